"""The output contract: a folder appears complete or not at all, and nothing else is deleted.

- :func:`check_output` runs before any compute: the location must be writable
  with :data:`MIN_FREE_BYTES` free, and an existing non-empty ``--out`` is
  refused unless ``overwrite`` — and even then only a folder carrying this
  tool's manifest (:func:`is_tool_folder`: more than its ``"tool"``), or a
  file that is a policy file, is replaced. ``.``, the working directory or an
  ancestor of it and ``''`` are always refused.
- :func:`atomic_dir` writes the folder as a temporary sibling with the
  manifest in it and swaps it in at the end; :func:`write_bytes_atomic` does
  the same for one file. Both leave the usual permissions (the umask's).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.files import TOOL, normal_mode
from pgmarl_sumo.core.policy_file import load_policy
from pgmarl_sumo.core.validation import MAX_MANIFEST_BYTES, read_json

MANIFEST = "manifest.json"
#: The commands that write an output folder, as its manifest names them.
COMMANDS: tuple[str, ...] = ("paper", "run", "ablate", "sweep")
#: Free space required at the output location before a command starts (bytes).
MIN_FREE_BYTES = 16 * 2**20


class OutputError(InputError):
    """An output location that cannot or must not be written."""


def is_tool_folder(path: Path) -> bool:
    """Whether ``path`` holds a manifest this tool wrote in full: ``tool``, one of :data:`COMMANDS` and
    a ``version`` (a ``run`` folder from before its manifest named them: ``config`` and the ``versions``
    of the packages, this one's among them)."""
    try:
        manifest = read_json(path / MANIFEST, "manifest", MAX_MANIFEST_BYTES, depth=64)
    except InputError:
        return False
    if not isinstance(manifest, dict) or manifest.get("tool") != TOOL:
        return False
    if manifest.get("command") in COMMANDS and isinstance(manifest.get("version"), str):
        return True
    versions = manifest.get("versions")
    return isinstance(manifest.get("config"), dict) and isinstance(versions, dict) and TOOL in versions


def is_policy_file(path: Path) -> bool:
    """Whether ``path`` is a policy file this tool wrote (:func:`~pgmarl_sumo.core.policy_file.load_policy`
    reads it)."""
    try:
        load_policy(path)
    except InputError:
        return False
    return True


def _existing_ancestor(path: Path) -> Path:
    for p in (path, *path.parents):
        if p.exists() or p.is_symlink():
            return p
    return Path("/")


def check_output(out: str | Path, *, overwrite: bool = False, kind: str = "dir",
                 option: str = "--out", need_bytes: int = MIN_FREE_BYTES,
                 ours: tuple[Callable[[Path], bool], str] = (is_policy_file, "a policy file")) -> Path:
    """Refuse an output location before any compute (see the module docstring); returns the path.

    ``kind`` is ``"dir"`` (a folder the command writes) or ``"file"``; an existing file is replaced only
    with ``overwrite`` and when ``ours`` (a test, and what it accepts) says this tool wrote it.
    """
    if str(out).strip() == "":
        raise OutputError(f"{option}: empty path")
    path = Path(out)
    try:
        full = path.resolve()
    except (RuntimeError, OSError) as exc:  # a symlink loop (RuntimeError before Python 3.13)
        raise OutputError(f"{option} {out}: cannot be resolved ({exc})") from None
    cwd = Path.cwd().resolve()
    if full == cwd or cwd.is_relative_to(full):
        raise OutputError(f"{option} {out}: is the working directory or holds it; name a new folder")
    if path.exists() or path.is_symlink():
        if kind == "dir":
            if not path.is_dir():
                raise OutputError(f"{option} {out}: exists and is not a folder")
            if any(path.iterdir()):
                if not overwrite:
                    raise OutputError(f"{option} {out}: exists and is not empty (--overwrite replaces "
                                      "a folder this tool wrote)")
                if not is_tool_folder(path):
                    raise OutputError(f"{option} {out}: not written by {TOOL} (no {MANIFEST} of ours); "
                                      "refusing to replace it")
        else:
            if path.is_dir():
                raise OutputError(f"{option} {out}: is a folder; name a file")
            test, what = ours
            if not overwrite:
                raise OutputError(f"{option} {out}: exists (--overwrite replaces {what} of ours)")
            if not test(path):
                raise OutputError(f"{option} {out}: not {what} of ours; refusing to replace it")
    base = _existing_ancestor(full.parent)
    if not base.is_dir():
        raise OutputError(f"{option} {out}: {base} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".pgmarl-sumo-probe-", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{option} {out}: cannot write in {base} ({exc.strerror or exc})") from None
    free = shutil.disk_usage(base).free
    if free < need_bytes:
        raise OutputError(f"{option} {out}: only {free / 2**20:.1f} MiB free in {base} "
                          f"(at least {need_bytes / 2**20:g} MiB needed)")
    return path


def manifest_of(command: str, **extra) -> dict:
    """The manifest head every output folder carries: tool, command, package version."""
    from importlib import metadata

    try:
        version = metadata.version(TOOL)
    except metadata.PackageNotFoundError:
        version = "unknown"
    return {"tool": TOOL, "command": command, "version": version, **extra}


@contextmanager
def atomic_dir(path: str | Path, manifest: dict, *, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary sibling folder that replaces ``path`` once the block succeeds.

    ``manifest.json`` (``manifest`` with ``"tool"`` set) is written first. The
    output contract is checked again before the swap (``overwrite`` as given;
    the Python API's ``save`` replaces folders of ours). On an exception the
    temporary folder is removed and ``path`` is untouched.
    """
    path = Path(path)
    check_output(path, overwrite=overwrite, option="output folder", need_bytes=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        normal_mode(tmp, folder=True)
        (tmp / MANIFEST).write_text(json.dumps({**manifest, "tool": TOOL}, indent=1, default=str))
        yield tmp
        check_output(path, overwrite=overwrite, option="output folder", need_bytes=0)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if exc.filename is None:  # a write that found the disk full says which output it was
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if path.exists():
        old = path.parent / f"{tmp.name}.old"
        os.replace(path, old)
    os.replace(tmp, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
