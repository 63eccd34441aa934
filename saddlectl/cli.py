"""Command line: ``saddlectl init | info | validate | run | fit | export-gains | export-mpc``.

User mistakes print one line on stderr (no traceback) and exit with code 2; numerical failures exit
with code 1. ``-q`` / ``-v`` (before or after the subcommand) set the verbosity: ``-q`` prints only
errors and the output asked for (``info``, ``--json``), ``-v`` adds the library's log lines on stderr
(``-vv``: debug lines too).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import re
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saddlectl.errors import ConfigError, ConfigWarning, SolverError, show_value

EXIT_BAD_INPUT = 2
EXIT_SOLVER = 1


class _Parser(argparse.ArgumentParser):
    """An argument parser whose misuse errors are one line, ``saddlectl: error: ...`` (exit 2);
    ``--help`` still prints the usage."""

    def error(self, message: str):
        message = _LONG_QUOTE.sub(lambda found: show_value(found.group(1)), message)
        self.exit(EXIT_BAD_INPUT, f"saddlectl: error: {message} (see: {self.prog} --help)\n")


#: a quoted argument longer than a message shows (argparse quotes what it rejects whole)
_LONG_QUOTE = re.compile(r"'([^']{80,})'")


def _add_set(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a setup or study value, e.g. particle.radius='100 nm' "
                             "or params.n_omega=11 (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``saddlectl``: ``--version`` and the subcommands of the module docstring."""
    parser = _Parser(prog="saddlectl", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    init = sub.add_parser(
        "init", help="write a project folder with the shipped setups and studies",
        description="Write DIR/models/ (every shipped setup and my_setup.yaml, a commented template of "
                    "every setup key with its unit and default) and DIR/studies/ (every shipped study, "
                    "its model: pointing into DIR/models/, and my_study.yaml on my_setup.yaml). DIR "
                    "must be new or empty (exit 2 otherwise, nothing written).")
    init.add_argument("folder", metavar="DIR", help="project folder to create (new or empty)")

    info = sub.add_parser(
        "info", help="derived quantities of a setup",
        description="Print the derived quantities of a setup in groups, each as it is computed: "
                    "whether it has a saddle ('yes' or 'no: <why>'), its frequencies in rad/s and "
                    "Hz, the anti-trapping axis, Omega_c. If a quantity fails, what came before it "
                    "is printed and the failure follows on its own line (exit 1).")
    info.add_argument("model", help="setup YAML file (models/*.yaml)")
    info.add_argument("--json", action="store_true",
                      help="print one JSON object (SI units; with 'failed' if a quantity failed)")
    info.add_argument("--omega-ratio", type=float, default=None, metavar="R",
                      help="also report, at Omega = R Omega_c (closed form), the gas and photon-recoil "
                           "heating per normal mode and, for a setup with a noise: section, the heating "
                           "each technical-noise source causes")
    _add_set(info)

    validate = sub.add_parser("validate", help="check a study file and its setup")
    validate.add_argument("study", help="study YAML file (studies/*.yaml)")
    validate.add_argument("--smoke", action="store_true", help="validate the smoke parameters")
    _add_set(validate)

    run = sub.add_parser(
        "run", help="run a study and write its results folder",
        description="Validate the study as validate does (exit 2, nothing computed), compute it and "
                    "write <out>/<name>/ (results.nc, summary.json, figures). If batched tasks "
                    "failed, what succeeded is written with a status per task (task_status) and the "
                    "run ends with 'N of M tasks failed (first: ...)' on stderr (exit 1).")
    run.add_argument("study", help="study YAML file (studies/*.yaml)")
    run.add_argument("--out", default="results", help="results directory (default: results)")
    run.add_argument("--smoke", action="store_true", help="shrink the study to seconds")
    run.add_argument("--no-progress", action="store_true", help="hide progress bars")
    run.add_argument("--json", action="store_true",
                     help="print the summary (summary.json) as one JSON object on stdout, nothing else "
                          "(progress bars and log lines go to stderr)")
    run.add_argument("--resume", action="store_true",
                     help="keep the tasks an interrupted run of the same study finished "
                          "(<out>/<name>/checkpoint.jsonl) and compute only the rest (a record that "
                          "fails its checksum, edited or damaged, is recomputed, with one warning)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace the results of an earlier, finished run in <out>/<name>/, or the "
                          "checkpoint of an interrupted one (without it, and without --resume, such "
                          "a folder is refused; the earlier results are replaced only once the new "
                          "ones are written, the checkpoint once this run records its first task)")
    run.add_argument("--scheduler", metavar="ADDRESS", default=None,
                     help="run batched tasks on a Dask distributed scheduler, e.g. tcp://host:8786")
    run.add_argument("--workers", type=int, default=None, metavar="N",
                     help="local process-pool size for batched tasks (1: in-process)")
    _add_set(run)

    export = sub.add_parser(
        "export-gains", help="check the controller of an lqg results folder and write it",
        description="Check the stored controller (K against the stored Riccati solution, the closed loop "
                    "and, with --fixed-point, the quantised closed loop) and write it. Nothing is written "
                    "if a check fails: exit 2 for bad input (bad --format/--fixed-point, no or an altered "
                    "design, no model to check it with), exit 1 for an unstable closed loop. Gain files "
                    "an earlier export left in the output folder are not replaced unless --overwrite "
                    "or --force (exit 2, nothing written).")
    export.add_argument("results", help="results folder of an lqg study (holds results.nc)")
    export.add_argument("--format", required=True, choices=("json", "npz", "mat", "c-header", "c"),
                        help="output format; c: the bit-true firmware controller (needs --fixed-point "
                             "and --out: saddlectl_lqg.c/.h, test_vectors.csv, rom/, manifest.json, "
                             "Makefile with check)")
    export.add_argument("--delay-samples", type=int, default=None, metavar="N",
                        help="--format c: loop latency [samples] to design for (default: the study's "
                             "params.delay_samples)")
    export.add_argument("--fixed-point", metavar="Qm.n", default=None,
                        help="also quantise the gains to signed fixed point Qm.n (m integer, n fractional "
                             "bits), e.g. Q3.28; Qn means Q0.n")
    export.add_argument("--out", metavar="DIR", default=None,
                        help="folder to write the gain files to (created; default: the results folder)")
    export.add_argument("--overwrite", action="store_true",
                        help="replace the gain files of an earlier export in the output folder (every "
                             "check still applies)")
    export.add_argument("--force", action="store_true",
                        help="write even if a check fails (one warning line on stderr), replacing "
                             "earlier gain files as --overwrite does")
    export.add_argument("--calibration", metavar="FIT_JSON", default=None,
                        help="also write gains_hardware.json: the gains for the detector volts of this "
                             "fit.json of saddlectl fit (and with the options below for ADC and DAC "
                             "counts), each conversion stated in its manifest")
    export.add_argument("--adc-bits", type=float, default=None, metavar="N",
                        help="ADC word length [bits] (with --calibration and --adc-range-v)")
    export.add_argument("--adc-range-v", type=float, default=None, metavar="V",
                        help="ADC full-scale range [V]")
    export.add_argument("--dac-bits", type=float, default=None, metavar="N",
                        help="DAC word length [bits] (with --dac-range-v and --actuator-n-per-v)")
    export.add_argument("--dac-range-v", type=float, default=None, metavar="V",
                        help="DAC full-scale range [V]")
    export.add_argument("--actuator-n-per-v", type=float, default=None, metavar="N_PER_V",
                        help="force per actuator volt [N/V]: the inputs in volts")
    _add_fit(sub)
    mpc = sub.add_parser(
        "export-mpc", help="write the C solver of an expansion_mpc study's MPC",
        description="Rebuild the MPC of an expansion_mpc results folder and write it as a "
                    "self-contained C solver (saddlectl_mpc.c/.h, a main that reads 'k x y z vx vy vz' "
                    "and prints the force, a Makefile, manifest.json).")
    mpc.add_argument("results", help="results folder of an expansion_mpc study (holds results.nc)")
    mpc.add_argument("--out", required=True, help="folder to write the C files to (created)")
    mpc.add_argument("--force", action="store_true",
                     help="replace the files of an earlier export in --out (without it such a folder "
                          "is refused before the MPC is rebuilt: exit 2, nothing written)")
    mpc.add_argument("--daqp", metavar="DIR", default=None,
                     help="DAQP's C sources (csrc of its sdist or GitHub): also time the constrained "
                          "path by DAQP (manifest) and build it with make mpc_daqp DAQP=DIR")
    _add_verbosity(parser, top=True)
    for command in sub.choices.values():
        _add_verbosity(command, top=False)
    return parser


def _add_fit(sub) -> None:
    fit = sub.add_parser(
        "fit", help="calibrate a setup from measured detector records",
        description="Fit the setup's free values, the detector gains [V/m] and the white imprecision "
                    "floors [V^2/Hz] to the averaged periodograms of measured records (maximum "
                    "likelihood, standard errors, degenerate combinations, per-band goodness of fit) "
                    "and write DIR/fit.json, DIR/calibrated.yaml and DIR/fit.png. Bad input: exit 2, "
                    "nothing computed; a fit that does not converge, hits a bound or fits badly is "
                    "written with its status and exits 1.")
    fit.add_argument("model", metavar="SETUP", help="setup YAML file (the start values)")
    fit.add_argument("--data", action="append", required=True, metavar="FILE",
                     help="detector record (.npz, .csv with a header row, .h5/.hdf5, .mat) with t [s] "
                          "or sample_rate_hz and channels x, y, z [V]; repeat to fit several jointly")
    fit.add_argument("--omega-hz", type=float, required=True, metavar="F",
                     help="rotation rate Omega / 2 pi of the drive [Hz]")
    fit.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    fit.add_argument("--free", default=None, metavar="KEY[,KEY...]",
                     help="numeric setup keys to fit (default laser.power,gas.pressure); gains and "
                          "floors are always fitted")
    fit.add_argument("--bootstrap", type=int, default=0, metavar="N",
                     help="also N parametric bootstrap refits (their spread in fit.json)")
    fit.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    fit.add_argument("--cross-talk", action="store_true",
                     help="fit a full 3x3 gain matrix G [V/m] (V = G r) instead of one gain per "
                          "channel (fit.json: detector_gain_V_per_m as a matrix)")
    _add_set(fit)


def _fit(args: argparse.Namespace, overrides: dict) -> int:
    from saddlectl.calibration.fit import fit_records
    from saddlectl.calibration.parameters import DEFAULT_FREE_KEYS
    from saddlectl.io.calibration_files import FIT_FIGURE, calibration_files
    from saddlectl.io.detector_data import read_detector_record
    from saddlectl.io.output_folder import writable_folder, write_files
    from saddlectl.model import load_model

    free = DEFAULT_FREE_KEYS if args.free is None else tuple(k.strip() for k in args.free.split(","))
    if any(not k for k in free):
        raise ConfigError(f"--free: got {show_value(args.free)}, expected KEY[,KEY...] without empty keys")
    if args.bootstrap < 0:
        raise ConfigError(f"--bootstrap: got {args.bootstrap}, expected a count >= 0")
    if not (math.isfinite(args.omega_hz) and args.omega_hz > 0):
        raise ConfigError(f"--omega-hz: got {show_value(args.omega_hz)}, expected a rate > 0 Hz")
    records = [read_detector_record(path) for path in args.data]
    model = load_model(args.model, overrides)
    folder = writable_folder(args.out, option="--out")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)  # the status says it, once, below
        result = fit_records(model, records, omega_rad_s=2 * math.pi * args.omega_hz, free=free,
                             n_bootstrap=args.bootstrap, seed=args.seed, cross_talk=args.cross_talk)
    from saddlectl.studies.kinds.calibration import fit_dataset, plot

    figure = plot(fit_dataset(result))["fit"]
    paths = write_files(folder, calibration_files(result), option="--out")
    figure.savefig(folder / FIT_FIGURE)
    paths.append(folder / FIT_FIGURE)
    _say(args, *(f"wrote {path}" for path in paths))
    for key, est in result.parameters.items():
        _say(args, f"  {key} = {est.value:.6g} +- {est.stderr:.2g}")
    for group in result.degenerate:
        print(f"saddlectl: warning: degenerate: {group['separate_by']}", file=sys.stderr)
    if not result.converged:
        print(f"saddlectl: fit: {result.status}", file=sys.stderr)
        return EXIT_SOLVER
    return 0


