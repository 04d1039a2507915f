"""The compiled kernels cache in the user's cache folder, never beside the installed sources."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_kernels_cache_in_the_users_cache_folder_and_leave_numbas_setting_alone(tmp_path):
    code = (
        "import numba, numpy as np\n"
        "from pgmarl_sumo.grid import kernel\n"
        "from pgmarl_sumo.sumo import hop_kernel\n"
        "kernel._sign(0.5, 0.1)\n"
        "print(repr(numba.config.CACHE_DIR))\n"
        "print(kernel._sign._cache._cache_path)\n"
        "print(hop_kernel.decide._cache._cache_path)\n"
    )
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path)}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env,
                         cwd=tmp_path).stdout.splitlines()
    assert out[0] == "''"
    assert all(Path(p).is_relative_to(tmp_path / "pgmarl-sumo" / "numba") for p in out[1:])
    assert list((tmp_path / "pgmarl-sumo" / "numba").rglob("*.nbi"))
    assert not list((ROOT / "pgmarl_sumo").rglob("*.nbi"))
