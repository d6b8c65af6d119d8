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

import glob
import os

from setuptools import find_packages, setup

package_name = 'thermal_piml_ros'


def tree(src):
    """Return data_files entries that install every file under src into share/<pkg>/<src>."""
    out = {}
    for path in glob.glob(os.path.join(src, '**', '*'), recursive=True):
        if os.path.isfile(path):
            share = os.path.join('share', package_name, os.path.dirname(path))
            out.setdefault(share, []).append(path)
    return sorted(out.items())


setup(
    name=package_name,
    version='0.1.0',
    # training/ (a top-level folder of the repository) installs as thermal_piml_ros.training.
    packages=find_packages(include=[package_name, package_name + '.*'])
    + [f'{package_name}.training'] + [f'{package_name}.training.{p}'
                                      for p in find_packages('training')],
    package_dir={f'{package_name}.training': 'training'},
    package_data={f'{package_name}.training': ['presets/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ] + tree('config') + tree('models') + tree('launch'),
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='thermal_piml_ros developers',
    maintainer_email='thermal-piml@example.com',
    description='Physics-informed ML spacecraft thermal prediction for ROS 2 Jazzy.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'thermal-piml = thermal_piml_ros.cli.main:main',
            'thermal_estimator = thermal_piml_ros.node.estimator_node:main',
        ],
    },
)
