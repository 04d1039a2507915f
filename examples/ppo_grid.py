"""Independent PPO with parameter sharing on the grid env, in one file (in the style of CleanRL's ppo.py).

Every agent of every env copy is one slot of a SuperSuit vector env; one actor-critic
(an MLP on the agent's own ``local-grid`` window) acts for all of them, each on its own
observation: decentralised execution, shared parameters. Moves the static world blocks
are masked out of the policy (``infos[agent]["action_mask"]``). Rewards are the env's
(the paper's weights), scaled by ``--reward-scale`` for the value loss.

With ``--baseline DIR`` (a ``pgmarl-sumo paper`` output folder) the trained policy then
acts greedily on that run's test scenarios (``scenarios.json``, the same step cap) and
``--out`` gets ``eval.csv``: the baseline's rows and PPO's, in the paper's columns.
``learning_curve.csv`` holds one row per update.

    pip install -e ".[rl]"
    python examples/ppo_grid.py --smoke
    python examples/ppo_grid.py --seed 0 --baseline runs/paper-0 --out runs/ppo-grid-0
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import pandas as pd
import supersuit as ss
import torch
from torch import nn
from torch.distributions import Categorical

from pgmarl_sumo.grid.env import parallel_env
from pgmarl_sumo.grid.maps import load_scenarios


@dataclass
class Args:
    seed: int = field(default=0, metadata={"help": "seeds torch, the envs' scenarios and the action draws"})
    total_steps: int = field(default=1_000_000, metadata={"help": "agent steps of training (all slots)"})
    num_envs: int = field(default=4, metadata={"help": "copies of the env (each holds every agent)"})
    num_steps: int = field(default=128, metadata={"help": "env steps per copy per rollout"})
    learning_rate: float = field(default=2.5e-4, metadata={"help": "Adam's, annealed linearly to 0"})
    gamma: float = field(default=0.99, metadata={"help": "discount per env step"})
    gae_lambda: float = field(default=0.95, metadata={"help": "λ of the advantage estimate"})
    num_minibatches: int = field(default=4, metadata={"help": "minibatches per epoch"})
    update_epochs: int = field(default=4, metadata={"help": "epochs per rollout"})
    clip_coef: float = field(default=0.2, metadata={"help": "PPO's ratio clip"})
    ent_coef: float = field(default=0.01, metadata={"help": "entropy bonus"})
    vf_coef: float = field(default=0.5, metadata={"help": "value loss weight"})
    max_grad_norm: float = field(default=0.5, metadata={"help": "gradient clip"})
    reward_scale: float = field(default=0.01, metadata={"help": "rewards are multiplied by this to learn"})
    radius: int = field(default=3, metadata={"help": "R of the local-grid observation"})
    max_steps: int = field(default=200, metadata={"help": "the env's step cap (a baseline's is 200)"})
    hidden: int = field(default=128, metadata={"help": "units of each of the two hidden layers"})
    baseline: Path | None = field(default=None, metadata={"help": "a paper output folder to evaluate on"})
    out: Path | None = field(default=None, metadata={"help": "folder for learning_curve.csv and eval.csv"})
    smoke: bool = field(default=False, metadata={"help": "a few hundred steps, to check that it runs"})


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
        args.total_steps, args.num_envs, args.num_steps = 384, 2, 32
    return args


def layer(n_in: int, n_out: int, std: float = np.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    """The shared actor-critic: a flattened observation in, masked action logits and a value out."""

    def __init__(self, n_obs: int, n_actions: int, hidden: int) -> None:
        super().__init__()
        self.body = nn.Sequential(nn.Flatten(), layer(n_obs, hidden), nn.Tanh(), layer(hidden, hidden),
                                  nn.Tanh())
        self.actor = layer(hidden, n_actions, std=0.01)
        self.critic = layer(hidden, 1, std=1.0)

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(self.body(x)).squeeze(-1)

    def act(self, x: torch.Tensor, mask: torch.Tensor, action: torch.Tensor | None = None):
        h = self.body(x)
        dist = Categorical(logits=self.actor(h).masked_fill(~mask, -1e8))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action), dist.entropy(), self.critic(h).squeeze(-1)

    def greedy(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.actor(self.body(x)).masked_fill(~mask, -1e8).argmax(-1)


def masks_of(infos: list[dict]) -> torch.Tensor:
    return torch.tensor(np.stack([i["action_mask"] for i in infos]), dtype=torch.bool)


def train(args: Args) -> tuple[Agent, pd.DataFrame]:
    """PPO on ``num_envs`` copies of the env; returns the actor-critic and the learning curve."""
    torch.manual_seed(args.seed)
    env = parallel_env(obs="local-grid", radius=args.radius, max_steps=args.max_steps)
    n_agents = len(env.possible_agents)
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), args.num_envs, num_cpus=0,
                                base_class="gymnasium")
    slots = args.num_envs * n_agents
    shape = vec.observation_space.shape
    agent = Agent(int(np.prod(shape)), int(vec.action_space.n), args.hidden)
    opt = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)
    obs_b = torch.zeros((args.num_steps, slots, *shape))
    mask_b = torch.zeros((args.num_steps, slots, vec.action_space.n), dtype=torch.bool)
    act_b, logp_b, rew_b, done_b, val_b = (torch.zeros((args.num_steps, slots)) for _ in range(5))
    batch = args.num_steps * slots
    updates = max(1, args.total_steps // batch)
    obs, infos = vec.reset(seed=args.seed)
    obs, mask, done = torch.tensor(obs), masks_of(infos), torch.zeros(slots)
    ret, curve, ended, t0 = np.zeros(slots), [], [], time.perf_counter()
    for update in range(updates):
        for g in opt.param_groups:
            g["lr"] = args.learning_rate * (1.0 - update / updates)
        for t in range(args.num_steps):
            obs_b[t], mask_b[t], done_b[t] = obs, mask, done
            with torch.no_grad():
                action, logp, _, value = agent.act(obs, mask)
            act_b[t], logp_b[t], val_b[t] = action, logp, value
            obs, reward, term, trunc, infos = vec.step(action.numpy())
            ret += reward
            over = np.logical_or(term, trunc)
            ended += [(r, bool(s)) for r, s in zip(ret[over], term[over], strict=True)]
            ret[over] = 0.0
            rew_b[t] = torch.tensor(reward) * args.reward_scale
            obs, mask, done = torch.tensor(obs), masks_of(infos), torch.tensor(over, dtype=torch.float32)
        with torch.no_grad():  # generalised advantage estimation, cut where an episode ended
            next_value, adv, last = agent.value(obs), torch.zeros_like(rew_b), 0.0
            for t in reversed(range(args.num_steps)):
                keep = 1.0 - (done if t == args.num_steps - 1 else done_b[t + 1])
                nv = next_value if t == args.num_steps - 1 else val_b[t + 1]
                delta = rew_b[t] + args.gamma * nv * keep - val_b[t]
                adv[t] = last = delta + args.gamma * args.gae_lambda * keep * last
            returns = adv + val_b
        flat = [x.reshape(batch, *x.shape[2:]) for x in (obs_b, mask_b, act_b, logp_b, adv, returns)]
        b_obs, b_mask, b_act, b_logp, b_adv, b_ret = flat
        size = batch // args.num_minibatches
        for _ in range(args.update_epochs):
            order = torch.randperm(batch)
            for lo in range(0, batch, size):
                i = order[lo:lo + size]
                _, logp, entropy, value = agent.act(b_obs[i], b_mask[i], b_act[i].long())
                ratio = (logp - b_logp[i]).exp()
                a = (b_adv[i] - b_adv[i].mean()) / (b_adv[i].std() + 1e-8)
                pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
                v_loss = 0.5 * ((value - b_ret[i]) ** 2).mean()
                loss = pg - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                opt.step()
        done_now, ended = ended, []
        curve.append({"update": update + 1, "agent_steps": (update + 1) * batch,
                      "wall_s": round(time.perf_counter() - t0, 1), "episodes": len(done_now) // n_agents,
                      "return": np.mean([r for r, _ in done_now]) if done_now else np.nan,
                      "success": np.mean([s for _, s in done_now]) if done_now else np.nan})
    vec.close()
    return agent, pd.DataFrame(curve)


def evaluate(agent: Agent, args: Args) -> pd.DataFrame:
    """PPO's greedy policy on the baseline's test scenarios, in the paper's ``eval.csv`` columns."""
    env = parallel_env(obs="local-grid", radius=args.radius, max_steps=args.max_steps)
    rows = []
    for i, scenario in enumerate(load_scenarios(args.baseline / "scenarios.json")):
        t0, decisions = time.perf_counter(), 0
        obs, infos = env.reset(options={"scenario": scenario})
        while env.agents:
            x = torch.tensor(np.stack([obs[a] for a in env.agents]))
            with torch.no_grad():
                acts = agent.greedy(x, masks_of([infos[a] for a in env.agents])).tolist()
            decisions += int((env.fleet.targets >= 0).sum())
            obs, _, _, _, infos = env.step(dict(zip(env.agents, acts, strict=True)))
        f = env.fleet
        rows.append({"strategy": "ppo", "iteration": i, "total_steps": f.total_steps,
                     "static_collisions": f.static_collisions, "agent_collisions": f.agent_collisions,
                     "collisions": f.static_collisions + f.agent_collisions,
                     "makespan": f.makespan if f.finished else f.t, "success": f.finished,
                     "exec_s": time.perf_counter() - t0, "decisions": decisions})
    return pd.DataFrame(rows)


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    agent, curve = train(args)
    last = curve.iloc[-1]
    print(f"{int(last.agent_steps)} agent steps in {last.wall_s:.0f} s; last update: "
          f"return {last['return']:.1f}, success {last.success:.2f}")
    if args.out is None:
        return
    args.out.mkdir(parents=True, exist_ok=True)
    curve.to_csv(args.out / "learning_curve.csv", index=False)
    if args.baseline is not None:
        ppo = evaluate(agent, args)
        pd.concat([pd.read_csv(args.baseline / "eval.csv"), ppo]).to_csv(args.out / "eval.csv", index=False)
        print(f"PPO on {len(ppo)} baseline scenarios: success {ppo.success.mean():.2f}, "
              f"total steps {ppo.total_steps.mean():.1f}, collisions {ppo.collisions.mean():.2f}")


if __name__ == "__main__":
    main()
