"""Core benchmarks: DMP fit time, reproduction error against movement_primitives,
the control-law tick and the online task step.  Prints figures; asserts nothing (targets in the issue).

usage (from the repository root, after source scripts/env.sh): python -m benchmarks.bench_core
"""
from __future__ import annotations

import time

import numpy as np

from dmp_hfpc.primitives.cdmp import QuaternionDMP

from dmp_hfpc.geometry.quaternion import angle_between
from dmp_hfpc.control.law import HybridCommandSet, HybridController
from dmp_hfpc.control.kernel import CompiledHybridController, compile_kernel
from dmp_hfpc.learning.constraint_frame import force_demo
from dmp_hfpc.primitives.dmp import DMP, DMPParameters, fit_weights
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.learning.task import learn_task
from dmp_hfpc.execution.executor import FORCE_MODES, TaskExecutor
from tests.support.demos import contact_demo, min_jerk, rotation


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def fit_all(t, pos, quat, forces):
    """What one task phase learns: position DMP, orientation CDMP, frame CDMP, force DMP,
    with their residual columns stacked into one ridge regression (shared features)."""
    p = DMPParameters()
    y0, g, r_pos = DMP.residual_targets(t, pos, p)
    q0, qg, d0, r_ori = QuaternionDMP.residual_targets(t, quat, p)
    fd = force_demo(t, forces, quat)
    c0, cg, dc, r_cf = QuaternionDMP.residual_targets(t, fd.frames, p)
    f0, fg, r_f = DMP.residual_targets(t, fd.magnitude, p)
    W = fit_weights(t, np.hstack([r_pos, r_ori, r_cf, r_f]), p)
    return W


def main() -> None:
    t10, _ = min_jerk(10.0)
    _, pos10 = min_jerk(10.0)
    quat10 = rotation(t10, 90.0)
    forces10 = np.stack([0.5 * np.sin(t10), 0.3 * np.cos(t10), -3.0 - np.sin(0.5 * t10)], 1)
    fit = best_of(lambda: fit_all(t10, pos10, quat10, forces10))
    print(f"fit 10 s @ 1 kHz (position + orientation + constraint frame + force): {fit * 1e3:.1f} ms (target <= 50 ms)")

    t, pos = min_jerk(5.0)
    quat = rotation(t, 90.0)
    _, ys, _, _ = DMP.fit(t, pos).rollout(dt=1e-3)
    _, qs, _ = QuaternionDMP.fit(t, quat).rollout(dt=1e-3)
    ours_p = np.sqrt(np.mean(np.sum((ys - pos) ** 2, axis=1)))
    ours_o = np.sqrt(np.mean(np.rad2deg(angle_between(qs, quat)) ** 2))
    try:
        from movement_primitives.dmp import CartesianDMP
        Y = np.hstack([pos, quat])
        mp = CartesianDMP(execution_time=t[-1], dt=1e-3, n_weights_per_dim=50)
        t0 = time.perf_counter()
        mp.imitate(t, Y)
        mp_fit = time.perf_counter() - t0
        _, Yr = mp.open_loop()
        n = min(len(Yr), len(Y))
        mp_p = np.sqrt(np.mean(np.sum((Yr[:n, :3] - pos[:n]) ** 2, axis=1)))
        mp_o = np.sqrt(np.mean(np.rad2deg(angle_between(Yr[:n, 3:], quat[:n])) ** 2))
        ours_fit = best_of(lambda: (DMP.fit(t, pos), QuaternionDMP.fit(t, quat)), 3)
        print(f"reproduction RMSE, 5 s demo, 50 basis: position ours {ours_p * 1e3:.4f} mm vs "
              f"movement_primitives {mp_p * 1e3:.4f} mm (ratio {ours_p / mp_p:.3f}, target <= 0.5)")
        print(f"                                      orientation ours {ours_o:.4f} deg vs "
              f"movement_primitives {mp_o:.4f} deg (ratio {ours_o / mp_o:.3f}, target <= 0.5)")
        print(f"fit 5 s pose demo: ours {ours_fit * 1e3:.1f} ms, movement_primitives {mp_fit * 1e3:.1f} ms "
              f"(ratio {ours_fit / mp_fit:.2f})")
    except ImportError as exc:
        print(f"movement_primitives not available ({exc}); ours: {ours_p * 1e3:.4f} mm, {ours_o:.4f} deg")

    arm = Arm()
    q = np.array([0.5, -0.2, 0.0, 1.9, 0.0, 0.9, 0.0])
    arm.update(q, np.zeros(7))
    cmd = HybridCommandSet(pose=arm.tool_pose().copy(), selection=np.array([1, 1, 0, 1, 1, 1.0]),
                           wrench=np.array([0, 0, -2.0, 0, 0, 0]))
    print(f"compiled control law: loaded in {compile_kernel():.2f} s (compiled by scripts/setup.sh)")
    for law in (HybridController, CompiledHybridController):
        ctl = law(arm, posture=q)
        for paced in (False, True):
            ticks = []
            rng = np.random.default_rng(0)
            due = time.monotonic()
            for _ in range(3000):
                if paced:                         # as the 1 kHz loop runs it: caches go cold between
                    due += 1e-3
                    time.sleep(max(0.0, due - time.monotonic()))
                dq = rng.normal(0, 0.05, 7)
                w = np.array([0, 0, -2.0 + rng.normal(0, 0.1), 0, 0, 0])
                t0 = time.perf_counter()
                ctl.compute(q, dq, cmd, w, age=2e-3)
                ticks.append(time.perf_counter() - t0)
            ticks = np.array(ticks[100:]) * 1e6
            print(f"control-law tick, {law.__name__}, {'paced at 1 kHz' if paced else 'back to back'} "
                  f"(dynamics and the setpoint's evaluation included): median {np.median(ticks):.1f} us, "
                  f"p99 {np.percentile(ticks, 99):.1f} us (target median <= 100 us)")
    task_step_benchmark()


