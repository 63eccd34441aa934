"""The one Omega(t) / p(t) description: theta(t) is the integral of Omega(t) for every form."""

import copy
import math
import pickle

import numpy as np
import pytest
from scipy import integrate
from testkit import MODELS

from saddlectl.config.loading import load_setup
from saddlectl.drive import KINDS, Drive, common_period
from saddlectl.errors import ConfigError

W0, EPS, NU = 2.6e6, 0.3, 2 * math.pi * 274e3  # rad/s, 1, rad/s (the paper's Omega scale)


def _modulated_rate(t):
    return W0 * (1 + EPS * np.cos(NU * t))


DRIVES = {
    "constant": lambda: Drive.constant(W0, theta0_rad=0.7),
    "modulated": lambda: Drive(W0, EPS, NU / (2 * math.pi), theta0_rad=-0.2),
    "piecewise_linear": lambda: Drive.piecewise_linear([1e-6, 4e-6, 9e-6, 12e-6],
                                                       [W0, 0.3 * W0, 1.4 * W0, 0.0],
                                                       theta0_rad=0.1),
    "callable": lambda: Drive.from_callable(_modulated_rate, theta0_rad=1.3),
}


def _quad_theta(drive, t, breaks=()):
    """theta0 + integral_0^t Omega by adaptive quadrature (relative tolerance 2e-14)."""
    points = [b for b in breaks if 0 < b < t] or None
    value = integrate.quad(lambda s: float(drive.omega(s)), 0.0, t, points=points, limit=500,
                           epsabs=0.0, epsrel=2e-14)[0]
    return drive.theta0_rad + value


@pytest.mark.parametrize("kind", list(DRIVES))
def test_theta_is_the_integral_of_omega(kind):
    drive = DRIVES[kind]()
    assert drive.kind == kind and kind in KINDS
    breaks = () if drive.knot_times_s is None else tuple(drive.knot_times_s)
    # before, between and after the knots; the callable's times unsorted and 2-D
    t = np.array([[3.7e-6, 0.4e-6], [15e-6, 1e-6], [10.2e-6, 6.1e-6]])
    expected = np.vectorize(lambda s: _quad_theta(drive, s, breaks))(t)
    theta = drive.theta(t)
    assert theta.shape == t.shape
    np.testing.assert_allclose(theta, expected, rtol=1e-12, atol=0)


def test_modulated_theta_is_the_closed_form():
    drive = Drive(W0, EPS, NU / (2 * math.pi))
    t = np.linspace(0.0, 2e-5, 2001)
    np.testing.assert_allclose(drive.theta(t), W0 * t + (EPS * W0 / NU) * np.sin(NU * t),
                               rtol=1e-15, atol=1e-12)
    np.testing.assert_allclose(drive.omega(t), _modulated_rate(t), rtol=1e-15)
    np.testing.assert_allclose(drive.wobble(t), (EPS * W0 / NU) * np.sin(NU * t), rtol=1e-15)
    assert drive.rotation_modulated and drive.periodic and not drive.power_modulated
    # a depth without rotation, or no depth, is a constant drive
    assert Drive(0.0, 0.2, 1e5).kind == "constant"
    assert Drive(W0).kind == "constant" and not np.any(Drive(W0).wobble(t))


