"""Recovery after a state expansion: the spin-up protocol, its linear prediction and the candidate search.

After an expansion that stops the rotation at T, the rotation is spun up at the slew limit to a
peak rate, brought to omega0 at the slew limit and held; when Omega has settled the feedback
starts (a schedule of LTI LQG designs, :func:`~saddlectl.control.lqg.closed_loop_transient`).

**Predicted recapture** is the product of P(max over [T, settle] of |r_perp| < R_cap), taken as
``1 - max_t P(|r_perp(t)| > R_cap)`` from the linear Gaussian model of the spin-up (exact when the
expanded state is rank one, an upper bound otherwise), and P(|r_perp| < f l_peak) at the end of
the cooling window from the closed-loop covariance. ``linear_region_bound`` is
``1 - max_t P(|r_perp| > f l_peak)`` over the spin-up, a lower bound of recapture.

**Re-cooled**: every normal-mode occupation within a tolerance of the initial one;
:func:`search_candidates` predicts every candidate (peak rate, recapture design, stage length) and
:func:`choose_candidate` takes, among those within a tolerance of the best predicted recapture,
the one with the shortest predicted cycle (settle + time to recool). :func:`recovery_search` sets up
a whole search (the recapture designs, the spin-up of every peak and of the naive jump back, every
candidate as a task payload) and :meth:`RecoverySearch.plans` turns the chosen candidate into the
optimised and the naive :class:`RecoveryPlan`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from saddlectl.control.lqg import LqgDesign, closed_loop_transient, design_lti_lqg
from saddlectl.frames import frame_transform
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.gaussian import transverse_escape_probability
from saddlectl.protocols.protocol import Protocol

__all__ = ["CandidateSpec", "CoolingPrediction", "RecoveryCandidate", "RecoveryPlan", "RecoverySearch",
           "SpinUp", "candidate_specs", "choose_candidate", "cooling_prediction", "describe_stages",
           "exceedance", "first_crossing", "predict_candidate", "predicted_recapture", "recovery_protocol",
           "recovery_search", "search_candidates", "spin_up"]


def recovery_protocol(expansion: Protocol, *, peak_rad_s: float, omega0_rad_s: float, cooling_s: float,
                      label: str) -> tuple[Protocol, float]:
    """(expansion + spin-up to the peak + down to omega0 + hold, time Omega settles at omega0 [s]).

    The spin-up starts at the expansion's end T, at the slew limit both ways.

    Parameters
    ----------
    expansion : Protocol
        The expansion, ending at T with Omega = 0.
    peak_rad_s, omega0_rad_s : float
        Peak of the spin-up and the rate it settles at [rad/s].
    cooling_s : float
        Hold at omega0 after settling [s].
    label : str
        Label of the protocol.
    """
    slew = expansion.slew_limit_rad_s2
    t_end = expansion.duration_s
    times, omegas = list(expansion.times_s), list(expansion.omega_rad_s)
    t_peak = t_end + peak_rad_s / slew
    settle = t_peak + (peak_rad_s - omega0_rad_s) / slew
    for t, w in ((t_peak, peak_rad_s), (settle, omega0_rad_s), (settle + cooling_s, omega0_rad_s)):
        if t > times[-1]:
            times.append(t)
            omegas.append(w)
    pr = Protocol(np.array(times), np.array(omegas), omega_max_rad_s=expansion.omega_max_rad_s,
                  slew_limit_rad_s2=slew, theta0_rad=expansion.theta0_rad, label=label).check()
    return pr, settle


def exceedance(covariances, radii_m) -> np.ndarray:
    """max over the times of P(|r_perp| > radius) [1] for each radius.

    Parameters
    ----------
    covariances : array_like
        (n, 6, 6) lab covariances [m^2, ...] of a zero-mean Gaussian state.
    radii_m : float or array_like
        Radii [m]; a radius <= 0 gives 1.
    """
    c = np.asarray(covariances, float)
    return np.array([float(np.max(transverse_escape_probability(c[:, 0, 0], c[:, 0, 1], c[:, 1, 1], r)))
                     if r > 0 else 1.0 for r in np.atleast_1d(radii_m)])


def predicted_recapture(lgm: LinearGaussianModel, protocol: Protocol, covariance0, *, start_s: float,
                        settle_s: float, radius_m: float, n: int) -> float:
    """1 - the largest predicted P(|r_perp| > radius) on [start, settle] (linear Gaussian model).

    With the linear radius this is the ``linear_region_bound``; with the capture radius the
    spin-up factor of the predicted recapture. ``n`` times [s] evenly spaced on [start, settle].
    """
    times = np.linspace(start_s, settle_s, n)
    _, covs = lgm.propagate(protocol, np.r_[0.0, times], covariance0)
    return float(1.0 - exceedance(covs[1:], radius_m)[0])


def first_crossing(times_s, occupations, allowed) -> float:
    """First time [s] all occupations (n, 3) are <= ``allowed`` (3,) (NaN if never)."""
    ok = np.nonzero(np.all(occupations <= allowed, axis=1))[0]
    return float(times_s[ok[0]]) if ok.size else math.nan


@dataclass(frozen=True)
class SpinUp:
    """The linear prediction of a spin-up (see :func:`spin_up`).

    Attributes
    ----------
    protocol : Protocol
        Expansion + spin-up + hold.
    settle_s : float
        Time Omega settles at omega0 [s].
    covariance_at_settle : numpy.ndarray
        (6, 6) rotating-frame covariance at settle.
    pass_probabilities : numpy.ndarray
        1 - max_t P(|r_perp| > radius) on [T, settle], one per radius asked for.
    covariances : numpy.ndarray
        (n, 6, 6) lab covariances on [T, settle].
    """

    protocol: Protocol
    settle_s: float
    covariance_at_settle: np.ndarray
    pass_probabilities: np.ndarray
    covariances: np.ndarray


def spin_up(lgm: LinearGaussianModel, expansion: Protocol, covariance0, *, start_s: float,
            peak_rad_s: float, omega0_rad_s: float, cooling_s: float, label: str,
            radii_m: Sequence[float], n_predicted: int) -> SpinUp:
    """The recovery protocol of a peak rate and its spin-up predicted on ``n_predicted`` times.

    Parameters
    ----------
    lgm : LinearGaussianModel
    expansion : Protocol
        The expansion (its T starts the spin-up).
    covariance0 : array_like
        (6, 6) lab covariance at t = 0.
    start_s : float
        Start [s] of the predicted spin-up (T of the expansion).
    peak_rad_s, omega0_rad_s, cooling_s, label
        See :func:`recovery_protocol`.
    radii_m : sequence of float
        Radii [m] of the pass probabilities.
    n_predicted : int
        Times of the prediction on [T, settle].
    """
    pr, settle = recovery_protocol(expansion, peak_rad_s=peak_rad_s, omega0_rad_s=omega0_rad_s,
                                   cooling_s=cooling_s, label=label)
    times = np.linspace(start_s, settle, n_predicted)
    _, covs = lgm.propagate(pr, np.r_[0.0, times], covariance0)
    t_inv = np.linalg.inv(frame_transform(float(pr.theta(settle)), omega0_rad_s))
    return SpinUp(pr, settle, t_inv @ covs[-1] @ t_inv.T, 1.0 - exceedance(covs[1:], radii_m), covs[1:])


@dataclass(frozen=True)
class CoolingPrediction:
    """The closed-loop prediction of the cooling after settle (see :func:`cooling_prediction`).

    Attributes
    ----------
    occupations : numpy.ndarray
        (n, 3) normal-mode occupations at the prediction times.
    time_to_recool_s : float
        First time [s] every occupation is within the allowed ones (NaN if never).
    inside_at_end : float
        P(|r_perp| < radius) at the end [1].
    """

    occupations: np.ndarray
    time_to_recool_s: float
    inside_at_end: float


def cooling_prediction(stages, covariance_at_settle, modes, allowed, times_s, radius_m: float
                       ) -> CoolingPrediction:
    """The closed-loop covariance of a schedule of LQG designs from the state at settle.

    Parameters
    ----------
    stages : list of (float, LqgDesign)
        ``(start [s], design)`` from settle on (:func:`~saddlectl.control.lqg.closed_loop_transient`).
    covariance_at_settle : array_like
        (6, 6) rotating-frame covariance at settle.
    modes : NormalModes
        Normal modes at omega0 (their occupations).
    allowed : array_like
        (3,) occupations that count as re-cooled.
    times_s : array_like
        Times [s] after settle.
    radius_m : float
        Radius [m] of the linear region.
    """
    cov = closed_loop_transient(stages, covariance_at_settle, times_s)
    occ = modes.occupations(cov[:, :6, :6])
    end = cov[-1]
    inside = 1.0 - float(transverse_escape_probability(end[0, 0], end[0, 1], end[1, 1], radius_m))
    return CoolingPrediction(occ, first_crossing(times_s, occ, allowed), inside)


@dataclass(frozen=True)
class RecoveryCandidate:
    """One predicted recovery (peak rate, recapture design, stage length) of :func:`search_candidates`.

    Attributes
    ----------
    peak_omega_ratio : float
        Peak Omega / Omega_c of the spin-up.
    input_weight, filter_noise_factor : float
        The recapture design's options (:func:`~saddlectl.control.lqg.design_lti_lqg`).
    switch_after_s : float
        Duration [s] of the recapture design before the nominal one (the cooling window: none).
    settle_time_s : float
        Time Omega settles [s].
    predicted_recapture, linear_region_bound : float
        Predicted recapture and its lower bound [1].
    predicted_time_to_recool_s, predicted_cycle_time_s : float
        Predicted time to recool after settle and settle + that [s] (NaN if never).
    """

    peak_omega_ratio: float
    input_weight: float
    filter_noise_factor: float
    switch_after_s: float
    settle_time_s: float
    predicted_recapture: float
    linear_region_bound: float
    predicted_time_to_recool_s: float
    predicted_cycle_time_s: float

    def as_dict(self) -> dict[str, float]:
        """The fields by name."""
        return asdict(self)


def stages_of(design, nominal, switch_after_s: float, cooling_s: float) -> list:
    """``[(0, design)]`` then ``(switch_after_s, nominal)`` if that comes within the cooling window."""
    return [(0.0, design)] + ([(switch_after_s, nominal)] if switch_after_s < cooling_s else [])


@dataclass(frozen=True)
class CandidateSpec:
    """One candidate recovery to predict (:func:`predict_candidate`): a typed task payload.

    Attributes
    ----------
    peak_omega_ratio : float
        Peak Omega / Omega_c of the spin-up.
    input_weight, filter_noise_factor : float
        The recapture design's options (its key in the designs of :func:`candidate_specs`).
    switch_after_s : float
        Duration [s] of the recapture design before the nominal one.
    settle_s : float
        Time Omega settles at omega0 [s].
    covariance_at_settle : numpy.ndarray
        (6, 6) rotating-frame covariance at settle.
    pass_probabilities : tuple of float
        The spin-up's pass probabilities at (linear radius, capture radius) [1].
    stages : tuple of (float, LqgDesign)
        The schedule from settle on (:func:`stages_of`).
    modes, allowed, times_s, radius_m
        See :func:`cooling_prediction`.
    """

    peak_omega_ratio: float
    input_weight: float
    filter_noise_factor: float
    switch_after_s: float
    settle_s: float
    covariance_at_settle: np.ndarray
    pass_probabilities: tuple[float, float]
    stages: tuple
    modes: object
    allowed: np.ndarray
    times_s: np.ndarray
    radius_m: float


def predict_candidate(spec: CandidateSpec) -> RecoveryCandidate:
    """The predicted recapture and cycle of one candidate (its closed-loop cooling after settle)."""
    bound, spin_pass = spec.pass_probabilities
    cool = cooling_prediction(list(spec.stages), spec.covariance_at_settle, spec.modes, spec.allowed,
                              spec.times_s, spec.radius_m)
    return RecoveryCandidate(spec.peak_omega_ratio, spec.input_weight, spec.filter_noise_factor,
                             spec.switch_after_s, spec.settle_s, spin_pass * cool.inside_at_end, bound,
                             cool.time_to_recool_s, spec.settle_s + cool.time_to_recool_s)


def candidate_specs(spins: dict[float, SpinUp], designs: dict, nominal, *, nominal_key: tuple,
                    switch_after_s: Sequence[float], cooling_s: float, modes, allowed, times_s,
                    radius_m: float) -> list[CandidateSpec]:
    """Every candidate recovery, in the order peak, design, stage length.

    Parameters
    ----------
    spins : dict of float to SpinUp
        The spin-up of each peak Omega / Omega_c, with pass probabilities at (linear radius,
        capture radius).
    designs : dict of (float, float) to LqgDesign
        Recapture designs by (input weight, filter noise factor).
    nominal : LqgDesign
        The initial state's design (after the recapture stage).
    nominal_key : (float, float)
        The key of ``designs`` that is the nominal design (it gets no second stage).
    switch_after_s : sequence of float
        Candidate durations [s] of the recapture stage.
    cooling_s : float
        Cooling window [s].
    modes, allowed, times_s, radius_m
        See :func:`cooling_prediction`.
    """
    allowed, times = np.asarray(allowed, float), np.asarray(times_s, float)
    return [CandidateSpec(ratio, key[0], key[1], switch, spin.settle_s, spin.covariance_at_settle,
                          tuple(float(p) for p in spin.pass_probabilities),
                          tuple(stages_of(design, nominal, switch, cooling_s)), modes, allowed, times,
                          float(radius_m))
            for ratio, spin in spins.items() for key, design in designs.items()
            for switch in ([cooling_s] if key == nominal_key else switch_after_s)]


def search_candidates(spins: dict[float, SpinUp], designs: dict, nominal, **options
                      ) -> list[RecoveryCandidate]:
    """Predict every candidate recovery (:func:`candidate_specs`, then :func:`predict_candidate`).

    Parameters
    ----------
    spins, designs, nominal
        See :func:`candidate_specs`.
    **options
        The keyword-only options of :func:`candidate_specs` (``nominal_key``, ``switch_after_s``,
        ``cooling_s``, ``modes``, ``allowed``, ``times_s``, ``radius_m``).

    Returns
    -------
    list of RecoveryCandidate
        In the order peak, design, stage length.
    """
    return [predict_candidate(spec) for spec in candidate_specs(spins, designs, nominal, **options)]


def choose_candidate(candidates: Sequence[RecoveryCandidate], tolerance: float) -> RecoveryCandidate:
    """Among the candidates within ``tolerance`` of the best predicted recapture, the shortest cycle.

    A candidate that never re-cools (NaN cycle) comes last; ties keep the first.
    """
    best = max(c.predicted_recapture for c in candidates)
    eligible = [c for c in candidates if c.predicted_recapture >= best - tolerance]
    return min(eligible, key=lambda c: c.predicted_cycle_time_s if math.isfinite(
        c.predicted_cycle_time_s) else math.inf)


@dataclass(frozen=True)
class RecoveryPlan:
    """A recovery to run: the spin-up of its protocol and its feedback schedule.

    Attributes
    ----------
    spin : SpinUp
        The protocol (expansion + spin-up + hold) and its linear prediction.
    stages : tuple of (float, LqgDesign)
        ``(start [s] after settle, design)`` of the feedback (:func:`stages_of`).
    """

    spin: SpinUp
    stages: tuple


@dataclass(frozen=True)
class RecoverySearch:
    """The candidates of a recovery search, and what turns the chosen one into a plan
    (:func:`recovery_search`).

    Attributes
    ----------
    spins : dict of float to SpinUp
        The spin-up of each peak Omega / Omega_c, pass probabilities at (linear, capture radius).
    naive : SpinUp
        The jump back to omega0 (peak omega0 / Omega_c).
    designs : dict of (float, float) to LqgDesign
        The recapture designs by (input weight, filter noise factor).
    nominal : LqgDesign
        The initial state's design.
    specs : tuple of CandidateSpec
        Every candidate (:func:`candidate_specs`), a task payload of :func:`predict_candidate`.
    cooling_s : float
        Cooling window after settle [s].
    """

    spins: dict[float, SpinUp]
    naive: SpinUp
    designs: dict[tuple[float, float], LqgDesign]
    nominal: LqgDesign
    specs: tuple[CandidateSpec, ...]
    cooling_s: float

    def plans(self, chosen: RecoveryCandidate) -> dict[str, RecoveryPlan]:
        """``optimised``: the spin-up and stages of ``chosen``; ``naive``: the jump back to omega0
        with the nominal design from settle on."""
        recapture = self.designs[(chosen.input_weight, chosen.filter_noise_factor)]
        stages = stages_of(recapture, self.nominal, chosen.switch_after_s, self.cooling_s)
        return {"optimised": RecoveryPlan(self.spins[chosen.peak_omega_ratio], tuple(stages)),
                "naive": RecoveryPlan(self.naive, ((0.0, self.nominal),))}


def recovery_search(lgm: LinearGaussianModel, expansion: Protocol, covariance0, *, start_s: float,
                    omega_c_rad_s: float, omega0_rad_s: float, naive_omega_ratio: float,
                    peak_omega_ratios: Sequence[float], nominal_input_weight: float,
                    input_weights: Sequence[float], filter_noise_factors: Sequence[float],
                    switch_after_s: Sequence[float], cooling_s: float, radius_m: float,
                    capture_radius_m: float, n_predicted: int, modes, allowed, times_s
                    ) -> RecoverySearch:
    """Set up the search of a recovery after ``expansion``: designs, spin-ups and candidates.

    The recapture designs are :func:`~saddlectl.control.lqg.design_lti_lqg` at omega0 for every
    input weight x filter noise factor, the nominal one that of ``nominal_input_weight`` (filter
    noise x1); each peak's spin-up (:func:`spin_up`, labelled ``peak <r> Omega_c``) and the naive
    one (``naive: back to omega0``) are predicted with pass probabilities at (``radius_m``,
    ``capture_radius_m``).

    Parameters
    ----------
    lgm : LinearGaussianModel
    expansion : Protocol
        The expansion (ends with Omega = 0 at ``start_s``).
    covariance0 : array_like
        (6, 6) lab covariance at t = 0.
    start_s : float
        End T of the expansion [s].
    omega_c_rad_s, omega0_rad_s : float
        Omega_c and the rate the recovery settles at [rad/s].
    naive_omega_ratio : float
        Peak / Omega_c of the naive recovery (omega0 / Omega_c: no overshoot).
    peak_omega_ratios : sequence of float
        Peaks / Omega_c of the candidates.
    nominal_input_weight : float
        Input weight of the initial state's design.
    input_weights, filter_noise_factors : sequence of float
        Options of the recapture designs.
    switch_after_s : sequence of float
        Candidate durations [s] of the recapture stage.
    cooling_s : float
        Cooling window after settle [s].
    radius_m, capture_radius_m : float
        Radius of the linear region and capture radius [m].
    n_predicted : int
        Times of each predicted spin-up.
    modes, allowed, times_s
        See :func:`cooling_prediction`.

    Returns
    -------
    RecoverySearch
    """
    model = lgm.model
    nominal = design_lti_lqg(model, omega0_rad_s, input_weight=nominal_input_weight)
    designs = {(iw, f): design_lti_lqg(model, omega0_rad_s, input_weight=iw, filter_noise_factor=f)
               for iw in input_weights for f in filter_noise_factors}

    def predict(ratio: float, label: str) -> SpinUp:
        return spin_up(lgm, expansion, covariance0, start_s=start_s, peak_rad_s=ratio * omega_c_rad_s,
                       omega0_rad_s=omega0_rad_s, cooling_s=cooling_s, label=label,
                       radii_m=[radius_m, capture_radius_m], n_predicted=n_predicted)

    spins = {ratio: predict(ratio, f"peak {ratio:g} Omega_c") for ratio in peak_omega_ratios}
    specs = candidate_specs(spins, designs, nominal, nominal_key=(nominal_input_weight, 1.0),
                            switch_after_s=switch_after_s, cooling_s=cooling_s, modes=modes,
                            allowed=allowed, times_s=times_s, radius_m=radius_m)
    return RecoverySearch(spins, predict(naive_omega_ratio, "naive: back to omega0"), designs, nominal,
                          tuple(specs), cooling_s)


def describe_stages(stages, energy_scale_J: float) -> str:
    """'from 0 us: input weight 0.1, filter noise x1; ...' (input weight = R m Omega^2 [J])."""
    return "; ".join(f"from {s * 1e6:g} us: input weight {d.R[0, 0] * energy_scale_J:.3g}, filter noise "
                     f"x{d.filter_noise_factor:g}" for s, d in stages)
