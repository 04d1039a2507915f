"""Independent PPO with parameter sharing on SumoFleetEnv, in one file (in the style of CleanRL's ppo.py).

One actor-critic (an MLP on the one-hot of the agent's ``MultiDiscrete`` observation) acts
for every fleet vehicle when it decides (``infos[agent]["acting"]``), masked to the moves it
can drive. A transition runs from one decision of an agent to its next, its reward what
the agent was paid in between, discounted by ``gamma ** duration_s`` (a semi-MDP: one
decision may span a long edge). A service ending cuts the bootstrap, as in the tabular
learner; a decision still open at the horizon is not learned from. Updates come after
whole episodes, once ``--decisions-per-update`` transitions are in.

With ``--baseline DIR`` (a ``pgmarl-sumo run`` output folder) the env takes that run's
configuration, and the trained policy then acts greedily on the run's own episodes
(``reset(options={"episode": k})``); ``--out`` gets ``episodes.csv``: the run's rows and
PPO's, in ``run``'s columns. ``learning_curve.csv`` holds one row per training episode.

    pip install -e ".[rl]"
    python examples/ppo_sumo.py --smoke
    python examples/ppo_sumo.py --seed 0 --baseline runs/district10-0 --out runs/ppo-sumo-0
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from torch import nn
from torch.distributions import Categorical

from pgmarl_sumo.runs.sumo_run import config_from_manifest
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo.env import OBS_NVEC, SumoFleetEnv

RECORD = ("tasks_done", "success", "makespan_s", "distance_m", "decisions", "conflicts", "collisions",
          "teleports", "fleet_lost")


@dataclass
class Args:
    seed: int = field(default=0, metadata={"help": "seeds torch, the training episodes and the draws"})
    total_decisions: int = field(default=30_000, metadata={"help": "agent decisions of training"})
    decisions_per_update: int = field(default=512, metadata={"help": "transitions per update (at least)"})
    learning_rate: float = field(default=3e-4, metadata={"help": "Adam's, annealed linearly to 0"})
    gamma: float = field(default=0.995, metadata={"help": "discount per simulated second"})
    gae_lambda: float = field(default=0.95, metadata={"help": "λ of the advantage estimate (per decision)"})
    num_minibatches: int = field(default=4, metadata={"help": "minibatches per epoch"})
    update_epochs: int = field(default=4, metadata={"help": "epochs per update"})
    clip_coef: float = field(default=0.2, metadata={"help": "PPO's ratio clip"})
    ent_coef: float = field(default=0.01, metadata={"help": "entropy bonus"})
    vf_coef: float = field(default=0.5, metadata={"help": "value loss weight"})
    max_grad_norm: float = field(default=0.5, metadata={"help": "gradient clip"})
    reward_scale: float = field(default=0.01, metadata={"help": "rewards are multiplied by this to learn"})
    hidden: int = field(default=64, metadata={"help": "units of each of the two hidden layers"})
    fleet: int = field(default=3, metadata={"help": "vehicles (without --baseline)"})
    tasks: int = field(default=6, metadata={"help": "tasks per episode (without --baseline)"})
    horizon: float = field(default=900.0, metadata={"help": "episode horizon in s (without --baseline)"})
    baseline: Path | None = field(default=None, metadata={"help": "a run output folder to evaluate on"})
    out: Path | None = field(default=None, metadata={"help": "folder of learning_curve.csv, episodes.csv"})
    smoke: bool = field(default=False, metadata={"help": "a few hundred decisions, to check that it runs"})


def parse_args() -> Args:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.type == "bool":
            ap.add_argument(flag, action="store_true", help=f.metadata["help"])
        else:
            kind = {"int": int, "float": float}.get(f.type, Path)
            ap.add_argument(flag, type=kind, default=f.default, help=f.metadata["help"])
    args = Args(**vars(ap.parse_args()))
    if args.smoke:
        args.total_decisions, args.decisions_per_update, args.horizon = 200, 100, 300.0
    return args


def layer(n_in: int, n_out: int, std: float = np.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    """The shared actor-critic on the one-hot observation."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.offsets = torch.tensor(np.concatenate(([0], np.cumsum(OBS_NVEC)[:-1])))
        n_in = int(OBS_NVEC.sum())
        self.body = nn.Sequential(layer(n_in, hidden), nn.Tanh(), layer(hidden, hidden), nn.Tanh())
        self.actor = layer(hidden, 5, std=0.01)
        self.critic = layer(hidden, 1, std=1.0)

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        x = torch.zeros((obs.shape[0], int(OBS_NVEC.sum())))
        return x.scatter_(1, obs + self.offsets, 1.0)

    def act(self, obs: torch.Tensor, mask: torch.Tensor, action: torch.Tensor | None = None, greedy=False):
        h = self.body(self.encode(obs))
        logits = self.actor(h).masked_fill(~mask, -1e8)
        dist = Categorical(logits=logits)
        if action is None:
            action = logits.argmax(-1) if greedy else dist.sample()
        return action, dist.log_prob(action), dist.entropy(), self.critic(h).squeeze(-1)


