"""`warehouse demo`: train (or reuse) a policy, evaluate and render it, serve it, and watch ten deliveries.

Trains the default TL+CL curriculum unless `out_dir/policy.npz` exists (or
`policy_path` is given) and writes its learning curve
(`out_dir/learning_curve.png`); evaluates the policy greedily on 200 unseen
episodes and renders one (`out_dir/episode.gif`); then starts the service on a fresh SQLite database `out_dir/demo.db` (kept
afterwards, with the server's info-level log `out_dir/server.log`)
as a subprocess on a free loopback port, uploads the policy, creates a fleet
of 3 robots and 2 humans, submits 10 deliveries through the Python client,
waits for them, prints each task's robot and timeline and the fleet's
totals, stops the server and prints what to do next.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

DEMO_ROBOTS = 3
DEMO_HUMANS = 2
DEMO_DELIVERIES = 10
DEMO_TICK_RATE_HZ = 50.0
"""Fast enough to finish in seconds, slow enough that the fleet is visibly live while it works."""


def _policy_file(policy_path: str | None, out: Path) -> Path:
    if policy_path is not None:
        path = Path(policy_path)
        if not path.exists():
            raise FileNotFoundError(f"policy file {path} does not exist")
        print(f"Using the policy {path}")
        return path
    cached = out / "policy.npz"
    if cached.exists():
        from warehouse.policy import PolicyError, load_policy

        try:
            load_policy(cached)
            print(f"Reusing the cached policy {cached} (delete it to train again)")
            return cached
        except PolicyError as exc:
            print(f"The cached policy {cached} cannot be used ({exc}); training again")
    from curricula.train import train_policy

    print("Training the default TL+CL curriculum (900, 1400, 1800, 1900 episodes)...")
    started = time.monotonic()
    policy, result = train_policy(strategy="tl-cl", seed=0)
    success = ", ".join(f"{s.final_success:.2f}" for s in result.stages)
    print(f"  trained in {time.monotonic() - started:.1f} s; moving success per stage: {success}")
    out.mkdir(parents=True, exist_ok=True)
    size = policy.save(cached)
    print(f"  Q-tables {policy.nbytes / 2**20:.1f} MiB in memory, policy file {size / 1024:.0f} KiB")
    _plot_curve(out / "learning_curve.png", result.curve, [s.spec.episodes for s in result.stages])
    print(f"  learning curve: {out / 'learning_curve.png'}")
    return cached


def _plot_curve(path: Path, curve: object, schedule: list[int]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from curricula.experiments import moving_mean

    y = moving_mean(np.asarray(curve, dtype=float))
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(np.arange(1, len(y) + 1), y, linewidth=1.2)
    ends = np.cumsum(schedule)[:-1]
    ax.plot(ends, y[ends - 1], "o")
    ax.set(xlabel="training episode", ylabel="success (last 10 episodes)", ylim=(-0.02, 1.02),
           title="TL+CL training on the default warehouse; markers: stage changes")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _evaluate_and_render(policy_file: Path, out: Path) -> None:
    import numpy as np

    from warehouse.evaluation import evaluate
    from warehouse.policy import load_policy
    from warehouse.qlearning import run_episodes
    from warehouse.render import frame_picture, save_gif
    from warehouse.sim import WarehouseConfig

    policy = load_policy(policy_file)
    ev = evaluate(policy, episodes=200, seed=0)
    print(f"Greedy evaluation on 200 unseen episodes: success {ev.success_rate:.3f}, "
          f"collisions {ev.collision_rate:.3f}, mean {ev.mean_steps:.1f} steps")
    frames: list[np.ndarray] = []
    env = WarehouseConfig(layout=policy.layout, stage=4, robots=int(policy.metadata["robots"]), wait=policy.wait)
    run_episodes(policy.q_tables.copy(), [i % len(policy.q_tables) for i in range(env.n_robots)], env,
                 policy.hyperparameters, 1, np.random.default_rng([2, 0]), learn=False,
                 on_tick=lambda sim: frames.append(frame_picture(sim, 16)))
    save_gif(out / "episode.gif", frames)
    print(f"Rendered a greedy episode ({len(frames)} frames): {out / 'episode.gif'}")


def main(policy_path: str | None = None, out_dir: str = "out/demo") -> int:
    """Run the demo; returns a process exit code (0: every delivery completed without a collision)."""
    from api.server import start_server_process
    from warehouse.layout import default_layout

    out = Path(out_dir)
    policy_file = _policy_file(policy_path, out)
    out.mkdir(parents=True, exist_ok=True)
    _evaluate_and_render(policy_file, out)
    db_path = (out / "demo.db").resolve()
    for stale in (db_path, Path(f"{db_path}-wal"), Path(f"{db_path}-shm")):
        stale.unlink(missing_ok=True)  # a fresh database each run, kept afterwards to look at
    db_url = f"sqlite:///{db_path}"
    log_path = out / "server.log"
    log_path.unlink(missing_ok=True)
    print(f"Starting the service on {db_url} (its log, at info level: {log_path})")
    server = start_server_process(db_url, log_path=log_path, env={"WAREHOUSE_LOG_LEVEL": "info"})
    try:
        print(f"  serving at {server.url}")
        rc = _run(server.url, policy_file, default_layout().desks, default_layout().goals)
    finally:
        server.stop()
        print("Service stopped.")
    _next_steps(db_url, out, log_path, policy_file)
    return rc


def _next_steps(db_url: str, out: Path, log_path: Path, policy_file: Path) -> None:
    warehouse = Path(sys.executable).with_name("warehouse")
    cmd = str(warehouse) if warehouse.exists() else "warehouse"
    print(f"""
