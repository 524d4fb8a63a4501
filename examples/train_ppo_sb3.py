"""PPO (Stable-Baselines3) on the warehouse through PettingZoo's SuperSuit pipeline.

One policy shared by every robot (parameter sharing), trained on the flat observation
(`warehouse.observation`) of ``parallel_env(observation="flat")`` through
``black_death_v3`` → ``pettingzoo_env_to_vec_env_v1`` → ``concat_vec_envs_v1``
(`warehouse.pipeline`), first on stage 3 with the stage-4 robot count (a curriculum,
as the tabular TL+CL runs have), then on stage 4. Then greedy evaluation the way
``warehouse evaluate`` does it: stage-4 episodes seeded apart from training, robot-level
success = delivered, back at the desk, no collision, within the step limit.

    pip install -e '.[deep]'        # stable-baselines3 (brings torch) and supersuit
    python examples/train_ppo_sb3.py --timesteps 1000000 --out ppo_warehouse.zip
    python examples/train_ppo_sb3.py --load ppo_warehouse.zip --eval-episodes 200   # evaluate only

Greedy here is the argmax of the policy's action logits over the moves the env's action
mask allows (``infos[agent]["action_mask"]``); the argmax over all four moves is
reported beside it.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize
from tqdm import tqdm

from warehouse.env import WarehouseEnv
from warehouse.evaluation import Evaluation, evaluation_rng
from warehouse.pipeline import supersuit_vec_env
from warehouse.sim import SUCCESS, WarehouseConfig


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=1_000_000,
                   help="robot-steps of training in all (default 1,000,000)")
    p.add_argument("--stage3-share", type=float, default=0.3,
                   help="share of the timesteps spent on stage 3 before stage 4 (0: stage 4 only)")
    p.add_argument("--copies", type=int, default=8, help="warehouses stepped together (default 8)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--eval-episodes", type=int, default=200, help="greedy stage-4 episodes (default 200)")
    p.add_argument("--eval-seed", type=int, default=0, help="evaluation seed, as warehouse evaluate --seed")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--out", default="ppo_warehouse.zip", help="where to save the model")
    p.add_argument("--load", default=None, help="skip training: evaluate this saved model")
    p.add_argument("--json", action="store_true", help="print the evaluation as JSON")
    return p.parse_args()


class GymnasiumToSB3(VecEnv):
    """Stable-Baselines3's VecEnv interface over SuperSuit's gymnasium-style vector env.

    SuperSuit's own ``base_class="stable_baselines3"`` wrapper fails on Stable-Baselines3
    2.x as soon as a seed is set (it forwards ``seed()`` to a vector env that has none), so
    the chain ends with ``base_class="gymnasium"`` and this adapter. Time-limit ends are
    not marked ``TimeLimit.truncated``: black death reports one done flag per episode, so a
    truncated robot cannot be told from a finished one; the observation carries the time.
    """

    def __init__(self, venv: object) -> None:
        self.venv = venv
        super().__init__(venv.num_envs, venv.observation_space, venv.action_space)

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        observations, self.reset_infos = self.venv.reset(seed=seed)
        self._reset_seeds()
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        observations, rewards, terminations, truncations, infos = self.venv.step(self._actions)
        dones = np.logical_or(terminations, truncations)
        return observations, rewards, dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: object = None) -> list:
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: object, indices: object = None) -> None:
        raise AttributeError(f"set_attr: not supported ({attr_name})")

    def env_method(self, method_name: str, *args: object, indices: object = None, **kw: object) -> list:
        raise AttributeError(f"env_method: not supported ({method_name})")

    def env_is_wrapped(self, wrapper_class: type, indices: object = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class Progress(BaseCallback):
    """A tqdm bar over robot-steps with the mean return of the last 100 robot-episodes."""

    def __init__(self, total: int, stage: int) -> None:
        super().__init__()
        self.bar = tqdm(total=total, desc=f"stage {stage}", unit=" robot-steps", smoothing=0.05)

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_rollout_end(self) -> None:
        returns = [e["r"] for e in self.model.ep_info_buffer]
        if returns:
            self.bar.set_postfix(mean_return=f"{np.mean(returns):.1f}")

    def _on_training_end(self) -> None:
        self.bar.close()


def make_vec(stage: int, copies: int, seed: int) -> VecMonitor:
    # Stage 3 with the stage-4 robot count keeps the number of slots (robots × copies),
    # which a Stable-Baselines3 model fixes when it is built.
    robots = WarehouseConfig(stage=4).n_robots
    config = WarehouseConfig(stage=stage, robots=robots)  # type: ignore[arg-type]
    vec = GymnasiumToSB3(supersuit_vec_env(copies, base_class="gymnasium", config=config))
    vec.seed(seed)
    return VecMonitor(vec)


def train(args: argparse.Namespace) -> tuple[PPO, float]:
    stage3 = int(args.timesteps * args.stage3_share)
    plan = [(3, stage3), (4, args.timesteps - stage3)]
    plan = [(stage, steps) for stage, steps in plan if steps > 0]
    model: PPO | None = None
    norm: VecNormalize | None = None
    started = time.perf_counter()
    for k, (stage, steps) in enumerate(plan):
        # Rewards are ±K = ±100: scaled by a running return estimate, observations as they are.
        vec = make_vec(stage, args.copies, args.seed + 1000 * k)
        previous = norm
        norm = VecNormalize(vec, norm_obs=False, norm_reward=True, gamma=0.99)
        if previous is not None:
            norm.ret_rms = previous.ret_rms  # the reward scale carries over to the next stage
        if model is None:
            model = PPO(
                "MlpPolicy", norm, n_steps=128, batch_size=768, n_epochs=4, learning_rate=3e-4,
                gamma=0.99, gae_lambda=0.95, ent_coef=0.01, clip_range=0.2,
                policy_kwargs={"net_arch": [128, 128]}, seed=args.seed, verbose=0, device="cpu",
            )
        else:
            model.set_env(norm)
        model.learn(total_timesteps=steps, reset_num_timesteps=k == 0,
                    callback=Progress(steps, stage))
    assert model is not None
    return model, time.perf_counter() - started


def greedy_actions(model: PPO, obs: np.ndarray, masks: np.ndarray, masked: bool) -> np.ndarray:
    with torch.no_grad():
        dist = model.policy.get_distribution(torch.as_tensor(obs))
        logits = dist.distribution.logits.numpy()
    if masked:
        logits = np.where(masks.astype(bool), logits, -np.inf)
    return logits.argmax(axis=1)


def evaluate(model: PPO, episodes: int, seed: int, masked: bool) -> Evaluation:
    """Greedy stage-4 episodes as `warehouse.evaluation.evaluate` counts them."""
    env = WarehouseEnv(WarehouseConfig(stage=4), observation="flat")
    agents = env.possible_agents
    seeds = evaluation_rng(seed).integers(2**31, size=episodes)
    success = collided = truncated = deliveries = all_done = 0
    steps = []
    for episode_seed in seeds:
        obs, infos = env.reset(seed=int(episode_seed))
        while env.agents:
            live = list(env.agents)
            moves = greedy_actions(
                model,
                np.stack([obs[a] for a in live]),
                np.stack([infos[a]["action_mask"] for a in live]),
                masked,
            )
            obs, _, _, _, infos = env.step(dict(zip(live, moves.tolist(), strict=True)))
        metrics = env.sim.metrics
        wins = [m.outcome == SUCCESS for m in metrics]
        success += sum(wins)
        all_done += all(wins)
        collided += sum(1 for m in metrics if m.collisions)
        truncated += env.sim.truncated
        deliveries += sum(m.deliveries for m in metrics)
        steps.append(env.sim.t)
    robot_episodes = episodes * len(agents)
    return Evaluation(
        episodes=episodes,
        robots=len(agents),
        success_rate=success / robot_episodes,
        episode_success_rate=all_done / episodes,
        collision_rate=collided / robot_episodes,
        truncation_rate=truncated / episodes,
        mean_steps=float(np.mean(steps)),
        deliveries=deliveries,
    )


def main() -> None:
    args = parse_args()
    torch.set_num_threads(args.threads)
    if args.load:
        model = PPO.load(args.load, device="cpu")
        seconds = None
    else:
        model, seconds = train(args)
        model.save(args.out)
        print(f"training: {seconds:.0f} s for {args.timesteps:,} robot-steps; saved {args.out}")
    results = {
        "masked": evaluate(model, args.eval_episodes, args.eval_seed, masked=True),
        "unmasked": evaluate(model, args.eval_episodes, args.eval_seed, masked=False),
    }
    if args.json:
        print(json.dumps({"training_seconds": seconds, "timesteps": args.timesteps,
                          **{k: v.as_dict() for k, v in results.items()}}))
    for name, ev in results.items():
        print(
            f"greedy ({name}): robot-level success {ev.success_rate:.3f} over "
            f"{ev.episodes} episodes × {ev.robots} robots; all robots {ev.episode_success_rate:.3f}, "
            f"collisions {ev.collision_rate:.3f}, truncations {ev.truncation_rate:.3f}, "
            f"mean ticks {ev.mean_steps:.1f}, deliveries {ev.deliveries}"
        )


if __name__ == "__main__":
    main()
