"""The simulator's step loop, and who answers its states.

For each step the loop publishes the state, asks its `Answers` for the torques (the
answer paces the step: lockstep waits for it, realtime for the wall clock's tick), and
steps the physics with them, or with the safe hold when none came.  Two kinds of
answers, one loop:
- `InProcessAnswers` (composed): the controller answers by a call (the tick order),
  lockstep then steps at once, realtime at the next tick;
- `TopicAnswers` (separate): the controller's commands come on a topic; lockstep waits
  for the one that answers the state (`AnswerWatchdog`), realtime takes the newest if it
  is fresh.  While no controller publishes, the arm is held at real time.
The host (the simulator bridge) hands in its clock, its spin and its stop flag, so
tests run the loop with neither ROS nor a wall clock.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from dmp_hfpc.loop.pacing import AnswerWatchdog, Collector, StepTimes, StepTiming, TickClock
from dmp_hfpc.loop.session import SimSession, SimState

DISCOVERY_PERIOD = 0.2      # s of wall time between two looks for the command's publishers (a graph query)
SPIN_EVERY = 10             # composed lockstep: steps per spin of the host (a spin costs ~100 us)


@dataclass
class Waits:
    """How the host waits: realtime (on the wall clock's ticks) or lockstep, its tick
    clock, its spin (callbacks run inside it, for up to the given s), its garbage
    collector and its stop flag."""

    realtime: bool
    ticks: TickClock
    spin: Callable[[float], None]
    collector: Collector
    running: Callable[[], bool]


class Answers(Protocol):
    mode: int | None                    # the controller's mode with the newest answer (supervisor's codes)

    def poll(self, now: float) -> None:
        """Before each step (now: s, wall)."""

    def answer(self, step_ns: int, state: SimState, waits: Waits) -> np.ndarray | None:
        """The torques (nq,) for the state stamped step_ns, once due; None: hold safely."""

    def answering(self, now: float, sim_time: float) -> bool:
        """Whether a controller drives the arm (not the safe hold)."""


class InProcessAnswers:
    """Composed: answer(step ns, state) -> (torques (nq,), the controller's mode), by a call."""

    def __init__(self, answer: Callable[[int, SimState], tuple[np.ndarray, int]],
                 spin_every: int = SPIN_EVERY) -> None:
        self._answer = answer
        self.spin_every = spin_every
        self.mode: int | None = None
        self._steps = 0

    def poll(self, now: float) -> None:
        pass

    def answer(self, step_ns: int, state: SimState, waits: Waits) -> np.ndarray | None:
        tau, self.mode = self._answer(step_ns, state)
        if waits.realtime:
            waits.ticks.wait(waits.spin, waits.collector)
        elif self._steps % self.spin_every == 0:
            waits.spin(0.0)
        self._steps += 1
        return tau

    def answering(self, now: float, sim_time: float) -> bool:
        return True


class Logger(Protocol):
    def info(self, text: str) -> object: ...
    def error(self, text: str) -> object: ...


class TopicAnswers:
    """Separate: the controller's commands, handed in by the host's subscription
    (`receive`).  publishers() counts the topic's publishers (looked at every
    DISCOVERY_PERIOD s); log is the host's logger."""

    def __init__(self, realtime: bool, command_timeout: float, watchdog: AnswerWatchdog,
                 publishers: Callable[[], int], log: Logger, topic: str,
                 discovery_period: float = DISCOVERY_PERIOD) -> None:
        self.realtime = realtime
        self.command_timeout = command_timeout       # s, wall and sim (realtime): an older command trips the hold
        self.watchdog = watchdog
        self._publishers = publishers
        self._log = log
        self.topic = topic
        self.discovery_period = discovery_period
        self.controlled = False                      # a publisher was seen at the last look
        self.mode: int | None = None
        self._checked = -float("inf")
        self._stamp_ns: int | None = None            # the newest command's: the state it answers
        self._tau: np.ndarray | None = None          # its torques; None when it was invalid
        self._wall = 0.0

    def receive(self, state_stamp_ns: int, tau: np.ndarray | None, mode: int, now: float) -> None:
        """A command answering the state stamped state_stamp_ns (tau None: invalid), at now (s, wall)."""
        self._stamp_ns, self._tau, self._wall, self.mode = state_stamp_ns, tau, now, mode

    def poll(self, now: float) -> None:
        if now - self._checked <= self.discovery_period:
            return
        self._checked = now
        was, self.controlled = self.controlled, self._publishers() > 0
        if not self.controlled:
            self._stamp_ns = None                    # a controller that comes (back) is awaited afresh
        if self.controlled != was:
            self._log.info(f"{self.topic} has " + (
                ("a publisher: stepping at real time with its newest command" if self.realtime else
                 "a publisher: stepping in lockstep with it") if self.controlled else
                "no publisher: holding the arm at real time"))

    def _answers(self, step_ns: int) -> bool:
        return self._stamp_ns == step_ns

    def answer(self, step_ns: int, state: SimState, waits: Waits) -> np.ndarray | None:
        # Lockstep waits once the controller has answered a state: until then its
        # subscription may not have matched, and the state would never reach it.
        if not self.realtime and self.controlled and self._stamp_ns is not None:
            self.watchdog.wait(lambda: self._answers(step_ns), waits.spin, waits.running)
            if not waits.running():
                return None
            tau = self._tau if self._answers(step_ns) else None
            if tau is None and self.watchdog.fault():
                self._log.error(f"watchdog fault: no valid command answered the state at t = {step_ns * 1e-9:.3f} s "
                                   f"within {self.watchdog.timeout} s (is the controller running?): safe hold "
                                   f"({self.watchdog.faults} faults so far)")
            return tau
        # realtime, or lockstep with nobody controlling: the wall clock's tick.
        waits.ticks.wait(waits.spin, waits.collector)
        if not self.realtime or self._stamp_ns is None:
            return None
        if self.answering(waits.ticks.clock(), state.time):
            return self._tau
        self.watchdog.fault()                        # counted; realtime logs no fault per step
        return None

    def answering(self, now: float, sim_time: float) -> bool:
        """Lockstep: once a command came; realtime: the newest came at most command_timeout
        s (wall) ago and answers a state at most command_timeout s (sim) old."""
        if self._stamp_ns is None:
            return False
        if not self.realtime:
            return True
        return now - self._wall <= self.command_timeout and sim_time - self._stamp_ns * 1e-9 <= self.command_timeout


class SimLoop:
    """Steps `session` until waits.running() turns false.  publish(state) sends the state
    and returns its stamp (ns); epoch() changes when a service replaced the world's state
    (the new state is then published before any step); after_step() runs after each step
    (a demonstration's watch); on_timing and on_rtf take the step timing windows and the
    real-time factors."""

    def __init__(self, session: SimSession, answers: Answers, waits: Waits, *, publish: Callable[[SimState], int],
                 safe_hold: Callable[[], np.ndarray], epoch: Callable[[], int], after_step: Callable[[], None],
                 times: StepTimes, on_timing: Callable[[StepTiming], None], on_rtf: Callable[[float], None],
                 collect_each_step: bool) -> None:
        self.session, self.answers, self.waits = session, answers, waits
        self._publish, self._safe_hold, self._epoch, self._after_step = publish, safe_hold, epoch, after_step
        self.times, self._on_timing, self._on_rtf = times, on_timing, on_rtf
        self.collect_each_step = collect_each_step        # lockstep: collect after the step, not in a tick's wait

    def run(self) -> None:
        clock, waits = self.waits.ticks.clock, self.waits
        while waits.running():
            self.answers.poll(clock())
            state = self.session.state()
            step_ns = self._publish(state)
            epoch = self._epoch()
            tau = self.answers.answer(step_ns, state, waits)
            if not waits.running():
                break
            if self._epoch() != epoch:
                continue            # a service reset the world while we waited: publish the new state first
            self.session.step(tau if tau is not None else self._safe_hold())
            self._after_step()
            if self.collect_each_step:
                waits.collector.collect()
            now = clock()
            if timing := self.times.step(now):
                self._on_timing(timing)
            if (rtf := self.times.real_time_factor(now, self.session.world.time)) is not None:
                self._on_rtf(rtf)
