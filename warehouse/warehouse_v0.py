"""The warehouse environment under a PettingZoo-style versioned name.

    from warehouse import warehouse_v0
    env = warehouse_v0.parallel_env(render_mode="ansi")   # ParallelEnv
    aec = warehouse_v0.env()                              # AECEnv

Same arguments as `warehouse.env.parallel_env` / `warehouse.env.env`.
"""

from warehouse.env import WarehouseEnv, env, parallel_env

__all__ = ["WarehouseEnv", "env", "parallel_env"]
