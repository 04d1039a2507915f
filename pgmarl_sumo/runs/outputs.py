"""The output contract: a folder appears complete or not at all, and nothing else is deleted.

- :func:`check_output` runs before any compute: the location must be writable
  with :data:`MIN_FREE_BYTES` free, and an existing non-empty ``--out`` is
  refused unless ``overwrite`` — and even then only a folder carrying this
  tool's manifest (:func:`is_tool_folder`: more than its ``"tool"``), or a
  file that is a policy file, is replaced. ``.``, the working directory or an
  ancestor of it and ``''`` are always refused.
- :func:`output_lock` makes one process the owner of an output location
  before any compute: a lock file beside it, taken with ``flock`` (the kernel
  releases it when the process dies), so a second run into it is refused at
  once, naming the pid that holds it; the owner removes what a killed write
  into the location left behind.
- :func:`atomic_dir` writes the folder as a temporary sibling with the
  manifest in it and swaps it in at the end; :func:`write_bytes_atomic` does
  the same for one file. Both leave the usual permissions (the umask's); a
  write that fails names the location (a full disk says where).
"""

from __future__ import annotations

import fcntl
import glob
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.files import TOOL, is_temporary_sibling, normal_mode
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


#: The output locations whose lock this process holds, and how many claims of each are open.
_HELD: dict[str, int] = {}
#: The name :func:`tempfile.mkdtemp` gives :func:`atomic_dir`'s folder after ``.NAME.``, and its ``.old``.
_TEMPORARY_FOLDER = re.compile(r"[a-z0-9_]{8}(\.old)?")


def lock_file(out: str | Path) -> Path:
    """The lock file of output location ``out``: ``.NAME.lock`` beside it."""
    out = Path(out)
    return out.parent / f".{out.name}.lock"


def _holder(fd: int) -> str:
    """Who holds the lock, as its file says (``pid N``)."""
    try:
        text = os.pread(fd, 200, 0).decode(errors="replace").split()
    except OSError:
        text = []
    return f"pid {text[-1]}" if len(text) >= 2 and text[-2] == "pid" else "another process"


@contextmanager
def output_lock(out: str | Path, option: str = "--out") -> Iterator[Path]:
    """Own output location ``out`` for the block (see the module docstring); a nested claim of the same
    location in this process is the same claim. Folders made for the lock file are removed with it."""
    out = Path(out)
    key = os.path.abspath(out)
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield out
        finally:
            _HELD[key] -= 1
        return
    made = [p for p in (out.parent, *out.parent.parents) if not p.exists()]
    out.parent.mkdir(parents=True, exist_ok=True)
    lock = lock_file(out)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            for folder in made:
                _remove_empty(folder)
            raise OutputError(f"{option} {out}: in use by another run ({holder}, lock {lock}); wait for it "
                              "to end or choose another location") from None
        try:  # its last owner may have removed the file between our open and our lock
            if os.stat(lock).st_ino == os.fstat(fd).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{TOOL} pid {os.getpid()}\n".encode())
        _HELD[key] = 1
        remove_stale_temporaries(out)
        yield out
    finally:
        _HELD.pop(key, None)
        lock.unlink(missing_ok=True)  # still ours: we hold its lock
        os.close(fd)
        for folder in made:
            _remove_empty(folder)


def _remove_empty(folder: Path) -> None:
    try:
        folder.rmdir()
    except OSError:  # not empty (the command wrote into it), or gone
        pass


def remove_stale_temporaries(out: str | Path) -> None:
    """Remove the temporary siblings of ``out`` that a killed write left: :func:`atomic_dir`'s folders
    (empty, or holding a manifest of ours) and :func:`write_bytes_atomic`'s files. Only the owner of the
    location (:func:`output_lock`) may call this: nobody else can be writing them."""
    out = Path(out)
    for sibling in out.parent.glob(f".{glob.escape(out.name)}.*"):
        rest = sibling.name[len(out.name) + 2:]
        if sibling.is_dir() and not sibling.is_symlink() and _TEMPORARY_FOLDER.fullmatch(rest) and (
                is_tool_folder(sibling) or not any(sibling.iterdir())):
            shutil.rmtree(sibling)
        elif sibling.is_file() and is_temporary_sibling(sibling.name):
            sibling.unlink()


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