def _add_verbosity(parser: argparse.ArgumentParser, *, top: bool) -> None:
    """``-q`` / ``-v`` on ``parser``; a subcommand's copy sets them only when given (not its default)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true",
                       default=False if top else argparse.SUPPRESS,
                       help="print only errors and the output asked for (info, --json): no progress "
                            "bars, warnings or 'results written' lines")
    group.add_argument("-v", "--verbose", action="count", default=0 if top else argparse.SUPPRESS,
                       help="also print what the library does on stderr (log lines; -vv: debug "
                            "lines too)")


def _terminate(signum, frame):
    raise KeyboardInterrupt  # SIGTERM ends a run like Ctrl-C: workers stop, results stay on disk


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"saddlectl: warning: {message}", file=file or sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``) and return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a misuse, already reported on one line (2)
        return int(exc.code or 0)
    with warnings.catch_warnings():
        _user_warnings(quiet=args.quiet)
        return _main(parser, args)


def _user_warnings(*, quiet: bool) -> None:
    """Show saddlectl's own warnings on one line (none with ``-q``); third-party deprecation chatter
    stays hidden.

    ``python -W ...`` or ``PYTHONWARNINGS`` (``sys.warnoptions``) keep their say.
    """
    warnings.showwarning = _one_line_warning
    if not sys.warnoptions:
        warnings.simplefilter("ignore")
        if not quiet:
            warnings.filterwarnings("default", module=r"saddlectl(\.|$)")
            warnings.filterwarnings("default", category=ConfigWarning)


class _LogFormatter(logging.Formatter):
    """``saddlectl: message`` (``saddlectl: warning: message`` from WARNING up), one line."""

    def format(self, record: logging.LogRecord) -> str:
        level = "" if record.levelno < logging.WARNING else f"{record.levelname.lower()}: "
        return f"saddlectl: {level}{record.getMessage()}"


def _log_level(args: argparse.Namespace) -> int:
    if args.quiet and args.verbose:
        raise ConfigError("-q/--quiet and -v/--verbose: got both, expected one of them")
    if args.quiet:
        return logging.ERROR
    return {0: logging.WARNING, 1: logging.INFO}.get(args.verbose, logging.DEBUG)


@contextlib.contextmanager
def _logging_to_stderr(level: int) -> Iterator[None]:
    """The library's log records of ``level`` and up on stderr while the command runs."""
    logger = logging.getLogger("saddlectl")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_LogFormatter())
    saved = logger.level, logger.propagate
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(saved[0])
        logger.propagate = saved[1]


