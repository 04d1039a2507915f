"""Compiled kernels' disk cache: the user's cache folder, never the installed package.

numba's default cache sits beside the source file, inside site-packages for an
installed package, where an uninstall leaves it behind as a stray folder that
then shadows the next install. :func:`cached_njit` is ``numba.njit(cache=True)``
with the cache in ``$XDG_CACHE_HOME/pgmarl-sumo/numba`` (``~/.cache`` by default),
unless ``NUMBA_CACHE_DIR`` names another; numba's global setting is left as it was.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from pathlib import Path

import numba


def cache_dir() -> Path:
    """Where the compiled kernels are kept: ``NUMBA_CACHE_DIR``, else the user's cache folder."""
    if numba.config.CACHE_DIR:
        return Path(numba.config.CACHE_DIR)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pgmarl-sumo" / "numba"


def cached_njit(fn: Callable | None = None, *, parallel: bool = False) -> Callable:
    """``numba.njit(cache=True, parallel=parallel)``, cached in :func:`cache_dir`; ``@cached_njit`` or
    ``@cached_njit(parallel=True)``."""
    if fn is None:
        return functools.partial(cached_njit, parallel=parallel)
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(cache_dir())
    try:
        return numba.njit(cache=True, parallel=parallel)(fn)
    finally:
        numba.config.CACHE_DIR = previous
