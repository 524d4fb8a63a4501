"""Multi-agent warehouse simulation: Q-learning robots, curricula, and a delivery service.

`warehouse.__version__` is the installed package's version (read from its
metadata on first use, so importing the package stays cheap). The PettingZoo
environment is `warehouse.env`, also reachable as `warehouse.warehouse_v0`,
the way PettingZoo's own environments are named.
"""

from __future__ import annotations

from typing import Any

__all__ = ["__version__"]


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
