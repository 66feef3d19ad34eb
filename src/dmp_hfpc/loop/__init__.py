"""The loop: the in-process session that steps state, run, controller and physics, and the numba warm-up."""
from dmp_hfpc.loop.session import (DT, Recording, start_configuration, make_demonstrator,
    record_demonstration, START_POSES, TARE_SAMPLES, TARE_MAX_CONTACT, SimState, SimSession, RunOutcome,
    execute_task)

__all__ = [
    'DT', 'Recording', 'start_configuration', 'make_demonstrator', 'record_demonstration', 'START_POSES',
    'TARE_SAMPLES', 'TARE_MAX_CONTACT', 'SimState', 'SimSession', 'RunOutcome', 'execute_task',
]
