"""Technical noise: the ``noise:`` section of a setup, its spectra and the processes the simulator draws.

Statistical checks use fixed seeds and state their sigma: a Hann-windowed periodogram bin (away from
0 Hz) of a Gaussian process is exponentially distributed about its expectation, so the average of K
independent segments has the relative standard deviation 1/sqrt(K); adjacent Hann bins are
correlated (coefficient 4/9 of their powers, 1/36 two bins apart), so the mean of G adjacent bins
has sigma sqrt((1 + 2 (G - 1)/G * 4/9 + 2 (G - 2)/G / 36) / (G K)).
"""

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.signal import get_window, welch
from testkit import MODELS, STUDIES

from saddlectl import cli
from saddlectl.config.loading import load_setup, parse_set_arguments, validate
from saddlectl.config.schema import Setup, setup_value_unit
from saddlectl.errors import ConfigError
from saddlectl.physics.technical_noise import (
    CHANNELS,
    NoiseGenerator,
    ProcessModel,
    Spectrum,
    process_model,
    relative_psd_error,
    spectrum_from_config,
    technical_noise,
)

TABLE1 = MODELS / "paper_table1.yaml"


def _setup(**noise):
    return load_setup(TABLE1, {f"noise.{k}": v for k, v in noise.items()})


# --- config -------------------------------------------------------------------------------------------


def test_no_noise_by_default():
    setup = load_setup(TABLE1)
    assert setup.noise.relative_intensity is None and setup.noise.pointing is None
    assert not technical_noise(setup).active


@pytest.mark.parametrize(("key", "value", "expected"), [
    ("relative_intensity.psd", "1e-8 1/Hz", 1e-8),
    ("relative_intensity.psd", "1e-8 Hz^-1", 1e-8),
    ("relative_intensity.psd", 2e-9, 2e-9),                    # a plain number is SI
    ("rotation_phase.psd", "1e-10 rad^2/Hz", 1e-10),
    ("rotation_phase.psd", "1 mrad^2/Hz", 1e-6),
    ("pointing.psd", "(1 pm)^2/Hz", 1e-24),
    ("pointing.psd", "1e-6 nm^2/Hz", 1e-24),
])
def test_white_levels_with_units(key, value, expected):
    setup = _setup(**{key: value})
    section = getattr(setup.noise, key.split(".")[0])
    assert section.psd == pytest.approx(expected, rel=1e-12)
    assert section.exponent == 0.0 and section.band is None and section.table is None


def test_power_law_and_band_in_si():
    setup = _setup(**{"rotation_phase.psd": "1e-9 rad^2/Hz", "rotation_phase.exponent": -1,
                      "rotation_phase.reference_frequency": "10 kHz",
                      "rotation_phase.band": ["1 Hz", "0.1 MHz"]})
    phase = setup.noise.rotation_phase
    assert (phase.exponent, phase.reference_frequency, phase.band) == (-1.0, 1e4, (1.0, 1e5))
    spectrum = spectrum_from_config(phase)
    assert spectrum.psd(1e3) == pytest.approx(1e-8, rel=1e-12)
    assert spectrum.psd(0.5) == 0.0 and spectrum.psd(2e5) == 0.0


def test_pointing_axes_are_independent_channels():
    noise = technical_noise(_setup(**{"pointing.psd": 1e-24}))
    assert list(noise.spectra) == ["pointing_x", "pointing_y"]
    only_y = technical_noise(_setup(**{"pointing.psd": 1e-24, "pointing.axes": ["y"]}))
    assert list(only_y.spectra) == ["pointing_y"]
    x = noise.generator(dt_s=1e-5, duration_s=1e-2, seed_sequences=[7]).draw(4000)[:, 0]
    assert abs(np.corrcoef(x[:, 2], x[:, 3])[0, 1]) < 4 / math.sqrt(4000)  # independent, 4 sigma
    assert np.all(x[:, :2] == 0)


