"""Pairing each joint state with the F/T reading of the same simulator step.

The simulator publishes a step's wrench, then its joint state, on two topics; DDS
orders messages within a topic, not across topics, so a node may see a state
before its reading.  A node that used "the latest reading" would then compute
with the previous step's, and what it computes would depend on the CPU's load.
`StatePairing` hands out states in order (`first_ready`, then `pop_first`), each with the reading stamped like it
(or, where that reading was lost, the newest one before it).
"""
from __future__ import annotations

from collections import deque

import numpy as np

KEEP = 64         # readings kept waiting for their state (64 ms at 1 kHz)


class StatePairing:
    def __init__(self) -> None:
        self._readings: dict[int, np.ndarray] = {}
        self._order: deque[int] = deque()
        self._states: deque = deque()
        self.newest_reading_ns = -1

    def add_reading(self, stamp_ns: int, values: np.ndarray) -> None:
        self._readings[stamp_ns] = values
        self._order.append(stamp_ns)
        self.newest_reading_ns = max(self.newest_reading_ns, stamp_ns)
        while len(self._order) > KEEP:
            self._readings.pop(self._order.popleft(), None)

    def add_state(self, stamp_ns: int, state) -> None:
        self._states.append((stamp_ns, state))

    @property
    def waiting(self) -> int:
        return len(self._states)

    def first_ready(self):
        """(stamp ns, state, reading) of the first waiting state if its reading is in
        (a state whose reading was lost gets the newest earlier one), else None.  Until
        the first reading arrives, states come with reading None: at start-up the
        reading topic may match after the states' topic, and nothing is waited for."""
        if not self._states:
            return None
        stamp, state = self._states[0]
        reading = self._readings.get(stamp)
        if reading is None and self.newest_reading_ns < 0:
            return stamp, state, None          # no reading yet at all (the topic is still matching)
        if reading is None:
            if self.newest_reading_ns < stamp:
                return None
            earlier = [s for s in self._order if s < stamp]
            if not earlier:
                return None
            reading = self._readings[max(earlier)]
        return stamp, state, reading

    def pop_first(self) -> None:
        self._states.popleft()

    def take_oldest(self, fallback: np.ndarray):
        """Give up waiting for the first state's reading (a watchdog): (stamp, state, reading)."""
        stamp, state = self._states.popleft()
        return stamp, state, self._readings.get(stamp, fallback)