def _say(args: argparse.Namespace, *lines: str) -> None:
    """Print ``lines`` on stdout unless ``-q``."""
    if not args.quiet:
        for line in lines:
            print(line)


def _main(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    else:  # pragma: no cover - signal handlers can only be set in the main thread
        previous = None
    try:
        with _logging_to_stderr(_log_level(args)):
            return _dispatch(parser, args)
    except ConfigError as exc:
        print(f"saddlectl: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SolverError as exc:
        print(f"saddlectl: numerical failure: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except KeyboardInterrupt:
        print("saddlectl: interrupted; results written so far stay on disk", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (``saddlectl info ... | head``): not an error of ours
        _silence_stdout()
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _silence_stdout() -> None:
    """Point stdout at the null device so that the interpreter's final flush of a closed pipe is quiet."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _dispatch(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from saddlectl.config.loading import parse_set_arguments

    if args.version:
        from saddlectl.io.run_record import package_version

        print(package_version())
        return 0
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    if args.command == "init":
        return _init(args)
    if args.command == "export-gains":
        return _export_gains(args)
    if args.command == "export-mpc":
        from saddlectl.studies.export_mpc import export_mpc

        _say(args, *(f"wrote {path}" for path in export_mpc(args.results, args.out, force=args.force,
                                                            daqp_dir=args.daqp)))
        return 0
    overrides = parse_set_arguments(args.overrides)
    if args.command == "info":
        return _info(args, overrides)
    if args.command == "fit":
        return _fit(args, overrides)
    from saddlectl.studies import runner

    prepared = runner.prepare(args.study, overrides, smoke=getattr(args, "smoke", False))
    if args.command == "validate":
        _say(args, f"{args.study}: ok (kind {prepared.kind.name}, setup {prepared.setup.name}"
                   f"{', smoke' if prepared.smoke else ''})")
        return 0
    folder = runner.run(prepared, args.out, show_progress=not (args.no_progress or args.quiet),
                        resume=args.resume, overwrite=args.overwrite, scheduler=args.scheduler,
                        workers=args.workers)
    summary = json.loads((folder / "summary.json").read_text())
    if args.json:
        from saddlectl.io.jsonable import to_json

        print(to_json(summary, indent=2))
    else:
        _say(args, f"results written to {folder}/",
             *(f"  {key}: {value}" for key, value in summary.items()
               if isinstance(value, int | float | str | bool) or value is None))
    failed = runner.failed_tasks_line(summary)  # the results stay on disk; the run failed
    if failed is not None:
        print(f"saddlectl: {failed}", file=sys.stderr)
        return EXIT_SOLVER
    return 0


@dataclass(frozen=True, eq=False)
class GainExport:
    """Result of :func:`export_checked_gains`.

    Attributes
    ----------
    paths : tuple of Path
        Files written (the gains file, then the fixed-point report if any).
    check : saddlectl.control.design_check.DesignCheck
        What was checked before writing.
    fixed_point : saddlectl.io.fixed_point.FixedPointGains or None
        The quantised controller, with the closed-loop checks in its report.
    warnings : tuple of str
        One-line warnings (a forced export, damping removed by quantisation).
    """

    paths: tuple
    check: Any
    fixed_point: Any
    warnings: tuple


def export_checked_gains(results_dir: str | Path, fmt: str, *, fixed_point: str | None = None,
                         force: bool = False, out: str | Path | None = None,
                         overwrite: bool = False, calibration: str | Path | None = None,
                         hardware: dict | None = None) -> GainExport:
    """Check the design stored in ``results_dir/results.nc`` and write it as gains (``export-gains``).

    Checked, for every format: the stored ``K`` (and continuous ``L``) against the gains recomputed
    from the stored Riccati solutions (tolerance from the conditioning), the closed loop of the design
    and, with ``fixed_point``, the closed loop with the quantised controller
    (:func:`saddlectl.control.design_check.check_design`). If any check fails nothing is written,
    unless ``force``; a quantised loop whose slowest decay rate [1/s] falls below half the exact one
    is written with a warning. Files an earlier export left in the output folder are not replaced
    unless ``overwrite`` or ``force`` (checked before the design).

    Parameters
    ----------
    results_dir : str or Path
        Results folder of an ``lqg`` study (``DIR/<study name>/``).
    fmt : {"json", "npz", "mat", "c-header"}
        See :func:`saddlectl.io.gain_export.export_gains`.
    fixed_point : str, optional
        ``"Qm.n"`` (``"Qn"`` is ``Q0.n``): also quantise the controller.
    force : bool
        Write even if a check fails (the failure becomes a warning and is recorded in the file);
        implies ``overwrite``.
    out : str or Path, optional
        Folder to write the files to (created); default ``results_dir``.
    overwrite : bool
        Replace the gain files of an earlier export in the output folder (the checks still apply).
    calibration : str or Path, optional
        A ``fit.json`` of ``saddlectl fit``: also write ``gains_hardware.json``, the matrices for
        the detector volts (:mod:`saddlectl.io.counts_export`).
    hardware : dict, optional
        Keywords of :func:`saddlectl.io.counts_export.hardware_scaling` (``adc_bits``,
        ``adc_range_v``, ``dac_bits``, ``dac_range_v``, ``actuator_n_per_v``); need ``calibration``.

    Returns
    -------
    GainExport

    Raises
    ------
    ConfigError
        Bad format or Q format, no ``results.nc``, an unusable output folder or one holding an
        earlier export (without ``overwrite`` or ``force``), no design, an inconsistent or altered
        design (a gain off its Riccati solution), or a design without a model (CLI exit code 2).
    SolverError
        The exact or the quantised closed loop is unstable (CLI exit code 1).
    """
    from saddlectl.control.design import as_gain_design
    from saddlectl.control.design_check import check_design
    from saddlectl.io.datasets import read_results_folder
    from saddlectl.io.design_dataset import design_from_dataset
    from saddlectl.io.fixed_point import parse_q_format, quantize_design
    from saddlectl.io.gain_export import FIXED_POINT_REPORT, FORMATS, check_format, export_gains
    from saddlectl.io.output_folder import refuse_overwrite, writable_folder

    check_format(fmt)
    q = None if fixed_point is None else parse_q_format(fixed_point)
    scaling = _hardware_scaling(calibration, hardware or {})
    results_dir = Path(results_dir)
    nc, ds = read_results_folder(results_dir, expected="an lqg study")
    folder = writable_folder(results_dir if out is None else out, option="--out")
    if not (overwrite or force):
        refuse_overwrite(folder, [FORMATS[fmt]] + ([FIXED_POINT_REPORT] if q is not None else []),
                         option="--out", flag="--overwrite (or --force)")
    fields = design_from_dataset(ds, where=str(nc))
    try:
        design = as_gain_design(fields)
    except ConfigError as exc:
        raise ConfigError(f"{nc}: stored design is inconsistent: {exc}") from None
    fxp = label = None
    if q is not None:
        fxp = quantize_design(design, q)
        zeroed = fxp.report["n_entries_zeroed"]
        label = (f"--fixed-point {show_value(fixed_point)} (read as {q}: {q.int_bits} integer and "
                 f"{q.frac_bits} fractional bits"
                 + (f", {zeroed} nonzero entries rounded to zero)" if zeroed else ")"))
    check = check_design(design, quantized=None if fxp is None else fxp.values,
                         **({} if label is None else {"quantized_label": label}))
    if fxp is not None:
        fxp = fxp.with_closed_loop(check.exact, check.quantized)
    notes = list(check.warnings)
    if not check.ok:
        if not force:
            error = ConfigError if check.bad_input else SolverError
            raise error(f"{nc}: {check.message()}; nothing written (--force writes it anyway)")
        notes.insert(0, f"{nc}: {check.message()}; written anyway (--force)")
    source = {"results": str(nc), "study": results_dir.name, "study_kind": str(ds.attrs.get("kind", "")),
              "saddlectl_version": str(ds.attrs.get("saddlectl_version", "")),
              "git_revision": str(ds.attrs.get("git_revision", "")),
              "created_utc": str(ds.attrs.get("created_utc", ""))}
    verification = {**check.summary(), "forced": not check.ok}
    paths = export_gains(design, folder, fmt, fixed_point=fxp, source=source,
                         verification=verification)
    if scaling is not None:
        from saddlectl.io.counts_export import HARDWARE_GAINS, hardware_gains_document
        from saddlectl.io.output_folder import write_files

        text = hardware_gains_document(design, scaling, calibration_path=str(calibration))
        paths = [*paths, *write_files(folder, {HARDWARE_GAINS: text}, option="--out")]
    return GainExport(tuple(paths), check, fxp, tuple(notes))


def _hardware_scaling(calibration, hardware: dict):
    """The scaling of ``export-gains --calibration`` (None without it), checked before any work."""
    given = {k: v for k, v in hardware.items() if v is not None}
    if calibration is None:
        if given:
            option = "--" + next(iter(given)).replace("_", "-")
            raise ConfigError(f"{option}: expected --calibration FIT_JSON too (the detector gains)")
        return None
    from saddlectl.io.calibration_files import read_calibration
    from saddlectl.io.counts_export import hardware_scaling

    return hardware_scaling(read_calibration(calibration), **given)


def _export_gains(args: argparse.Namespace) -> int:
    hardware = {"adc_bits": args.adc_bits, "adc_range_v": args.adc_range_v, "dac_bits": args.dac_bits,
                "dac_range_v": args.dac_range_v, "actuator_n_per_v": args.actuator_n_per_v}
    if args.format == "c" or args.delay_samples is not None:
        return _export_lqg_c(args, hardware)
    result = export_checked_gains(args.results, args.format, fixed_point=args.fixed_point,
                                  force=args.force, out=args.out, overwrite=args.overwrite,
                                  calibration=args.calibration, hardware=hardware)
    _say(args, *(f"wrote {path}" for path in result.paths))
    if result.fixed_point is not None:
        report = result.fixed_point.report
        _say(args, f"  {args.fixed_point}: max relative quantisation error {report['max_rel_error']:.3g}, "
                   f"closed loop with the quantised gains stable: {report['stable']}")
    if result.warnings and not args.quiet:  # one line, whatever the number of warnings
        print("saddlectl: warning: " + "; ".join(result.warnings), file=sys.stderr)
    return 0


def _export_lqg_c(args: argparse.Namespace, hardware: dict) -> int:
    from saddlectl.studies.export_lqg_c import export_lqg_c

    if args.format != "c":
        raise ConfigError(f"--delay-samples: applies to --format c, got --format {args.format}")
    if args.fixed_point is None or args.out is None:
        raise ConfigError("--format c: expected --fixed-point Qm.n and --out DIR (e.g. --fixed-point "
                          "Q3.28 --out firmware)")
    units = {}
    if args.calibration is None:
        _hardware_scaling(None, hardware)  # a converter option without --calibration: one line
    else:
        from saddlectl.io.calibration_files import read_calibration
        from saddlectl.io.counts_export import firmware_units

        given = {k: v for k, v in hardware.items() if v is not None}
        fw = firmware_units(read_calibration(args.calibration), calibration_path=str(args.calibration),
                            **given)
        units = {"adc_lsb_m": fw.adc_lsb_m, "dac_lsb_N": fw.dac_lsb_N, "calibration": fw.manifest,
                 **({} if fw.adc_bits is None else {"adc_bits": fw.adc_bits}),
                 **({} if fw.dac_bits is None else {"dac_bits": fw.dac_bits})}
    result = export_lqg_c(args.results, fixed_point=args.fixed_point, out=args.out,
                          delay_samples=args.delay_samples, overwrite=args.overwrite or args.force,
                          **units)
    _say(args, *(f"wrote {path}" for path in result.paths),
         f"  {args.fixed_point}: predicted occupations {result.check.fixed_occupations.round(3).tolist()} "
         f"(float {result.check.float_occupations.round(3).tolist()}); check with make -C {args.out} check")
    if result.warnings and not args.quiet:
        print("saddlectl: warning: " + "; ".join(result.warnings), file=sys.stderr)
    return 0


def _init(args: argparse.Namespace) -> int:
    from saddlectl.studies.project import MY_SETUP, MY_STUDY, init_project

    files = init_project(args.folder)
    _say(args, f"wrote {files.folder / 'models'}/: {len(files.setups) - 1} shipped setups and {MY_SETUP} "
               "(a commented template of every key)",
         f"wrote {files.folder / 'studies'}/: {len(files.studies) - 1} shipped studies and {MY_STUDY} "
         f"(on {MY_SETUP})",
         f"next: saddlectl run {files.folder / 'studies' / 'quickstart.yaml'} --smoke")
    return 0


def _info(args: argparse.Namespace, overrides: dict) -> int:
    import numpy as np

    from saddlectl.io.jsonable import to_json
    from saddlectl.model import load_model

    ratio = args.omega_ratio
    if ratio is not None and not (math.isfinite(ratio) and ratio > 1):
        raise ConfigError(f"--omega-ratio: got {show_value(ratio)}, expected Omega / Omega_c > 1 "
                          "(a rotation rate that traps)")
    model = load_model(args.model, overrides)
    if ratio is not None:
        _check_heating_setup(model, ratio)
    out: dict[str, Any] = {}
    failed = None
    for title, compute in _info_steps(model, ratio):
        try:
            values = compute()
        except (SolverError, ArithmeticError, np.linalg.LinAlgError) as exc:
            failed = {"quantity": title, "message": str(exc)}
            break
        out.update(values)
        if not args.json:
            _show_group(title, values)
    imperfections = model.imperfections()
    if args.json:
        print(to_json({**out, "imperfections": imperfections,
                       **({} if failed is None else {"failed": failed})}, indent=2))
    else:
        _show_group("imperfections and noise", imperfections)
    if failed is None:
        return 0
    sys.stdout.flush()
    print(f"saddlectl: numerical failure: {failed['quantity']}: {failed['message']}", file=sys.stderr)
    return EXIT_SOLVER


def _check_heating_setup(model, ratio: float) -> None:
    """``--omega-ratio`` needs a saddle and a rigidly turning focus (normal modes); one line if not."""
    problem = model.saddle_problem()
    if problem is not None:
        raise ConfigError(f"--omega-ratio {ratio:g}: expected a setup with a saddle (an Omega_c to "
                          f"scale), but {problem}")
    if not model.rigid:
        raise ConfigError(f"--omega-ratio {ratio:g}: the heating per normal mode needs a focus that "
                          "turns rigidly (paraxial, or vectorial with laser.polarization: circular); "
                          "this linearly polarised vectorial focus changes shape as it turns")


def _info_steps(model, ratio: float | None) -> list:
    """(title, compute) of every group ``info`` shows, in order: derived(), Floquet, heating."""
    from saddlectl.physics.focusing import is_vectorial
    from saddlectl.physics.technical_noise import technical_noise

    steps = [(step.title, step.compute) for step in model.derived_steps()]
    if is_vectorial(model.beam):
        steps.append(("rotation threshold (Floquet)", lambda: _floquet_threshold(model)))
    if ratio is not None:
        steps.append((f"gas and photon-recoil heating at {ratio:g} Omega_c",
                      lambda: {"heating": _mode_heating(model, ratio)}))
        if technical_noise(model.setup).spectra:
            steps.append((f"technical-noise heating at {ratio:g} Omega_c",
                          lambda: {"noise_heating": _noise_heating(model, ratio)}))
    return steps


def _floquet_threshold(model) -> dict:
    """The exact (Floquet) threshold of a vectorial focus, None without a saddle."""
    from saddlectl.model import with_hz
    from saddlectl.stability.threshold import omega_c_floquet

    defined = model.saddle_problem() is None and model.axial_equilibrium_problem() is None
    return with_hz("omega_c_floquet", omega_c_floquet(model) if defined else None)


def _mode_heating(model, omega_ratio: float) -> dict:
    """Gas and photon-recoil heating [quanta/s] per normal mode at ``omega_ratio`` x Omega_c."""
    from saddlectl.physics import noise
    from saddlectl.quantum.heating import mode_heating_rates
    from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes

    omega = omega_ratio * model.omega_c_closed_form()
    modes = normal_modes(model, omega)
    gas = noise.thermal_force_psd(model.mass_kg, model.damping_rate_per_s, model.temperature_K)
    rates = {"gas": mode_heating_rates(modes, gas),
             "photon_recoil": mode_heating_rates(modes, model.recoil_force_psd_two_sided)}
    return {"omega_rad_s": omega, "omega_hz": omega / (2 * math.pi),
            "mode_frequency_hz": dict(zip(MODE_NAMES, modes.frequencies_hz.tolist(), strict=True)),
            "krein_sign": dict(zip(MODE_NAMES, modes.krein_signs.tolist(), strict=True)),
            "heating_quanta_per_s": {source: dict(zip(MODE_NAMES, rate.tolist(), strict=True))
                                     for source, rate in rates.items()},
            "photon_recoil_in_setup": bool(model.setup.forces.photon_recoil)}


def _noise_heating(model, omega_ratio: float) -> dict:
    """Heating per source and normal mode of the setup's noise at ``omega_ratio`` x Omega_c."""
    from saddlectl.quantum.normal_modes import MODE_NAMES
    from saddlectl.stability.noise_response import setup_noise_response

    response = setup_noise_response(model, omega_ratio * model.omega_c_closed_form())
    rates = {source: dict(zip(MODE_NAMES, (float(r) for r in rate), strict=True))
             for source, rate in response.heating_rates_quanta_per_s.items()}
    return {"method": response.method, "heating_quanta_per_s": rates,
            "mode_frequency_hz": dict(zip(MODE_NAMES, response.modes.frequencies_hz.tolist(), strict=True)),
            "mean_square_stable": bool(response.ms_stable),
            "position_variance_m2_lab": response.position_variance_m2.tolist()}


def _show_group(title: str, values: dict) -> None:
    """One group of ``info``: a heading, then one line per quantity (angular frequencies with Hz)."""
    from saddlectl.model_display import info_rows

    print(f"{title}:")
    scalars = {key: value for key, value in values.items() if key not in ("heating", "noise_heating")}
    rows = info_rows(scalars)
    width = max((len(key) for key, *_ in rows), default=0)
    for key, text, unit, note in rows:
        print(f"  {key:<{width}}  " + "  ".join(filter(None, (f"{text} {unit}".rstrip(), note))))
    for key in ("heating", "noise_heating"):
        if key in values:
            _show_heating(values[key])


def _show_heating(heating: dict) -> None:
    """A heating group as a table: one column per normal mode, one row per source [quanta/s]."""
    from saddlectl.model_display import hz_text

    rates = heating["heating_quanta_per_s"]
    modes = list(heating["mode_frequency_hz"])
    rows = {"mode frequency [Hz]": heating["mode_frequency_hz"]}
    if "krein_sign" in heating:
        rows["Krein sign"] = heating["krein_sign"]
    for source, per_mode in rates.items():
        off = source == "photon_recoil" and not heating.get("photon_recoil_in_setup", True)
        rows[f"{source} [quanta/s]" + (" (forces.photon_recoil: false)" if off else "")] = per_mode
    if "omega_rad_s" in heating:
        print(f"  Omega = {heating['omega_rad_s']:.6g} rad/s  ({hz_text(heating['omega_hz'])})")
    for key in ("method", "mean_square_stable", "position_variance_m2_lab"):
        if key in heating:
            print(f"  {key}: {heating[key]}")
    width = max(map(len, rows))
    print(f"  {'':<{width}}" + "".join(f"  {mode:>15}" for mode in modes))
    for label, per_mode in rows.items():
        print(f"  {label:<{width}}" + "".join(f"  {per_mode[m]:>15.6g}" for m in modes))


if __name__ == "__main__":
    sys.exit(main())
