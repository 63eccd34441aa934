import math

import numpy as np
import pytest
import sympy as sp
from scipy import constants as sc

from saddlectl.frames import frame_transform
from saddlectl.physics.field import BeamSpec, ModeSpec
from saddlectl.symbolic import closed_forms as cf
from saddlectl.symbolic.casadi_model import ForceParameters, SymbolicModel
from saddlectl.symbolic.closed_form_cache import stiffness_functions

PAPER_MODES = ((0, 0, 1.0), (0, 2, 0.75), (0, -2, 0.75))


def numeric_stiffness(model):
    p = model.beam
    return stiffness_functions(PAPER_MODES)(p.power_W, model.alpha.real, p.waist_m,
                                            p.rayleigh_range_m, model.mass_kg, sc.c, sc.epsilon_0)


def test_stiffness_closed_forms_are_the_papers_eq_omega_definition():
    forms = cf.stiffness_closed_forms(PAPER_MODES)
    pref = 16 * cf.P * cf.re_alpha / (17 * cf.c * cf.eps0 * sp.pi * cf.w0**2 * cf.mass)
    assert sp.simplify(forms["omega_x2"] - pref * (3 * sp.sqrt(2) - 2) / cf.w0**2) == 0
    assert sp.simplify(forms["omega_y2"] - pref * (3 * sp.sqrt(2) + 2) / cf.w0**2) == 0
    assert sp.simplify(forms["omega_z2"] - pref / cf.z_r**2) == 0
    # on-axis intensity at the focus: I0 = 16 P / (17 pi w0^2), i.e. |E|^2 = 32 P/(17 c eps0 pi w0^2)
    assert sp.simplify(forms["intensity_axis"] - 16 * cf.P / (17 * sp.pi * cf.w0**2)) == 0


def test_sympy_stiffness_equals_casadi_hessian(table1):
    assert table1.focal_stiffness() == pytest.approx(numeric_stiffness(table1), rel=1e-10)


def test_sympy_rotating_frame_matrix_equals_casadi_linearisation(table1_no_scattering):
    model = table1_no_scattering
    assert model.z_eq_m == 0.0
    wx2, wy2, wz2 = model.focal_stiffness()
    forms = cf.rotating_frame_closed_forms()
    for omega in (0.0, 1.3e6, 3.1e6):
        subs = {cf.omega_x: math.sqrt(wx2), cf.omega_y: math.sqrt(wy2), cf.omega_z: math.sqrt(wz2),
                cf.gamma: model.damping_rate_per_s, cf.Omega: omega}
        a_sym = np.array(forms["A"].subs(subs).evalf(), dtype=float)
        a_num, b_num = model.rotating_frame_matrices(omega)
        scale = np.abs(a_sym).max()
        assert np.abs(a_num - a_sym).max() < 1e-10 * scale
        assert b_num[3:] == pytest.approx(np.eye(3) / model.mass_kg, rel=1e-14)


def test_characteristic_polynomial_and_hurwitz_condition():
    forms = cf.rotating_frame_closed_forms()
    g, ox, oy, om = cf.gamma, cf.omega_x, cf.omega_y, cf.Omega
    # the transverse quartic derived here equals the paper's printed characteristic equation
    printed = (cf.lam**4 + 2 * g * cf.lam**3 + cf.lam**2 * (g**2 + 2 * om**2 + oy**2 - ox**2)
               + cf.lam * (2 * g * om**2 + g * oy**2 - g * ox**2)
               + om**4 + om**2 * (g**2 + ox**2 - oy**2) - ox**2 * oy**2)
    assert sp.expand(forms["quartic"] - printed) == 0
    # third Hurwitz determinant: positive whenever omega_y > omega_x, so a0 > 0 decides stability
    h3 = sp.lambdify((ox, oy, g, om), forms["hurwitz3"])
    rng = np.random.default_rng(3)
    for wx, dw, gam, omg in rng.uniform([0.1, 0.01, 1e-3, 0], [2, 2, 1, 5], (200, 4)):
        assert h3(wx, wx + dw, gam, omg) > 0


