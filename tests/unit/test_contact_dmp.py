"""Contact-aware extensions (Sec. IV-B)."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.contact_dmp import DynamicGoal, EpsilonPush, Halting, IncrementalSelection
from dmp_hfpc.dmp import DMP, DMPParameters

DT = 1e-3


def _reach(duration=2.0):
    t = np.arange(0, duration + DT / 2, DT)
    u = t / duration
    mj = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
    return DMP.fit(t, np.stack([0.1 * mj, 0.1 * mj, -0.2 * mj], 1))


def _run(dmp, halting, contact_z, duration):
    """Step the DMP; a surface at z = contact_z pushes back when reached.

    As in the paper's angled approach, the dynamic goal (eq. 13) acts on the
    same dimensions as the halting, driven by the contact classifier.
    """
    state = dmp.start()
    goal = DynamicGoal()
    s = 1.0
    for _ in range(int(duration / DT)):
        f = np.array([0.0, 0.0, 5.0 if state.y[2] <= contact_z else 0.0])
        in_contact = float(np.abs(f).max() > 0.5)
        sigma = np.where(halting.dims, in_contact, 0.0)
        dmp.step(state, s, DT, halt=np.asarray(halting.divisor(np.full(3, in_contact), f[2] * np.ones(3))))
        state.g = np.asarray(goal.step(state.g, state.y, dmp.goal, sigma, DT))
        s *= np.exp(-dmp.params.alpha_s * DT / dmp.tau)
    return state


def test_halting_on_z_stops_z_while_x_y_converge():
    dmp = _reach()
    state = _run(dmp, Halting(np.array([False, False, True])), contact_z=-0.1, duration=4.0)
    assert np.abs(state.y[:2] - dmp.goal[:2]).max() < 1e-3        # x, y reached
    assert state.y[2] > -0.12                                    # z halted near the surface


def test_halting_on_all_dims_leaves_x_y_short():
    dmp = _reach()
    state = _run(dmp, Halting(np.array([True, True, True])), contact_z=-0.1, duration=4.0)
    assert np.abs(state.y[:2] - dmp.goal[:2]).min() > 0.01


def test_dynamic_goal_moves_to_y_under_contact_and_back_without():
    goal = DynamicGoal(alpha_c=5.0, alpha_nc=5.0)
    g0, y = np.array([0.0, 0.0, -0.2]), np.array([0.0, 0.0, -0.1])
    g = g0.copy()
    for _ in range(2000):
        g = goal.step(g, y, g0, 1.0, DT)
    assert np.abs(g - y).max() < 1e-4 * 1.01 + np.abs(g0 - y).max() * np.exp(-10) 
    for _ in range(2000):
        g = goal.step(g, y, g0, 0.0, DT)
    assert np.abs(g - g0).max() < 0.1 * np.exp(-10) * 1.01 + 1e-9


def test_incremental_selection_is_one_at_contact_and_falls_monotonically_to_zero():
    sel = IncrementalSelection()
    y, g = np.array([0.0, 0.0, -0.10]), np.array([0.0, 0.0, -0.15])
    assert sel.value(y, g) == 1.0
    sel.on_contact(y, g)
    goal = DynamicGoal()
    values = []
    for _ in range(3000):
        values.append(sel.value(y, g))
        g = goal.step(g, y, g, 1.0, DT)
    values = np.array(values)
    assert values[0] == pytest.approx(1.0)
    assert np.all(np.diff(values) <= 1e-12)
    assert values[-1] < 1e-3


def test_epsilon_push_moves_at_constant_velocity():
    dmp = _reach(1.0)
    state = dmp.start()
    push = EpsilonPush(direction=np.array([0.0, 0.0, -1.0]), epsilon=0.0005)
    s, zs = 1.0, []
    for k in range(int(8.0 / DT)):
        state.g = np.asarray(push.goal(state.g, state.y, state.yd, in_contact=False))
        dmp.step(state, s, DT)
        s *= np.exp(-dmp.params.alpha_s * DT / dmp.tau)
        zs.append(state.y[2])
    p = DMPParameters()
    expected = p.alpha_v * 0.0005 / (p.beta_v * dmp.tau)     # m/s, see contact_dmp
    speed = -np.gradient(np.array(zs), DT)
    assert push.active
    assert speed[-3000:].mean() == pytest.approx(expected, rel=0.02)
    assert speed[-3000:].std() < 0.02 * expected
