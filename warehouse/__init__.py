"""Multi-agent warehouse simulation: Q-learning robots, curricula, and a delivery service.

`warehouse.__version__` is the installed package's version (read from its
metadata on first use, so importing the package stays cheap). The PettingZoo
environment is `warehouse.env`, also reachable as `warehouse.warehouse_v0`,
the way PettingZoo's own environments are named.

Importing the package also sets where numba caches the compiled kernels, before any module
imports numba: ``NUMBA_CACHE_DIR`` when it is set, else ``warehouse/numba`` under the user's
cache directory (``$XDG_CACHE_HOME``, else ``~/.cache``). Every entry point (the installed
``warehouse`` command, ``make demo``, ``make test``, ``python -m api``) so shares one cache, and
the kernels are compiled once per machine and numba version rather than once per entry point.
"""

from __future__ import annotations

import os
from typing import Any

__all__ = ["__version__", "numba_cache_dir"]


def numba_cache_dir() -> str:
    """The folder for numba's cache: ``NUMBA_CACHE_DIR``, else the user cache's ``warehouse/numba``."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return given
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "warehouse", "numba")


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
