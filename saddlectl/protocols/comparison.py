"""Expansion protocols and their baselines compared in quantum units: coherence length and purity at T.

Every method of stopping the rotation (an open protocol, or one held by feedback for a window and
released, :class:`OpenLoopPrediction`, :class:`FeedbackReleasePrediction`) and every baseline
(:mod:`saddlectl.protocols.baselines`) is an :class:`ExpansionPrediction`: its Gaussian propagation
with a choice of decoherence channels (gas, photon recoil; the gas quadratic) and its exact coherence
function at T with the gas as collisions (:mod:`saddlectl.protocols.coherence_function`).
:func:`coherence_figures` gives the figures a study reports for each:

* the curves on the output times with every channel, and xi at T with each channel alone (gas
  only, recoil only, none: the **decoherence split**, which says what limits it);
* the exact coherence function at T with the gas as collisions, with and without the recoil.

For a protocol, :meth:`~OpenLoopPrediction.light_on` is the same knots with the light on to T (what
the release gains), :func:`admissible` the constraints of the objective at T (purity floor,
escape bound), and :func:`release_search` / :func:`best_release` choose the light-off time of a
protocol held by feedback.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol as TypingProtocol

import numpy as np

from saddlectl.linear.gaussian import LinearGaussianModel, velocity_noise
from saddlectl.protocols.coherence import CoherencePropagation, protocol_coherence
from saddlectl.protocols.coherence_function import CoherenceFunction, protocol_exact_coherence
from saddlectl.protocols.feedback_release import feedback_then_open_coherence, feedback_then_open_exact
from saddlectl.protocols.gaussian import ExpansionObjective, transverse_escape_probability
from saddlectl.protocols.protocol import Protocol

__all__ = ["NOISES", "CoherenceFigures", "ExpansionPrediction", "FeedbackReleasePrediction",
           "OpenLoopPrediction", "admissible", "best_release", "channel_noise", "coherence_figures",
           "escape_probability", "light_on_figures", "release_search", "release_times"]

#: the decoherence channels of the split, each alone: (gas, recoil) switched on
NOISES = {"gas": (True, False), "recoil": (False, True), "none": (False, False)}


class ExpansionPrediction(TypingProtocol):
    """What :func:`coherence_figures` asks of a protocol or a baseline."""

    #: T [s] of the exact coherence function
    duration_s: float
    #: lab axis (0, 1, 2 for x, y, z) of the coherence function
    axis: int
    #: whether the Gaussian noise holds a recoil part (without, the gas-only exact function is the same)
    has_recoil: bool

    def curves(self, times_s, *, gas: bool = True, recoil: bool = True) -> CoherencePropagation:
        """Gaussian propagation (the gas quadratic) with the chosen channels on the output times [s]."""

    def exact(self, *, recoil: bool = True) -> CoherenceFunction:
        """The coherence function at T, the gas as collisions, with or without the recoil."""


def channel_noise(lgm: LinearGaussianModel, *, gas: bool, recoil: bool
                  ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(Q with the light on, Q once it is off) [m^2/s^3] of the chosen decoherence channels.

    Both channels give ``(None, None)``: the model's own noise (``lgm.noise``, ``lgm.gas_noise``).
    Once the light is off only the gas acts; the recoil is ``lgm.model.recoil_force_psd_two_sided``
    (zero without ``forces.photon_recoil``).
    """
    if gas and recoil:
        return None, None
    zero = np.zeros((6, 6))
    if gas:
        return lgm.gas_noise, lgm.gas_noise
    if recoil:
        model = lgm.model
        psd = model.recoil_force_psd_two_sided if model.setup.forces.photon_recoil else np.zeros(3)
        return velocity_noise(psd, lgm.mass_kg), zero
    return zero, zero


