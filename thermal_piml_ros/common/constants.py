"""Physical constants and shared defaults (SI units, kelvin)."""

SIGMA = 5.670374419e-8          # Stefan-Boltzmann constant, W/m^2/K^4
KELVIN_OFFSET = 273.15          # 0 degC in kelvin
DEFAULT_TEMPERATURE_K = 290.0   # uniform temperature of warm-ups and of the initial estimate
# REP-105 frame of the spacecraft body: the frame_id of every ThermalState, live
# (the node's ``frame_id`` parameter default) and in the bags of ``generate``.
BODY_FRAME_ID = 'base_link'
