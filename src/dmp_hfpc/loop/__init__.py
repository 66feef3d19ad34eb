"""The loop: the in-process session that steps state, run, controller and physics, the
simulator's step loop and who answers its states, lockstep's pairing, and the numba warm-up."""
from dmp_hfpc.loop.session import (DT, Recording, start_configuration, make_demonstrator,
    record_demonstration, START_POSES, TARE_SAMPLES, TARE_MAX_CONTACT, SimState, SimSession, RunOutcome,
    execute_task)
from dmp_hfpc.loop.stepping import Answers, InProcessAnswers, SimLoop, TopicAnswers, Waits
from dmp_hfpc.loop.pairing import LockstepAnswers, StatePairing

__all__ = [
    'DT', 'Recording', 'start_configuration', 'make_demonstrator', 'record_demonstration', 'START_POSES',
    'TARE_SAMPLES', 'TARE_MAX_CONTACT', 'SimState', 'SimSession', 'RunOutcome', 'execute_task',
    'Answers', 'InProcessAnswers', 'SimLoop', 'TopicAnswers', 'Waits', 'LockstepAnswers', 'StatePairing',
]
