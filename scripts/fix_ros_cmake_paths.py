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

"""
Rewrite the build-machine include paths baked into the ROS wheels' CMake files.

The ros-jazzy-* wheels export CMake targets that name the Python and numpy include
directories of the machine they were built on (/opt/python/cp311-cp311/...).
CMake refuses targets with non-existent include paths, so point them at this venv.
"""
import pathlib
import re
import sys
import sysconfig

import numpy


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    py_inc = sysconfig.get_paths()['include']
    np_inc = numpy.get_include()
    np_pat = re.compile(r'/opt/python/cp311-cp311/[^;"\s]*numpy/(?:_core|core)/include')
    py_pat = re.compile(r'/opt/python/cp311-cp311/include/python3\.11')
    changed = 0
    for path in (prefix / 'share').glob('*/cmake/*.cmake'):
        text = path.read_text()
        if '/opt/python/cp311-cp311' not in text:
            continue
        new = py_pat.sub(py_inc, np_pat.sub(np_inc, text))
        if new != text:
            path.write_text(new)
            changed += 1
    print(f'[setup] rewrote include paths in {changed} CMake files')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
