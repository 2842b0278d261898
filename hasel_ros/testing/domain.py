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
ROS domains for tests: one per test, none shared by two tests on this machine.

A domain is held by an exclusive lock on a file in the temporary directory,
which the kernel releases when the holder closes it or dies, so concurrent
pytest sessions (and a crashed one) never share or leak a domain.  Domains
come from DOMAINS, the range that is safe on Linux (ports below the
ephemeral range).
"""

import fcntl
import os
from pathlib import Path
import tempfile

DOMAINS = range(1, 102)
"""ROS_DOMAIN_IDs handed out (0 is left to interactive use)."""

LOCK_DIRECTORY = Path(tempfile.gettempdir()) / 'hasel_ros_domains'
"""Where the lock files live, one per domain."""

_next_start = None
"""Index in DOMAINS where this process's next claim starts looking (None: none yet)."""


class DomainsExhausted(RuntimeError):
    """Every domain in DOMAINS is held by another test."""


def claim_domain():
    """
    Return (domain id, lock file) for a domain no other test holds.

    Keep the file open while the domain is in use; closing it frees the
    domain.  The first claim starts at a point that depends on the process
    id, so parallel sessions rarely contend for the same lock; each later
    one starts after the domain claimed before it.  Consecutive tests thus
    get different domains, and a process that a test left running, or a
    participant that a killed process left in discovery, is not in the next
    test's domain.
    """
    global _next_start
    LOCK_DIRECTORY.mkdir(exist_ok=True)
    start = os.getpid() % len(DOMAINS) if _next_start is None else _next_start
    for offset in range(len(DOMAINS)):
        index = (start + offset) % len(DOMAINS)
        lock = open(LOCK_DIRECTORY / f'domain_{DOMAINS[index]}.lock', 'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        _next_start = index + 1
        return DOMAINS[index], lock
    raise DomainsExhausted(f'all {len(DOMAINS)} ROS domains are held by other tests '
                           f'(locks in {LOCK_DIRECTORY})')


def claim_isolated_domain():
    """
    Claim a domain (claim_domain) for this process and the processes it starts.

    Sets ROS_DOMAIN_ID and localhost-only discovery in os.environ and returns
    (domain id, lock file), for a benchmark or a script outside pytest.
    """
    domain, lock = claim_domain()
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return domain, lock
