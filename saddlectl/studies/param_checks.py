"""Shared pieces of the study kinds' parameter models: bounded types and cross-field checks.

The checks raise :class:`ValueError` with a message that starts with the key relative to the
model (``"discard_s: got ..."``), so that a ``model_validator`` of a parameter model reports one
line naming ``params.<key>`` (:func:`saddlectl.config.loading.describe_validation_error`).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field

from saddlectl.errors import ConfigError

__all__ = ["OMEGA_RATIO_MAX", "OmegaRatio", "OmegaRatioOrZero", "Plant", "check_before",
           "check_latency_against_omega", "check_levels", "check_rate", "check_rate_against_omega",
           "check_samples", "check_steps",
           "omega_c_rad_s"]

#: largest Omega / Omega_c a study accepts: far beyond every regime of the trap (the stable band
#: of the saddle ends a few Omega_c above the threshold), and small enough for the step sizes
OMEGA_RATIO_MAX = 100.0

#: Omega / Omega_c of a rotating saddle: finite, in (0, OMEGA_RATIO_MAX]
OmegaRatio = Annotated[float, Field(gt=0, le=OMEGA_RATIO_MAX, allow_inf_nan=False)]
#: Omega / Omega_c where the static saddle (0) is meaningful: finite, in [0, OMEGA_RATIO_MAX]
OmegaRatioOrZero = Annotated[float, Field(ge=0, le=OMEGA_RATIO_MAX, allow_inf_nan=False)]
#: the simulator's plants (``saddlectl.simulator.plant.PLANTS``)
Plant = Literal["full", "linear"]


def check_before(name: str, value: float, limit_name: str, limit: float, *,
                 strict: bool = True) -> None:
    """Refuse a time ``value`` [s] not before ``limit`` [s] (``strict``) or after it.

    Raises
    ------
    ValueError
        ``"<name>: got <value> s, expected a value below <limit_name> = <limit> s"``.
    """
    if value > limit or (strict and value >= limit):
        relation = "below" if strict else "at most"
        raise ValueError(f"{name}: got {value:g} s, expected a value {relation} "
                         f"{limit_name} = {limit:g} s")


def check_steps(duration_name: str, duration_s: float, dt_name: str, dt_s: float, *,
                steps: int = 2) -> None:
    """Refuse a simulated time ``duration_s`` [s] shorter than ``steps`` integrator steps ``dt_s`` [s].

    Raises
    ------
    ValueError
        Naming ``duration_name``, its value and the least duration.
    """
    if duration_s < steps * dt_s * (1 - 1e-9):
        raise ValueError(f"{duration_name}: got {duration_s:g} s, expected at least {steps} steps "
                         f"of {dt_name} = {dt_s:g} s")


def check_samples(name: str, duration_s: float, rate_name: str, rate_hz: float, *,
                  samples: int = 2) -> None:
    """Refuse a time ``duration_s`` [s] shorter than ``samples`` periods of ``rate_hz`` [Hz].

    Raises
    ------
    ValueError
        Naming ``name``, its value and the least duration.
    """
    if duration_s * rate_hz < samples * (1 - 1e-9):
        raise ValueError(f"{name}: got {duration_s:g} s, expected at least {samples} samples of "
                         f"{rate_name} = {rate_hz:g} Hz ({samples / rate_hz:g} s)")


def check_rate(rate_name: str, rate_hz: float, dt_name: str, dt_s: float) -> None:
    """Refuse a sample rate ``rate_hz`` [Hz] that the simulator cannot keep with the step ``dt_s``.

    The simulator samples a controller once every whole number of integrator steps
    (:func:`saddlectl.simulator.core.check_sample_rate`, the one rule): a rate above ``1 / dt_s`` or
    between two whole numbers of steps is refused here, at validation, instead of in the run.

    Raises
    ------
    ConfigError
        Naming ``rate_name``, its value, the step and a rate that would do.
    """
    from saddlectl.simulator.core import check_sample_rate

    check_sample_rate(rate_hz, dt_s, rate_name=rate_name, dt_name=dt_name)


def check_levels(name: str, levels, omega0_ratio: float, omega_max_ratio: float) -> None:
    """Refuse Omega levels (units of Omega_c) that do not run from ``omega0_ratio`` to 0 within
    ``[0, omega_max_ratio]`` (what :func:`saddlectl.protocols.optimal.optimal_switching` needs).

    Raises
    ------
    ValueError
        Naming ``name`` (or the bad entry ``name.i``), the value and what was expected.
    """
    levels = [float(v) for v in levels]
    if len(levels) < 2 or not math.isclose(levels[0], omega0_ratio, rel_tol=1e-12) or levels[-1] != 0:
        raise ValueError(f"{name}: got {levels}, expected at least two levels, omega0_ratio = "
                         f"{omega0_ratio:g} first and 0 last")
    for i, value in enumerate(levels):
        if not 0 <= value <= omega_max_ratio:
            raise ValueError(f"{name}.{i}: got {value:g}, expected a value in "
                             f"[0, omega_max_ratio = {omega_max_ratio:g}]")


def omega_c_rad_s(setup_data: dict) -> float:
    """Omega_c [rad/s] (closed form) of a setup mapping, for the checks of a kind's ``check``."""
    from saddlectl.config.loading import validate_setup
    from saddlectl.model import TrapModel

    return TrapModel(validate_setup(setup_data, notify=False)).omega_c_closed_form()


def check_rate_against_omega(key: str, rate_hz: float, ratio_key: str, omega_ratio: float,
                             setup_data: dict) -> None:
    """Refuse a controller rate ``rate_hz`` [Hz] below two samples per half-turn ``pi / Omega`` at
    ``Omega = omega_ratio Omega_c`` (the period of the rotating pattern: a slower loop cannot follow it).

    Raises
    ------
    ConfigError
        Naming ``key`` (a full key, ``params.`` included), the rate and the least one.
    """
    omega = omega_ratio * omega_c_rad_s(setup_data)
    least = 2.0 * omega / math.pi
    if rate_hz < least:
        raise ConfigError(f"{key}: got {rate_hz:g} Hz, expected at least two samples per half-turn "
                          f"pi/Omega at {ratio_key} = {omega_ratio:g} ({least:.6g} Hz)")


def check_latency_against_omega(key: str, delay_samples: int, rate_hz: float, ratio_key: str,
                                omega_ratio: float, setup_data: dict) -> None:
    """Refuse a loop latency [samples] longer than the samples of a half-turn pi/Omega at
    ``Omega = omega_ratio Omega_c`` and the loop rate ``rate_hz`` [Hz] (the periodic design's N).

    Raises
    ------
    ConfigError
        Naming ``key`` (a full key, ``params.`` included), the latency and the largest one.
    """
    omega = omega_ratio * omega_c_rad_s(setup_data)
    half_turn = math.pi * rate_hz / omega if omega > 0 else math.inf
    if not math.isfinite(half_turn):
        return  # no finite half-turn: any latency fits (the rate itself is checked elsewhere)
    most = max(1, round(half_turn))
    if delay_samples > most:
        raise ConfigError(f"{key}: got {delay_samples}, expected at most {most} samples (a half-turn "
                          f"pi/Omega at {ratio_key} = {omega_ratio:g} and {rate_hz:g} Hz)")
