"""Learning from demonstration: the demonstration, the contact classifier and segmentation,
the constraint frame (eq. 8-9), the task and its file."""
from dmp_hfpc.learning.constraint_frame import (MIN_FORCE, PARALLEL_ANGLE, frames_from_forces,
    frame_quaternions, ForceDemo, force_demo, force_along_z)
from dmp_hfpc.learning.contact import (WINDOW, SAMPLE_TIME, NOISE_SIGMAS, MIN_DURATION, FREE_SPACE_TIME,
    PHASE_TYPES, estimate_mu0, ContactClassifier, classify, remove_short_runs, Segment, segment)
from dmp_hfpc.learning.demonstration import (Demonstration, from_robot_samples, MAX_GAP_PERIODS, load_bag,
    SEGMENTS_FILE, save_segments)
from dmp_hfpc.learning.task import Phase, Task, learn_task
from dmp_hfpc.learning.task_file import (FORMAT, VERSION, SUPPORTED_VERSIONS, QUAT_NORM_TOLERANCE,
                                         TaskFormatError, task_to_dict, TASK_NAME, task_file, save_task,
                                         task_from_dict, load_task)

__all__ = [
    'MIN_FORCE', 'PARALLEL_ANGLE', 'frames_from_forces', 'frame_quaternions', 'ForceDemo', 'force_demo',
    'force_along_z', 'WINDOW', 'SAMPLE_TIME', 'NOISE_SIGMAS', 'MIN_DURATION', 'FREE_SPACE_TIME',
    'PHASE_TYPES', 'estimate_mu0', 'ContactClassifier', 'classify', 'remove_short_runs', 'Segment',
    'segment', 'Demonstration', 'from_robot_samples', 'MAX_GAP_PERIODS', 'load_bag', 'SEGMENTS_FILE',
    'save_segments', 'FORMAT', 'VERSION', 'SUPPORTED_VERSIONS', 'QUAT_NORM_TOLERANCE', 'TaskFormatError',
    'Phase', 'Task', 'learn_task', 'task_to_dict', 'TASK_NAME', 'task_file', 'save_task',
    'task_from_dict', 'load_task',
]
