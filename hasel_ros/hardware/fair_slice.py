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
A short time slice for a thread under Linux's fair scheduler, so that its wake-ups preempt.

Linux's EEVDF scheduler (6.12 and later) takes a time-shared thread's own
slice in sched_setattr's ``sched_runtime`` (0.1 to 100 ms; default about
3 ms): a thread with a shorter slice gets an earlier virtual deadline, so
that it preempts the running thread when it wakes, without real-time
priority and without a privilege; it gets no larger share of the CPU.  A
sampler that sleeps to each deadline wants that.  Elsewhere (another
kernel, another system) request() answers False and nothing changes.
"""

import ctypes
import os
import platform

SAMPLER_SLICE_NS = 100_000
"""The slice a sampling thread asks for, ns: the shortest the kernel takes."""

_SCHED_SETATTR = {'x86_64': 314, 'aarch64': 274}
_SCHED_GETATTR = {'x86_64': 315, 'aarch64': 275}
"""The system calls' numbers (glibc has no wrapper)."""


class _Attributes(ctypes.Structure):
    """struct sched_attr (SCHED_ATTR_SIZE_VER1)."""

    _fields_ = [('size', ctypes.c_uint32), ('policy', ctypes.c_uint32),
                ('flags', ctypes.c_uint64), ('nice', ctypes.c_int32),
                ('priority', ctypes.c_uint32), ('runtime', ctypes.c_uint64),
                ('deadline', ctypes.c_uint64), ('period', ctypes.c_uint64),
                ('util_min', ctypes.c_uint32), ('util_max', ctypes.c_uint32)]


def _syscall(numbers, *arguments):
    number = numbers.get(platform.machine())
    if number is None or not hasattr(os, 'SCHED_OTHER'):
        return -1
    return ctypes.CDLL(None, use_errno=True).syscall(number, 0, *arguments)


def request(slice_ns=SAMPLER_SLICE_NS):
    """Give the calling time-shared thread a slice of ``slice_ns``; return whether it took it."""
    attributes = _Attributes(size=ctypes.sizeof(_Attributes), policy=os.SCHED_OTHER,
                             nice=os.getpriority(os.PRIO_PROCESS, 0), runtime=int(slice_ns))
    return _syscall(_SCHED_SETATTR, ctypes.byref(attributes), 0) == 0


def current():
    """Return the calling thread's slice, ns (0: unknown, or not time-shared)."""
    attributes = _Attributes()
    if _syscall(_SCHED_GETATTR, ctypes.byref(attributes), ctypes.sizeof(_Attributes), 0) != 0:
        return 0
    return int(attributes.runtime) if attributes.policy == os.SCHED_OTHER else 0
