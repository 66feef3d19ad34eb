"""Contact-aware extensions (Sec. IV-B)."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.primitives.contact_dmp import ALPHA_C, ALPHA_F, DynamicGoal, EpsilonPush, Halting, IncrementalSelection, PhaseHalting
from dmp_hfpc.primitives.dmp import DMP, DMPParameters

DT = 1e-3


def _reach(duration=2.0):
    t = np.arange(0, duration + DT / 2, DT)
    u = t / duration
    mj = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
    return DMP.fit(t, np.stack([0.1 * mj, 0.1 * mj, -0.2 * mj], 1))


def _run(dmp, halting, contact_z, duration, dynamic_goal=True):
    """Step the DMP; a surface at z = contact_z pushes back with 5 N when reached.

    As in the paper's angled approach, the dynamic goal (eq. 13) acts on the
    same dimensions as the halting, driven by the contact classifier.
    """
    state = dmp.start()
    goal = DynamicGoal()
    s = 1.0
    for _ in range(int(duration / DT)):
        f = np.array([0.0, 0.0, CONTACT_FORCE if state.y[2] <= contact_z else 0.0])
        in_contact = float(np.abs(f).max() > 0.5)
        sigma = np.where(halting.dims, in_contact, 0.0)
        dmp.step(state, s, DT, halt=np.asarray(halting.divisor(np.full(3, in_contact), f[2] * np.ones(3))))
        if dynamic_goal:
            state.g = np.asarray(goal.step(state.g, state.y, dmp.goal, sigma, DT))
        s *= np.exp(-dmp.params.alpha_s * DT / dmp.tau)
    return state


CONTACT_FORCE = 5.0                    # N
# The reach is a min-jerk of 0.2 m down in 2 s; the surface at its midpoint is met at
# the peak speed 1.875 x 0.2 m / 2 s.
CONTACT_SPEED = 1.875 * 0.2 / 2.0      # m/s


def test_halting_on_z_stops_z_while_x_y_converge():
    dmp = _reach()
    state = _run(dmp, Halting(np.array([False, False, True])), contact_z=-0.1, duration=4.0)
    assert np.abs(state.y[:2] - dmp.goal[:2]).max() < 1e-3        # x, y reached
    # z creeps at most at the contact speed / (1 + alpha_f |f|) for the 0.5 s (2.5 / alpha_c)
    # the dynamic goal takes to come to the state: 1.8 mm (measured 1.45 mm; with
    # alpha_f 20 times weaker 17.7 mm, without halting 44 mm).
    creep = CONTACT_SPEED / (1.0 + ALPHA_F * CONTACT_FORCE) * 2.5 / ALPHA_C
    assert -0.1 - state.y[2] < creep


def test_halting_divides_the_velocity_of_the_halted_dimensions_only():
    """Eq. 11: tau dy/dt = v / (1 + alpha_f sigma |f|), for the chosen dimensions."""
    dmp = _reach()
    halting = Halting(np.array([False, True, True]))
    state, s = dmp.start(), 1.0
    for k in range(1000):
        contact = k >= 800
        div = np.asarray(halting.divisor(np.full(3, float(contact)), np.full(3, CONTACT_FORCE if contact else 0.0)))
        dmp.step(state, s, DT, halt=div)
        s *= np.exp(-dmp.params.alpha_s * DT / dmp.tau)
    np.testing.assert_allclose(state.yd, state.v / dmp.tau / np.array([1.0, 51.0, 51.0]), rtol=1e-12)
    assert halting.divisor([1.0, 1.0, 0.0], [-2.0, -2.0, 7.0]) == [1.0, 1.0 + ALPHA_F * 2.0, 1.0]


def test_halting_on_all_dims_leaves_x_y_short():
    """Halting alone (no dynamic goal): once the tool touches, x and y creep at most at
    (alpha_v / beta_v) |g - y| / (tau (1 + alpha_f |f|)) = 3 mm/s, so 2 s later they are
    still > 40 mm short of the goal they were 50 mm from; without halting they arrive."""
    dmp = _reach()
    state = _run(dmp, Halting(np.array([True, True, True])), contact_z=-0.1, duration=4.0, dynamic_goal=False)
    assert np.abs(state.y[:2] - dmp.goal[:2]).min() > 0.03
    free = _run(_reach(), Halting(np.array([True, True, True]), alpha_f=0.0), contact_z=-0.1, duration=4.0,
                dynamic_goal=False)
    assert np.abs(free.y[:2] - dmp.goal[:2]).max() < 1e-3
    with_goal = _run(_reach(), Halting(np.array([True, True, True])), contact_z=-0.1, duration=4.0)
    assert np.abs(with_goal.y[:2] - dmp.goal[:2]).min() > 0.03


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


def test_incremental_selection_is_eq_14_along_the_contact_direction():
    """S = exp(1 - |y_c - g_c| / |y - g|), distances read along C's z only."""
    n = np.array([0.0, 0.6, -0.8])
    sel = IncrementalSelection(direction=tuple(n))
    y_c = np.array([0.1, 0.2, 0.3])
    sel.on_contact(y_c, y_c + 0.04 * n + np.array([0.05, 0.0, 0.0]))   # x is across n: ignored
    assert sel.contact_distance == pytest.approx(0.04, rel=1e-12)
    for fraction in (1.0, 0.8, 0.5, 0.25, 0.1):
        g = y_c + fraction * 0.04 * n + np.array([0.3, 0.0, 0.0])
        assert sel.value(y_c, g) == pytest.approx(np.exp(1.0 - 1.0 / fraction), rel=1e-12)
    assert sel.value(y_c, y_c + 0.08 * n) == 1.0                      # farther than at contact: capped
    assert sel.value(y_c, y_c) == 0.0
    floor = IncrementalSelection(direction=tuple(n))
    floor.on_contact(y_c, y_c)
    assert floor.contact_distance == floor.min_distance


