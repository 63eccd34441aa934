"""The sweeps of the expansion kinds as typed tasks of the executor (``ctx.map``).

* :class:`SwitchingTask` / :func:`switching_task`: the switching optimisation of one level sequence
  (:func:`optimal_switchings` sends several through the executor);
* :class:`ReleaseSearchTask` / :func:`release_search_task`: the light-off times of one ramp of the
  MPC-held slow stop (:func:`mpc_release_method` searches every ramp and rebuilds the best).

Each payload carries the setup as JSON and the stopping problem's parameters as JSON, rebuilt once
per worker process, so that the serial, local-pool and Dask executors give the same numbers.
Not a study kind: the kinds import from here, never from each other.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass

from saddlectl.control.mpc import predict_closed_loop
from saddlectl.protocols.comparison import (
    FeedbackReleasePrediction,
    best_release,
    release_search,
    release_times,
)
from saddlectl.protocols.gaussian import ExpansionObjective, peak_separation_m
from saddlectl.protocols.optimal import OptimizationResult, optimal_switching
from saddlectl.studies.expansion_setup import (
    ExpansionParams,
    MpcParams,
    map_checked,
    mpc_problem_filling,
    setup_problem,
)
from saddlectl.studies.payloads import model_of, setup_json

__all__ = ["ReleaseSearchTask", "SwitchingTask", "mpc_release_method", "mpc_release_problem",
           "optimal_switchings", "release_search_task", "switching_task"]


@dataclass(frozen=True)
class SwitchingTask:
    """Task payload: one switching-time optimisation (:func:`switching_task`).

    Attributes
    ----------
    setup_json : str
        The setup (:func:`~saddlectl.studies.payloads.setup_json`).
    params_json : str
        The :class:`ExpansionParams` of the stopping problem (JSON).
    levels_omega_ratio : tuple of float
        The levels in units of Omega_c (the first is replaced by omega0 exactly).
    release, grid_points, starts, max_iter
        Options of :func:`~saddlectl.protocols.optimal.optimal_switching`.
    """

    setup_json: str
    params_json: str
    levels_omega_ratio: tuple[float, ...]
    release: bool
    grid_points: int
    starts: int
    max_iter: int


@functools.lru_cache(maxsize=4)
def _problem_of(setup_json_text: str, params_json: str):
    """:func:`setup_problem` of a task's setup and parameters (cached per process)."""
    return setup_problem(model_of(setup_json_text), ExpansionParams.model_validate_json(params_json))


def switching_task(task: SwitchingTask) -> dict:
    """:func:`~saddlectl.protocols.optimal.optimal_switching` of one level sequence (a task function).

    Returns
    -------
    dict
        :meth:`~saddlectl.protocols.optimal.OptimizationResult.as_record` and ``solve_time_s``, the
        optimiser's wall time [s].
    """
    lgm, setup, oc = _problem_of(task.setup_json, task.params_json)
    levels = [r * oc for r in task.levels_omega_ratio]
    levels[0] = setup.omega0_rad_s
    started = time.perf_counter()
    result = optimal_switching(lgm, setup, levels, release=task.release, grid_points=task.grid_points,
                               starts=task.starts, max_iter=task.max_iter)
    return {**result.as_record(), "solve_time_s": time.perf_counter() - started}


def optimal_switchings(model, params: ExpansionParams, ctx, sequences: dict[str, list[float]], *,
                       release: bool = False, grid_points: int, starts: int, max_iter: int
                       ) -> dict[str, tuple[OptimizationResult, float]]:
    """The switching optimisation of every level sequence (by name, in units of Omega_c) through
    ``ctx.map`` (tasks ``switching/<name>``): ``{name: (OptimizationResult, solve time [s])}``.

    Raises
    ------
    SolverError
        A task failed (its one-line error).
    """
    text = setup_json(model)
    base = ExpansionParams.model_validate(params.model_dump(include=set(ExpansionParams.model_fields)))
    tasks = {f"switching/{name}": SwitchingTask(text, base.model_dump_json(), tuple(ratios), release,
                                                grid_points, starts, max_iter)
             for name, ratios in sequences.items()}
    results = map_checked(ctx, switching_task, tasks, "switching optimisations")
    return {name: (OptimizationResult.from_record({k: v for k, v in results[f"switching/{name}"].items()
                                                   if k != "solve_time_s"}),
                   results[f"switching/{name}"]["solve_time_s"]) for name in sequences}


@dataclass(frozen=True)
class ReleaseSearchTask:
    """Task payload: the light-off times of one MPC-held slow stop (:func:`release_search_task`).

    Attributes
    ----------
    setup_json : str
        The setup (:func:`~saddlectl.studies.payloads.setup_json`).
    params_json : str
        Its :class:`MpcParams` (JSON), ``expansion_s`` the first guess of :func:`mpc_problem_filling`.
    duration_s : float
        T [s].
    n_release : int
        Light-off times tried (:func:`~saddlectl.protocols.comparison.release_times`).
    release : bool
        Whether the light may go off at all.
    axis : int
        Lab axis of the coherence length.
    """

    setup_json: str
    params_json: str
    duration_s: float
    n_release: int
    release: bool
    axis: int