def test_omega_c_closed_form_equals_bisection(table1_no_scattering):
    model = table1_no_scattering
    closed = model.omega_c_closed_form()
    numerical = model.omega_c_numerical(tolerance=1e-13)
    assert closed == pytest.approx(numerical, rel=1e-9)
    # and equals the paper's printed Eq. (stability_criteria), which is correct
    wx, wy = math.sqrt(model.focal_stiffness()[0]), math.sqrt(model.focal_stiffness()[1])
    g = model.damping_rate_per_s
    printed = math.sqrt((-g**2 + wy**2 - wx**2 + math.sqrt((g**2 + wx**2 - wy**2) ** 2
                                                          + 4 * wx**2 * wy**2)) / 2)
    assert closed == pytest.approx(printed, rel=1e-12)


def test_omega_c_of_table1_is_about_280_khz(table1):
    assert table1.omega_c_closed_form() / (2 * math.pi) == pytest.approx(280e3, rel=0.01)


def test_full_linearisation_boundary_is_below_closed_form(table1):
    # the scattering force pushes the equilibrium to z_eq ~ 0.25 z_R where the saddle is weaker
    numerical = table1.omega_c_numerical()
    assert 0.85 < numerical / table1.omega_c_closed_form() < 0.95
    assert table1.max_real_eigenvalue(1.01 * numerical) < 0 < table1.max_real_eigenvalue(
        0.99 * numerical)


def test_peak_positions_numerical_equal_sympy(table1):
    exact = cf.peak_positions_closed_form(PAPER_MODES)
    assert sp.simplify(exact["x"] - sp.sqrt(1 - sp.sqrt(2) / 3)) == 0
    assert sp.simplify(exact["y"] - sp.sqrt(1 + sp.sqrt(2) / 3)) == 0
    px, py = table1.peak_positions()
    w0 = table1.beam.waist_m
    assert px / w0 == pytest.approx(float(exact["x"]), rel=1e-8)
    assert py / w0 == pytest.approx(float(exact["y"]), rel=1e-8)
    # the paper's printed separations (w0/2) sqrt(16 -+ 3 sqrt 2) are wrong
    assert abs(2 * px / w0 - 0.5 * math.sqrt(16 - 3 * math.sqrt(2))) > 0.2


def test_brightest_points_of_the_plane_lie_on_x_axis(table1):
    from scipy import optimize

    def minus(r):
        return -float(table1.symbolic.intensity([r[0], r[1], 0.0], 0.0))

    w0 = table1.beam.waist_m
    best = optimize.minimize(minus, [0.5 * w0, 0.3 * w0], method="Nelder-Mead",
                             options={"xatol": 1e-12, "fatol": 1e-3, "maxiter": 4000})
    assert abs(best.x[1]) < 1e-5 * w0
    assert abs(best.x[0]) == pytest.approx(table1.peak_positions()[0], rel=1e-5)


def test_z_eq_equals_derived_force_balance_and_not_the_printed_one(table1):
    intensity, (x, y, z) = cf.symbolic_intensity(PAPER_MODES)
    on_axis = intensity.subs({x: 0, y: 0})
    sigma = sp.symbols("sigma", positive=True)
    fz = cf.re_alpha / (2 * cf.c * cf.eps0) * sp.diff(on_axis, z) + sigma / cf.c * on_axis
    roots = sp.solve(sp.numer(sp.together(fz)), z)
    p = table1.beam
    values = {cf.re_alpha: table1.alpha.real, cf.c: sc.c, cf.eps0: sc.epsilon_0, cf.P: p.power_W,
              cf.w0: p.waist_m, cf.z_r: p.rayleigh_range_m, sigma: table1.sigma_ext_m2}
    nearest = min(float(r.subs(values)) for r in roots)
    assert table1.z_eq_m == pytest.approx(nearest, rel=1e-9)
    # the corrected closed form: z_eq = beta/2 - sqrt(beta^2/4 - z_R^2), beta = Re(alpha)/(eps0 sigma)
    beta = table1.alpha.real / (sc.epsilon_0 * table1.sigma_ext_m2)
    zr = p.rayleigh_range_m
    assert table1.z_eq_m == pytest.approx(beta / 2 - math.sqrt(beta**2 / 4 - zr**2), rel=1e-9)
    lam, a2 = p.wavelength_m, abs(table1.alpha) ** 2
    b_paper = 3 * lam**4 * sc.epsilon_0 * table1.alpha.real / (math.pi**3 * a2)
    assert b_paper**2 - 4 * zr**2 > 0  # the printed Eq. (z_eq) is not even close:
    printed = b_paper / 16 - 0.5 * math.sqrt(b_paper**2 - 4 * zr**2)
    assert printed < 0 < table1.z_eq_m


