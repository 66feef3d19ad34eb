"""Movement primitives: the DMP (eq. 1-3), the quaternion DMP (eq. 10-11) and the contact terms (eq. 12-14)."""
from dmp_hfpc.primitives.cdmp import (QuaternionDMP)
from dmp_hfpc.primitives.contact_dmp import (ALPHA_F, ALPHA_C, ALPHA_NC, EPSILON, CONVERGED_DISTANCE,
    CONVERGED_SPEED, MIN_CONTACT_DISTANCE, Halting, PhaseHalting, DynamicGoal, EpsilonPush,
    IncrementalSelection)
from dmp_hfpc.primitives.dmp import (ALPHA_Z, ALPHA_S, N_BASIS, RIDGE, DERIVATIVE_WINDOW, DERIVATIVE_ORDER,
    MIN_SAMPLES, TAIL_EXTENT, FIT_SAMPLES_PER_BASIS, DMPParameters, DMP_PARAMETERS, Basis, check_demo, smooth_derivative,
    derivatives, ridge_fit, fit_weights, DMPState, Primitive, DMP)

__all__ = [
    'QuaternionDMP', 'ALPHA_F', 'ALPHA_C', 'ALPHA_NC', 'EPSILON', 'CONVERGED_DISTANCE', 'CONVERGED_SPEED',
    'MIN_CONTACT_DISTANCE', 'Halting', 'PhaseHalting', 'DynamicGoal', 'EpsilonPush',
    'IncrementalSelection', 'ALPHA_Z', 'ALPHA_S', 'N_BASIS', 'RIDGE', 'DERIVATIVE_WINDOW',
    'DERIVATIVE_ORDER', 'MIN_SAMPLES', 'TAIL_EXTENT', 'FIT_SAMPLES_PER_BASIS', 'DMPParameters', 'DMP_PARAMETERS', 'Basis',
    'check_demo', 'smooth_derivative', 'derivatives', 'ridge_fit', 'fit_weights', 'DMPState', 'Primitive',
    'DMP',
]
