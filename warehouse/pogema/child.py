"""The POGEMA side of the bridge: owns one POGEMA 1.3.0 lifelong environment, driven over a pipe.

Run as a file by the POGEMA environment's python (`warehouse.pogema.venv`),
never imported by the project: it imports only the standard library,
pogema, numpy and yaml. One JSON object per line on stdin, one reply per
line on stdout (`warehouse.pogema.bridge` is the other end):

    {"cmd": "reset", "config": PATH, "maps": PATH, "map_name": NAME, "seed": S, "num_agents": N,
     "max_episode_steps": null}
        -> {"positions": [[r, c], ...], "targets": [[r, c], ...], "grid": ["#..", ...],
            "max_episode_steps": 256, "pogema_version": "1.3.0"}
    {"cmd": "step", "actions": [a, ...]}
        -> {"positions": ..., "targets": ..., "done": false, "metrics": {}}
    {"cmd": "targets", "count": K}
        -> {"targets": [[[r, c], ...], ...]}   per agent: its current target, then the next K
    {"cmd": "close"}  -> {"closed": true}, and the script exits

Any failure replies {"error": "..."}. The environment is built the way the
benchmark's evaluator builds it (pogema-toolbox's `MultiMapWrapper`):
``GridConfig`` from the ``environment`` section of ``config.yaml`` with the
instance's seed, agent count and map, the map's text from ``maps.yaml``,
then ``reset(seed=seed)``. Coordinates are POGEMA's with the border cut off
(``ignore_borders=True``): [row, column] of the map text. Actions are
POGEMA's: 0 idle, 1 up, 2 down, 3 left, 4 right. Grid rows use ``#`` for an
obstacle and ``.`` for a free cell.
"""

from __future__ import annotations

import copy
import json
import sys
from typing import Any

Message = dict[str, Any]

SETTINGS_NOT_PASSED = ("name", "with_animation", "use_maps")
"""Keys of config.yaml's environment section that belong to the evaluator, not to GridConfig."""


class Session:
    def __init__(self) -> None:
        self.env: Any = None
        self.n = 0

    def reset(self, msg: Message) -> Message:
        import yaml
        from pogema import GridConfig, pogema_v0

        with open(msg["config"], encoding="utf-8") as fh:
            settings = dict(yaml.safe_load(fh)["environment"])
        with open(msg["maps"], encoding="utf-8") as fh:
            maps = yaml.safe_load(fh)
        name = msg["map_name"]
        if name not in maps:
            raise KeyError(f"map {name!r} is not in {msg['maps']}")
        for key in SETTINGS_NOT_PASSED:
            settings.pop(key, None)
        settings.update(seed=msg["seed"], num_agents=msg["num_agents"], map_name=name, map=maps[name])
        if msg.get("max_episode_steps") is not None:
            settings["max_episode_steps"] = msg["max_episode_steps"]
        # A fresh GridConfig per instance: POGEMA shuffles the config's start and target lists in place.
        config = GridConfig(**settings)
        self.env = pogema_v0(grid_config=config)
        self.env.reset(seed=config.seed)
        self.n = config.num_agents
        grid = self.env.get_obstacles(ignore_borders=True)
        import pogema

        return {**self._state(), "grid": ["".join("#" if v else "." for v in row) for row in grid.tolist()],
                "max_episode_steps": config.max_episode_steps, "pogema_version": pogema.__version__}

    def _state(self) -> Message:
        return {"positions": [[int(x), int(y)] for x, y in self.env.get_agents_xy(ignore_borders=True)],
                "targets": [[int(x), int(y)] for x, y in self.env.get_targets_xy(ignore_borders=True)]}

    def step(self, msg: Message) -> Message:
        if self.env is None:
            raise RuntimeError("step before reset")
        actions = msg["actions"]
        if len(actions) != self.n or any(not isinstance(a, int) or not 0 <= a <= 4 for a in actions):
            raise ValueError(f"actions: need {self.n} integers 0-4, got {actions!r}")
        _, _, terminated, truncated, infos = self.env.step(list(actions))
        done = all(terminated) or all(truncated)
        metrics = {k: float(v) for k, v in infos[0].get("metrics", {}).items()}
        return {**self._state(), "done": done, "metrics": metrics}

    def targets(self, msg: Message) -> Message:
        """Each agent's next targets if it reached every one: POGEMA's draw, on copies of its generators.

        A new target is drawn when an agent stands on its target, so the
        agent's cell then is that target and the sequence does not depend on
        when it gets there. This is `PogemaLifeLong._generate_new_target`
        with the candidate cells converted to arrays once (``choice`` then
        draws the same index from the generator, without converting the
        list on every call); the environment itself is left as it was, and
        the bridge checks every target the environment issues against it.
        """
        if self.env is None:
            raise RuntimeError("targets before reset")
        import numpy as np
        from pogema.generator import generate_from_possible_targets, generate_new_target

        count = int(msg["count"])
        env = self.env.unwrapped
        r = env.grid_config.obs_radius
        possible = env.grid_config.possible_targets_xy
        if possible is not None:
            cells = np.array(possible)

            def draw(rng: Any, cell: tuple[int, int]) -> tuple[int, int]:
                x, y = generate_from_possible_targets(rng, cells, cell)
                return int(x) + r, int(y) + r
        else:
            components = {k: np.array(v) for k, v in env.grid.component_to_points.items()}

            def draw(rng: Any, cell: tuple[int, int]) -> tuple[int, int]:
                x, y = generate_new_target(rng, env.grid.point_to_component, components, cell)
                return int(x), int(y)

        out: list[list[list[int]]] = []
        for i in range(self.n):
            rng = copy.deepcopy(env.random_generators[i])
            x, y = env.grid.finishes_xy[i]
            seq = [(int(x), int(y))]
            for _ in range(count):
                seq.append(draw(rng, seq[-1]))
            out.append([[x - r, y - r] for x, y in seq])
        return {"targets": out}


def main() -> None:
    session = Session()
    commands: dict[str, Any] = {"reset": session.reset, "step": session.step, "targets": session.targets}
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            msg = json.loads(line)
            cmd = msg.get("cmd")
            if cmd == "close":
                reply: Message = {"closed": True}
            elif cmd in commands:
                reply = commands[cmd](msg)
            else:
                reply = {"error": f"unknown command {cmd!r} (expected reset, step, targets or close)"}
        except Exception as exc:  # every failure goes back to the parent, which names the instance
            reply = {"error": f"{type(exc).__name__}: {exc}"}
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()
        if reply.get("closed"):
            return


if __name__ == "__main__":
    main()
