"""The material table (saddlectl.config.materials) against published refractive indices."""

import math

import pytest

from saddlectl.config.materials import (
    MATERIALS,
    clausius_mossotti_factor,
    find_material,
    index_from_factor,
)


# (material, vacuum wavelength [nm], published n, its last quoted digit)
@pytest.mark.parametrize(("name", "wavelength_nm", "published", "digit"), [
    # fused silica (Malitson 1965; e.g. Corning 7980 and Heraeus data sheets)
    ("fused_silica", 587.56, 1.4585, 1e-4), ("fused_silica", 1064.0, 1.4496, 1e-4),
    ("fused_silica", 1550.0, 1.4440, 1e-4), ("SiO2", 1550.0, 1.4440, 1e-4),
    # diamond: n_D = 2.417 (e.g. Zaitsev, Optical Properties of Diamond (2001))
    ("diamond", 589.3, 2.417, 1e-3),
    # LPCVD Si3N4 at 1550 nm (Luke et al. 2015)
    ("silicon_nitride", 1550.0, 1.996, 1e-3),
    # polystyrene n_D = 1.59 (Sultanova et al. 2009; Kasarova et al. 2007)
    ("polystyrene", 589.3, 1.59, 1e-2),
])
def test_dispersion_reproduces_published_indices(name, wavelength_nm, published, digit):
    material = MATERIALS[name]
    assert material.in_range(wavelength_nm * 1e-9)
    assert material.refractive_index(wavelength_nm * 1e-9) == pytest.approx(published, abs=digit / 2)


def test_silica_abbe_number_and_diamond_fire():
    """Dispersions, not only one index: V_d = 67.8 of fused silica, the B-G 'fire' 0.044 of diamond."""
    silica = MATERIALS["fused_silica"]
    n_d, n_f, n_c = (silica.refractive_index(lam * 1e-9) for lam in (587.56, 486.13, 656.27))
    assert (n_d - 1) / (n_f - n_c) == pytest.approx(67.8, abs=0.05)
    diamond = MATERIALS["diamond"]
    fire = diamond.refractive_index(430.8e-9) - diamond.refractive_index(686.7e-9)
    assert fire == pytest.approx(0.044, abs=5e-4)


def test_lookup_ranges_and_factor_inverse():
    assert find_material("Fused-Silica") is MATERIALS["fused_silica"]
    assert find_material("sio2") is MATERIALS["SiO2"] and find_material("gold") is None
    assert not MATERIALS["polystyrene"].in_range(1550e-9)
    assert MATERIALS["SiO2"].density_kg_m3 == 1850.0 and MATERIALS["fused_silica"].density_kg_m3 == 2201.0
    for n in (1.3, 1.4204, 2.4):
        assert index_from_factor(clausius_mossotti_factor(n)) == pytest.approx(n, rel=1e-14)
    assert clausius_mossotti_factor(math.sqrt(4.0)) == pytest.approx(0.5, rel=1e-15)
