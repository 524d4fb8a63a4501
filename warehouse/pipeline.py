"""The warehouse in PettingZoo's standard training pipeline (SuperSuit 3.x), for deep-RL learners.

``black_death_v3`` → ``pettingzoo_env_to_vec_env_v1`` → ``concat_vec_envs_v1`` over the
``observation="flat"`` env. Needs SuperSuit (in the ``test`` and ``deep`` extras); nothing
else in the package imports this module.

SuperSuit 3.11.0 (the newest release) has a bug that stops the chain at the end of our
first episode: its ``black_death_v3`` ends an episode only when every robot is terminated
*and* truncated on the same tick, which never happens (a robot is one or the other), so it
never reports the episode done, the vector env never resets, and the next step reaches an
env with no robot left. Upstream fixed it after that release (``|`` for ``&``, SuperSuit
pull request 265); `black_death_v3` here is SuperSuit's wrapper with that fix applied and
is the same wrapper once a release carries it.
"""

from __future__ import annotations

from typing import Any

import supersuit
from supersuit.multiagent_wrappers.black_death import black_death_par
from supersuit.utils.wrapper_chooser import WrapperChooser

from warehouse.env import parallel_env


class _BlackDeath(black_death_par):  # type: ignore[misc]
    """SuperSuit's black-death wrapper: robots that left the floor observe zeros and earn 0
    until the episode is over; terminations and truncations are per episode (every robot
    True on the tick the last one leaves), with upstream's end-of-episode fix."""

    def step(self, actions: dict[str, Any]) -> tuple[Any, ...]:
        observations, rewards, terminations, truncations, infos = super().step(actions)
        if self.agents and not self.env.agents:
            # Every robot has left (terminated or truncated): what the fixed release returns.
            done = dict.fromkeys(self.agents, True)
            self.agents.clear()
            return observations, rewards, done, done, infos
        return observations, rewards, terminations, truncations, infos


black_death_v3 = WrapperChooser(parallel_wrapper=_BlackDeath)
"""``supersuit.black_death_v3`` with the end-of-episode fix (module docstring)."""


def supersuit_vec_env(copies: int = 8, base_class: str = "gymnasium", **env_kwargs: Any) -> Any:
    """`copies` warehouses as one vector env with one slot per robot, through SuperSuit.

    Slot ``c · robots + i`` is robot ``i`` of copy ``c``. ``reset(seed=s)`` seeds copy ``c``
    with ``s + c``; a copy whose episode is over resets itself unseeded (continuing its
    generator) and returns the new episode's first observation, the last one going to
    ``infos[slot]["terminal_observation"]``. `base_class` as in
    ``supersuit.concat_vec_envs_v1`` (``"gymnasium"`` or ``"stable_baselines3"``);
    `env_kwargs` go to `warehouse.env.parallel_env`, with ``observation="flat"``.
    """
    if copies < 1:
        raise ValueError(f"copies: must be at least 1, got {copies}")
    env_kwargs.setdefault("observation", "flat")
    env = black_death_v3(parallel_env(**env_kwargs))
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
    # num_cpus=0: every copy steps in this process.
    return supersuit.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class=base_class)