def test_setup_value_unit_walks_optional_sections():
    assert setup_value_unit("noise.relative_intensity.psd") == "1/Hz"
    assert setup_value_unit("noise.rotation_phase.psd") == "rad^2/Hz"
    assert setup_value_unit("noise.pointing.psd") == "m^2/Hz"
    assert setup_value_unit("noise.pointing.reference_frequency") == "Hz"
    with pytest.raises(KeyError, match=r"noise\.pointing\.axis: unknown key"):
        setup_value_unit("noise.pointing.axis")


def _write_table(path, rows, header="frequency_Hz, psd_per_Hz"):
    lines = ([header] if header else []) + [f"{f!r}, {s!r}" for f, s in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_table_from_csv_is_stored_in_the_validated_setup(tmp_path, monkeypatch):
    rows = [(1.0, 1e-12), (10.0, 1e-13), (1e3, 1e-15)]
    folder = tmp_path / "setups"
    folder.mkdir()
    _write_table(folder / "rin.csv", rows)
    text = TABLE1.read_text(encoding="utf-8") + "noise:\n  relative_intensity:\n    table: rin.csv\n"
    (folder / "setup.yaml").write_text(text, encoding="utf-8")
    monkeypatch.chdir(tmp_path)  # a table path in a setup file is relative to the file's folder
    setup = load_setup(folder / "setup.yaml")
    assert setup.noise.relative_intensity.table == tuple(rows)
    again = Setup.model_validate_json(setup.model_dump_json())  # no file needed any more
    assert again.noise.relative_intensity.table == tuple(rows)
    # on the command line, a relative path starts at the current folder
    over = load_setup(TABLE1, {"noise.rotation_phase.table": "setups/rin.csv"})
    assert over.noise.rotation_phase.table == tuple(rows)
    spectrum = spectrum_from_config(setup.noise.relative_intensity)
    assert spectrum.psd(np.sqrt(10.0)) == pytest.approx(np.sqrt(1e-12 * 1e-13), rel=1e-12)
    # a table is also accepted inline (rows in SI)
    inline = _setup(**{"pointing.table": [[1, 1e-24], [100, 1e-26]]})
    assert inline.noise.pointing.table == ((1.0, 1e-24), (100.0, 1e-26))


@pytest.mark.parametrize(("override", "match"), [
    ({"relative_intensity.psd": "1e-8 m"},
     r"noise\.relative_intensity\.psd: '1e-8 m' has dimension \[length\], expected \[time\]"),
    ({"pointing.psd": "1e-20 1/Hz"},
     r"noise\.pointing\.psd: '1e-20 1/Hz' has dimension \[time\], expected \[length\]\*\*2\*\[time\]"),
    ({"rotation_phase.psd": "1e-8"}, r"noise\.rotation_phase\.psd: '1e-8' has no units"),
    ({"relative_intensity.psd": -1e-8},
     r"noise\.relative_intensity\.psd: got -1e-08 \(SI\), expected a value >= 0"),
    ({"relative_intensity.psd": 1e-8, "relative_intensity.exponent": -3},
     r"noise\.relative_intensity\.exponent: got -3 \(SI\), expected a value >= -2"),
    ({"relative_intensity.psd": 1e-8, "relative_intensity.exponent": float("nan")},
     r"noise\.relative_intensity\.exponent: got nan, input should be a finite number"),
    ({"relative_intensity.psd": 1e-8, "relative_intensity.band": [100, 10]},
     r"noise\.relative_intensity\.band: got \[100, 10\] Hz, expected 0 < f_low < f_high"),
    ({"relative_intensity.psd": 1e-8, "relative_intensity.band": ["1 Hz", "1 m"]},
     r"noise\.relative_intensity\.band\.1: '1 m' has dimension \[length\]"),
    ({"relative_intensity.exponent": -1},
     r"noise\.relative_intensity: got neither of psd and table, expected exactly one"),
    ({"relative_intensity.psd": 1e-8, "relative_intensity.table": [[1, 1e-8], [2, 1e-8]]},
     r"noise\.relative_intensity: got both of psd and table, expected exactly one"),
    ({"relative_intensity.table": [[1, 1e-8], [2, 1e-8]], "relative_intensity.exponent": 1},
     r"noise\.relative_intensity\.exponent: got 1 with reference_frequency 1 Hz and a table"),
    ({"relative_intensity.table": [[1, 1e-8]]},
     r"noise\.relative_intensity\.table: got 1 row, expected at least 2 rows"),
    ({"relative_intensity.table": [[1, 1e-8], [1, 2e-8]]},
     r"noise\.relative_intensity\.table: row 1: got frequency 1 Hz after 1 Hz, expected strictly increasing"),
    ({"relative_intensity.table": [[0, 1e-8], [1, 2e-8]]},
     r"noise\.relative_intensity\.table: row 0: got frequency 0 Hz, expected a finite frequency > 0 Hz"),
    ({"relative_intensity.table": [[1, 1e-8], [2, -1e-9]]},
     r"noise\.relative_intensity\.table: row 1: got PSD -1e-09, expected a finite value >= 0"),
    ({"relative_intensity.table": [[1, 1e-8, 3]]},
     r"noise\.relative_intensity\.table: row 0: got \[1, 1e-08, 3\], expected \[frequency \[Hz\], PSD\]"),
    ({"relative_intensity.table": "no-such-file.csv"},
     r"noise\.relative_intensity\.table: cannot read file '.*no-such-file\.csv'"),
    ({"pointing.psd": 1e-24, "pointing.axes": ["x", "x"]},
     r"noise\.pointing\.axes: got \['x', 'x'\], expected distinct axes"),
    ({"pointing.psd": 1e-24, "pointing.axis": ["x"]}, r"noise\.pointing\.axis: unknown key; allowed keys"),
    ({"rotation_phase.psd": 1e-12, "rotation_phase.axes": ["x"]},
     r"noise\.rotation_phase\.axes: unknown key"),
])
def test_bad_noise_values_name_key_value_and_expectation(override, match):
    with pytest.raises(ConfigError, match=match) as info:
        _setup(**override)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("lines", "match"), [
    (["f, S", "1, 1e-8", "1, 2e-8"], r"line 3: got frequency 1 Hz after 1 Hz, expected strictly increasing"),
    (["1, 1e-8", "2, nan"], r"line 2: got PSD nan, expected a finite value >= 0"),
    (["1, 1e-8", "2, 1e-8, 5"], r"line 2: got 3 columns, expected two"),
    (["f, S", "1, 1e-8", "two, 1e-8"], r"line 3: got 'two, 1e-8', expected two numbers"),
    (["f, S", "1, 1e-8"], r"got 1 row, expected at least 2 rows"),
    (["1, 0", "2, 0"], r"every PSD value is 0"),
])
def test_bad_table_files_name_key_file_and_line(tmp_path, lines, match):
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"noise\.relative_intensity\.table: file '.*bad\.csv'.*" + match):
        _setup(**{"relative_intensity.table": str(path)})


