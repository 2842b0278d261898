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

"""The model's inversion on one float (the controller's per-sample path) against numpy's."""

import numpy as np
import pytest

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control.model_inversion import (
    _interpolate,
    model_phi,
    ModelValues,
    Move,
    sensitivity,
    shape_lists,
    shape_table,
)
from hasel_ros.model import geometry
from hasel_ros.model.actuator import Actuator


@pytest.fixture
def stiff():
    """Return the inertial Fig. 3 actuator with a stiffness (holding_phi's restoring term)."""
    actuator = Actuator.from_mapping(load_parameters(preset_path('fig3_inertial')))
    return actuator.with_values(stiffness=30.0)


def test_the_interpolation_of_one_float_is_np_interp():
    table = shape_table()
    lists = shape_lists()
    alphas = np.concatenate([np.random.default_rng(3).uniform(table[0][0] - 0.01,
                                                              table[0][-1] + 0.01, 2000),
                             table[0][:20], table[0][-1:]])
    for column in range(1, 5):
        wanted = np.interp(alphas, table[0], table[column])
        got = [_interpolate(alpha, lists[0], lists[column]) for alpha in alphas.tolist()]
        assert np.array_equal(got, wanted)


def test_model_phi_and_a_move_of_one_float_are_the_arrays(stiff):
    move = Move.plan(0.2, geometry.ALPHA_UNZIPPED, 0.0, 0.0, 0.9, 0.05)
    times = np.linspace(0.19, 0.26, 141)
    angles, rates, accelerations = move.at(times)
    phi = model_phi(stiff, angles, rates, accelerations)
    for k, t in enumerate(times.tolist()):
        one = move.at(t)
        assert all(type(value) is float for value in one)
        assert one == (angles[k], rates[k], accelerations[k])
        assert model_phi(stiff, *one) == pytest.approx(phi[k], rel=1e-14, abs=1e-14)


def test_model_values_are_the_functions_at_each_new_point(stiff):
    values = ModelValues(stiff)
    for alpha in (0.5, 0.5, 0.7, 0.5):
        assert values.holding_phi(alpha) == float(stiff.holding_phi(alpha))
        assert values.sensitivity(alpha) == sensitivity(stiff, alpha)
        assert values.model_phi(alpha, 1.0, -2.0) == float(model_phi(stiff, alpha, 1.0, -2.0))
