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
The three private rclpy APIs that hasel_ros uses, one function each.

rclpy 7.1 (Jazzy) has no public way to any: the parameter values that
apply to a node before it declares them, the exception that rclpy.init
raises for a bad command line, and publishing serialized messages without
Publisher.publish's checks of each (half of its 2-3 us a message).
test/test_rclpy_private.py fails, naming the API, the day an rclpy release
changes them.
"""


class PrivateApiChanged(RuntimeError):
    """rclpy no longer has a private API that hasel_ros relies on."""


def parameter_overrides(node):
    """
    Return {name: rclpy.parameter.Parameter} that apply to ``node`` and are not declared yet.

    What rclpy keeps from the parameter files (after ``/**`` and node-name
    matching), ``-p`` and the constructor's ``parameter_overrides``: its
    private ``Node._parameter_overrides``.
    """
    try:
        return dict(node._parameter_overrides)
    except AttributeError:
        raise PrivateApiChanged('rclpy.node.Node._parameter_overrides is gone: the nodes '
                                'cannot check their parameters before declaring them') from None


def rcl_error():
    """Return the exception class that rclpy.init raises for a bad command line (RCLError)."""
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation
        return rclpy_implementation.RCLError
    except (ImportError, AttributeError):
        raise PrivateApiChanged('rclpy.impl.implementation_singleton.rclpy_implementation'
                                '.RCLError is gone: bad command lines are no longer told '
                                'apart') from None


def publish_serialized(publisher, messages):
    """
    Publish each of ``messages`` (bytes: serialized messages of the publisher's type) in turn.

    One hold of the publisher's handle, and its private ``publish_raw`` for each.
    """
    handle = publisher.handle
    with handle:
        try:
            publish = handle.publish_raw
        except AttributeError:
            raise PrivateApiChanged('the handle of rclpy.publisher.Publisher has no '
                                    'publish_raw: serialized samples cannot be published '
                                    'in one go') from None
        for message in messages:
            publish(message)
