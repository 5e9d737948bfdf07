"""Tests of the plant's parts: reel friction, encoders, force sensor."""

import math

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.simulation import (
    NOISE_BLOCK,
    Encoders,
    ForceSensor,
    HandModel,
    SimulatedDevice,
    clip_torque,
    lowpass_coefficient,
    reel_velocity_step,
)

INERTIA = 6e-5
DT = 1e-4


def test_reel_sticks_below_coulomb_and_slips_above():
    tau_c = 4e-3
    # at rest, a drive below the friction torque cannot start the drum
    assert reel_velocity_step(0.0, 0.9 * tau_c, INERTIA, 0.0, tau_c, DT) == 0.0
    assert reel_velocity_step(0.0, -0.9 * tau_c, INERTIA, 0.0, tau_c, DT) == 0.0
    # above it, the drum accelerates at (drive - tau_c) / I
    w = 0.0
    for _ in range(100):
        w = reel_velocity_step(w, 3 * tau_c, INERTIA, 0.0, tau_c, DT)
    assert w == pytest.approx(100 * DT * 2 * tau_c / INERTIA, rel=1e-12)
    # a spinning, undriven drum decelerates at tau_c / I and stops exactly, never reversing
    w = 1.0
    ws = []
    for _ in range(200):
        w = reel_velocity_step(w, 0.0, INERTIA, 0.0, tau_c, DT)
        ws.append(w)
    assert min(ws) == 0.0 and ws[-1] == 0.0
    stop = ws.index(0.0)
    assert stop == math.ceil(1.0 / (DT * tau_c / INERTIA)) - 1


def test_reel_viscous_terminal_velocity():
    b = 2e-4
    w = 0.0
    for _ in range(20000):
        w = reel_velocity_step(w, 1e-3, INERTIA, b, 0.0, DT)
    # backward Euler: w_n = w_inf (1 - (1 + dt b / I)^-n), w_inf = drive / b
    expected = 1e-3 / b * (1.0 - (1.0 + DT * b / INERTIA) ** -20000)
    assert w == pytest.approx(expected, rel=1e-9)
    assert w == pytest.approx(1e-3 / b, rel=2e-3)  # the continuous time constant I / b = 0.3 s


def test_clip_torque():
    assert clip_torque(3.0, 2.0) == 2.0
    assert clip_torque(-3.0, 2.0) == -2.0
    assert clip_torque(0.5, 2.0) == 0.5


def test_encoders_quantise_within_one_count():
    lpc = 1e-5
    enc = Encoders([1.0, 2.0], lpc, 1e-3)
    rng = np.random.default_rng(3)
    for paid in rng.uniform(-0.1, 0.1, (200, 2)):
        enc.sample(paid.tolist())
        lengths = np.array(enc.lengths())
        truth = np.array([1.0, 2.0]) + paid
        assert np.all(lengths <= truth + 1e-15)
        assert np.all(truth - lengths < lpc)


def test_encoder_velocity_is_the_count_difference():
    lpc, dt = 1e-5, 1e-3
    enc = Encoders([1.0], lpc, dt)
    enc.sample([0.0])
    enc.sample([0.000123])  # 12 counts in one period
    assert enc.velocities()[0] == pytest.approx(12 * lpc / dt)
    enc.jump(0, 5e-5)
    assert enc.lengths()[0] == pytest.approx(1.0 + 17 * lpc)


def test_filtered_encoder_velocity_converges_to_the_rate():
    lpc, dt = 1e-6, 1e-3
    enc = Encoders([1.0], lpc, dt, velocity_filter_hz=20.0)
    for k in range(1, 400):
        enc.sample([0.01 * k * dt])  # 10 mm/s
    assert enc.velocities()[0] == pytest.approx(0.01, rel=1e-3)


def test_sensor_noise_bias_statistics():
    spec = ch.SensorSpec(noise_std=0.2, bias=(1.0, -2.0, 0.5))
    sensor = ForceSensor(spec, seed=1)
    readings = np.array([sensor.read((3.0, 0.0, -1.0)) for _ in range(20000)])
    assert np.allclose(readings.mean(axis=0), [4.0, -2.0, -0.5], atol=0.01)
    assert np.allclose(readings.std(axis=0), 0.2, rtol=0.03)
    # white: no correlation between successive samples
    x = readings[:, 0] - readings[:, 0].mean()
    assert abs(np.dot(x[1:], x[:-1]) / np.dot(x, x)) < 0.03


