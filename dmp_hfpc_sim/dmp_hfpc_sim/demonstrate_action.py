"""The simulator's /sim/demonstrate action (dmp_hfpc_msgs/action/RunDemonstration): a
goal starts the demonstrator and ends when the demonstration does, with feedback every
FEEDBACK_PERIOD s of wall time; a cancel lets go of the arm, a reset_scene aborts it.
One goal at a time.  The goal's coroutine waits for the step loop (`watch`, after
each step) without holding the one thread that steps the world.
"""
from __future__ import annotations

import time
import traceback
from dataclasses import dataclass
from typing import Callable

from rclpy.action import ActionServer, CancelResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.task import Future

from dmp_hfpc_msgs.action import RunDemonstration as RunDemonstrationAction
from dmp_hfpc_ros.conversions import stamp_from_seconds

FEEDBACK_PERIOD = 0.1       # s of wall time between a demonstration goal's feedback messages


@dataclass
class DemonstrationGoal:
    """A running /sim/demonstrate goal."""

    handle: ServerGoalHandle
    ended: Future                       # set to (how it ended, s of sim time) by DemonstrateAction.watch
    start: float                        # s, sim
    duration: float                     # s of sim time
    last_feedback: float = 0.0          # s, monotonic


class DemonstrateAction:
    """The action on `node`; start(task, duration, reset start pose) starts a
    demonstration (ValueError naming why not) and returns its duration and start (s, sim)."""

    def __init__(self, node, start: Callable[[str, float, str], tuple[float, float]]) -> None:
        self.log = node.get_logger()
        self._start = start
        self.goal: DemonstrationGoal | None = None
        self.server = ActionServer(node, RunDemonstrationAction, "/sim/demonstrate", self._on_goal,
                                   cancel_callback=lambda _: CancelResponse.ACCEPT)

    def destroy(self) -> None:
        self.server.destroy()

    async def _on_goal(self, goal_handle):
        """The demonstrate action, its unforeseen errors answered (as guarded() does for
        the services): raised out of an action's coroutine, they would end the loop."""
        try:
            return await self._run(goal_handle)
        except Exception as exc:  # noqa: BLE001 - the point is to catch everything
            self.log.error(f"demonstrate failed:\n{traceback.format_exc()}")
            if goal_handle.is_active:
                goal_handle.abort()
            return RunDemonstrationAction.Result(
                success=False, message=f"internal error in demonstrate: {type(exc).__name__}: {exc}")

    async def _run(self, goal_handle):
        """Start, then wait (a coroutine, resumed by watch() after each step) for
        the demonstration's end, a cancel or a reset."""
        result = RunDemonstrationAction.Result()
        request = goal_handle.request
        try:
            if self.goal is not None:
                raise ValueError("another demonstration goal is running: cancel it or let it end")
            result.duration, start = self._start(request.task, float(request.duration), request.reset_start_pose)
        except ValueError as exc:
            result.success, result.message = False, f"demonstrate refused: {exc}"
            goal_handle.abort()
            return result
        result.start = stamp_from_seconds(start)
        ended = Future()
        self.goal = DemonstrationGoal(goal_handle, ended, start, result.duration)
        try:
            how, at = await ended
        finally:
            self.goal = None
        result.end = stamp_from_seconds(at)
        held = f"{at - start:.2f} s of the {result.duration:.2f} s"
        if how == "cancelled":
            result.message = f"cancelled: the demonstrator let go of the arm after {held}"
            goal_handle.canceled()
        elif how == "done":
            result.success = True
            result.message = f"demonstrated {request.task!r}: {result.duration:.2f} s of sim time"
            goal_handle.succeed()
        else:
            result.message = f"aborted: the demonstration ended after {held} ({how})"
            goal_handle.abort()
        self.log.info(f"demonstrate {request.task!r}: {result.message}")
        return result

    def watch(self, session, dt: float) -> None:
        """After each step (of dt s) while a goal runs: end it (done, cancelled, or replaced
        by a reset) or send its feedback."""
        goal = self.goal
        if goal is None or goal.ended.done():
            return
        now = session.world.time
        elapsed = session.demonstration_elapsed()
        if goal.handle.is_cancel_requested:
            session.stop_demonstration()
            goal.ended.set_result(("cancelled", now))
        elif elapsed is None:
            # The session lets go once the script's time is over; before it, a reset did.
            finished = now - goal.start >= goal.duration - 1.5 * dt
            goal.ended.set_result(("done" if finished else session.schedule_failure
                                   or "the scene was reset (reset_scene)", now))
        elif time.monotonic() - goal.last_feedback >= FEEDBACK_PERIOD:
            goal.last_feedback = time.monotonic()
            goal.handle.publish_feedback(RunDemonstrationAction.Feedback(
                stamp=stamp_from_seconds(now), elapsed=max(elapsed, 0.0), duration=goal.duration))
