"""Multi-agent warehouse simulation: Q-learning robots, curricula, and a delivery service.

`warehouse.__version__` is the installed package's version (read from its
metadata on first use, so importing the package stays cheap). The PettingZoo
environment is `warehouse.env`, also reachable as `warehouse.warehouse_v0`,
the way PettingZoo's own environments are named.

Importing the package also sets where numba caches the compiled kernels, before any module
imports numba: ``NUMBA_CACHE_DIR`` when it is set, else ``warehouse/numba`` under the user's
cache directory (``$XDG_CACHE_HOME``, else ``~/.cache``), in a subfolder named by a digest of
the compiled core's sources (``warehouse/core/*.py``). Every entry point (the installed
``warehouse`` command, ``make demo``, ``make test``, ``python -m api``) so shares one cache, and
the kernels are compiled once per machine and numba version rather than once per entry point.
The digest is there because numba checks a cached kernel against its own file only: a kernel
that inlines a helper from another core module would otherwise be loaded stale after an edit to
that helper. (A ``NUMBA_CACHE_DIR`` set by hand is used as it is; clear it after editing the core.)
"""

from __future__ import annotations

import os
from typing import Any

__all__ = ["__version__", "numba_cache_dir"]


def _core_digest() -> str:
    """First 12 hex digits of the SHA-256 of the compiled core's sources (names and bytes)."""
    import hashlib

    digest = hashlib.sha256()
    core = os.path.join(os.path.dirname(os.path.abspath(__file__)), "core")
    try:
        names = sorted(n for n in os.listdir(core) if n.endswith(".py"))
        for name in names:
            with open(os.path.join(core, name), "rb") as fh:
                digest.update(name.encode() + b"\0" + fh.read())
    except OSError:  # an unusual install without readable sources: one shared folder
        return "any"
    return digest.hexdigest()[:12]


def numba_cache_dir() -> str:
    """The folder for numba's cache: ``NUMBA_CACHE_DIR``, else the user cache's
    ``warehouse/numba/<digest of the core's sources>``."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return given
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "warehouse", "numba", _core_digest())


os.environ["NUMBA_CACHE_DIR"] = numba_cache_dir()  # read by numba when it is first imported


def __getattr__(name: str) -> Any:
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("warehouse-sim")
        except PackageNotFoundError:  # a source tree that was never installed
            value = "0+unknown"
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module 'warehouse' has no attribute {name!r}")
