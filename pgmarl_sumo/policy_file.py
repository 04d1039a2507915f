"""Policy files: Q-tables as a ``.npz`` of plain arrays plus JSON metadata.

The file holds ``q`` (``agents × 144 × 5`` float64) and ``meta`` (a JSON
string): format version, the Q-learning and reward configs, and where the
policy was trained. It is read with ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from pgmarl_sumo.errors import InputError
from pgmarl_sumo.observation import N_STATES
from pgmarl_sumo.policies import QPolicy
from pgmarl_sumo.qlearning import QConfig, config_dict
from pgmarl_sumo.rewards import RewardConfig
from pgmarl_sumo.topology import N_ACTIONS

FORMAT_VERSION = 1


def save_policy(path: str | Path, policy: QPolicy, rewards: RewardConfig, trained_on: str) -> None:
    """Write ``policy`` atomically to ``path`` (a ``.npz``)."""
    path = Path(path)
    meta = {"format_version": FORMAT_VERSION, "trained_on": trained_on,
            **config_dict(policy.cfg, rewards)}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".npz", dir=path.parent)
    os.close(fd)
    try:
        np.savez(tmp, q=policy.q, meta=np.array(json.dumps(meta)))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_policy(path: str | Path) -> tuple[QPolicy, dict]:
    """Read a policy file; returns the policy and its metadata.

    Raises :class:`InputError` naming the file and field when it is missing,
    not a policy file, of another format version, or inconsistent.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            q = np.array(data["q"], dtype=np.float64)
            meta = json.loads(str(data["meta"]))
    except FileNotFoundError:
        raise InputError(f"{path}: policy file not found") from None
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: not a pgmarl-sumo policy file ({exc})") from None
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise InputError(f"{path}: format_version {version!r} is not {FORMAT_VERSION}")
    if q.ndim != 3 or q.shape[1:] != (N_STATES, N_ACTIONS):
        raise InputError(f"{path}: q has shape {q.shape}, expected (agents, {N_STATES}, {N_ACTIONS})")
    try:
        cfg = QConfig(**meta["q"])
        RewardConfig(**meta["rewards"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: metadata does not match this version ({exc})") from None
    return QPolicy(q, cfg), meta
