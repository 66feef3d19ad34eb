"""Contact classification (paper eq. 12) and segmentation of a demonstration.

    sigma(f) = 1  if mu_w > mu_0,  0 otherwise                             (12)

mu_w is the mean of |f| over a sliding window of the last n samples and mu_0
the noise level of the sensor.  The paper takes mu_0 as the noise mean; with
the threshold at the mean, a window of pure noise lies above it about half of
the time, so here mu_0 = mean(|f|) + noise_sigmas * std(|f|) of free-space
samples (`estimate_mu0`), or a configured value.

Segmentation (Sec. V) splits a demo into making-contact, in-contact and
breaking-contact phases.  Chatter is removed by a minimum duration: a run of
sigma shorter than `min_duration` is merged into its neighbours.  When a demo
touches the surface more than once, the in-contact phase spans from the first
onset to the last release.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WINDOW = 20                 # samples, 20 ms at 1 kHz
SAMPLE_TIME = 1e-3          # s between the samples WINDOW counts (the sensor's 1 kHz)
NOISE_SIGMAS = 4.0
MIN_DURATION = 0.05         # s
FREE_SPACE_TIME = 0.2       # s at the start of a demo assumed free of contact

MAKING_CONTACT, IN_CONTACT, BREAKING_CONTACT = "making_contact", "in_contact", "breaking_contact"
PHASE_TYPES = (MAKING_CONTACT, IN_CONTACT, BREAKING_CONTACT)


def estimate_mu0(free_space: np.ndarray, noise_sigmas: float = NOISE_SIGMAS) -> float:
    """mu_0 (N) from free-space samples of |f| (T,) or of a force (T, k)."""
    free_space = np.asarray(free_space, dtype=float)
    mag = np.linalg.norm(free_space, axis=1) if free_space.ndim == 2 else np.abs(free_space)
    if len(mag) < 2 or not np.all(np.isfinite(mag)):
        raise ValueError("mu_0 needs at least two finite free-space samples")
    return float(np.mean(mag) + noise_sigmas * np.std(mag))


class ContactClassifier:
    """Online sigma(f) over k channels (e.g. x, y, z of a force), eq. 12.

    `update(f)` takes the newest sensed value(s) (k,) and returns sigma (k,) as
    a tuple of floats 0.0/1.0.  mu_0 is a scalar or (k,).  The ring buffer is
    kept in Python floats: at 1 kHz per-call numpy overhead on k <= 4 values
    costs more than the arithmetic.
    """

    def __init__(self, mu0: float | np.ndarray, window: int = WINDOW, channels: int = 1):
        if window < 1:
            raise ValueError(f"window must be at least 1 sample, got {window}")
        mu0 = np.broadcast_to(np.asarray(mu0, dtype=float), (channels,))
        if np.any(mu0 < 0) or not np.all(np.isfinite(mu0)):
            raise ValueError(f"mu_0 must be finite and non-negative, got {mu0}")
        self.mu0 = tuple(float(m) for m in mu0)
        self.window = window
        self.channels = channels
        self.reset()

    def update(self, f) -> tuple:
        value = [abs(float(v)) for v in (np.ravel(f) if not isinstance(f, (tuple, list)) else f)]
        if len(value) != self.channels:
            raise ValueError(f"expected {self.channels} sensed value(s), got {len(value)}")
        if not all(math.isfinite(v) for v in value):
            raise ValueError(f"sensed force is not finite: {f}")
        old = self._buffer[self._head]
        self._sum = [s + v - o for s, v, o in zip(self._sum, value, old)]
        self._buffer[self._head] = value
        self._head = (self._head + 1) % self.window
        self._count = min(self._count + 1, self.window)
        n = self._count
        return tuple(1.0 if s / n > m else 0.0 for s, m in zip(self._sum, self.mu0))

    def reset(self) -> None:
        zero = [0.0] * self.channels
        self._buffer = [zero] * self.window
        self._sum = list(zero)
        self._count = self._head = 0


def classify(magnitude: np.ndarray, mu0: float, window: int = WINDOW) -> np.ndarray:
    """Offline sigma (T,) bool of |f| samples (T,): causal sliding-window mean > mu_0."""
    mag = np.abs(np.asarray(magnitude, dtype=float))
    csum = np.concatenate([[0.0], np.cumsum(mag)])
    k = np.arange(1, len(mag) + 1)
    lo = np.maximum(k - window, 0)
    return (csum[k] - csum[lo]) / (k - lo) > mu0


def remove_short_runs(sigma: np.ndarray, min_samples: int) -> np.ndarray:
    """Merge runs shorter than min_samples into their neighbours, the shortest (then the
    earliest) first.  sigma (T,) bool; returns a new array."""
    sigma = np.asarray(sigma, dtype=bool).copy()
    while True:
        edges = np.flatnonzero(sigma[1:] != sigma[:-1]) + 1
        starts = np.concatenate([[0], edges])
        lengths = np.diff(np.concatenate([starts, [len(sigma)]]))
        k = int(np.argmin(lengths))
        if len(lengths) <= 1 or lengths[k] >= min_samples:
            return sigma
        # Runs alternate, so merging a run into either neighbour flips it.
        sigma[starts[k]:starts[k] + lengths[k]] = not sigma[starts[k]]


@dataclass(frozen=True)
class Segment:
    """One phase of a demo: samples [start, end) of type in PHASE_TYPES."""

    name: str
    type: str
    start: int
    end: int


def segment(times: np.ndarray, forces: np.ndarray, mu0: float | None = None, window: int = WINDOW,
            min_duration: float = MIN_DURATION, free_space_time: float = FREE_SPACE_TIME,
            noise_sigmas: float = NOISE_SIGMAS) -> tuple[list[Segment], float, np.ndarray]:
    """Split a demo into phases.  times (T,) s, forces (T, 3) N (tool on environment).

    Returns (segments, mu_0 used, sigma (T,)).  Raises ValueError for a demo
    without contact, or with NaN, mismatched lengths or too few samples.
    """
    times = np.asarray(times, dtype=float)
    forces = np.asarray(forces, dtype=float)
    if forces.ndim != 2 or forces.shape[1] != 3:
        raise ValueError(f"forces must be (T, 3), got {forces.shape}")
    if len(times) != len(forces):
        raise ValueError(f"mismatched lengths: {len(times)} times, {len(forces)} forces")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(forces))):
        raise ValueError("demo contains NaN or inf")
    if len(times) < 2 * window:
        raise ValueError(f"demo too short to segment: {len(times)} samples, window {window}")
    magnitude = np.linalg.norm(forces, axis=1)
    if mu0 is None:
        free = times - times[0] <= free_space_time
        mu0 = estimate_mu0(magnitude[free], noise_sigmas)
    dt = float(np.median(np.diff(times)))
    sigma = remove_short_runs(classify(magnitude, mu0, window), int(round(min_duration / dt)))
    if not np.any(sigma):
        raise ValueError(f"demo has no contact: |F| never exceeds mu_0 = {mu0:.3f} N "
                         f"(max |F| {magnitude.max():.3f} N)")
    on = int(np.argmax(sigma))
    off = len(sigma) - int(np.argmax(sigma[::-1]))
    segments = []
    if on > 0:
        segments.append(Segment(MAKING_CONTACT, MAKING_CONTACT, 0, on))
    segments.append(Segment(IN_CONTACT, IN_CONTACT, on, off))
    if off < len(sigma):
        segments.append(Segment(BREAKING_CONTACT, BREAKING_CONTACT, off, len(sigma)))
    return segments, float(mu0), sigma
