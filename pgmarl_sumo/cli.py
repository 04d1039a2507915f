"""``pgmarl-sumo``: a thin command line over the Python API.

Bad input ends with one line on stderr naming the input and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pgmarl_sumo.errors import InputError


def _paper(args: argparse.Namespace) -> None:
    from pgmarl_sumo.experiment import PaperConfig, run_paper
    from pgmarl_sumo.grid import load_scenarios
    from pgmarl_sumo.qlearning import QConfig
    from pgmarl_sumo.rewards import RewardConfig

    scenarios = load_scenarios(args.scenarios) if args.scenarios else None
    q = QConfig(episodes=args.episodes, state_kind=args.state, sensing=args.sensing)
    cfg = PaperConfig(tests=args.tests, seed=args.seed, q=q,
                      rewards=RewardConfig(shaping=args.shaping, gamma=q.gamma))
    report = run_paper(cfg, scenarios, progress=not args.quiet)
    out = report.save(args.out)
    print(f"wrote {out}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="pgmarl-sumo", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("paper", help="the paper's grid experiment (Figures 2-6)")
    p.add_argument("--episodes", type=int, default=2500, help="training episodes (2500)")
    p.add_argument("--tests", type=int, default=50, help="sampled test scenarios (50)")
    p.add_argument("--seed", type=int, default=0, help="master seed (0)")
    p.add_argument("--scenarios", type=Path, help="evaluate on the scenarios of this JSON file")
    p.add_argument("--shaping", choices=("paper", "ng", "none"), default="paper")
    p.add_argument("--state", choices=("target-sign", "next-hop-sign"), default="target-sign")
    p.add_argument("--sensing", choices=("static", "static+teammates"), default="static")
    p.add_argument("--out", type=Path, default=Path("runs/paper"), help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_paper)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except InputError as exc:
        print(f"pgmarl-sumo: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pgmarl-sumo: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
