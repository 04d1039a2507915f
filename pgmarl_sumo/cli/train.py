"""``pgmarl-sumo train``: a PG-MARL policy file, trained on the grid, a scenario's Topology or in SUMO."""

from __future__ import annotations

import argparse

from pgmarl_sumo.cli.common import (
    LEARNING,
    add_job_timeout,
    add_output_options,
    job_timeout,
    owning_out,
    scenario_path,
    synced,
)
from pgmarl_sumo.cli.options import add_options, values
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.runs.outputs import check_output

HELP = "train a PG-MARL policy file (defaults: run's training)"
TRAIN_FLEET = ["fleet", "tasks"]
TRAIN_Q = ["seed", ("q.episodes", "--episodes"), ("q.max_steps", "--max-steps"), *LEARNING]
TRAIN = [*TRAIN_FLEET, *TRAIN_Q]
#: train --in-sumo: the rollouts' episode settings
TRAIN_SUMO = [("horizon_s", "--horizon"), ("service_s", "--service"), "workers", "commit", "switch_margin",
              "ties", "sumo_shaping", "demand", "decision_window_s"]


@owning_out("file")
def _train(args: argparse.Namespace) -> None:
    import numpy as np

    from pgmarl_sumo.core.policy_file import save_policy
    from pgmarl_sumo.grid.maps import GridMap, sample_scenario
    from pgmarl_sumo.grid.training import train
    from pgmarl_sumo.runs.paper import PaperConfig
    from pgmarl_sumo.runs.sumo_run import train_policy
    from pgmarl_sumo.sumo.config import RunConfig

    out = check_output(args.out, overwrite=args.overwrite, kind="file")
    if args.grid and args.scenario is not None:
        raise InputError(f"--grid: trains on the paper's grid, which {args.scenario!r} is not; give a "
                         "SCENARIO or --grid, not both")
    kw = values(RunConfig, synced(args), [*TRAIN, *TRAIN_SUMO, "rewards.gamma"])
    if args.in_sumo:
        from pgmarl_sumo.runs.sumo_training import train_policy_in_sumo

        if args.grid or args.scenario is None:
            raise InputError("--in-sumo: name the SUMO scenario to train in")
        cfg = RunConfig(scenario=scenario_path(args.scenario), **kw)
        log = train_policy_in_sumo(cfg, out, yielding=args.yield_rule, progress=not args.quiet,
                                   job_timeout=job_timeout(args))
        last = log.tail(max(1, len(log) // 10))
        print(f"wrote {out} ({len(log)} SUMO episodes in {log.attrs['train_s']:.0f} s; last {len(last)}: "
              f"tasks done {last.tasks_done.mean():.1f}, conflicts {last.conflicts.mean():.1f}, "
              f"decisions {last.decisions.mean():.0f})")
        return
    if args.grid or args.scenario is None and args.grid is None:
        from pgmarl_sumo.core.qtable import QTable

        cfg = PaperConfig(n_agents=kw["fleet"], n_tasks=kw["tasks"], seed=kw["seed"], q=kw["q"],
                          rewards=kw["rewards"], max_steps=kw["q"].max_steps)
        grid = GridMap(cfg.map)

        def sampler(r):
            s = sample_scenario(grid, cfg.n_agents, cfg.n_tasks, r)
            return grid.topology, grid.nodes(s.agents), grid.nodes(s.tasks)

        sampler(np.random.default_rng(0))  # refuse a fleet the map cannot hold before training
        q, log = train(sampler, cfg.n_agents, cfg.q, cfg.rewards, np.random.default_rng(cfg.seed),
                       progress=not args.quiet)
        save_policy(out, QTable(q, cfg.q), cfg.rewards, "grid")
        last = log.tail(100)
        tail = f" (last 100 training episodes: success {last.success.mean():.0%}, " \
               f"mean collisions {last.collisions.mean():.1f})"
    else:
        from pgmarl_sumo.sumo.adapter import load_network
        from pgmarl_sumo.sumo.rerouters import sumocfg_closures

        cfg = RunConfig(scenario=scenario_path(args.scenario), **kw)
        network = load_network(cfg.scenario, vclass=cfg.vclass)
        sumocfg_closures(cfg.scenario).validate(network).apply(network, 0.0)
        train_policy(cfg, network, out, progress=not args.quiet)
        tail = ""
    print(f"wrote {out}{tail}")


def register(sub) -> None:
    """Add the ``train`` command."""
    from pgmarl_sumo.sumo.config import RunConfig

    p = sub.add_parser("train", help=HELP, description=f"{HELP[0].upper()}{HELP[1:]}.")
    p.add_argument("scenario", nargs="?", help="a .sumocfg or bundled name; without it, the paper's grid")
    where = p.add_argument_group("where to learn")
    where.add_argument("--grid", action="store_true", default=None, help="train on the paper's grid")
    where.add_argument("--in-sumo", action="store_true",
                       help="learn from SumoFleetEnv rollouts in the scenario itself (worker processes); the "
                       "table then drives --strategies pgmarl-learned-yield (or pgmarl with --yield-rule)")
    where.add_argument("--yield-rule", action="store_true",
                       help="with --in-sumo: keep the hand-written yielding rule while learning")
    flags = add_options(p.add_argument_group("fleet and tasks"), RunConfig, TRAIN_FLEET)
    output = p.add_argument_group("output")
    add_output_options(output, "policy.npz", "policy file")
    flags.update(add_options(p.add_argument_group("training"), RunConfig, TRAIN_Q))
    rollouts = p.add_argument_group("--in-sumo rollouts")
    flags.update(add_options(rollouts, RunConfig, TRAIN_SUMO))
    add_job_timeout(rollouts, "a rollout")
    p.set_defaults(_flags={**flags, **{("PaperConfig", f): flags[("RunConfig", g)] for f, g in
                                       (("n_agents", "fleet"), ("n_tasks", "tasks"), ("seed", "seed"))}})
    p.set_defaults(func=_train)