@dataclass(frozen=True)
class OpenLoopPrediction:
    """An open protocol's predictions (:func:`~saddlectl.protocols.coherence.protocol_coherence`).

    Attributes
    ----------
    lgm : LinearGaussianModel
    protocol : Protocol
        theta(t) and the light-off time.
    covariance0 : numpy.ndarray
        (6, 6) lab covariance at t = 0.
    duration_s : float
        T [s].
    axis : int
        Lab axis of the coherence function.
    """

    lgm: LinearGaussianModel
    protocol: Protocol
    covariance0: np.ndarray
    duration_s: float
    axis: int
    has_recoil = True

    def curves(self, times_s, *, gas: bool = True, recoil: bool = True) -> CoherencePropagation:
        """Gaussian propagation with the chosen channels (:func:`channel_noise`)."""
        on, off = channel_noise(self.lgm, gas=gas, recoil=recoil)
        return protocol_coherence(self.lgm, self.protocol, times_s, self.covariance0, noise=on, noise_off=off)

    def exact(self, *, recoil: bool = True) -> CoherenceFunction:
        """:func:`~saddlectl.protocols.coherence_function.protocol_exact_coherence` at T."""
        return protocol_exact_coherence(self.lgm, self.protocol, self.covariance0, axis=self.axis,
                                        duration_s=self.duration_s, gas=True, recoil=recoil)

    def light_on(self) -> OpenLoopPrediction:
        """The same knots with the light on to T (:meth:`Protocol.light_on`)."""
        return dataclasses.replace(self, protocol=self.protocol.light_on())


@dataclass(frozen=True)
class FeedbackReleasePrediction:
    """A protocol held by feedback for a window, then open (:mod:`saddlectl.protocols.feedback_release`).

    Attributes
    ----------
    lgm : LinearGaussianModel
    protocol : Protocol
        theta(t) and the light-off time (after the window, or None).
    closed_covariances : numpy.ndarray
        (n, 6, 6) closed-loop lab covariances at the samples k / ``sample_rate_hz``.
    feedback_end_s : float
        End of the feedback window [s].
    sample_rate_hz : float
        The closed loop's sample rate [Hz].
    duration_s : float
        T [s].
    axis : int
        Lab axis of the coherence function.
    """

    lgm: LinearGaussianModel
    protocol: Protocol
    closed_covariances: np.ndarray
    feedback_end_s: float
    sample_rate_hz: float
    duration_s: float
    axis: int
    has_recoil = True

    def curves(self, times_s, *, gas: bool = True, recoil: bool = True) -> CoherencePropagation:
        """The closed loop to the end of its window, then the open saddle, with the chosen channels."""
        on, off = channel_noise(self.lgm, gas=gas, recoil=recoil)
        return feedback_then_open_coherence(
            self.lgm, self.protocol, self.closed_covariances, feedback_end_s=self.feedback_end_s,
            sample_rate_hz=self.sample_rate_hz, times_s=times_s, noise_on=on, noise_off=off)

    def exact(self, *, recoil: bool = True) -> CoherenceFunction:
        """:func:`~saddlectl.protocols.feedback_release.feedback_then_open_exact` at T."""
        return feedback_then_open_exact(
            self.lgm, self.protocol, self.closed_covariances, feedback_end_s=self.feedback_end_s,
            sample_rate_hz=self.sample_rate_hz, duration_s=self.duration_s, axis=self.axis, gas=True,
            recoil=recoil)

    def light_on(self) -> FeedbackReleasePrediction:
        """The same knots with the light on to T (:meth:`Protocol.light_on`)."""
        return dataclasses.replace(self, protocol=self.protocol.light_on())


@dataclass(frozen=True)
class CoherenceFigures:
    """The figures of one protocol or baseline (see :func:`coherence_figures`).

    Attributes
    ----------
    curves : CoherencePropagation
        Gaussian propagation with every channel on the output times.
    coherence_length_only_m : dict of str to float
        xi [m] at T along the axis with each channel of :data:`NOISES` alone (Gaussian).
    exact : CoherenceFunction
        At T, the gas as collisions, with the recoil.
    exact_gas_only : CoherenceFunction
        The same without the recoil.
    axis : int
        Lab axis.
    """

    curves: CoherencePropagation
    coherence_length_only_m: dict[str, float]
    exact: CoherenceFunction
    exact_gas_only: CoherenceFunction
    axis: int

    @property
    def gaussian_coherence_length_m(self) -> float:
        """xi [m] at T of the Gaussian propagation with every channel."""
        return float(self.curves.coherence_length_m()[-1, self.axis])

    @property
    def decoherence_factor(self) -> float:
        """Exact xi at T / xi without noise (1: no decoherence) [1]."""
        return self.exact.coherence_length_m / self.coherence_length_only_m["none"]

    @property
    def gaussian_decoherence_factor(self) -> float:
        """Gaussian xi at T / xi without noise [1]."""
        return self.gaussian_coherence_length_m / self.coherence_length_only_m["none"]


