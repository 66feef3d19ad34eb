"""Online task execution with the contact-aware extensions switched as the paper's
methods and baselines, against an idealised plant (perfect tracking, a spring surface)."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.contact_dmp import EPSILON
from dmp_hfpc.dmp import DMPParameters
from dmp_hfpc.task import learn_task
from dmp_hfpc.task_executor import FORCE_MODES, Extensions, TaskExecutor, force_mode

from .demos import TABLE_Z, contact_demo

DT = 1e-3
STIFFNESS = 2000.0     # N/m, a stiff-ish table under a plastic sphere


@pytest.fixture(scope="module")
def task():
    return learn_task("slide", contact_demo(), evaluate=False)


def run(task, mode="ours", surface=TABLE_Z, max_time=40.0, **kwargs):
    """Close the loop: where S_z = 1 the tool is at the commanded z and the surface
    pushes back with a spring; where S_z = 0 the force controller delivers the
    desired force; in between the two blend, as eq. 1's convex combination."""
    ex = TaskExecutor(task, force_mode(mode) if isinstance(mode, str) else mode, **kwargs)
    force = np.zeros(3)
    log = []
    for _ in range(int(max_time / DT)):
        sp = ex.step(force)
        log.append(sp)
        if sp.done:
            break
        s_z = sp.selection[2]
        spring = -STIFFNESS * max(0.0, surface - sp.position[2])
        force = np.array([0.0, 0.0, s_z * spring + (1.0 - s_z) * sp.wrench[2]])
    return ex, log


def positions(log):
    return np.array([sp.position for sp in log])


def test_open_loop_reproduces_the_demonstration(task):
    demo = contact_demo()
    ex, log = run(task, "open_loop", surface=-np.inf)
    assert ex.done
    assert len(log) == pytest.approx(len(demo.times), rel=0.01)
    p = positions(log)
    n = min(len(p), len(demo.positions))
    assert np.sqrt(np.mean(np.sum((p[:n] - demo.positions[:n]) ** 2, axis=1))) < 2e-3


def test_tau_scale_stretches_duration(task):
    _, log1 = run(task, "open_loop", surface=-np.inf)
    _, log2 = run(task, "open_loop", surface=-np.inf, tau_scale=2.0)
    assert len(log2) == pytest.approx(2 * len(log1), rel=0.01)


def test_open_loop_hovers_above_a_lower_table(task):
    _, log = run(task, "open_loop", surface=TABLE_Z - 0.03)
    z = positions(log)[:, 2]
    assert z.min() - (TABLE_Z - 0.03) == pytest.approx(0.03, abs=1e-3)
    assert not any(sp.in_contact for sp in log)


def test_epsilon_push_reaches_a_lower_table_and_tracks_the_force(task):
    ex, log = run(task, "ours", surface=TABLE_Z - 0.03, max_time=60.0)
    assert ex.done
    types = [sp.phase_type for sp in log]
    assert types.index("in_contact") > 0
    # The push approaches at alpha_v epsilon / (beta_v tau) (contact_dmp docstring).
    p = DMPParameters()
    speed = p.alpha_v * EPSILON / (p.beta_v * task.phases[0].tau)
    z = positions(log)[:, 2]
    k_hover = int(np.argmax(z < TABLE_Z - 0.01))
    k_touch = int(np.argmax(z < TABLE_Z - 0.025))
    measured = 0.015 / ((k_touch - k_hover) * DT)
    assert measured == pytest.approx(speed, rel=0.1)
    # Once touched, the making-contact goal stays at the surface: the push moved the goal
    # itself, so eq. 13 has nothing 3 cm up to pull the tool back to (measured: it stays
    # 0.1 mm into the spring; with the goal left behind it rose 1.0 mm on this plant,
    # and on the simulated arm lifted off by a centimetre).
    making = [sp for sp in log if sp.phase_type == "making_contact"]
    first = next(i for i, sp in enumerate(making) if sp.in_contact)
    assert max(sp.position[2] for sp in making[first:]) < (TABLE_Z - 0.03) + 0.0005
    # The sliding phase's goals follow the real surface: shifted 3 cm down along the contact direction.
    sliding = [sp for sp in log if sp.phase_type == "in_contact"]
    assert ex.phase.type == "breaking_contact"
    assert ex._shift[2] == pytest.approx(-0.03, abs=0.003)
    assert np.mean([sp.force for sp in sliding]) == pytest.approx(2.3, abs=0.3)


def test_higher_table_halts_z_and_hands_over_to_force_control_incrementally(task):
    surface = TABLE_Z + 0.03
    ex, log = run(task, "ours", surface=surface)
    assert ex.done
    making = [sp for sp in log if sp.phase_type == "making_contact"]
    k_contact = next(k for k, sp in enumerate(making) if sp.in_contact)
    z = positions(making)[:, 2]
    assert surface - z.min() < 0.005                   # halted within 5 mm of the surface, not 3 cm in
    s_z = np.array([sp.selection[2] for sp in making[k_contact:]])
    assert s_z[0] > 0.9 and s_z[-1] <= 0.011
    assert np.all(np.diff(s_z) <= 1e-9)                # monotone hand-over 1 -> 0
    assert ex._shift[2] == pytest.approx(0.03, abs=0.005)


def test_pi_switches_selection_at_contact(task):
    _, log = run(task, "pi", surface=TABLE_Z + 0.03)
    making = [sp for sp in log if sp.phase_type == "making_contact"]
    k = next(k for k, sp in enumerate(making) if sp.in_contact)
    assert making[k - 1].selection[2] == 1.0 and making[k].selection[2] == 0.0
    assert all(sp.ies_beta == 1.0 for sp in log)
    assert FORCE_MODES["pi_ies"].ies_beta == pytest.approx(0.001)


def test_world_frame_projects_the_learned_force(task):
    ex = TaskExecutor(task, FORCE_MODES["ours"], frame_mode="world")
    learned = TaskExecutor(task, FORCE_MODES["ours"])
    for _ in range(10):
        a, b = ex.step(np.zeros(3)), learned.step(np.zeros(3))
    assert a.frame == (0.0, 1.0, 0.0, 0.0)
    z_learned = np.array(b.wrench[:3]) / b.force
    assert a.force == pytest.approx(b.force * -z_learned[2], rel=1e-9)
    np.testing.assert_allclose(a.wrench[:3], [0.0, 0.0, -a.force], atol=1e-12)


def test_halting_axes_and_bad_input(task):
    ext = Extensions().with_halting_axes(["x", "z"])
    assert ext.halting_dims == (True, False, True)
    with pytest.raises(ValueError, match="unknown halting dimension"):
        Extensions().with_halting_axes(["q"])
    with pytest.raises(ValueError, match="unknown force mode"):
        force_mode("magic")
    with pytest.raises(ValueError, match="unknown frame mode"):
        TaskExecutor(task, frame_mode="sideways")
    with pytest.raises(ValueError, match="tau_scale"):
        TaskExecutor(task, tau_scale=0.0)
    with pytest.raises(ValueError, match="halting must be"):
        Extensions(halting="sometimes")
    ex = TaskExecutor(task)
    with pytest.raises(ValueError, match="not finite"):
        ex.step(np.array([0.0, np.nan, 0.0]))
