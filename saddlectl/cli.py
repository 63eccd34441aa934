"""Command line: ``saddlectl info | validate | run | export-gains``.

User mistakes print one line on stderr (no traceback) and exit with code 2; numerical failures exit
with code 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from saddlectl.errors import ConfigError, SolverError

EXIT_BAD_INPUT = 2
EXIT_SOLVER = 1


def _add_set(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a setup or study value, e.g. particle.radius='100 nm' "
                             "or params.n_omega=11 (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="saddlectl", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command")

    info = sub.add_parser("info", help="derived quantities of a setup")
    info.add_argument("model", help="setup YAML file (models/*.yaml)")
    info.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    _add_set(info)

    validate = sub.add_parser("validate", help="check a study file and its setup")
    validate.add_argument("study", help="study YAML file (studies/*.yaml)")
    validate.add_argument("--smoke", action="store_true", help="validate the smoke parameters")
    _add_set(validate)

    run = sub.add_parser("run", help="run a study and write its results folder")
    run.add_argument("study", help="study YAML file (studies/*.yaml)")
    run.add_argument("--out", default="results", help="results directory (default: results)")
    run.add_argument("--smoke", action="store_true", help="shrink the study to seconds")
    run.add_argument("--no-progress", action="store_true", help="hide progress bars")
    run.add_argument("--resume", action="store_true",
                     help="keep the tasks an interrupted run of the same study finished "
                          "(<out>/<name>/checkpoint.jsonl) and compute only the rest")
    run.add_argument("--scheduler", metavar="ADDRESS", default=None,
                     help="run batched tasks on a Dask distributed scheduler, e.g. tcp://host:8786")
    run.add_argument("--workers", type=int, default=None, metavar="N",
                     help="local process-pool size for batched tasks (1: in-process)")
    _add_set(run)

    export = sub.add_parser("export-gains", help="write the controller of an lqg results folder")
    export.add_argument("results", help="results folder of an lqg study (holds results.nc)")
    export.add_argument("--format", required=True, choices=("json", "npz", "mat", "c-header"),
                        help="output format")
    export.add_argument("--fixed-point", metavar="Qm.n", default=None,
                        help="also quantise the gains to signed fixed point, e.g. Q3.28")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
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


def _dispatch(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from saddlectl.config.loading import parse_set_arguments

    if args.version:
        from saddlectl.io.provenance import package_version

        print(package_version())
        return 0
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    if args.command == "export-gains":
        return _export_gains(args)
    overrides = parse_set_arguments(args.overrides)
    if args.command == "info":
        return _info(args, overrides)
    from saddlectl.studies import runner

    prepared = runner.prepare(args.study, overrides, smoke=getattr(args, "smoke", False))
    if args.command == "validate":
        print(f"{args.study}: ok (kind {prepared.kind.name}, setup {prepared.setup.name}"
              f"{', smoke' if prepared.smoke else ''})")
        return 0
    folder = runner.run(prepared, args.out, show_progress=not args.no_progress, resume=args.resume,
                        scheduler=args.scheduler, workers=args.workers)
    summary = json.loads((folder / "summary.json").read_text())
    print(f"results written to {folder}/")
    for key, value in summary.items():
        if isinstance(value, int | float | str | bool) or value is None:
            print(f"  {key}: {value}")
    return 0


def _export_gains(args: argparse.Namespace) -> int:
    from saddlectl.io.gains import export_gains

    paths = export_gains(args.results, args.format, fixed_point=args.fixed_point)
    for path in paths:
        print(f"wrote {path}")
    if args.fixed_point:
        report = json.loads(paths[1].read_text())
        print(f"  {args.fixed_point}: max relative quantisation error {report['max_rel_error']:.3g}, "
              f"closed loop with the quantised gains stable: {report['stable']}")
    return 0


def _info(args: argparse.Namespace, overrides: dict) -> int:
    from saddlectl.model import DERIVED_UNITS, load_model

    derived = load_model(args.model, overrides).derived()
    if args.json:
        print(json.dumps(derived, indent=2))
        return 0
    width = max(map(len, derived))
    for key, value in derived.items():
        unit = DERIVED_UNITS.get(key, "")
        shown = f"{value:.6g}" if isinstance(value, float) and math.isfinite(value) else value
        print(f"{key:<{width}}  {shown} {unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