def test_piecewise_linear_theta_is_exact_on_every_segment():
    ts, ws = np.array([2.0, 3.0, 5.0]), np.array([4.0, -2.0, 6.0])  # s, rad/s
    drive = Drive.piecewise_linear(ts, ws, theta0_rad=0.5)
    # before the first knot Omega = 4: theta = 0.5 + 4 t; the segments are exact quadratics
    at = {0.0: 0.5, 1.0: 4.5, 2.0: 8.5,
          2.5: 8.5 + 4 * 0.5 - 3 * 0.25,  # slope -6 rad/s^2
          3.0: 8.5 + 1.0,
          4.0: 9.5 - 2.0 + 2 * 1.0,  # slope 4 rad/s^2
          5.0: 9.5 + 4.0,
          7.0: 13.5 + 12.0}  # constant 6 rad/s after the end
    t = np.array(list(at))
    np.testing.assert_allclose(drive.theta(t), list(at.values()), rtol=1e-15)
    np.testing.assert_allclose(drive.omega(t), [4, 4, 4, 1, -2, 2, 6, 6], rtol=1e-15)
    assert drive.theta(3.0).shape == ()  # a scalar time gives a 0-d array
    assert drive.description == "piecewise linear over 3 knots"
    assert math.isnan(drive.omega_rad_s) and not drive.periodic
    with pytest.raises(ValueError, match="read-only"):
        drive.knot_times_s[0] = 0.0
    with pytest.raises(ConfigError, match="strictly increasing"):
        Drive.piecewise_linear([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ConfigError, match=r"equal 1-D lengths, got \(2,\) and \(3,\)"):
        Drive.piecewise_linear([0.0, 1.0], [1.0, 2.0, 3.0])


def test_callable_theta_far_from_zero():
    # regression (from the schedule tests): the stage times of a simulator chunk at 0.5 ms
    drive = Drive.from_callable(_modulated_rate)
    times = 0.5e-3 + np.arange(64)[:, None] * 1e-9 + np.array([0.0, 0.5, 1.0])[None, :] * 1e-9
    exact = W0 * times + W0 * EPS * np.sin(NU * times) / NU
    np.testing.assert_allclose(drive.theta(times), exact, rtol=1e-12)
    assert drive.theta(np.empty((0, 3))).shape == (0, 3)
    # times many modulation periods apart (a dataset's saved times): adaptive quadrature between
    nu = 2 * math.pi * 1.1e6
    fast = Drive.from_callable(lambda t: W0 * (1 + EPS * np.cos(nu * t)))
    coarse = np.array([5e-6, 0.0, 10.3e-6, 30e-6])
    np.testing.assert_allclose(fast.theta(coarse), W0 * coarse + W0 * EPS * np.sin(nu * coarse) / nu,
                               rtol=1e-12)


def test_callable_with_its_antiderivative():
    closed = Drive(W0, EPS, NU / (2 * math.pi))
    drive = Drive.from_callable(closed.omega, antiderivative=closed.theta, theta0_rad=0.25,
                                description="wobbling")
    t = np.linspace(0.0, 1e-4, 7)
    np.testing.assert_array_equal(drive.theta(t), 0.25 + closed.theta(t))
    assert drive.description == "wobbling"
    with pytest.raises(ConfigError, match=r"its value at t = 0 is 0\.5 rad"):
        Drive.from_callable(np.cos, antiderivative=lambda t: np.sin(t) + 0.5)
    with pytest.raises(ConfigError, match="expected vectorised callables"):
        Drive.from_callable(3.0)


def test_power_scale():
    t = np.linspace(0.0, 3e-5, 31)
    for drive in (Drive(W0), Drive(W0, EPS, 1e5), Drive.piecewise_linear([0.0, 1.0], [0.0, 1.0])):
        np.testing.assert_array_equal(drive.power_scale(t), np.ones_like(t))
    fp = 1.7e5
    modulated = [Drive(W0, 0.0, 0.0, 0.2, fp), Drive.constant(W0, power_depth=0.2, power_frequency_hz=fp),
                 Drive.piecewise_linear([0.0, 1e-5], [0.0, W0], power_depth=0.2, power_frequency_hz=fp),
                 Drive.from_callable(_modulated_rate, power_depth=0.2, power_frequency_hz=fp)]
    for drive in modulated:
        assert drive.power_modulated
        np.testing.assert_allclose(drive.power_scale(t), 1 + 0.2 * np.cos(2 * math.pi * fp * t),
                                   rtol=1e-15)
        assert drive.description.endswith("; power (1 + 0.2 cos(2 pi 170000 Hz t))")
    with pytest.raises(ConfigError, match=r"power_frequency_hz: got 0; a modulation with "
                                          r"power_depth = 0\.2 needs a frequency > 0 Hz"):
        Drive.constant(W0, power_depth=0.2)


def test_coerce_and_descriptions():
    assert Drive.coerce(1e6).description == "constant 1e+06 rad/s"
    assert Drive.coerce(np.float64(2.0)).kind == "constant"
    assert Drive.coerce(([0.0, 1.0], [1.0, 2.0])).kind == "piecewise_linear"
    assert Drive.coerce(np.cos).description == "callable"
    drive = Drive(1e6, 0.1, 2e5)
    assert Drive.coerce(drive) is drive
    assert drive.description == "1e+06 rad/s (1 + 0.1 cos(2 pi 200000 Hz t))"
    with pytest.raises(ConfigError, match=r"expected a rate in rad/s, a \(times, values\) pair"):
        Drive.coerce("fast")
    with pytest.raises(ConfigError, match=r"omega_rad_s: got -1, expected a rate >= 0 rad/s"):
        Drive(-1.0)
    with pytest.raises(ConfigError, match="theta0_rad: got nan, expected a finite number"):
        Drive.constant(1.0, theta0_rad=math.nan)
    assert Drive.constant(-3.0).theta(2.0) == pytest.approx(-6.0, rel=1e-15)  # either sense


def test_value_semantics():
    a, b = Drive(1e6, 0.1, 2e5), Drive(1e6, 0.1, 2e5)
    assert a == b and hash(a) == hash(b) and a != Drive(1e6, 0.1, 3e5)
    p, q = (Drive.piecewise_linear([0.0, 1.0], [1.0, 2.0]) for _ in range(2))
    assert p == q and len({p, q, a}) == 2
    with pytest.raises(AttributeError, match="immutable"):
        a.omega_rad_s = 2.0
    for twin in (copy.deepcopy(p), pickle.loads(pickle.dumps(a))):
        assert twin in (p, a)
    assert "modulated" in repr(a)


def test_setup_drive_and_periods():
    setup = load_setup(MODELS / "paper_table1.yaml", {
        "modulation.rotation_depth": 0.2, "modulation.rotation_frequency": "500 kHz",
        "modulation.power_depth": 0.05, "modulation.power_frequency": "250 kHz"})
    omega = 2 * math.pi * 250e3  # pi / Omega0 = 2 us, 1/f = 2 us, 1/f_P = 4 us
    drive = Drive.from_setup(setup, omega)
    assert drive == Drive(omega, 0.2, 5e5, 0.05, 2.5e5)
    assert drive.periods_s() == pytest.approx((2e-6, 2e-6, 4e-6), rel=1e-15)
    assert drive.common_period_s() == pytest.approx(4e-6, rel=1e-12)
    assert Drive(omega, 0.1, 5e5 / math.sqrt(2)).common_period_s() is None
    assert Drive(0.0).common_period_s() == math.inf
    assert Drive(omega).periods_s(pattern_period_rad=math.inf) == ()
    assert common_period([3.0, 2.0]) == pytest.approx(6.0)
    with pytest.raises(ConfigError, match="periods_s: needs a constant or sinusoidally modulated "
                                          "drive, got a piecewise-linear one"):
        Drive.piecewise_linear([0.0, 1.0], [1.0, 2.0]).periods_s()
    with pytest.raises(ConfigError, match="wobble: needs a constant"):
        Drive.from_callable(np.cos).wobble(1.0)


def test_the_three_users_share_the_drive():
    from saddlectl.protocols.protocol import Protocol
    from saddlectl.simulator import OmegaSchedule
    from saddlectl.simulator.schedule import OmegaSchedule as ScheduleFromModule
    from saddlectl.stability import lab_frame

    assert lab_frame.Drive is Drive and lab_frame.common_period is common_period
    assert ScheduleFromModule is OmegaSchedule
    for schedule in (OmegaSchedule.constant(1.0), OmegaSchedule.coerce(2.0),
                     OmegaSchedule.piecewise_linear([0.0, 1.0], [1.0, 2.0]),
                     OmegaSchedule.from_callable(np.cos)):
        assert type(schedule) is Drive
    closed = Drive(W0, EPS, NU / (2 * math.pi))
    legacy = OmegaSchedule(closed.omega, closed.theta, "legacy")  # (omega, theta, description)
    assert type(legacy) is Drive and legacy.kind == "callable" and legacy.description == "legacy"
    assert legacy.theta(1e-3) == closed.theta(1e-3)
    pr = Protocol([0.0, 1e-6, 3e-6], [W0, W0, 0.0], omega_max_rad_s=W0, slew_limit_rad_s2=1e12,
                  theta0_rad=0.4)
    assert pr.drive is pr.schedule and pr.drive == Drive.piecewise_linear(
        [0.0, 1e-6, 3e-6], [W0, W0, 0.0], theta0_rad=0.4)
    assert pr.final_theta_rad == pytest.approx(0.4 + W0 * 2e-6, rel=1e-15)


def test_light_off_zeroes_the_power_from_then_on():
    """A release: p(t) = 0 for t >= power_off_s (times the modulation before), in the description,
    the value semantics and the validation."""
    t = np.linspace(0.0, 1e-5, 101)
    off = 4.3e-6
    fp = 1.7e5
    for drive in (Drive.piecewise_linear([0.0, 1e-5], [W0, 0.0], power_off_s=off),
                  Drive.from_callable(_modulated_rate, power_off_s=off)):
        assert drive.power_off_s == off and not drive.power_modulated
        np.testing.assert_array_equal(drive.power_scale(t), np.where(t >= off, 0.0, 1.0))
        assert drive.power_scale(off) == 0.0 and drive.power_scale(np.nextafter(off, 0)) == 1.0
        assert drive.description.endswith("; light off at t >= 4.3e-06 s")
    modulated = Drive.piecewise_linear([0.0, 1e-5], [W0, 0.0], power_depth=0.2,
                                       power_frequency_hz=fp, power_off_s=off)
    np.testing.assert_allclose(modulated.power_scale(t), np.where(
        t >= off, 0.0, 1 + 0.2 * np.cos(2 * math.pi * fp * t)), rtol=1e-15, atol=0)
    assert modulated.description.endswith("Hz t)); light off at t >= 4.3e-06 s")
    # theta and Omega do not see the light; the light-off time is part of the value
    lit = Drive.piecewise_linear([0.0, 1e-5], [W0, 0.0])
    dark = lit.with_power_off(off)
    np.testing.assert_array_equal(dark.theta(t), lit.theta(t))
    assert dark == Drive.piecewise_linear([0.0, 1e-5], [W0, 0.0], power_off_s=off)
    assert dark != lit and hash(dark) != hash(lit) and dark.with_power_off(None) == lit
    assert lit.power_off_s is None and Drive.piecewise_linear([0.0], [1.0], power_off_s=0).power_off_s == 0
    assert pickle.loads(pickle.dumps(dark)) == dark and copy.deepcopy(dark).power_off_s == off
    with pytest.raises(AttributeError, match="immutable"):
        dark.power_off_s = 1.0


@pytest.mark.parametrize("bad", [-1e-9, math.nan, math.inf, "1 us", True])
def test_light_off_time_is_validated(bad):
    with pytest.raises(ConfigError, match=r"power_off_s: got .*, expected a finite time >= 0 s"):
        Drive.piecewise_linear([0.0, 1.0], [1.0, 2.0], power_off_s=bad)
    with pytest.raises(ConfigError, match=r"power_off_s: got .*, expected a finite time >= 0 s"):
        Drive.from_callable(np.cos, power_off_s=bad)


def test_periodic_drives_keep_the_light_on():
    assert Drive.constant(W0).with_power_off(None) == Drive.constant(W0)
    for drive in (Drive.constant(W0), Drive(W0, EPS, 1e5)):
        with pytest.raises(ConfigError, match=r"power_off_s: got 1e-06 for a (constant|modulated) "
                                              r"drive .*expected None"):
            drive.with_power_off(1e-6)
