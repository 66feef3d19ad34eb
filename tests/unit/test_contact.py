"""Contact classifier (eq. 12) and segmentation."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.contact import (BREAKING_CONTACT, IN_CONTACT, MAKING_CONTACT, ContactClassifier,
                              classify, estimate_mu0, segment)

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
