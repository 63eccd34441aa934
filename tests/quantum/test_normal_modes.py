"""Normal modes of the rotating-frame Hamiltonian and per-mode occupations (saddlectl.quantum)."""

import numpy as np
import pytest
from scipy import constants as sc
from testkit import MODELS

from saddlectl import load_model
from saddlectl.errors import SolverError
from saddlectl.quantum import MODE_NAMES, normal_modes, normal_modes_of
from saddlectl.quantum.normal_modes import canonical_from_state
from saddlectl.verification.lti_lqg import lab_kinetic_temperature

OMEGA_S = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])


def test_isotropic_rotating_trap_in_lab_thermal_equilibrium():
    """Known answer: modes omega -+ Omega, and n + 1/2 = k_B T / (hbar omega) in each mode."""
    m, w, wz, om, temp = 1e-17, 2 * np.pi * 1e5, 2 * np.pi * 3e4, 2 * np.pi * 2e4, 1e-3
    modes = normal_modes_of(m * np.diag([w**2, w**2, wz**2]), m, om)
    np.testing.assert_allclose(modes.frequencies_rad_s, [w - om, w + om, wz], rtol=1e-12)
    assert modes.krein_signs.tolist() == [1, 1, 1]
    # lab thermal state: position variance kT/(m w^2), lab momentum variance m kT, uncorrelated
    cov = np.diag([sc.k * temp / (m * w**2)] * 2 + [sc.k * temp / (m * wz**2)] + [m * sc.k * temp] * 3)
    n = modes.occupations(cov, coordinates="canonical")
    np.testing.assert_allclose(n + 0.5, sc.k * temp / (sc.hbar * np.array([w, w, wz])), rtol=1e-10)


@pytest.fixture(scope="module")
def saddle():
    model = load_model(MODELS / "paper_feedback.yaml")
    omega = 1.5 * model.omega_c_closed_form()
    return model, omega, normal_modes(model, omega)


def test_saddle_normal_form_and_frequencies(saddle):
    model, omega, modes = saddle
    s, m = modes.symplectic, modes.hamiltonian
    scale = np.abs(s).max() ** 2
    np.testing.assert_allclose(s.T @ OMEGA_S @ s, OMEGA_S, atol=1e-11 * scale)
    normal = np.diag(np.tile(modes.krein_signs * modes.frequencies_rad_s, 2))
    np.testing.assert_allclose(s.T @ m @ s, normal, atol=1e-10 * modes.frequencies_rad_s.max())
    # the same frequencies as the (weakly damped, 1e-5 mbar) linearisation of the CasADi model:
    # damping moves them by O(gamma^2 / nu) ~ 1e-14 relative
    a, _ = model.rotating_frame_matrices(omega)
    nu = np.sort(np.abs(np.linalg.eigvals(a).imag))[::2]
    np.testing.assert_allclose(np.sort(modes.frequencies_rad_s), nu, rtol=1e-9)
    # the slow transverse mode of the saddle carries negative energy, the others positive
    assert MODE_NAMES == ("slow_transverse", "fast_transverse", "axial")
    assert modes.krein_signs.tolist() == [-1, 1, 1]
    assert modes.frequencies_rad_s[0] < modes.frequencies_rad_s[1]


def test_occupations_are_positive_for_a_negative_energy_mode(saddle):
    model, omega, modes = saddle
    # the ground state of every normal mode: C_zeta = hbar/2 I gives n = 0 exactly
    vacuum = modes.symplectic @ (sc.hbar / 2 * np.eye(6)) @ modes.symplectic.T
    np.testing.assert_allclose(modes.occupations(vacuum, coordinates="canonical"), 0.0, atol=1e-9)
    # a lab-frame thermal state of the Gaussian tweezer: occupied in every mode, n > 0 also where
    # the mode's energy is negative, and the energies add up: <H'> = sum s_k hbar nu_k (n_k + 1/2)
    temp = 1e-4
    rng = np.random.default_rng(0)
    x = rng.normal(size=(6, 6))
    cov_state = np.diag([1e-16, 1e-16, 4e-16, *(3 * [sc.k * temp / model.mass_kg])]) + 1e-20 * x @ x.T
    n = modes.occupations(cov_state)
    assert np.all(n > 0)
    z = canonical_from_state(omega, model.mass_kg) @ cov_state @ canonical_from_state(omega, model.mass_kg).T
    energy = 0.5 * np.trace(modes.hamiltonian @ z)
    np.testing.assert_allclose(np.sum(modes.krein_signs * sc.hbar * modes.frequencies_rad_s * (n + 0.5)),
                               energy, rtol=1e-9)


def test_fig9_design_lab_temperatures_and_mode_occupations(saddle):
    """The Fig. 9 design (input weight 100): transverse lab-frame temperatures equal in x and y,
    and the per-mode occupations follow from the same covariance as the energies do."""
    from saddlectl.control.lqg import design_lti_lqg

    model, omega, modes = saddle
    cov = design_lti_lqg(model, omega, input_weight=100).closed_loop_covariance()[:6, :6]
    t_lab = lab_kinetic_temperature(model, cov, omega)
    assert t_lab[0] == pytest.approx(t_lab[1], rel=1e-9)  # a turn average is isotropic in x, y
    n = modes.occupations(cov)
    # rotating-frame "kinetic temperatures" m <v'^2> / k_B differ from the lab ones: v' has Omega x r
    t_rot = model.mass_kg * np.diag(cov)[3:] / sc.k
    assert abs(t_rot[0] / t_lab[0] - 1) > 0.5
    # the transverse motion is colder (in quanta) than the axial one
    assert n[0] < n[2] and n[1] < n[2]


def test_unstable_motion_has_no_modes():
    model = load_model(MODELS / "paper_feedback.yaml")
    with pytest.raises(SolverError, match="not stable"):
        normal_modes(model, 0.5 * model.omega_c_closed_form())
