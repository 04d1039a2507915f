"""``pgmarl-sumo sweep FILE.toml``: a grid of SUMO runs, resumable, on local processes or Ray."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from pgmarl_sumo.cli.common import add_job_timeout, backend_options, job_timeout

HELP = "a scenario x strategy x seed x closures grid, resumable"


def _sweep(args: argparse.Namespace) -> int:
    from pgmarl_sumo.runs.outputs import output_lock
    from pgmarl_sumo.runs.sweep import NOT_RUN, load_sweep, run_sweep

    backend_options(args, least=0)  # 0: options.workers, else one per core
    timeout = job_timeout(args)
    sweep = load_sweep(args.file, args.out)
    # a second sweep into OUT is refused before any compute; a report alone may be built meanwhile
    with contextlib.nullcontext() if args.report else output_lock(sweep.out):
        report = run_sweep(sweep, backend=args.backend, address=args.address, workers=args.workers,
                           resume=args.resume, report_only=args.report, progress=not args.quiet,
                           job_timeout=timeout)
        out = report.save(sweep.out / "report")
    for line in report.errors:
        if not line.endswith(NOT_RUN):
            print(f"pgmarl-sumo: job failed: {line}", file=sys.stderr)
    jobs = report.manifest["jobs"]
    print(f"wrote {out} ({jobs['total']} jobs: {jobs['run']} run, {jobs['resumed']} resumed, "
          f"{jobs['missing']} missing)")
    failed = len(report.errors) - jobs["missing"]
    return 1 if failed else 0


def register(sub) -> None:
    """Add the ``sweep`` command."""
    p = sub.add_parser("sweep", help=HELP, description=f"{HELP[0].upper()}{HELP[1:]}.",
                       epilog="OUT/results/ holds one result per finished job; OUT/report/ the "
                       "merged report. docs/sweeps.md is the file's schema.")
    p.add_argument("file", type=Path, help="the sweep's TOML file")
    output = p.add_argument_group("output")
    output.add_argument("--out", type=Path, help="output folder (default: the file's out)")
    output.add_argument("--report", action="store_true",
                        help="only (re)build OUT/report/ from the results saved so far")
    output.add_argument("--resume", action="store_true",
                        help="continue in an existing OUT, skipping finished jobs")
    output.add_argument("--quiet", action="store_true", help="no progress bar")
    backend = p.add_argument_group("workers")
    backend.add_argument("--backend", choices=("local", "ray"), default="local",
                         help="local worker processes (default) or Ray tasks "
                         "(pip install \"pgmarl-sumo[ray]\")")
    backend.add_argument("--address", help="a running Ray cluster's address (ray start --head prints it)")
    backend.add_argument("--workers", type=int, default=0,
                         help="jobs at a time (default: options.workers, else one per core; Ray: the "
                         "cluster's CPUs)")
    add_job_timeout(backend, "a job")
    p.set_defaults(func=_sweep)

