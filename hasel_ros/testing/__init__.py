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

"""
Integration-test kit for stacks built on hasel_ros: a pytest plugin (doc/testing.md).

Installed with the package, it registers itself through the ``pytest11``
entry point ``hasel_ros``, so a downstream package's tests get its fixtures
(``hasel_domain``, ``hasel_probe``, ``hasel_stack``; see
``hasel_ros.testing.plugin``) without a conftest.py; ``-p no:hasel_ros``
turns it off.  The pieces, for use without the fixtures:

- ``domain.claim_domain``: a ROS domain no other test on this machine holds;
- ``probe.Probe``: a test-side node that records any topic and spins until
  a condition holds;
- ``stack.Stack`` and ``stack.executable``: the installed hasel_ros
  executables as processes, found through the ament index, stopped with a
  check for 0 V.
"""
