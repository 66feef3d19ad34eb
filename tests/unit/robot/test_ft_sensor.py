"""F/T sensor model: the 1.5 Hz low-pass, weight compensation and noise; the sphere's contact model."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import sosfilt

from dmp_hfpc.robot.ft_sensor import LowPass, contact_wrench, contact_wrenches, weight_reading

from dmp_hfpc.sim.sensor_noise import SensorNoise
from dmp_hfpc.sim.surface_contact import STIFFNESS, ContactModel, Plane, SphericalBowl

RATE = 1000.0


def test_lowpass_passes_dc_and_attenuates_10_hz_as_a_2nd_order_butterworth():
    lp = LowPass(RATE)
    t = np.arange(0, 6.0, 1 / RATE)
    dc = np.array([lp(np.full(6, 2.5)) for _ in t])
    np.testing.assert_allclose(dc[-1], 2.5, rtol=1e-9)
    lp = LowPass(RATE)
    x = np.sin(2 * np.pi * 10.0 * t)
    y = np.array([lp(np.full(6, v))[0] for v in x])
    gain = np.abs(y[3000:]).max()
    expected = 1 / np.sqrt(1 + (10.0 / 1.5) ** 4)          # |H(j w)| of a Butterworth, order 2
    assert gain == pytest.approx(expected, rel=0.05)


def test_lowpass_equals_scipy_sosfilt_with_carried_state():
    lp = LowPass(RATE, channels=1)
    x = np.random.default_rng(0).normal(size=500)
    online = np.array([lp(np.array([v]))[0] for v in x])
    zi = lp._zi0[:, :, None] * x[0]
    batch, _ = sosfilt(lp.sos, x[:, None], axis=0, zi=zi)      # scipy's own filter, same state
    np.testing.assert_allclose(online, batch[:, 0], atol=1e-12)


def test_lowpass_rejects_a_cutoff_above_nyquist():
    with pytest.raises(ValueError, match="cutoff"):
        LowPass(RATE, cutoff=600.0)


def test_weight_compensation_round_trip():
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    com = np.array([0.0, 0.0, 0.08])
    contact = np.array([0.3, -0.2, -4.0])                 # tool on environment, base
    reading = weight_reading(R, 0.1, com)
    reading[:3] += R.T @ contact
    np.testing.assert_allclose(contact_wrench(reading, R, 0.1, com)[:3], contact, atol=1e-12)


def test_contact_wrench_is_the_rotated_reading_less_the_tools_weight():
    """The per-tick form against the definition: blockdiag(R, R) (reading - weight reading),
    forces and torques, for random orientations, centres of mass and readings."""
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(7)
    for seed in range(20):
        R = Rotation.random(random_state=seed).as_matrix()
        com, mass, reading = rng.normal(0, 0.1, 3), rng.uniform(0.05, 0.5), rng.normal(0, 5, 6)
        w = reading - weight_reading(R, mass, com)
        np.testing.assert_allclose(contact_wrench(reading, R, mass, com), np.concatenate([R @ w[:3], R @ w[3:]]),
                                   atol=1e-12)


def test_contact_wrenches_is_contact_wrench_row_by_row():
    """The replay's batch form against the per-tick one, and its shapes checked."""
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(3)
    R = Rotation.random(50, random_state=3).as_matrix()
    readings, com = rng.normal(0, 5, (50, 6)), np.array([0.01, -0.02, 0.08])
    batch = contact_wrenches(readings, R, 0.3, com)
    np.testing.assert_array_equal(batch, [contact_wrench(r, m, 0.3, com) for r, m in zip(readings, R)])
    assert contact_wrenches(np.zeros((0, 6)), np.zeros((0, 3, 3)), 0.3, com).shape == (0, 6)
    with pytest.raises(ValueError, match="rotations"):
        contact_wrenches(readings, R[:-1], 0.3, com)


def test_noise_has_the_stated_sigma_and_bias():
    noise = SensorNoise(force_sigma=0.1, torque_sigma=0.003, bias=np.array([0.5, 0, 0, 0, 0, 0.01]), seed=2)
    samples = np.array([noise.apply(np.zeros(6)) for _ in range(20000)])
    np.testing.assert_allclose(samples.mean(axis=0), [0.5, 0, 0, 0, 0, 0.01], atol=0.005)
    np.testing.assert_allclose(samples.std(axis=0), [0.1] * 3 + [0.003] * 3, rtol=0.03)


def test_noise_is_one_draw_of_six_a_reading_and_restarts_on_reseed():
    """Drawn in blocks, the noise is the sequence a draw of 6 per reading gives, across
    block edges; reseed starts it again."""
    noise = SensorNoise(force_sigma=0.2, torque_sigma=0.01, bias=np.arange(6.0), seed=4)
    rng = np.random.default_rng(4)
    sigma = np.array([0.2] * 3 + [0.01] * 3)
    wrench = np.array([1.0, -2.0, 3.0, 0.1, 0.0, -0.1])
    for _ in range(2500):
        np.testing.assert_array_equal(noise.apply(wrench), wrench + np.arange(6.0) + sigma * rng.standard_normal(6))
    noise.reseed()
    np.testing.assert_array_equal(noise.apply(wrench),
                                  wrench + np.arange(6.0) + sigma * np.random.default_rng(4).standard_normal(6))


def test_plane_contact_static_penetration_and_sliding_friction():
    model = ContactModel([Plane(0.0, (0.0, 0.0), (1.0, 1.0), friction=0.8)], sphere_radius=0.015)
    delta = 3.0 / STIFFNESS
    f, point = model.force(np.array([0.1, 0.2, 0.015 - delta]), np.zeros(3))
    np.testing.assert_allclose(f, [0.0, 0.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(point, [0.1, 0.2, -delta], atol=1e-12)
    f, _ = model.force(np.array([0.0, 0.0, 0.015 - delta]), np.array([0.2, 0.0, 0.0]))
    assert f[0] == pytest.approx(-0.8 * 3.0, rel=0.01)     # Coulomb while sliding well above the slip speed
    assert np.all(model.force(np.array([0.0, 0.0, 0.02]), np.zeros(3))[0] == 0.0)     # above: no contact
    assert np.all(model.force(np.array([1.5, 0.0, 0.0]), np.zeros(3))[0] == 0.0)      # off the table


def test_bowl_contact_pushes_towards_the_centre():
    bowl = SphericalBowl((0.0, 0.0, 0.0), radius=0.15, rim=-0.05, friction=0.2)
    model = ContactModel([bowl], sphere_radius=0.015)
    direction = np.array([0.6, 0.0, -0.8])
    p = direction * (0.15 - 0.015 + 1e-4)
    f, _ = model.force(p, np.zeros(3))
    np.testing.assert_allclose(f / np.linalg.norm(f), -direction, atol=1e-9)
    assert np.linalg.norm(f) == pytest.approx(STIFFNESS * 1e-4)
    assert np.all(model.force(np.array([0.0, 0.0, 0.0]), np.zeros(3))[0] == 0.0)      # the middle