def test_set_on_the_command_line_reaches_the_validated_setup(capsys):
    from saddlectl.studies import runner

    item = 'noise.relative_intensity.psd=1e-8 1/Hz'  # the shell's view of --set ...psd="1e-8 1/Hz"
    assert cli.main(["validate", str(STUDIES / "quickstart.yaml"), "--set", item]) == 0
    assert "ok" in capsys.readouterr().out
    prepared = runner.prepare(STUDIES / "quickstart.yaml", parse_set_arguments([item]))
    assert prepared.setup.noise.relative_intensity.psd == pytest.approx(1e-8, rel=1e-12)
    bad = 'noise.relative_intensity.psd=1e-8 m'
    assert cli.main(["validate", str(STUDIES / "quickstart.yaml"), "--set", bad]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "noise.relative_intensity.psd: '1e-8 m' has dimension" in err


# --- spectra ------------------------------------------------------------------------------------------


def test_power_law_psd_and_band_power_closed_forms():
    white = Spectrum(unit="1/Hz", level=2e-8)
    assert np.all(white.psd([0.0, 1.0, 1e6]) == 2e-8)
    assert white.band_power(10.0, 110.0) == pytest.approx(2e-6, rel=1e-14)
    banded = Spectrum(unit="1/Hz", level=2e-8, band_hz=(50.0, 80.0))
    assert banded.band_power(10.0, 110.0) == pytest.approx(2e-8 * 30.0, rel=1e-14)
    assert banded.band_power(60.0, 70.0) == pytest.approx(2e-8 * 10.0, rel=1e-14)
    pink = Spectrum(unit="rad^2/Hz", level=1e-9, exponent=-1.0, reference_frequency_hz=100.0)
    assert pink.psd(1e3) == pytest.approx(1e-10, rel=1e-14)
    assert pink.band_power(1.0, 1e4) == pytest.approx(1e-9 * 100.0 * math.log(1e4), rel=1e-13)
    assert pink.band_power(0.0, 1.0) == math.inf and pink.psd(0.0) == math.inf
    for alpha in (-2.0, -0.5, 1.0, 1.7):
        law = Spectrum(unit="m^2/Hz", level=3e-24, exponent=alpha, reference_frequency_hz=10.0)
        exact = 3e-24 * 10.0**-alpha * (500.0 ** (alpha + 1) - 2.0 ** (alpha + 1)) / (alpha + 1)
        assert law.band_power(2.0, 500.0) == pytest.approx(exact, rel=1e-12)
    steep = Spectrum(unit="m^2/Hz", level=1.0, exponent=-2.0)
    assert steep.band_power(1.0, math.inf) == pytest.approx(1.0, rel=1e-14)
    assert Spectrum(unit="1/Hz", level=1.0, exponent=0.5).band_power(0.0, 4.0) == pytest.approx(16 / 3)
    with pytest.raises(ValueError, match="frequency_hz"):
        white.psd(-1.0)


def test_table_interpolation_and_band_power():
    f = np.array([1.0, 10.0, 100.0, 1e3])
    s = np.array([1e-10, 1e-12, 1e-12, 0.0])
    table = Spectrum(unit="1/Hz", table_frequency_hz=f, table_psd=s)
    np.testing.assert_allclose(table.psd(f), s, rtol=1e-14)
    assert table.psd(math.sqrt(10.0)) == pytest.approx(1e-11, rel=1e-12)  # log-log: geometric mean
    assert table.psd(550.0) == pytest.approx(0.5e-12, rel=1e-12)  # linear towards a zero row
    assert table.psd(0.5) == 0.0 and table.psd(2e3) == 0.0
    # per piece: 1e-10 f^-2 over [1, 10] gives 1e-10 (1 - 1/10), then 1e-12 * 90, then a triangle 1e-12 * 450
    assert table.band_power(0.0, 1e4) == pytest.approx(0.9e-10 + 90e-12 + 450e-12, rel=1e-12)
    grid = np.geomspace(2.0, 700.0, 200001)
    numeric = integrate.trapezoid(table.psd(grid), grid)
    assert table.band_power(2.0, 700.0) == pytest.approx(numeric, rel=1e-8)
    assert "table of 4 rows" in table.description and "1/Hz" in table.description


# --- process models -----------------------------------------------------------------------------------


@pytest.mark.parametrize("exponent", [-2.0, -1.0, -0.5, 1.0, 2.0])
@pytest.mark.parametrize("band", [(1.0, 1e4), (0.1, 5e5)])
def test_power_laws_are_fitted_within_two_percent(exponent, band):
    spectrum = Spectrum(unit="1/Hz", level=1e-10, exponent=exponent, reference_frequency_hz=30.0)
    model = process_model(spectrum, f_low_hz=band[0], f_high_hz=band[1])
    assert model.max_relative_error <= 0.02
    f = np.exp(np.random.default_rng(3).uniform(*np.log(band), 500))  # off the fit and check grids
    assert np.max(np.abs(model.psd(f) / spectrum.psd(f) - 1)) <= 0.02
    if -2 < exponent < 2:
        assert model.max_relative_error <= 1e-3


def test_flat_spectra_are_the_white_part_alone():
    white = process_model(Spectrum(unit="1/Hz", level=3e-9), f_low_hz=1.0, f_high_hz=1e5)
    assert (white.white_psd, white.rates_per_s.size, white.max_relative_error) == (3e-9, 0, 0.0)
    covering = process_model(Spectrum(unit="1/Hz", level=3e-9, band_hz=(0.5, 1e6)), f_low_hz=1.0,
                             f_high_hz=1e5)
    assert covering.white_psd == 3e-9 and covering.rates_per_s.size == 0
    zero = process_model(Spectrum(unit="1/Hz", level=0.0), f_low_hz=1.0, f_high_hz=1e5)
    assert zero.white_psd == 0.0 and zero.rates_per_s.size == 0


def _smooth_table():
    f = np.geomspace(1.0, 1e5, 61)
    return Spectrum(unit="m^2/Hz", table_frequency_hz=f,
                    table_psd=1e-22 / (1 + (f / 300.0) ** 2) + 1e-26 * np.sqrt(f))


def test_smooth_table_and_band_limited_spectra_are_fitted():
    table = _smooth_table()
    model = process_model(table, f_low_hz=1.0, f_high_hz=1e5)
    assert model.max_relative_error <= 0.02
    # a band inside the range: within 2 % farther than a factor EDGE_FACTOR = 2 from its edges
    banded = Spectrum(unit="1/Hz", level=1e-8, band_hz=(20.0, 2e3))
    fit = process_model(banded, f_low_hz=1.0, f_high_hz=1e4)
    assert fit.max_relative_error <= 0.02 and fit.resonance_rates_per_s.size > 0
    inside = np.geomspace(40.0, 1e3, 50)
    assert np.max(np.abs(fit.psd(inside) / 1e-8 - 1)) <= 0.02
    assert fit.psd(2.0) < 0.01 * 1e-8 and fit.psd(1e4) < 0.05 * 1e-8  # the skirts fall away


def _hand_model():
    return ProcessModel(1e-3, [30.0, 400.0], [2e-4, -1e-2], resonance_rates_per_s=[50 + 700j],
                        resonance_variances=[3e-4 - 1e-5j])


def test_laplace_correlation_against_direct_integration():
    model = _hand_model()
    for s in (-20.0 + 0j, -5.0 + 300j, -0.3 - 650j):
        def part(tau, fn, s=s):
            return fn(model.correlation(tau) * np.exp(s * tau))
        re = integrate.quad(part, 0, 2.0, args=(np.real,), limit=4000, epsabs=0, epsrel=1e-12)[0]
        im = integrate.quad(part, 0, 2.0, args=(np.imag,), limit=4000, epsabs=0, epsrel=1e-12)[0]
        direct = model.white_psd / 4 + re + 1j * im  # the delta at 0 counts half
        assert model.laplace_correlation(s) == pytest.approx(direct, rel=1e-8, abs=1e-12)
    f = np.geomspace(0.1, 1e4, 40)  # S(f) = 4 Re C^(i w): the PSD and the correlation agree
    np.testing.assert_allclose(model.psd(f), 4 * model.laplace_correlation(2j * np.pi * f).real, rtol=1e-12)
    assert model.psd(1e7) == pytest.approx(model.white_psd, rel=1e-6)


def _autocovariance(model, lags, dt):
    """R_m of the drawn sequence, the step averages of the process (independent of sampled_psd): for
    C = v exp(-kappa |tau|) and x = kappa dt, a = exp(-x), R_0 = 2 v (x - 1 + a) / x^2 and
    R_m = v (1 - a)^2 a^(m - 1) / x^2 (the double integral of C over two steps); the white part
    gives R_0 = S / (2 dt), a high-pass pair the increments of its OU integral z (variance -v/kappa^2)."""
    m = np.abs(np.asarray(lags))[:, None]

    def averaged(v, kappa):
        x = kappa * dt
        a = np.exp(-x)
        later = v * (1 - a) ** 2 * a ** np.maximum(m - 1, 0) / x**2
        return np.where(m == 0, 2 * v * (x - 1 + a) / x**2, later)

    r = np.where(m[:, 0] == 0, model.independent_white_psd / (2 * dt), 0.0)
    k, v = model.rates_per_s, model.variances
    low, high = v >= 0, v < 0
    r = r + np.sum(averaged(v[low], k[low]), axis=1)
    vz, ah = -v[high] / k[high] ** 2, np.exp(-k[high] * dt)
    r = r + np.sum(vz / dt**2 * (2 * ah**m - ah ** (m + 1) - ah ** np.abs(m - 1)), axis=1)
    return r + np.sum(2 * averaged(model.resonance_variances, model.resonance_rates_per_s).real, axis=1)


def test_sampled_psd_is_the_transform_of_the_drawn_sequence():
    model, dt = _hand_model(), 2e-4
    lags = np.arange(-6000, 6001)
    r = _autocovariance(model, lags, dt)
    f = np.linspace(0, 0.5 / dt, 37)
    wiener_khinchin = 2 * dt * np.sum(r * np.cos(2 * np.pi * f[:, None] * lags * dt), axis=1)
    np.testing.assert_allclose(model.sampled_psd(f, dt_s=dt), wiener_khinchin, rtol=1e-9)
    # and it tends to the continuous-time PSD for f << 1/dt, kappa dt << 1
    low = np.geomspace(0.5, 20.0, 9)
    np.testing.assert_allclose(model.sampled_psd(low, dt_s=1e-7), model.psd(low), rtol=1e-4)


def _welch_expectation(model, dt, n):
    """E of scipy.signal.welch (Hann window, no overlap, no detrend, density) at its bins."""
    w = get_window("hann", n)
    rw = np.correlate(w, w, "full")[n - 1:]  # sum_n w_n w_{n+m}
    m = np.arange(n)
    r = _autocovariance(model, m, dt) * rw
    k = np.arange(n // 2 + 1)
    total = r[0] + 2 * np.sum(r[1:] * np.cos(2 * np.pi * k[:, None] * m[1:] / n), axis=1)
    return 2 * dt * total / np.sum(w**2)


SPECTRA = {
    "white": (Spectrum(unit="1/Hz", level=2e-8), 1e-5, 1.0),
    "power law f^-1": (Spectrum(unit="rad^2/Hz", level=1e-10, exponent=-1.0, reference_frequency_hz=100),
                       1e-5, 1.0),
    "power law f^+1.5": (Spectrum(unit="1/Hz", level=1e-12, exponent=1.5), 1e-5, 0.1),
    "smooth table": (_smooth_table(), 1e-5, 1.0),
    "band-limited (resonances)": (Spectrum(unit="1/Hz", level=1e-8, band_hz=(300.0, 5e3)), 1e-5, 0.1),
}


@pytest.mark.parametrize("name", list(SPECTRA))
def test_generated_spectrum_matches_the_model(name):
    """K = 8192 independent segments (one per particle) of 256 steps: sigma 1/sqrt(K) = 1.1 % per bin,
    0.54 % for the mean of 8 adjacent bins; bins from 2 on (bin 1 holds the window's leakage of 0 Hz,
    which makes it non-exponential)."""
    spectrum, dt, duration = SPECTRA[name]
    model = process_model(spectrum, f_low_hz=1 / duration, f_high_hz=0.5 / dt)
    n_seg, length = 8192, 256
    noise = NoiseGenerator({"relative_intensity": model}, dt_s=dt,
                           seed_sequences=np.random.SeedSequence(2024).spawn(n_seg))
    x = noise.draw(length)[:, :, CHANNELS.index("relative_intensity")]
    _, p = welch(x.T, fs=1 / dt, window="hann", nperseg=length, noverlap=0, detrend=False, axis=-1)
    ratio = p.mean(axis=0)[2:-1] / _welch_expectation(model, dt, length)[2:-1]
    sigma = 1 / math.sqrt(n_seg)
    assert np.max(np.abs(ratio - 1)) < 5 * sigma, f"worst bin {np.max(np.abs(ratio - 1)) / sigma:.1f} sigma"
    g = 8
    groups = ratio[: ratio.size // g * g].reshape(-1, g).mean(axis=1)
    sigma_g = sigma * math.sqrt((1 + 2 * (g - 1) / g * 4 / 9 + 2 * (g - 2) / g / 36) / g)
    assert np.max(np.abs(groups - 1)) < 4 * sigma_g
    # the drawn sequence follows the target at f << 1/dt within the fit error plus the hold's droop
    # (pi f dt)^2 / 3 < 0.4 % up to f = 0.01 / dt, except a spectrum rising up to Nyquist, whose
    # power there aliases into the step averages (documented; discretization_errors reports it)
    low = np.geomspace(2 / duration, 0.01 / dt, 200)
    error = relative_psd_error(model.sampled_psd(low, dt_s=dt), spectrum.psd(low), low)
    if name == "power law f^+1.5":
        assert error > 0.5
    else:
        assert error <= model.max_relative_error + 0.004


def test_white_samples_have_variance_s_over_2dt():
    s, dt, n = 4e-9, 1e-6, 200_000
    noise = technical_noise(_setup(**{"relative_intensity.psd": s}))
    x = noise.generator(dt_s=dt, duration_s=n * dt, seed_sequences=[11]).draw(n)[:, 0, 1]
    # relative sigma of a sample variance of n normals: sqrt(2/n) = 0.32 %
    assert np.var(x) / (s / (2 * dt)) - 1 == pytest.approx(0, abs=4 * math.sqrt(2 / n))
    assert abs(np.mean(x)) < 4 * math.sqrt(s / (2 * dt) / n)


def _busy_noise():
    return technical_noise(_setup(**{
        "relative_intensity.psd": "1e-9 1/Hz",                                  # white
        "rotation_phase.psd": "1e-10 rad^2/Hz", "rotation_phase.exponent": 1,  # high-pass components
        "pointing.psd": 1e-24, "pointing.exponent": -1,                          # Lorentzians
        "pointing.band": [10, 3000]}))                                           # resonances


def test_draws_continue_the_streams_and_do_not_depend_on_chunking():
    noise = _busy_noise()
    seeds = np.random.SeedSequence(5).spawn(6)
    kw = {"dt_s": 1e-5, "duration_s": 0.1}
    models = noise.process_models(**kw)
    assert models["pointing_x"].resonance_rates_per_s.size and np.any(models["rotation_phase"].variances < 0)
    whole = noise.generator(**kw, seed_sequences=seeds).draw(8)
    assert whole.shape == (8, 6, 4) and whole.dtype == np.float64 and np.all(whole != 0)
    pieces = noise.generator(**kw, seed_sequences=seeds)
    np.testing.assert_array_equal(np.concatenate([pieces.draw(3), pieces.draw(0), pieces.draw(5)]), whole)
    split = np.concatenate([noise.generator(**kw, seed_sequences=seeds[:2]).draw(8),
                            noise.generator(**kw, seed_sequences=seeds[2:]).draw(8)], axis=1)
    np.testing.assert_array_equal(split, whole)
    other = noise.generator(**kw, seed_sequences=np.random.SeedSequence(6).spawn(6)).draw(8)
    assert not np.any(other == whole)
    # the noise streams are not the numbers the same SeedSequence gives elsewhere
    plain = np.random.default_rng(seeds[0]).standard_normal(8)
    assert not np.any(np.isclose(whole[:, 0, 1] / math.sqrt(1e-9 / 2e-5), plain))


def test_technical_noise_refuses_a_run_without_a_band():
    noise = _busy_noise()
    with pytest.raises(ConfigError, match=r"duration_s: got 2e-05 s, expected more than two steps"):
        noise.generator(dt_s=1e-5, duration_s=2e-5, seed_sequences=[1])
    quiet = technical_noise(validate(Setup, load_setup(TABLE1).model_dump()))
    assert np.all(quiet.generator(dt_s=1e-5, duration_s=1.0, seed_sequences=[1, 2]).draw(10) == 0)
