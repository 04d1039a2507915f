"""Policy files: Q-tables as a ``.npz`` of plain arrays plus JSON metadata.

The file holds ``q`` (``agents × 144 × 5`` float64, finite, at least one
agent) and ``meta`` (a JSON object): format version, the Q-learning and
reward configs, and where the policy was trained. It is read with
``allow_pickle=False``, at most :data:`MAX_POLICY_BYTES` of it; each member's
expanded size and each array header's shape are checked before anything is
expanded, so a small file cannot claim gigabytes.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.files import write_bytes_atomic
from pgmarl_sumo.core.observation import N_STATES
from pgmarl_sumo.core.qtable import QConfig, QTable, config_dict
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import N_ACTIONS
from pgmarl_sumo.core.validation import read_limited

FORMAT_VERSION = 1
#: Most agents (Q-tables) a policy file may hold.
MAX_AGENTS = 1000
_TABLE_BYTES = N_STATES * N_ACTIONS * 8
#: Largest expanded member of a policy file (``q`` of MAX_AGENTS tables plus headers).
MAX_MEMBER_BYTES = MAX_AGENTS * _TABLE_BYTES + 2**16
#: Largest policy file read (its members are stored uncompressed).
MAX_POLICY_BYTES = 2 * MAX_MEMBER_BYTES


def save_policy(path: str | Path, policy: QTable, rewards: RewardConfig, trained_on: str) -> None:
    """Write ``policy`` atomically to ``path`` (a ``.npz``)."""
    meta = {"format_version": FORMAT_VERSION, "trained_on": trained_on,
            **config_dict(policy.cfg, rewards)}

    def write(tmp: Path) -> None:
        with tmp.open("wb") as fh:  # a file object: np.savez appends ".npz" to a name that lacks it
            np.savez(fh, q=policy.q, meta=np.array(json.dumps(meta)))

    write_bytes_atomic(path, writer=write)


def _check_member(z: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> None:
    """Refuse a member that expands past :data:`MAX_MEMBER_BYTES`, or an array whose header claims more
    bytes than the member holds, before numpy allocates it."""
    if info.file_size > MAX_MEMBER_BYTES:
        raise InputError(f"{path}: member {info.filename} expands to {info.file_size} bytes "
                         f"(a policy of {MAX_AGENTS} agents is at most {MAX_MEMBER_BYTES})")
    if not info.filename.endswith(".npy"):
        return
    with z.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        header = np.lib.format.read_array_header_2_0 if version >= (2, 0) else \
            np.lib.format.read_array_header_1_0
        shape, _, dtype = header(fh)
        if dtype.hasobject:
            raise InputError(f"{path}: not a pgmarl-sumo policy file (member {info.filename} holds pickled "
                             "objects, which are never loaded)")
        claimed = math.prod(shape) * dtype.itemsize
        if claimed > info.file_size - fh.tell():
            raise InputError(f"{path}: member {info.filename}: its header claims {claimed} bytes of "
                             f"{dtype}, the member holds {info.file_size - fh.tell()}")


def _read(path: Path) -> tuple[np.ndarray, object]:
    data = io.BytesIO(read_limited(path, "policy file", MAX_POLICY_BYTES))
    with zipfile.ZipFile(data) as z:
        for info in z.infolist():
            _check_member(z, info, path)
    data.seek(0)
    with np.load(data, allow_pickle=False) as arrays:
        q = np.array(arrays["q"], dtype=np.float64)
        meta = json.loads(str(arrays["meta"][()]))
    return q, meta


def load_policy(path: str | Path) -> tuple[QTable, dict]:
    """Read a policy file; returns its tables and its metadata.

    Raises :class:`InputError` naming the file and field when it is missing,
    not a policy file, of another format version, or inconsistent.
    """
    path = Path(path)
    try:
        q, meta = _read(path)
    except InputError:
        raise
    except Exception as exc:  # any byte string: a zip, npy or JSON error of any kind
        why = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
        raise InputError(f"{path}: not a pgmarl-sumo policy file ({why})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{path}: meta: must be a JSON object, not {type(meta).__name__}")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise InputError(f"{path}: format_version {version!r} is not {FORMAT_VERSION}")
    if q.ndim != 3 or q.shape[1:] != (N_STATES, N_ACTIONS) or not 1 <= q.shape[0] <= MAX_AGENTS:
        raise InputError(f"{path}: q has shape {q.shape}, expected (agents, {N_STATES}, {N_ACTIONS}) "
                         f"with 1 to {MAX_AGENTS} agents")
    if not np.isfinite(q).all():
        raise InputError(f"{path}: q holds {int((~np.isfinite(q)).sum())} NaN or infinite values")
    try:
        cfg = QConfig(**meta["q"])
        RewardConfig(**meta["rewards"])
    except (KeyError, TypeError, ValueError) as exc:
        problem = " ".join(str(exc).split())  # a key with a line break stays on the one line
        raise InputError(f"{path}: metadata does not match this version ({problem})") from None
    return QTable(q, cfg), meta
