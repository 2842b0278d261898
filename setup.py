# Copyright 2026 The hasel_ros authors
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

from glob import glob

from setuptools import find_packages, setup

package_name = 'hasel_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name + '.model': ['transition_table.npz']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='hasel_ros maintainers',
    maintainer_email='maintainers@users.noreply.haselros.example',
    description='Peano-HASEL electrohydraulic soft actuators on ROS 2',
    license='Apache-2.0',
    # dask.distributed for --scheduler (doc/distributed.md); rosdep: python3-distributed.
    extras_require={'test': ['pytest'],
                    'distributed': ['dask==2026.8.0', 'distributed==2026.8.0']},
    entry_points={
        'console_scripts': [
            'predict = hasel_ros.cli.predict:main',
            'simulate = hasel_ros.cli.simulate:main',
            'analyze = hasel_ros.cli.analyze:main',
            'identify = hasel_ros.cli.identify:main',
            'sweep = hasel_ros.cli.sweep:main',
            'plant = hasel_ros.nodes.executables:plant',
            'observer = hasel_ros.nodes.executables:observer',
            'command = hasel_ros.nodes.executables:command',
            'bringup = hasel_ros.nodes.bringup:main',
            'emulator = hasel_ros.cli.emulator:main',
            'record = hasel_ros.nodes.record:main',
        ],
        'hasel_ros.backends': [
            'simulated = hasel_ros.hardware.backend:SimulatedBackend',
            'serial = hasel_ros.hardware.serial_backend:SerialBackend',
        ],
        'pytest11': [
            'hasel_ros = hasel_ros.testing.plugin',
        ],
    },
)