class Buffer:
    """Decision transitions of whole episodes: each closed by the agent's next decision, by a service
    ending or by the end of the episode (``cut``: not learned from)."""

    def __init__(self) -> None:
        self.obs, self.mask, self.action, self.logp, self.value = [], [], [], [], []
        self.reward, self.duration, self.next, self.terminal, self.cut = [], [], [], [], []
        self.open: dict[str, int] = {}

    def __len__(self) -> int:
        return len(self.obs)

    def add(self, agent: str, obs, mask, action: int, logp: float, value: float, duration: float) -> None:
        if agent in self.open:  # its previous decision ends here
            i = self.open.pop(agent)
            self.next[i], self.duration[i] = len(self.obs), duration
        self.open[agent] = len(self.obs)
        for lst, x in ((self.obs, obs), (self.mask, mask), (self.action, action), (self.logp, logp),
                       (self.value, value), (self.reward, 0.0), (self.duration, 0.0), (self.next, -1),
                       (self.terminal, False), (self.cut, False)):
            lst.append(x)

    def pay(self, agent: str, reward: float, terminal: bool) -> None:
        if agent in self.open:
            self.reward[self.open[agent]] += reward
            if terminal:
                self.terminal[self.open.pop(agent)] = True

    def end_episode(self) -> None:
        for i in self.open.values():
            self.cut[i] = True
        self.open = {}

    def advantages(self, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
        value, reward = np.array(self.value), np.array(self.reward)
        adv = np.zeros(len(self))
        for i in reversed(range(len(self))):
            if self.cut[i]:
                continue
            j, disc = self.next[i], gamma ** self.duration[i]
            if self.terminal[i] or j < 0:
                adv[i] = reward[i] - value[i]
            else:
                adv[i] = reward[i] + disc * value[j] - value[i] + disc * lam * adv[j]
        return adv, adv + value


def update(agent: Agent, opt, buf: Buffer, args: Args) -> None:
    adv, ret = buf.advantages(args.gamma, args.gae_lambda)
    keep = ~np.array(buf.cut)
    obs = torch.tensor(np.array(buf.obs)[keep])
    mask = torch.tensor(np.array(buf.mask)[keep], dtype=torch.bool)
    act, logp0 = torch.tensor(np.array(buf.action)[keep]), torch.tensor(np.array(buf.logp)[keep])
    adv, ret = torch.tensor(adv[keep], dtype=torch.float32), torch.tensor(ret[keep], dtype=torch.float32)
    n = len(obs)
    size = max(1, n // args.num_minibatches)
    for _ in range(args.update_epochs):
        order = torch.randperm(n)
        for lo in range(0, n, size):
            i = order[lo:lo + size]
            _, logp, entropy, value = agent.act(obs[i], mask[i], act[i])
            ratio = (logp - logp0[i]).exp()
            a = (adv[i] - adv[i].mean()) / (adv[i].std() + 1e-8) if len(i) > 1 else adv[i]
            pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
            v_loss = 0.5 * ((value - ret[i]) ** 2).mean()
            loss = pg - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
            opt.step()


def policy_step(agent: Agent, env: SumoFleetEnv, obs: dict, infos: dict, greedy: bool = False):
    """The deciding agents' actions, with what PPO keeps of each: (agent, obs, mask, action, logp, value)."""
    acting = [a for a in env.agents if infos[a]["acting"]]
    if not acting:
        return {}, []
    o = np.stack([obs[a] for a in acting])
    m = np.stack([infos[a]["action_mask"].astype(bool) for a in acting])
    with torch.no_grad():
        action, logp, _, value = agent.act(torch.tensor(o), torch.tensor(m), greedy=greedy)
    rows = list(zip(acting, o, m, action.tolist(), logp.tolist(), value.tolist(), strict=True))
    return dict(zip(acting, action.tolist(), strict=True)), rows


def train(args: Args, cfg: RunConfig) -> tuple[Agent, pd.DataFrame]:
    torch.manual_seed(args.seed)
    agent = Agent(args.hidden)
    opt = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)
    env = SumoFleetEnv(cfg)
    curve, buf, decisions, episode, t0 = [], Buffer(), 0, 0, time.perf_counter()
    obs, infos = env.reset(seed=args.seed)
    ret = 0.0
    while decisions < args.total_decisions:
        actions, rows = policy_step(agent, env, obs, infos)
        for a, o, m, act, logp, value in rows:
            buf.add(a, o, m, act, logp, value, infos[a]["duration_s"])
        decisions += len(rows)
        obs, rewards, terms, truncs, infos = env.step(actions)
        for a, r in rewards.items():
            ret += r
            buf.pay(a, r * args.reward_scale, infos[a]["subtask_done"] or terms[a])
        if env.agents:
            continue
        buf.end_episode()
        record = env.result
        curve.append({"episode": episode, "decisions": decisions,
                      "wall_s": round(time.perf_counter() - t0, 1), "return": ret / cfg.fleet,
                      **{k: record[k] for k in ("tasks_done", "success", "makespan_s")}})
        episode, ret = episode + 1, 0.0
        if len(buf) >= args.decisions_per_update or decisions >= args.total_decisions:
            for g in opt.param_groups:
                g["lr"] = args.learning_rate * max(0.0, 1.0 - decisions / args.total_decisions)
            update(agent, opt, buf, args)
            buf = Buffer()
        obs, infos = env.reset()
    env.close()
    return agent, pd.DataFrame(curve)


def evaluate(agent: Agent, cfg: RunConfig) -> pd.DataFrame:
    """PPO's greedy policy on the run's own episodes, in ``run``'s ``episodes.csv`` columns."""
    env = SumoFleetEnv(cfg)
    rows = []
    for k in range(cfg.episodes):
        obs, infos = env.reset(options={"episode": k})
        while env.agents:
            actions, _ = policy_step(agent, env, obs, infos, greedy=True)
            obs, _, _, _, infos = env.step(actions)
        job = env.episode.job
        rows.append({"strategy": "ppo", "episode": k, "seed": job.seed, "n_vehicles": cfg.fleet,
                     **{key: env.result[key] for key in RECORD}})
    env.close()
    return pd.DataFrame(rows)


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    if args.baseline is not None:
        cfg = config_from_manifest(args.baseline / "manifest.json")
    else:
        cfg = RunConfig(scenario="district10", fleet=args.fleet, tasks=args.tasks, horizon_s=args.horizon)
    agent, curve = train(args, cfg)
    tail = curve.tail(10)
    print(f"{len(curve)} episodes, {int(curve.decisions.iloc[-1])} decisions "
          f"in {curve.wall_s.iloc[-1]:.0f} s; "
          f"last 10 episodes: tasks done {tail.tasks_done.mean():.1f}/{cfg.tasks}, "
          f"success {tail.success.mean():.2f}")
    if args.out is None:
        return
    args.out.mkdir(parents=True, exist_ok=True)
    curve.to_csv(args.out / "learning_curve.csv", index=False)
    if args.baseline is not None:
        ppo = evaluate(agent, cfg)
        base = pd.read_csv(args.baseline / "episodes.csv")
        pd.concat([base, ppo]).to_csv(args.out / "episodes.csv", index=False)
        print(f"PPO on the run's {len(ppo)} episodes: success {ppo.success.mean():.2f}, "
              f"makespan {ppo.makespan_s.mean():.0f} s")


if __name__ == "__main__":
    main()
