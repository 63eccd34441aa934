import control
import numpy as np
import pytest
from scipy import linalg
from testkit import MODELS

from saddlectl import load_model
from saddlectl.control.lqg import (
    RotatingLqgController,
    design_lti_lqg,
    rotating_input_matrix,
    rotating_measurement_matrix,
    rotating_measurement_noise,
)
from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform
from saddlectl.simulator.core import simulate, to_rotating_frame


@pytest.fixture(scope="module")
def feedback():
    return load_model(MODELS / "paper_feedback.yaml")


@pytest.fixture(scope="module")
def design(feedback):
    return design_lti_lqg(feedback, 1.5 * feedback.omega_c_closed_form())


def test_rotating_measurement_and_input_matrices(feedback):
    theta, omega = 0.7, 2e6
    rot = frame_transform(theta, 0.0)[:3, :3]
    x_rot = np.array([1e-9, -2e-9, 3e-9, 1e-3, 2e-3, -1e-3])
    y_lab = (frame_transform(theta, omega) @ x_rot)[:3]
    # y' = R^T y equals C'(theta) x'
    assert rotating_measurement_matrix(theta, omega) @ x_rot == pytest.approx(rot.T @ y_lab,
                                                                               rel=1e-12)
    # isotropic transverse detection: C' = [I 0] for any theta
    np.testing.assert_allclose(rotating_measurement_matrix(theta, omega)[:, 3:], 0, atol=1e-15)
    # a lab force F acts on x' as B_f R^T F
    f_lab = np.array([1e-18, 0.0, 0.0])
    acc = rotating_input_matrix(feedback, theta) @ f_lab
    assert acc[3:] == pytest.approx(rot.T @ f_lab / feedback.mass_kg, rel=1e-12)
    noise = rotating_measurement_noise(theta, [1.0, 1.0, 3.0])
    np.testing.assert_allclose(noise, np.diag([1.0, 1.0, 3.0]), atol=1e-14)


def test_gains_match_python_control(design):
    k, _, _ = control.lqr(design.A, design.B, design.Q, design.R)
    assert np.abs(k - design.K).max() < 1e-9 * np.abs(design.K).max()
    # python-control's lqe fails in SI units (V ~ 1e-27 m^2 s); compare in scaled units
    ell = np.sqrt(design.V[0, 0] * design.omega_rad_s)
    d = np.diag([ell] * 3 + [ell * design.omega_rad_s] * 3)
    d_inv = np.linalg.inv(d)
    rate = design.omega_rad_s
    a_s = d_inv @ design.A @ d / rate
    c_s = design.C @ d / ell
    w_s = d_inv @ design.W @ d_inv / rate
    v_s = design.V * rate / ell**2
    l_s, _, _ = control.lqe(a_s, np.eye(6), c_s, w_s, v_s)
    l_back = d @ l_s / ell * rate
    assert np.abs(l_back - design.L).max() < 1e-8 * np.abs(design.L).max()
    # Riccati residuals (relative)
    res = (design.A @ design.P + design.P @ design.A.T
           - design.P @ design.C.T @ np.linalg.solve(design.V, design.C @ design.P) + design.W)
    assert np.abs(res).max() < 1e-7 * np.abs(design.W).max()
    assert np.max(np.linalg.eigvals(design.closed_loop_matrix()).real) < 0


def test_lti_design_averages_the_lab_noise_over_a_turn(feedback, design):
    s_lab = feedback.imprecision_psd_two_sided
    # recoil backaction differs along x and y (polarisation along x), so does the imprecision
    assert s_lab[1] == pytest.approx(s_lab[0] / 2, rel=1e-12)
    assert np.diag(design.V) == pytest.approx([0.75 * s_lab[0], 0.75 * s_lab[0], s_lab[2]],
                                              rel=1e-12)
    with pytest.raises(ConfigError, match="the lab-frame noise differs between x and y"):
        design_lti_lqg(feedback, design.omega_rad_s, check_isotropic=True)


def test_controller_filter_is_the_exact_sampled_kalman_bucy_filter(feedback, design):
    # the controller's discrete (predictor-form) Kalman filter against the exact discretization of
    # dx_hat/dt = (A - L C) x_hat + L y' + B u' with y', u' held over the sample, taken directly
    # (scipy expm of the block [[A - L C, L, B], [0, 0, 0]] dt)
    fs, n = 50e6, 3
    dt = 1 / fs
    ctrl = RotatingLqgController(design, fs, feedback.equilibrium_state[:3], n)
    big = np.zeros((12, 12))
    big[:6, :6] = design.A - design.L @ design.C
    big[:6, 6:9], big[:6, 9:] = design.L, design.B
    e = linalg.expm(big * dt)
    phi, g_y, g_u = e[:6, :6], e[:6, 6:9], e[:6, 9:]
    rng = np.random.default_rng(0)
    x_ref = np.zeros((n, 6))
    for k in range(50):
        t = k * dt
        y = feedback.equilibrium_state[:3] + 1e-9 * rng.standard_normal((n, 3))
        theta = design.omega_rad_s * t
        y_rot = (y - feedback.equilibrium_state[:3]) @ frame_transform(theta, 0.0)[:3, :3]
        u = -x_ref @ design.K.T
        force = ctrl.step(t, y)
        x_ref = x_ref @ phi.T + y_rot @ g_y.T + u @ g_u.T
        rot_mid = frame_transform(theta + 0.5 * design.omega_rad_s * dt, 0.0)[:3, :3]
        assert np.allclose(force, u @ rot_mid.T, rtol=1e-9, atol=1e-9 * np.abs(u).max())
    d = np.array([1.0] * 3 + [design.omega_rad_s] * 3)
    assert np.linalg.norm((ctrl.x_hat - x_ref) / d) < 1e-10 * np.linalg.norm(x_ref / d)  # found 6e-15


def test_closed_loop_covariance_on_the_simulator(feedback, design):
    # 200 particles, stationary window 0.1 ms; the closed-loop correlation time is
    # 1/|Re lambda| ~ 25 us, so each particle gives >= 4 independent samples: N_eff >= 800 and
    # sigma = sqrt(2/N_eff) <= 5 % per variance. The issue asks for 15 % (3 sigma).
    n, fs = 200, 50e6
    ctrl = RotatingLqgController(design, fs, feedback.equilibrium_state[:3], n)
    ds = simulate(feedback, omega=design.omega_rad_s, duration_s=0.3e-3, dt_s=5e-9,
                  n_particles=n, seed=3, plant="full", controller=ctrl, sample_rate_hz=fs,
                  save_every=200)
    assert bool(ds["survived"].all())
    rot = to_rotating_frame(ds).sel(time=slice(0.2e-3, None))
    measured = np.mean((rot["position"].values - feedback.equilibrium_state[:3]) ** 2, axis=(0, 1))
    predicted = np.diag(design.closed_loop_covariance())[:3]
    ratio = measured / predicted
    assert np.all(np.abs(ratio - 1) < 0.15), ratio
