"""TrapModel (issue 28): the polarisability option, the dipole model's error rows, no axial equilibrium."""

import warnings

import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.cli import main
from saddlectl.errors import ConfigWarning
from saddlectl.model_display import info_rows
from saddlectl.physics import particle


def test_polarizability_option_and_multipole_rows():
    """mie_dipole uses the Mie a_1 term; the particle rows carry |b1/a1| and |a2/a1|."""
    mie = load_model(MODELS / "paper_table1.yaml", {"particle.polarizability": "mie_dipole"})
    p = mie.setup.particle
    wavelength = mie.setup.laser.wavelength
    assert mie.alpha == pytest.approx(particle.mie_dipole_polarizability(p.radius, p.refractive_index,
                                                                         wavelength), rel=1e-14)
    assert mie.alpha.real == pytest.approx(0.90 * load_model(MODELS / "paper_table1.yaml").alpha.real,
                                           rel=0.01)  # 10 % below the corrected dipole
    rows = mie._particle_quantities()
    b1, a2 = particle.multipole_error(p.radius, p.refractive_index, wavelength)
    assert rows["magnetic_dipole_over_electric"] == b1 and rows["electric_quadrupole_over_dipole"] == a2
    assert rows["polarizability_model"] == "mie_dipole"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        info_rows(rows)  # Table I: 4.9 % and 2.1 %, no warning
    big = load_model(MODELS / "paper_table1.yaml", {"particle.radius": 200e-9, "particle.mass": None})
    with pytest.warns(ConfigWarning, match="magnetic_dipole_over_electric = 0.08"):
        info_rows(big._particle_quantities())


@pytest.mark.slow
def test_info_says_no_axial_equilibrium_with_the_filling_factor(capsys):
    """Behind NA 0.6 at f0 = 0.6 the scattering force wins: info says so, names f0 >= 0.614, exit 0."""
    code = main(["info", str(MODELS / "paper_table1.yaml"), "--set", "beam.focusing.model=vectorial",
                 "--set", "beam.focusing.filling_factor=0.6"])
    out = capsys.readouterr()
    assert code == 0, out.err
    line = next(row for row in out.out.splitlines() if "axial_equilibrium" in row)
    assert "no axial equilibrium" in line and "beam.focusing.filling_factor >= 0.614" in line
    assert "numerical failure" not in out.err
