"""The one module of rotations and lab <-> rotating frame transforms (:mod:`saddlectl.frames`)."""

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

from saddlectl import frames

THETAS = np.array([0.0, 0.3, -1.7, 2.9, 12.0])


def test_rotation_is_the_exponential_of_the_generator():
    for th in THETAS:
        np.testing.assert_allclose(frames.rotation(th), sla.expm(th * frames.ROTATION_GENERATOR),
                                   atol=1e-14)
    r = frames.rotation(THETAS)
    assert r.shape == (5, 3, 3)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-15)
    sym = ca.SX.sym("t")
    f = ca.Function("R", [sym], [frames.rotation_casadi(sym)])
    np.testing.assert_allclose(np.asarray(f(0.7)), frames.rotation(0.7), atol=1e-15)


def test_frame_transform_inverse_and_rate():
    omega = 2.3e6
    t = frames.frame_transform(THETAS, omega)
    ti = frames.inverse_frame_transform(THETAS, omega)
    # T T^-1 = I up to the rounding of the stored entries (c^2 + s^2 - 1, Omega R J: <= 1.5 eps
    # relative; R J = J R holds entrywise) and of the product, |fl(T T^-1) - T T^-1| <= gamma_6 |T| |T^-1|
    # (~3 eps, Higham Thm 3.5): 4 eps |T| |T^-1| elementwise, ~eps Omega in the velocity rows (a bare
    # atol of 1e-9 = 2 eps Omega was below that bound), ~eps elsewhere
    bound = 4 * np.finfo(float).eps * (np.abs(t) @ np.abs(ti))
    assert np.all(np.abs(t @ ti - np.eye(6)) <= bound)
    # dT/dt against a central difference in time (theta = omega t); relative error ~ (omega h)^2
    h = 1e-3 / omega
    for th in THETAS:
        fd = (frames.frame_transform(th + omega * h, omega)
              - frames.frame_transform(th - omega * h, omega)) / (2 * h)
        exact = frames.frame_transform_rate(th, omega)
        assert np.linalg.norm(fd - exact) < 1e-6 * np.linalg.norm(exact)
    np.testing.assert_allclose(frames.block_rotation(0.4)[3:, 3:], frames.rotation(0.4))


def test_lab_to_rotating_matches_the_inverse_transform():
    rng = np.random.default_rng(1)
    x_lab = rng.normal(size=(5, 6))
    omega = np.array([1.0, -2.0, 0.5, 3.0, 0.0])
    r_rot, v_rot = frames.lab_to_rotating(x_lab[:, :3], x_lab[:, 3:], THETAS, omega)
    expect = np.einsum("kij,kj->ki", frames.inverse_frame_transform(THETAS, omega), x_lab)
    np.testing.assert_allclose(np.hstack([r_rot, v_rot]), expect, atol=1e-14)
    # a particle at rest in the lab is seen moving as -Omega z x r' in the rotating frame
    _, v = frames.lab_to_rotating(np.array([1.0, 0.0, 0.0]), np.zeros(3), 0.0, 2.0)
    assert v == pytest.approx([0.0, -2.0, 0.0])