Kept: the database {db_url}, the server log {log_path}, the policy and pictures in {out}/.
What next:
  source .venv/bin/activate            # then `warehouse ...` works in this shell (or call {cmd})
  warehouse serve --database-url {db_url}
      then open http://127.0.0.1:8000/ (the dashboard) or http://127.0.0.1:8000/docs (the API)
  warehouse render {policy_file} --out {out / 'frame.png'} --frame 10
  warehouse --help                     # every command, with examples""")


def _run(url: str, policy_file: Path, desks: tuple[tuple[int, int], ...], goals: tuple[tuple[int, int], ...]) -> int:
    from warehouse.client import Client

    with Client(url, timeout=30.0) as api:
        policy = api.upload_policy(policy_file, name="demo")
        print(f"Uploaded policy {policy.id} ({policy.size_bytes} bytes, strategy {policy.strategy})")
        fleet = api.create_fleet(policy.id, robots=DEMO_ROBOTS, humans=DEMO_HUMANS, tick_rate_hz=DEMO_TICK_RATE_HZ)
        print(f"Fleet {fleet.id}: {fleet.n_robots} robots at {[r.cell for r in fleet.robots]}, {fleet.n_humans} humans at {fleet.humans}")
        tasks = []
        for i in range(DEMO_DELIVERIES):
            desk, goal = i % len(desks), (i * 2 + 1) % len(goals)
            tasks.append(api.create_task(fleet.id, desk, goal, priority=1 if i % 4 == 0 else 0, idempotency_key=f"demo-{fleet.id}-{i}"))
        print(f"Submitted {len(tasks)} deliveries; waiting...")
        started = time.monotonic()
        finished = [api.wait(t.id, timeout=180.0) for t in tasks]
        print(f"All finished in {time.monotonic() - started:.1f} s\n")
        for t in finished:
            timeline = " -> ".join(f"{e.status}@{e.tick}" for e in t.events)
            print(f"task {t.id:>2}  desk {t.desk} {desks[t.desk]} -> goal {t.goal} {goals[t.goal]}  "
                  f"priority {t.priority}  robot {t.robot_index}  {t.status}\n          {timeline}")
        detail = api.get_fleet(fleet.id)
        totals = detail.totals
        assert totals is not None
        print(f"\nFleet {fleet.id} after {detail.tick} ticks: deliveries {totals.deliveries}, waits {totals.waits}, "
              f"fallbacks {totals.fallbacks}, step-asides {totals.step_asides}, collisions {totals.collisions}")
        for r in detail.robots:
            print(f"  robot {r.index}: deliveries {r.deliveries}, moves {r.moves}, waits {r.waits}, fallbacks {r.fallbacks}, "
                  f"collisions {r.collisions}")
        ok = all(t.status == "completed" for t in finished) and totals.collisions == 0
        print("Demo OK" if ok else "Demo FAILED: not every delivery completed without a collision")
        return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