def percentiles(samples_s):
    us = np.array(samples_s) * 1e6
    return float(np.median(us)), float(np.percentile(us, 99))


def task_step_benchmark() -> None:
    """One online step of a whole task (pose + constraint frame + force, extensions on),
    against one step of movement_primitives' CartesianDMP (pose only), same run."""
    task = learn_task("bench", contact_demo(), evaluate=False)
    fit = best_of(lambda: learn_task("bench", contact_demo(duration_scale=10.0 / 6.5), evaluate=False), 3)
    print(f"learn a 10 s contact demo (segment + 3 phases x [position, orientation, frame, force]): "
          f"{fit * 1e3:.1f} ms (target <= 50 ms)")
    rows = []
    for mode in ("ours", "pi_ies", "phase_halting"):
        ex = TaskExecutor(task, FORCE_MODES[mode])
        rng = np.random.default_rng(0)
        forces = rng.normal(0.0, 0.05, (6000, 3))
        ticks = []
        for f in forces:
            t0 = time.perf_counter()
            ex.step(f)
            ticks.append(time.perf_counter() - t0)
        rows.append((mode, *percentiles(ticks[200:])))
    try:
        from movement_primitives.dmp import CartesianDMP
        t, pos = min_jerk(5.0)
        mp = CartesianDMP(execution_time=t[-1], dt=1e-3, n_weights_per_dim=50)
        mp.imitate(t, np.hstack([pos, rotation(t, 90.0)]))
        mp.configure(start_y=np.hstack([pos[0], rotation(t, 90.0)[0]]))
        y, yd = mp.start_y.copy(), np.zeros(6)
        mp_ticks = []
        for _ in range(3000):
            t0 = time.perf_counter()
            y, yd = mp.step(y, yd)
            mp_ticks.append(time.perf_counter() - t0)
        mp_med, mp_p99 = percentiles(mp_ticks[200:])
    except ImportError:
        mp_med = mp_p99 = float("nan")
    for mode, med, p99 in rows:
        print(f"one online step of a whole task ({mode}): median {med:.1f} us, p99 {p99:.1f} us "
              f"(target <= 30 us); movement_primitives CartesianDMP.step (pose only) median {mp_med:.1f} us, "
              f"p99 {mp_p99:.1f} us (ratio {med / mp_med:.2f})")


if __name__ == "__main__":
    main()