def test_lab_and_rotating_dynamics_are_the_same_motion(table1):
    sym = table1.symbolic
    rng = np.random.default_rng(4)
    w0 = table1.beam.waist_m
    for _ in range(5):
        sp_state = np.concatenate([rng.normal(0, 0.3 * w0, 3), rng.normal(0, 0.02, 3)])
        theta, omega = rng.uniform(0, 6.3), rng.uniform(1e5, 3e6)
        f_rot = rng.normal(0, 1e-15, 3)
        t_mat = frame_transform(theta, omega)
        h = 1e-4 / omega
        dt_mat = (frame_transform(theta + omega * h, omega)
                  - frame_transform(theta - omega * h, omega)) / (2 * h)
        lhs = dt_mat @ sp_state + t_mat @ np.asarray(
            sym.rotating_dynamics(sp_state, theta, omega, f_rot)).ravel()
        rhs = np.asarray(sym.lab_dynamics(t_mat @ sp_state, theta, t_mat[:3, :3] @ f_rot)).ravel()
        assert np.abs(lhs - rhs).max() < 1e-7 * np.abs(rhs).max()


def test_rotating_dynamics_do_not_depend_on_theta_for_ideal_beam(table1):
    sym = table1.symbolic
    s = np.array([2e-7, -1e-7, 3e-7, 1e-3, 2e-3, -1e-3])
    ref = np.asarray(sym.rotating_dynamics(s, 0.0, 1e6, np.zeros(3))).ravel()
    for theta in (0.4, 2.0, 5.5):
        other = np.asarray(sym.rotating_dynamics(s, theta, 1e6, np.zeros(3))).ravel()
        assert np.abs(other - ref).max() < 1e-12 * np.abs(ref).max()


def test_gradient_force_by_ad_equals_finite_differences(table1_no_scattering):
    sym = table1_no_scattering.symbolic
    r = np.array([3e-7, -2e-7, 4e-7])
    h = 1e-11
    grad = np.array([(float(sym.intensity(r + h * e, 0.3)) - float(sym.intensity(r - h * e, 0.3)))
                     / (2 * h) for e in np.eye(3)])
    expected = table1_no_scattering.alpha.real / (2 * sc.c * sc.epsilon_0) * grad
    assert sym.force(r, 0.3) == pytest.approx(expected, rel=1e-6)


def test_poynting_vector_of_single_vortex_carries_orbital_angular_momentum():
    # LG_{0,l} at the focus: S_perp = (P/k)(l/r)|U|^2 along phi_hat (Allen et al., PRA 45, 8185)
    for ell in (1, 2, -3):
        beam = BeamSpec((ModeSpec(0, ell, 1.0),), waist_m=1e-6, wavelength_m=1e-6, power_W=1.0)
        sym = SymbolicModel(beam, ForceParameters(1e-31, 1e-15, 1e-17, 1.0))
        x, y = 0.6e-6, 0.3e-6
        s = np.asarray(sym.poynting([x, y, 0.0], 0.0)).ravel()
        r = math.hypot(x, y)
        expected = ell / (beam.wavenumber_per_m * r) * s[2]
        assert s[:2] == pytest.approx(expected * np.array([-y / r, x / r]), rel=1e-12)
