"""Does the table gain from seeing congestion? One state bit more, trained in SUMO, against the hop.

The SUMO-trained ``pgmarl`` table's state is the PG-MARL state alone; the env also senses whether
each exit is congested (a halting vehicle, or a mean speed under half its limit). This script
trains two tables per seed with the same trainer on the same SUMO episodes:

- ``base``: the PG-MARL state (what ``train --in-sumo`` learns on);
- ``bit``: the PG-MARL state and whether the exit its next-hop signs point to is congested
  (twice the rows),

and runs both greedily beside ``nexthop`` (the broadcast hop at every junction: the no-learning
control) on the same held-out episodes, then pairs them by (seed, episode) as ``summary.md`` does,
and counts how many of ``nexthop``'s decisions meet a congested next-hop exit (what the bit can
act on).
Training is :func:`pgmarl_sumo.sumo.learn.rollout` and :func:`~pgmarl_sumo.sumo.learn.learn` one
episode after another on the study's training draws (``train --in-sumo`` learns in rounds of four);
test episodes come from a stream training never draws from.

    python examples/congestion_bit.py irregular --demand 3 --closure-info local --seeds 0,1,2 --out bit.csv
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from pgmarl_sumo import SumoFleetEnv
from pgmarl_sumo.analysis.paired import paired_comparison
from pgmarl_sumo.core.closures import read_csv
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.files import write_bytes_atomic
from pgmarl_sumo.core.observation import N_STATES, sign_actions
from pgmarl_sumo.core.topology import N_ACTIONS, STAY
from pgmarl_sumo.sumo.config import SUMO_TRAINING, RunConfig
from pgmarl_sumo.sumo.learn import episode_seeds, learn, rollout
from pgmarl_sumo.sumo_nets import BUNDLED, scenario_path

HOP = sign_actions()
CONGESTED = 11  # where the observation's congested bits start (up, down, left, right; see SumoFleetEnv)


class CongestionBit:
    """``env`` whose observed state index gains ``N_STATES`` where the next-hop exit is congested."""

    def __init__(self, env: SumoFleetEnv) -> None:
        self.env = env

    def __getattr__(self, name: str):
        return getattr(self.env, name)

    @staticmethod
    def with_bit(obs: dict) -> dict:
        """The observations with the bit added to each state index."""
        out = {}
        for agent, o in obs.items():
            hop = HOP[o[0]]
            out[agent] = o.copy()
            if hop != STAY and o[CONGESTED + hop]:
                out[agent][0] += N_STATES
        return out

    def reset(self, seed: int | None = None):
        obs, infos = self.env.reset(seed=seed)
        return self.with_bit(obs), infos

    def step(self, actions: dict):
        obs, *rest = self.env.step(actions)
        return (self.with_bit(obs), *rest)


def train(env, cfg: RunConfig, rows: int) -> np.ndarray:
    """One Q-table per vehicle with ``rows`` states, trained on ``cfg.q``'s schedules."""
    qc = cfg.q
    q = np.zeros((cfg.fleet, rows, N_ACTIONS))
    tables = np.arange(cfg.fleet)
    for i, seed in enumerate(episode_seeds(cfg.seed, qc.episodes)):
        learn(q, tables, rollout(env, q, tables, qc.epsilon(i), seed), qc.learning_rate(i), qc.gamma)
    return q


def run_seed(cfg: RunConfig, tests: int) -> list[dict]:
    """Episode records of ``nexthop``, ``base`` and ``bit`` on ``tests`` held-out episodes."""
    env = SumoFleetEnv(cfg)
    try:
        hop = np.zeros((cfg.fleet, 2 * N_STATES, N_ACTIONS))
        hop[..., STAY] = 1.0  # stay means the broadcast hop, congested or not
        arms = {"nexthop": (CongestionBit(env), hop),
                "base": (env, train(env, cfg, N_STATES)),
                "bit": (CongestionBit(env), train(CongestionBit(env), cfg, 2 * N_STATES))}
        seeds = episode_seeds(cfg.seed, tests, stream=3)
        out = []
        for name, (e, q) in arms.items():
            for k, s in enumerate(seeds):
                tr = rollout(e, q, np.arange(cfg.fleet), 0.0, s)
                out.append({"strategy": name, "seed": cfg.seed, "episode": k,
                            "makespan_s": tr.record["makespan_s"], "success": bool(tr.record["success"]),
                            "transitions": tr.states.size,
                            "at_congested_hop": int((tr.states >= N_STATES).sum())})
        return out
    finally:
        env.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("scenario", help="a bundled name or a .sumocfg (its closures.csv is used if present)")
    p.add_argument("--demand", type=float, default=3.0)
    p.add_argument("--closure-info", default="local")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--episodes", type=int, default=300, help="training episodes per table")
    p.add_argument("--tests", type=int, default=20)
    p.add_argument("--horizon", type=float, default=1800.0)
    p.add_argument("--out", type=Path, help="write the episode records here (CSV)")
    a = p.parse_args()
    path = scenario_path(a.scenario) if a.scenario in BUNDLED else Path(a.scenario)
    closures = path.parent / "closures.csv"
    closures = tuple(read_csv(closures)) if closures.exists() else ()
    base = RunConfig(scenario=path, fleet=3, tasks=6, horizon_s=a.horizon, demand=a.demand,
                     closure_info=a.closure_info, closures=closures,
                     q=replace(SUMO_TRAINING, episodes=a.episodes))
    records = []
    for seed in map(int, a.seeds.split(",")):
        records += run_seed(replace(base, seed=seed), a.tests)
    e = pd.DataFrame(records)
    e["pair"] = e.seed.astype(str) + "/" + e.episode.astype(str)
    if a.out:  # whole or not at all
        write_bytes_atomic(a.out, writer=lambda tmp: e.to_csv(tmp, index=False))
    hop = e[e.strategy == "nexthop"]
    k, n = hop.at_congested_hop.sum(), hop.transitions.sum()
    print(f"nexthop's decisions (learned transitions) at a congested next-hop exit: {k} of {n} "
          f"({k / max(1, n):.1%})")
    for reference in ("nexthop", "base"):
        t = paired_comparison(e, "makespan_s", reference, pair_on="pair")
        cols = ["success", "ratio_gmean", "ratio_low", "ratio_high", "n_paired", "wins", "ties", "losses"]
        print(f"makespan ÷ {reference}, paired on (seed, episode)", t[cols].round(3).to_string(), sep="\n")


if __name__ == "__main__":
    try:
        main()
    except InputError as exc:  # a scenario SUMO refuses, a bad closures.csv: one line, before training
        print(f"congestion_bit.py: error: {exc}", file=sys.stderr)
        sys.exit(2)
