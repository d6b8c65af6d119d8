# Copyright 2026 thermal_piml_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Physical constants and shared defaults (SI units, kelvin)."""

SIGMA = 5.670374419e-8          # Stefan-Boltzmann constant, W/m^2/K^4
KELVIN_OFFSET = 273.15          # 0 degC in kelvin
DEFAULT_TEMPERATURE_K = 290.0   # uniform temperature of warm-ups and of the initial estimate
# REP-105 frame of the spacecraft body: the frame_id of every ThermalState, live
# (the node's ``frame_id`` parameter default) and in the bags of ``generate``.
BODY_FRAME_ID = 'base_link'