def test_phase_halting_uses_the_largest_selected_contact_force():
    halting = PhaseHalting((True, False, True))
    assert halting.divisor((1.0, 1.0, 1.0), (-3.0, 9.0, 2.0)) == pytest.approx(1.0 + ALPHA_F * 3.0)
    assert halting.divisor((0.0, 1.0, 1.0), (-3.0, 9.0, 2.0)) == pytest.approx(1.0 + ALPHA_F * 2.0)
    assert PhaseHalting((False, False, False)).divisor((1, 1, 1), (5, 5, 5)) == 1.0


def test_dynamic_goal_is_one_euler_step_of_eq_13():
    goal = DynamicGoal(alpha_c=4.0, alpha_nc=3.0)
    g, y, g0 = [0.0, 1.0, 2.0], [1.0, 0.0, 1.0], [0.5, 0.5, 3.0]
    out = goal.step(g, y, g0, (1.0, 0.0, 0.25), 0.01)
    expected = [gi + (4.0 * s * (yi - gi) + 3.0 * (1 - s) * (g0i - gi)) * 0.01
                for gi, yi, g0i, s in zip(g, y, g0, (1.0, 0.0, 0.25))]
    np.testing.assert_allclose(out, expected, rtol=1e-15)
    np.testing.assert_allclose(goal.step(g, y, g0, 1.0, 0.01), goal.step(g, y, g0, (1.0,) * 3, 0.01))


def test_epsilon_push_waits_for_convergence_and_stops_at_contact():
    push = EpsilonPush(direction=(0.0, 0.0, -2.0), epsilon=0.001)
    assert push.direction == (0.0, 0.0, -1.0)
    y, g = [0.0, 0.0, 0.5], [0.0, 0.0, 0.5 - 0.9 * push.converged_distance]
    # Moving: not converged, the goal is left alone.
    assert push.goal(g, y, [0.0, 0.0, 1.1 * push.converged_speed], False) == g and not push.active
    far = [0.0, 0.0, 0.5 - 1.1 * push.converged_distance]
    assert push.goal(far, y, [0.0, 0.0, 0.0], False) == far and not push.active
    np.testing.assert_allclose(push.goal(g, y, [0.0, 0.0, 0.9 * push.converged_speed], False), [0.0, 0.0, 0.499])
    assert push.active
    # Once active it keeps pushing from wherever the state is, until contact.
    np.testing.assert_allclose(push.goal(g, [0.0, 0.0, 0.3], [0.0, 0.0, 0.5], False), [0.0, 0.0, 0.299])
    assert push.goal(g, y, [0.0, 0.0, 0.0], True) == g and not push.active
    with pytest.raises(ValueError, match="non-zero direction"):
        EpsilonPush(direction=(0.0, 0.0, 0.0))