def mpc_release_problem(model, params: MpcParams, duration_s: float, axis: int):
    """(:class:`~saddlectl.protocols.comparison.FeedbackReleasePrediction` of the MPC-held stop
    filling T, its MpcSettings): the closed loop predicted by
    :func:`~saddlectl.control.mpc.predict_closed_loop` to the end of the feedback window."""
    lgm, setup, _, with_fb, _, settings, total = mpc_problem_filling(model, params, duration_s)
    fs = settings.sample_rate_hz
    closed = predict_closed_loop(lgm, with_fb, settings, setup.covariance0, math.ceil(total * fs) + 1)
    return FeedbackReleasePrediction(lgm, with_fb, closed, with_fb.feedback_windows_s[0][1], fs,
                                     duration_s, axis), settings


def release_search_task(task: ReleaseSearchTask) -> dict:
    """xi at T [m] and admissibility of each light-off time of one ramp (a task function).

    Returns
    -------
    dict
        ``coherence_length_m`` and ``admissible``, one per
        :func:`~saddlectl.protocols.comparison.release_times` (objective and linear radius of the
        parameters).
    """
    model = model_of(task.setup_json)
    params = MpcParams.model_validate_json(task.params_json)
    prediction, _ = mpc_release_problem(model, params, task.duration_s, task.axis)
    offs = release_times(prediction.feedback_end_s, task.duration_s, task.n_release, release=task.release)
    found = release_search(prediction, offs, objective=ExpansionObjective(**params.objective.model_dump()),
                           radius_m=params.objective.linear_fraction * peak_separation_m(model))
    return {"coherence_length_m": [xi for xi, _ in found], "admissible": [ok for _, ok in found]}


def mpc_release_method(model, ctx, ramps: dict[float, MpcParams], *, duration_s: float, n_release: int,
                       release: bool, axis: int) -> tuple[FeedbackReleasePrediction, object, dict]:
    """The MPC-held slow stop with the largest admissible xi at T over its ramps and light-off times.

    Every ramp's light-off times are searched through ``ctx.map`` (tasks ``release_search/<i>``,
    :func:`release_search_task`); the best (:func:`~saddlectl.protocols.comparison.best_release`) is
    rebuilt here, its label naming the light-off time.

    Parameters
    ----------
    model : TrapModel
    ctx : StudyContext
    ramps : dict of float to MpcParams
        The ``expansion_mpc`` parameters of each ramp duration [s] (their expansion a first guess).
    duration_s : float
        T [s].
    n_release, release, axis
        See :class:`ReleaseSearchTask`.

    Returns
    -------
    (FeedbackReleasePrediction, MpcSettings, dict)
        The chosen protocol's prediction, the MPC settings, and ``admissible`` (1 if any candidate
        was), ``ramp_duration_s`` (the chosen ramp, snapped), ``searched_ramp_duration_s`` and
        ``searched_coherence_length_gain`` (the best admissible xi(T) / xi(0) of each ramp, -inf if
        none).
    """
    text = setup_json(model)
    found = map_checked(ctx, release_search_task, {f"release_search/{i}": ReleaseSearchTask(
        text, params.model_dump_json(), duration_s, n_release, release, axis)
        for i, params in enumerate(ramps.values())}, "MPC light-off search")
    searches = [list(zip(r["coherence_length_m"], r["admissible"], strict=True)) for r in found.values()]
    i, j, best_xi = best_release(searches)
    searched: dict[float, float] = {}
    for tau, search in zip(ramps, searches, strict=True):
        searched[tau] = max([searched.get(tau, -math.inf)] + [xi if ok else -math.inf for xi, ok in search])
    prediction, settings = mpc_release_problem(model, list(ramps.values())[i], duration_s, axis)
    off = release_times(prediction.feedback_end_s, duration_s, n_release, release=release)[j]
    best = dataclasses.replace(prediction.protocol, light_off_s=off)
    if off is not None:
        best = dataclasses.replace(best, label=f"{best.label}, light off at {off * 1e6:.4g} us")
    prediction = dataclasses.replace(prediction, protocol=best)
    xi0 = float(prediction.curves([0.0]).coherence_length_m()[0, axis])
    return prediction, settings, {"admissible": int(math.isfinite(best_xi)),
                                  "ramp_duration_s": float(best.times_s[1]),
                                  "searched_ramp_duration_s": list(searched),
                                  "searched_coherence_length_gain": [v / xi0 for v in searched.values()]}
