"""``pgmarl-sumo paper``: the paper's grid experiment (Figures 2-6)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pgmarl_sumo.cli.common import (
    LEARNING,
    add_backend_options,
    add_output_options,
    backend_options,
    owning_out,
    synced,
)
from pgmarl_sumo.cli.options import add_options, values
from pgmarl_sumo.runs.outputs import check_output

HELP = "the paper's grid experiment (Figures 2-6)"
#: ``paper``'s config options by help group, in the order ``--help`` shows them
GROUPS: dict[str, list] = {
    "scenarios": ["tests", "seed", ("n_agents", "--fleet"), ("n_tasks", "--tasks"), "max_steps"],
    "strategies": ["strategies", "variant"],
    "training": [("q.episodes", "--episodes"), *LEARNING],
}
PAPER = [spec for specs in GROUPS.values() for spec in specs]


@owning_out()
def _paper(args: argparse.Namespace) -> None:
    from pgmarl_sumo.grid.maps import load_scenarios
    from pgmarl_sumo.runs.paper import PaperConfig, run_paper

    out = check_output(args.out, overwrite=args.overwrite)
    run = backend_options(args)
    cfg = PaperConfig(**values(PaperConfig, synced(args, steps="max_steps"),
                               [*PAPER, "q.max_steps", "rewards.gamma"]))
    scenarios = load_scenarios(args.scenarios) if args.scenarios else None
    report = run_paper(cfg, scenarios, progress=not args.quiet, **run)
    print(f"wrote {report.save(out, overwrite=args.overwrite)}")


def register(sub) -> None:
    """Add the ``paper`` command."""
    from pgmarl_sumo.runs.grid_configs import ALL_STRATEGIES, VARIANTS, PaperConfig

    p = sub.add_parser("paper", help=HELP, description=f"{HELP[0].upper()}{HELP[1:]}.")
    groups = {name: p.add_argument_group(name) for name in ("scenarios", "strategies", "output", "training")}
    flags = {}
    for name, specs in GROUPS.items():
        flags.update(add_options(groups[name], PaperConfig, specs,
                                 listing={"strategies": ALL_STRATEGIES, "variant": tuple(VARIANTS)}))
    # --max-steps sets the Q-learning's step cap too, whose check may be the first to refuse it
    p.set_defaults(_flags={**flags, ("QConfig", "max_steps"): "--max-steps"})
    groups["scenarios"].add_argument("--scenarios", type=Path,
                                     help="evaluate on the scenarios of this JSON file")
    add_output_options(groups["output"], "runs/paper")
    add_backend_options(groups["output"], "the strategies' evaluations")
    p.set_defaults(func=_paper)