def test_sensor_saturates_at_its_range():
    sensor = ForceSensor(ch.SensorSpec(range=50.0, noise_std=0.0), seed=0)
    assert sensor.read((80.0, -120.0, 10.0)) == (50.0, -50.0, 10.0)


def test_sensor_is_seeded():
    a = ForceSensor(ch.SensorSpec(), seed=7)
    b = ForceSensor(ch.SensorSpec(), seed=7)
    zero = (0.0, 0.0, 0.0)
    assert [a.read(zero) for _ in range(5)] == [b.read(zero) for _ in range(5)]


def test_sensor_bandwidth_and_handle_inertia_in_the_plant():
    """A force step on a free platform: the sensor reads F - m_h a = F (1 - m_h / M) through its
    first-order low-pass."""
    spec = ch.paper_device()
    force = (6.0, -3.0, 2.0)
    hand = HandModel.pushing(lambda t: force)
    dev = SimulatedDevice(spec, hand=hand, gravity=False)
    for i in range(spec.n_cables):
        dev.schedule_fault("cable_slack", 0.0, cable=i)
    mass = spec.platform.mass + spec.sensor.handle_mass
    final = np.array(force) * (1.0 - spec.sensor.handle_mass / mass)
    alpha = lowpass_coefficient(spec.sensor.bandwidth, 1e-4)
    for k in range(1, 6):
        dev.advance(1e-3)
        steps = 10 * k
        expected = final * (1.0 - (1.0 - alpha) ** steps)
        got = np.array(dev.diagnostics()["sensor_true_force"])
        assert np.allclose(got, expected, rtol=1e-9, atol=1e-12)
    # the analytic first-order response 1 - exp(-2 pi f_c t), sampled exactly
    assert alpha == pytest.approx(1.0 - math.exp(-2 * math.pi * 500.0 * 1e-4))
    # and the acceleration is F / M
    assert np.allclose(dev.diagnostics()["true_acceleration"], np.array(force) / mass)


def test_sensor_noise_stream_does_not_depend_on_the_block_size():
    """Reading k uses the generator's normals 3k..3k+2, across block refills: the readings of a
    sensor equal bias + std * z_k + the force, z drawn all at once from the same seed."""
    spec = ch.SensorSpec(noise_std=0.3, bias=(0.5, -1.0, 0.25), range=2.0)
    sensor = ForceSensor(spec, seed=11)
    n = 3 * NOISE_BLOCK + 5
    rng = np.random.default_rng(3)
    forces = rng.uniform(-2.5, 2.5, (n, 3))
    got = np.array([sensor.read(tuple(f)) for f in forces.tolist()])
    z = np.random.default_rng(11).standard_normal((n, 3))
    expected = np.clip(forces + (z * 0.3 + np.array([0.5, -1.0, 0.25])), -2.0, 2.0)
    assert np.array_equal(got, expected)  # the same floating-point operations, in order
    assert 0 < np.mean(np.abs(got) == 2.0) < 0.5  # saturation was exercised, not everywhere


def test_device_readings_are_the_sensor_and_encoder_models_of_its_ground_truth():
    """The device's in-kernel read-out against the models applied to its ground truth: the
    force reading from the low-passed true force and the seed's normals (bias, noise, range),
    the encoders from the paid-out cable (floor counts, count-difference velocity)."""
    spec = ch.paper_device()
    hand = HandModel.following([(0.0, (0, 0, 0)), (0.2, (0.06, -0.04, 0.03))], relative=True)
    dev = SimulatedDevice(spec, hand=hand, seed=9)
    n = 2 * NOISE_BLOCK + 7
    z = np.random.default_rng(9).standard_normal((n + 1, 3))
    s = spec.sensor
    lpc = spec.reel.length_per_count
    initial = np.array(dev.spec.initial_lengths)
    previous = np.zeros(4)
    for k in range(n + 1):
        true = np.array(dev.diagnostics()["sensor_true_force"])
        expected = np.clip(true + (z[k] * s.noise_std + np.array(s.bias)), -s.range, s.range)
        assert np.array_equal(dev.read_force(), expected)
        counts = np.floor(np.array(dev.plant.paid_out) / lpc)
        assert np.array_equal(dev.read_cable_lengths(), initial + counts * lpc)
        assert np.allclose(dev.read_cable_velocities(), (counts - previous) * lpc / 1e-3,
                           rtol=1e-12, atol=1e-12)
        previous = counts
        dev.command_torques(dev.plant.initial_torques)
        dev.advance(1e-3)
    assert np.max(np.abs(previous)) > 100  # the cables really moved
