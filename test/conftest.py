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

"""Shared fixtures: the paper's Fig. 3 actuators and the colcon install tree."""

import os
from pathlib import Path

import pytest

from hasel_ros.actuator import Actuator

REPO = Path(__file__).resolve().parent.parent
INSTALL = Path(os.environ.get('HASEL_ROS_INSTALL', REPO / 'install')) / 'hasel_ros'


def fig3(viscosity):
    """Return the Fig. 3 actuator (12 x 4 cm L0WS shell, 0.6 kg, 6 kV) with an oil."""
    return Actuator(width=0.12, length=0.04, film_thickness=20.3e-6,
                    relative_permittivity=3.5, viscosity=viscosity, load_mass=0.6)


@pytest.fixture
def make_fig3():
    """Return the function fig3(viscosity)."""
    return fig3


@pytest.fixture
def viscous():
    return fig3(0.96)


@pytest.fixture
def inertial():
    return fig3(4.6e-3)


@pytest.fixture(scope='session')
def repo():
    """Return the repository root."""
    return REPO


@pytest.fixture(scope='session')
def install_tree():
    """Return the colcon install prefix install/hasel_ros; fail if it is not built."""
    if not (INSTALL / 'share' / 'hasel_ros' / 'package.xml').is_file():
        pytest.fail(f'no colcon install tree at {INSTALL}; run ./run_tests.sh')
    return INSTALL
