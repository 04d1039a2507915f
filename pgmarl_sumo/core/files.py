"""Files that appear whole or not at all: a temporary sibling and a rename, the usual permissions.

The one primitive every writer of the project uses (policy files, executor results,
output folders); it never deletes anything but its own temporary file.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

#: The tool's name, as its manifests and work folders carry it.
TOOL = "pgmarl-sumo"


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def normal_mode(path: Path, *, folder: bool) -> None:
    """Give ``path`` the permissions a plain ``open``/``mkdir`` would (0666/0777 less the umask)."""
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


#: the name of :func:`write_bytes_atomic`'s temporary sibling: ``.NAME.``, mkstemp's 8 characters, NAME's
#: suffix
_TEMPORARY_SIBLING = re.compile(r"\.(?P<name>.+)\.[a-z0-9_]{8}(?P<suffix>\.[^.]+)")


def is_temporary_sibling(name: str) -> bool:
    """Whether ``name`` is that of a temporary file :func:`write_bytes_atomic` writes before its rename."""
    m = _TEMPORARY_SIBLING.fullmatch(name)
    return m is not None and m["name"].endswith(m["suffix"])


def write_bytes_atomic(path: str | Path, data: bytes | None = None, *, writer=None) -> None:
    """Write ``path`` through a temporary sibling and a rename (``writer(tmp_path)`` or ``data``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        if writer is not None:
            writer(Path(tmp))
        else:
            Path(tmp).write_bytes(data or b"")
        normal_mode(Path(tmp), folder=False)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        if exc.filename is None:  # a write that found the disk full says which file it was
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise

