"""Multi-agent warehouse simulation: Q-learning robots, curricula, and a delivery service.

`warehouse.__version__` is the installed package's version. The PettingZoo
environment is `warehouse.env` (also reachable as `warehouse.warehouse_v0`,
the way PettingZoo's own environments are named).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__: str = version("warehouse-sim")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