def coherence_figures(prediction: ExpansionPrediction, times_s) -> CoherenceFigures:
    """The curves, the decoherence split and the exact coherence functions of a prediction.

    Parameters
    ----------
    prediction : ExpansionPrediction
        A protocol's or a baseline's predictions.
    times_s : array_like
        Output times [s] of the curves, from 0 to T.
    """
    end, k = np.array([0.0, prediction.duration_s]), prediction.axis
    only = {name: float(prediction.curves(end, gas=gas, recoil=recoil).coherence_length_m()[-1, k])
            for name, (gas, recoil) in NOISES.items()}
    exact = prediction.exact()
    return CoherenceFigures(prediction.curves(times_s), only, exact,
                            prediction.exact(recoil=False) if prediction.has_recoil else exact,
                            prediction.axis)


def escape_probability(curves: CoherencePropagation, radius_m: float) -> float:
    """P(|r_perp| > radius) [1] at the last time of the curves (the radius [m] of the linear region)."""
    c = curves.covariances[-1]
    return float(transverse_escape_probability(c[0, 0], c[0, 1], c[1, 1], radius_m))


def light_on_figures(prediction: OpenLoopPrediction | FeedbackReleasePrediction) -> tuple[float, float]:
    """(xi(T) / xi(0) [1], purity at T [1]) of the same knots with the light on to T (Gaussian,
    every channel): what the release gains."""
    curves = prediction.light_on().curves(np.array([0.0, prediction.duration_s]))
    xi = curves.coherence_length_m()[:, prediction.axis]
    return float(xi[-1] / xi[0]), float(curves.purity()[-1])


def admissible(curves: CoherencePropagation, objective: ExpansionObjective, radius_m: float) -> bool:
    """Purity at T at least the objective's floor and the escape probability at T within its bound.

    Parameters
    ----------
    curves : CoherencePropagation
        Ending at T.
    objective : ExpansionObjective
        Its ``purity_floor`` and ``escape_probability_max``.
    radius_m : float
        Radius [m] of the linear region (the escape).
    """
    return bool(curves.purity()[-1] >= objective.purity_floor
                and escape_probability(curves, radius_m) <= objective.escape_probability_max)


def release_times(feedback_end_s: float, duration_s: float, n_release: int, *, release: bool
                  ) -> list[float | None]:
    """The light-off times tried for a protocol held by feedback: None (light on to T), then, with
    ``release``, ``n_release - 1`` times [s] evenly spaced from the end of the window on, before T."""
    return [None] + (list(np.linspace(feedback_end_s, duration_s, n_release)[:-1]) if release else [])


def release_search(prediction: FeedbackReleasePrediction, light_off_s: Sequence[float | None], *,
                   objective: ExpansionObjective, radius_m: float) -> list[tuple[float, bool]]:
    """(xi at T [m] along the axis, admissible) of the prediction with each light-off time.

    Parameters
    ----------
    prediction : FeedbackReleasePrediction
        The protocol held by feedback (its own light-off time is replaced).
    light_off_s : sequence of float or None
        Light-off times [s] (None: light on to T), e.g. :func:`release_times`.
    objective, radius_m
        See :func:`admissible`.
    """
    out = []
    for off in light_off_s:
        protocol = dataclasses.replace(prediction.protocol, light_off_s=off)
        end = dataclasses.replace(prediction, protocol=protocol).curves([0.0, prediction.duration_s])
        out.append((float(end.coherence_length_m()[-1, prediction.axis]),
                    admissible(end, objective, radius_m)))
    return out


def best_release(searches: Sequence[Sequence[tuple[float, bool]]]) -> tuple[int, int, float]:
    """(search, light-off index, xi [m]) of the largest admissible xi over several searches.

    The first candidate is taken when none is admissible (xi then -inf); ties keep the first.
    """
    best, best_xi = None, -math.inf
    for i, search in enumerate(searches):
        for j, (xi, ok) in enumerate(search):
            if best is None or (ok and xi > best_xi):
                best, best_xi = (i, j), (xi if ok else -math.inf)
    return (*best, best_xi)
