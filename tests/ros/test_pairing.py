"""StatePairing: each joint state with the F/T reading of its step, whatever order the
two topics deliver in, and never a wait for a reading that can no longer come."""
from __future__ import annotations

import numpy as np

from dmp_hfpc_ros.pairing import KEEP, StatePairing


def _ms(k: int) -> int:
    return k * 1_000_000


def test_a_state_gets_the_reading_of_its_step_in_either_order():
    p = StatePairing()
    p.add_reading(_ms(0), np.zeros(6))
    p.add_state(_ms(1), "s1")
    assert p.first_ready() is None                        # its reading may still come
    p.add_reading(_ms(1), np.ones(6))
    stamp, state, reading = p.first_ready()
    assert (stamp, state) == (_ms(1), "s1") and np.array_equal(reading, np.ones(6))


def test_a_lost_reading_is_replaced_by_the_newest_earlier_one():
    p = StatePairing()
    for k in (0, 1, 3):
        p.add_reading(_ms(k), np.full(6, float(k)))
    p.add_state(_ms(2), "s2")
    assert p.first_ready()[2][0] == 1.0


def test_a_state_older_than_every_reading_kept_comes_without_one():
    """A backlog of states behind KEEP readings (a node whose 1 kHz path stalled while
    its queues overflowed): before, first_ready waited for ever on the first one, and
    the DMP server never ticked its run again."""
    p = StatePairing()
    for k in range(100, 100 + KEEP + 10):
        p.add_reading(_ms(k), np.full(6, float(k)))
    p.add_state(_ms(50), "old")
    p.add_state(_ms(120), "kept")
    assert p.first_ready() == (_ms(50), "old", None)
    p.pop_first()
    stamp, state, reading = p.first_ready()
    assert (stamp, state) == (_ms(120), "kept") and reading[0] == 120.0
