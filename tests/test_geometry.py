"""driftkf._geometry: one quaternion convention (scalar first), checked against scipy and
against the copies it replaced (simulation's scalar-last product and Euler routine,
attitude.py's Rodrigues matrices), whose code is kept here verbatim as the reference."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial.transform import Rotation

from driftkf import _geometry as G
from driftkf import attitude, simulation
from driftkf.logio import _reader


def _old_quat_mul_scalar_last(p, q):
    """simulation._quat_mul before issue 14 (scalar-last quaternions)."""
    x1, y1, z1, w1 = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    x2, y2, z2, w2 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def _old_euler_zyx_scalar_last(yaw, pitch, roll):
    """simulation._euler_zyx's quaternion before issue 14 (scalar-last)."""
    hy, hp, hr = 0.5 * np.asarray(yaw), 0.5 * np.asarray(pitch), 0.5 * np.asarray(roll)
    cy, sy, cp, sp, cr, sr = np.cos(hy), np.sin(hy), np.cos(hp), np.sin(hp), np.cos(hr), np.sin(hr)
    return np.stack(
        [
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
            cy * cp * cr + sy * sp * sr,
        ],
        axis=-1,
    )


def _last_to_first(q):
    return np.roll(q, 1, axis=-1)


@pytest.fixture
def rotations():
    return Rotation.random(500, random_state=np.random.default_rng(14))


def test_quat_mul_equals_the_old_scalar_last_product_bit_for_bit(rotations):
    p = rotations.as_quat()
    q = Rotation.random(500, random_state=np.random.default_rng(15)).as_quat()
    new = G.quat_mul(_last_to_first(p), _last_to_first(q))
    assert_array_equal(new, _last_to_first(_old_quat_mul_scalar_last(p, q)))


def test_quat_mul_is_scipys_composition(rotations):
    other = Rotation.random(500, random_state=np.random.default_rng(16))
    new = G.quat_mul(rotations.as_quat(scalar_first=True), other.as_quat(scalar_first=True))
    ref = (rotations * other).as_quat(scalar_first=True)
    # q and -q are one rotation
    sign = np.sign(np.sum(new * ref, axis=1))[:, None]
    assert_allclose(new * sign, ref, atol=1e-15)


def test_euler_to_quat_equals_the_old_euler_routine():
    rng = np.random.default_rng(3)
    roll, pitch, yaw = rng.uniform(-math.pi, math.pi, (3, 1000))
    pitch = pitch / 2
    new = G.euler_to_quat(roll, pitch, yaw)
    old = _last_to_first(_old_euler_zyx_scalar_last(yaw, pitch, roll))
    # the same products in another order: equal to rounding
    assert_allclose(new, old, rtol=0, atol=4e-16)
    ref = Rotation.from_euler("ZYX", np.c_[yaw, pitch, roll]).as_quat(scalar_first=True)
    sign = np.sign(np.sum(new * ref, axis=1))[:, None]
    assert_allclose(new * sign, ref, atol=1e-15)


def test_simulation_rotations_go_through_geometry(rotations):
    rng = np.random.default_rng(4)
    yaw, pitch, roll = rng.uniform(-1.0, 1.0, (3, 200))
    R = simulation._euler_zyx(yaw, pitch, roll)
    assert_allclose(
        R.as_matrix(), Rotation.from_euler("ZYX", np.c_[yaw, pitch, roll]).as_matrix(), atol=1e-15
    )
    A, B = rotations[:200], rotations[300:]
    assert_allclose(simulation._compose(A, B).as_matrix(), (A * B).as_matrix(), atol=1e-15)


def test_integrate_rates_equals_the_old_scalar_last_scan():
    """integrate_rates keeps its quaternions scalar-first now: the same scan as with the old
    scalar-last product (bit for bit); only scipy's final normalisation sums the squares in
    another order (one rounding)."""
    rng = np.random.default_rng(5)
    omega, fs = rng.normal(0.0, 0.5, (3000, 3)), 400.0
    R0 = Rotation.from_euler("ZYX", [0.3, -0.2, 0.1])
    q = np.empty((omega.shape[0], 4))
    q[0] = R0.as_quat()
    q[1:] = Rotation.from_rotvec(omega[:-1] / fs).as_quat()
    shift = 1
    while shift < q.shape[0]:
        q[shift:] = _old_quat_mul_scalar_last(q[:-shift].copy(), q[shift:])
        shift *= 2
        if shift & (shift - 1) == 0 and shift >= 64:
            q /= np.linalg.norm(q, axis=1, keepdims=True)
    new = simulation.integrate_rates(omega, fs, R0).as_quat()
    assert_allclose(new, Rotation.from_quat(q).as_quat(), rtol=0, atol=3e-16)


def test_rodrigues_matrices_agree_with_scipy():
    rng = np.random.default_rng(6)
    for v in [*rng.normal(0.0, 1.0, (50, 3)), np.array([1e-9, -2e-9, 3e-10]), np.zeros(3)]:
        assert_allclose(G.rotvec_to_matrix(v), Rotation.from_rotvec(v).as_matrix(), atol=1e-14)
        if np.linalg.norm(v) < 3.0:
            assert_allclose(G.matrix_to_rotvec(G.rotvec_to_matrix(v)), v, atol=1e-9)


def test_matrix_angle_is_attitudes_rotation_error(rotations):
    A, B = rotations[:250].as_matrix(), rotations[250:].as_matrix()
    ref = (rotations[:250].inv() * rotations[250:]).magnitude()
    assert_allclose(G.matrix_angle(A, B), ref, atol=1e-7)
    assert_array_equal(attitude.rotation_error(A, B), G.matrix_angle(A, B))


def test_one_gravity():
    assert simulation.GRAVITY is G.GRAVITY
    assert _reader.GRAVITY is G.GRAVITY
    assert G.GRAVITY == 9.80665  # standard gravity (CGPM 1901), m/s^2
