"""Contact classifier (eq. 12) and segmentation."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.learning.contact import (BREAKING_CONTACT, IN_CONTACT, MAKING_CONTACT, ContactClassifier, Segment,
                              classify, estimate_mu0, remove_short_runs, segment)

NOISE = 0.15   # N per axis, of the order of a wrist F/T sensor's noise


def _demo(on=1.5, off=4.0, total=5.0, force=3.0, seed=0):
    t = np.arange(0, total, 1e-3)
    f = np.random.default_rng(seed).normal(0, NOISE, (len(t), 3))
    contact = (t >= on) & (t < off)
    f[contact, 2] -= force
    return t, f, int(np.argmax(contact)), int(len(t) - np.argmax(contact[::-1]))


def test_three_phases_within_a_few_samples():
    t, f, on, off = _demo()
    segments, mu0, _ = segment(t, f)
    assert [s.type for s in segments] == [MAKING_CONTACT, IN_CONTACT, BREAKING_CONTACT]
    window = 20
    assert abs(segments[1].start - on) <= window // 2 + 2
    assert abs(segments[1].end - (off + window)) <= window // 2 + 2 or abs(segments[1].end - off) <= window
    assert segments[0].start == 0 and segments[-1].end == len(t)
    # Above the noise mean of |f| (sigma sqrt(8/pi)), well below the 3 N contact.
    assert NOISE * np.sqrt(8 / np.pi) < mu0 < 1.5


def test_chatter_is_removed():
    t, f, _, _ = _demo(force=0.0)
    f[2000:3000, 2] -= 3.0
    f[1000:1010, 2] -= 3.0    # a 10 ms tap: too short to be a phase
    segments, _, _ = segment(t, f)
    assert [s.type for s in segments] == [MAKING_CONTACT, IN_CONTACT, BREAKING_CONTACT]
    assert abs(segments[1].start - 2000) < 15


def test_demo_without_contact_is_an_error():
    t, f, _, _ = _demo(force=0.0)
    with pytest.raises(ValueError, match="no contact"):
        segment(t, f)


@pytest.mark.parametrize("bad,match", [("nan", "NaN"), ("length", "mismatched"), ("short", "too short")])
def test_bad_demos_raise(bad, match):
    t, f, _, _ = _demo()
    if bad == "nan":
        f[10, 0] = np.nan
    elif bad == "length":
        t = t[:-1]
    else:
        t, f = t[:10], f[:10]
    with pytest.raises(ValueError, match=match):
        segment(t, f)


def test_online_classifier_matches_offline():
    t, f, _, _ = _demo()
    mag = np.linalg.norm(f, axis=1)
    mu0 = estimate_mu0(f[:200])
    online = ContactClassifier(mu0, window=20)
    sig = np.array([online.update(m)[0] for m in mag])
    assert np.array_equal(sig.astype(bool), classify(mag, mu0, 20))


def test_classifier_rejects_nan():
    with pytest.raises(ValueError, match="not finite"):
        ContactClassifier(0.5).update(np.nan)


def test_online_classifier_is_eq_12_with_a_window_that_fills_up():
    """sigma = 1 iff the mean |f| over the last min(k, W) samples exceeds mu_0 (strictly),
    exactly 1.0 or 0.0, per channel."""
    clf = ContactClassifier(mu0=(1.0, 2.0), window=4, channels=2)
    assert clf.update((1.5, 2.0)) == (1.0, 0.0)           # mean of one sample; 2.0 is not above 2.0
    assert clf.update((0.4, -2.2)) == (0.0, 1.0)          # means 0.95 and 2.1 (|f|)
    assert clf.update((1.0, 2.0)) == (0.0, 1.0)           # 2.9 / 3 < 1; 6.2 / 3 > 2
    assert clf.update((1.1, 1.8)) == (0.0, 0.0)           # 4.0 / 4 is not above 1; 8.0 / 4 is not above 2
    assert clf.update((3.0, 0.0)) == (1.0, 0.0)           # window full: the 1.5 and 2.0 drop out: 5.5 / 4
    clf.reset()
    assert clf.update((1.01, 0.0)) == (1.0, 0.0)
    single = ContactClassifier(mu0=0.5, window=1)
    assert [single.update([v]) for v in (0.6, 0.4, 0.6)] == [(1.0,), (0.0,), (1.0,)]


def test_online_and_offline_classifiers_agree_sample_by_sample():
    rng = np.random.default_rng(5)
    mag = np.abs(rng.normal(0.8, 0.5, 3000))
    clf = ContactClassifier(mu0=1.0, window=20)
    online = np.array([clf.update([m])[0] for m in mag]) > 0.5
    np.testing.assert_array_equal(online, classify(mag, 1.0, 20))
    assert 0.05 < online.mean() < 0.95


@pytest.mark.parametrize("kwargs, match", [
    (dict(mu0=1.0, window=0), "window must be at least 1"),
    (dict(mu0=-0.1), "finite and non-negative"),
    (dict(mu0=float("nan")), "finite and non-negative"),
    (dict(mu0=(1.0, -1.0), channels=2), "finite and non-negative"),
])
def test_bad_classifier_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ContactClassifier(**kwargs)


def test_classifier_refuses_a_wrong_count_or_nan():
    clf = ContactClassifier(mu0=1.0, channels=3)
    with pytest.raises(ValueError, match="expected 3 sensed value"):
        clf.update(np.zeros(4))
    with pytest.raises(ValueError, match="not finite"):
        clf.update(np.array([0.0, np.inf, 0.0]))
    assert clf.update(np.array([0.0, 2.0, 0.0])) == (0.0, 1.0, 0.0)


def test_mu0_from_forces_or_magnitudes_needs_two_finite_samples():
    forces = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, -7.0]])           # |f| 5 and 7
    assert estimate_mu0(forces) == pytest.approx(6.0 + 4.0 * 1.0)
    assert estimate_mu0(np.array([-5.0, 7.0]), noise_sigmas=2.0) == pytest.approx(6.0 + 2.0)
    for bad in (np.array([1.0]), np.array([1.0, np.nan])):
        with pytest.raises(ValueError, match="at least two finite"):
            estimate_mu0(bad)


def test_short_runs_merge_into_the_run_before_and_the_first_into_the_next():
    s = np.array([0, 0, 0, 1, 1, 0, 0, 0, 0, 1, 1, 1, 1, 0], bool)
    np.testing.assert_array_equal(remove_short_runs(s, 3),
                                  [0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1])
    # A run of exactly min_samples stays; the short first run takes the next run's value.
    np.testing.assert_array_equal(remove_short_runs(np.array([1, 0, 0, 0, 1, 1, 1], bool), 3),
                                  [0, 0, 0, 0, 1, 1, 1])
    for whole in (np.ones(5, bool), np.zeros(5, bool)):
        np.testing.assert_array_equal(remove_short_runs(whole, 3), whole)
    np.testing.assert_array_equal(remove_short_runs(np.array([0, 1, 0], bool), 1), [0, 1, 0])
    assert remove_short_runs(np.array([], bool), 3).shape == (0,)
    # Two runs, the first short: one run is left.
    np.testing.assert_array_equal(remove_short_runs(np.array([0, 0, 1, 1, 1, 1], bool), 3), np.ones(6, bool))
    np.testing.assert_array_equal(remove_short_runs(np.array([1, 1, 1, 1, 0], bool), 2), np.ones(5, bool))


def test_a_demo_in_contact_from_its_first_to_its_last_sample_is_one_phase():
    t = np.arange(0.0, 1.0, 1e-3)
    f = np.tile([0.0, 0.0, -3.0], (len(t), 1))
    segments, mu0, sigma = segment(t, f, mu0=1.0)
    assert segments == [Segment(IN_CONTACT, IN_CONTACT, 0, len(t))] and sigma.all()
    shortest = segment(t[:40], f[:40], mu0=1.0)[0]          # two windows: just long enough
    assert shortest == [Segment(IN_CONTACT, IN_CONTACT, 0, 40)]


def test_mu0_is_estimated_from_the_free_space_start_only():
    t, f, on, off = _demo(on=1.5)
    _, mu0, _ = segment(t, f, free_space_time=1.0)
    mag = np.linalg.norm(f, axis=1)
    free = mag[t - t[0] <= 1.0]
    assert mu0 == pytest.approx(free.mean() + 4.0 * free.std(), rel=1e-12)
    _, mu0_2s, _ = segment(t, f, free_space_time=1.0, noise_sigmas=2.0)
    assert mu0_2s == pytest.approx(free.mean() + 2.0 * free.std(), rel=1e-12)


@pytest.mark.parametrize("times, forces, match", [
    (np.arange(100) * 1e-3, np.zeros((100, 2)), r"\(T, 3\)"),
    (np.arange(100) * 1e-3, np.zeros((99, 3)), "mismatched lengths"),
    (np.arange(100) * 1e-3, np.full((100, 3), np.nan), "NaN or inf"),
    (np.arange(39) * 1e-3, np.zeros((39, 3)), "too short"),
])
def test_bad_demos_are_refused(times, forces, match):
    with pytest.raises(ValueError, match=match):
        segment(times, forces)


def test_zero_mu0_is_allowed_and_the_offline_threshold_is_strict_too():
    assert ContactClassifier(mu0=0.0).update([0.001]) == (1.0,)
    np.testing.assert_array_equal(classify(np.array([1.0, 1.0, 3.0]), 1.0, window=1), [False, False, True])


def test_the_causal_window_mean_over_the_first_samples_is_of_what_has_been_seen():
    mag = np.array([1.5, 0.4, 0.4, 3.0, 0.0, 0.0, 0.0, 0.0])
    expected = [np.mean(mag[max(0, k - 3):k + 1]) > 1.0 for k in range(len(mag))]
    np.testing.assert_array_equal(classify(mag, 1.0, window=4), expected)
    assert expected[:4] == [True, False, False, True]


def test_segments_do_not_depend_on_when_the_demo_started_and_are_named_by_type():
    t = np.arange(0.0, 3.0, 1e-3)
    f = np.zeros((len(t), 3))
    f[1000:2000, 2] = -3.0
    f += np.random.default_rng(0).normal(0.0, 0.05, f.shape)
    segments, mu0, sigma = segment(t, f, window=40)
    later, mu0_later, _ = segment(t + 100.0, f, window=40)
    assert later == segments and mu0_later == pytest.approx(mu0, rel=1e-2)   # t + 100 - 100 != t to the bit
    assert [(x.name, x.type) for x in segments] == [(MAKING_CONTACT, MAKING_CONTACT), (IN_CONTACT, IN_CONTACT),
                                                     (BREAKING_CONTACT, BREAKING_CONTACT)]
    # A 40-sample window (the default is 20): the mean stays over mu_0 for up to 40 ms after release.
    assert 1000 <= segments[1].start <= 1010 and 2030 <= segments[1].end <= 2040
