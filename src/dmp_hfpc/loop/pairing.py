"""Pairing each joint state with the F/T reading of the same step, and answering states
in lockstep once what they need has come.

The simulator publishes a step's wrench, then its joint state, on two topics; DDS
orders messages within a topic, not across topics, so a node may see a state
before its reading.  A node that used "the latest reading" would then compute
with the previous step's, and what it computes would depend on the CPU's load.
`StatePairing` hands out states in order (`first_ready`, then `pop_first`), each with
the reading stamped like it (or, where that reading was lost, the newest one before it).
`LockstepAnswers` is the controller's side of lockstep: a state is answered once its
reading and, on a setpoint tick, its setpoint are in; one left waiting is a watchdog fault.
"""
from __future__ import annotations

import time
from collections import deque
from typing import Callable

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
        reading topic may match after the states' topic, and nothing is waited for.
        A state older than every reading kept comes with reading None too: readings
        arrive in order, so its own is lost, and one of a later step is no reading of
        its (a node whose queues overflowed waited for it for ever)."""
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
                return stamp, state, None
            reading = self._readings[max(earlier)]
        return stamp, state, reading

    def pop_first(self) -> None:
        self._states.popleft()

    def take_oldest(self, fallback: np.ndarray):
        """Give up waiting for the first state's reading (a watchdog): (stamp, state, reading)."""
        stamp, state = self._states.popleft()
        return stamp, state, self._readings.get(stamp, fallback)


class LockstepAnswers:
    """States answered in order: answer(stamp ns, state, reading) for each whose reading
    (StatePairing) and, when setpoint_due(t s), setpoint have come; fault(reason) for the
    oldest one kept waiting over `timeout` s of `clock` (wall), which is then answered
    with the newest reading."""

    def __init__(self, setpoint_due: Callable[[float], bool], answer: Callable[[int, object, np.ndarray], None],
                 fault: Callable[[str], None], timeout: float, clock: Callable[[], float] = time.monotonic) -> None:
        self._due, self._answer, self._fault = setpoint_due, answer, fault
        self.timeout, self.clock = timeout, clock
        self.pairing = StatePairing()
        self.reading = np.zeros(6)             # the newest reading: for a state whose own never came
        self._waiting_since: float | None = None

    def add_reading(self, stamp_ns: int, reading: np.ndarray) -> None:
        self.reading = reading
        self.pairing.add_reading(stamp_ns, reading)
        self.answer_ready()

    def add_state(self, stamp_ns: int, state) -> None:
        if self.pairing.waiting == 0:
            self._waiting_since = self.clock()
        self.pairing.add_state(stamp_ns, state)
        self.answer_ready()

    def answer_ready(self) -> None:
        """Answer, in order, each waiting state whose reading and (if due) setpoint are in."""
        while (first := self.pairing.first_ready()) is not None:
            stamp, state, reading = first
            if self._due(stamp * 1e-9):
                return
            self.pairing.pop_first()
            self._answer(stamp, state, self.reading if reading is None else reading)
            self._waiting_since = self.clock() if self.pairing.waiting else None

    def check(self) -> None:
        """The watchdog: a state waiting over timeout s is a fault, then answered."""
        if self._waiting_since is None or self.clock() - self._waiting_since <= self.timeout:
            return
        stamp, state, reading = self.pairing.take_oldest(self.reading)
        missing = "its setpoint (is the DMP server running?)" if self._due(stamp * 1e-9) else "its F/T reading"
        self._fault(f"watchdog fault: the state at t = {stamp * 1e-9:.3f} s waited {self.timeout:.1f} s for {missing}")
        self._answer(stamp, state, reading)
        self._waiting_since = self.clock() if self.pairing.waiting else None
        self.answer_ready()
