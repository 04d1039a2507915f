"""``pgmarl-sumo ablate``: the PG-MARL ablation, or the generalisation study."""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

from pgmarl_sumo.cli.common import add_backend_options, add_output_options, backend_options, owning_out
from pgmarl_sumo.cli.options import add_options, values
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.runs.outputs import check_output

HELP = "PG-MARL ablation (or --generalisation) study"
STUDY = ["seeds", "seed", "episodes", "tests"]


@owning_out()
def _ablate(args: argparse.Namespace) -> None:
    from pgmarl_sumo.runs.ablation import (
        ABLATION_VARIANTS,
        GENERALISATION_VARIANTS,
        VARIANTS,
        StudyConfig,
        generalisation_config,
        run_study,
    )

    out = check_output(args.out, overwrite=args.overwrite)
    run = backend_options(args)
    kw = values(StudyConfig, args, STUDY)
    if args.variants == ():
        raise InputError(f"--variants: names no variant; name at least one of: {', '.join(VARIANTS)}")
    names = args.variants or None
    start = time.perf_counter()
    if args.generalisation:
        cfg = replace(generalisation_config(kw["seeds"], kw["episodes"], kw["tests"],
                                            names or GENERALISATION_VARIANTS), seed=kw["seed"])
        report = run_study(cfg, "PG-MARL generalisation", progress=not args.quiet, **run)
    else:
        cfg = StudyConfig(variants=names or ABLATION_VARIANTS, **kw)
        report = run_study(cfg, progress=not args.quiet, **run)
    report.save(out, overwrite=args.overwrite)
    print(f"wrote {out} in {time.perf_counter() - start:.0f} s")


def register(sub) -> None:
    """Add the ``ablate`` command."""
    from pgmarl_sumo.runs.grid_configs import VARIANTS, StudyConfig

    p = sub.add_parser("ablate", help=HELP, description=f"{HELP[0].upper()}{HELP[1:]}.")
    study = p.add_argument_group("study")
    flags = add_options(study, StudyConfig, STUDY)
    study.add_argument("--variants", type=lambda t: tuple(s.strip() for s in t.split(",") if s.strip()),
                       metavar="A,B,...", help=f"comma-separated, from: {', '.join(VARIANTS)} (default: "
                       "the ablation's, or the generalisation study's)")
    study.add_argument("--generalisation", action="store_true",
                       help="train on random 10x10 maps, test on 10x10/20x20/40x40 and the paper map")
    output = p.add_argument_group("output")
    add_output_options(output, "runs/ablation")
    add_backend_options(output, "training seeds (each split into parts of its evaluation)")
    p.set_defaults(func=_ablate, _flags={**flags, ("StudyConfig", "variants"): "--variants"})
