"""An experiment over seeds: every setup x condition x seed, with a progress bar.

Seed 0 is the nominal trial; seeds 1.. perturb the start pose, table height,
friction and sensor noise (runner.Perturbation).  The summary keeps the mean
and standard deviation over seeds of every metric.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from .catalogue import Experiment
from .runner import Perturbation, Runner, TrialResult


@dataclass
class SweepResult:
    experiment: Experiment
    trials: list[TrialResult]

    def summary(self) -> dict:
        """{setup: {condition: {metric: (mean, std)}}} over seeds (nan-aware)."""
        out: dict = {}
        for setup, cond, trials in self._groups():
            keys = trials[0].metrics.keys()
            out.setdefault(setup, {})[cond] = {
                k: (float(np.nanmean(v)) if np.any(np.isfinite(v)) else float("nan"),
                    float(np.nanstd(v)) if np.any(np.isfinite(v)) else float("nan"))
                for k in keys for v in [np.array([t.metrics[k] for t in trials], dtype=float)]}
        return out

    def statuses(self) -> dict:
        out: dict = {}
        for setup, cond, trials in self._groups():
            out.setdefault(setup, {})[cond] = [t.status for t in trials]
        return out

    def nominal(self, setup: str) -> dict[str, TrialResult]:
        return {t.condition: t for t in self.trials if t.setup == setup and t.seed == 0}

    def _groups(self):
        seen: dict = {}
        for t in self.trials:
            seen.setdefault((t.setup, t.condition), []).append(t)
        for (setup, cond), trials in seen.items():
            yield setup, cond, trials


def run_experiment(experiment: Experiment, seeds: int = 3, runner: Runner | None = None,
                   progress: bool = True) -> SweepResult:
    runner = runner or Runner()
    jobs = [(name, setup, cond, seed) for name, setup in experiment.setups.items()
            for cond in experiment.conditions for seed in range(seeds)]
    trials = []
    bar = tqdm(jobs, desc=experiment.name, unit="run", disable=not progress)
    for name, setup, cond, seed in bar:
        bar.set_postfix_str(f"{name} / {cond.label} / seed {seed}")
        result = runner.run(setup, cond, Perturbation.draw(seed))
        result.setup = name
        trials.append(result)
    return SweepResult(experiment, trials)
