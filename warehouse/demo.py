"""`warehouse demo`: train (or reuse) a policy, evaluate and render it, serve it, and watch ten deliveries.

Trains the default TL+CL curriculum (and the tuned configuration's lifelong stage)
unless `out_dir/policy.npz` exists (or `policy_path` is given) and writes its learning
curve (`out_dir/learning_curve.png`: success per curriculum stage, the lifelong stage's
deliveries per 100 ticks on an axis of its own); evaluates the policy greedily on 200 unseen
episodes and renders one (`out_dir/episode.gif`); then starts the service on a fresh SQLite
database `out_dir/demo.db` (kept afterwards, with the server's info-level log
`out_dir/server.log`)
as a subprocess on a free loopback port, uploads the policy, creates a fleet
of 3 robots and 2 humans, submits 10 deliveries through the Python client,
waits for them, prints each task's robot and timeline and the fleet's
totals, stops the server and prints what to do next.

Before any work it takes `out_dir/demo.db`'s lock (`warehouse.cli.serve.replacing`): while a
`warehouse serve` runs on that file the demo refuses, in one line naming the server, instead of
deleting the database under it.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from warehouse.cli import compile_notice, warm_up

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEMO_ROBOTS = 3
DEMO_HUMANS = 2
DEMO_DELIVERIES = 10
DEMO_TICK_RATE_HZ = 50.0
"""Fast enough to finish in seconds, slow enough that the fleet is visibly live while it works."""

STAGE_NAMES = {1: "1 robot, empty floor", 2: "+ shelves", 3: "+ humans", 4: "all robots"}
"""What each environment stage of the curriculum adds (`warehouse.sim`), as the learning curve labels it."""
LIFELONG_NAME = "lifelong"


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
    from curricula.train import default_lifelong_stage, train_policy
    from warehouse.layout import default_layout
    from warehouse.qlearning import TUNED

    schedule = ", ".join(map(str, _tl_cl_schedule()))
    lifelong = default_lifelong_stage(default_layout(), TUNED)[0].lifelong_episodes
    print(f"Training the default TL+CL curriculum ({schedule} episodes)"
          + (f" and its lifelong stage ({lifelong} episodes)" if lifelong else "") + "...")
    started = time.monotonic()
    policy, result = train_policy(strategy="tl-cl", seed=0, notify=compile_notice())
    print(f"  trained in {time.monotonic() - started:.1f} s; " + "; ".join(
        f"{_stage_name(s.spec.stage, s.spec.lifelong)}: "
        + (f"{s.final_throughput:.2f} deliveries per 100 ticks" if s.spec.lifelong else f"success {s.final_success:.2f}")
        for s in result.stages))
    out.mkdir(parents=True, exist_ok=True)
    size = policy.save(cached)
    print(f"  Q-tables {policy.nbytes / 2**20:.1f} MiB in memory, policy file {size / 1024:.0f} KiB")
    save_learning_curve(out / "learning_curve.png", result.stages)
    print(f"  learning curve: {out / 'learning_curve.png'}")
    return cached


def _tl_cl_schedule() -> tuple[int, ...]:
    from curricula.stages import make_strategy

    return make_strategy("tl-cl").schedule


def _stage_name(stage: int, lifelong: bool) -> str:
    return LIFELONG_NAME if lifelong else f"stage {stage} ({STAGE_NAMES.get(stage, '?')})"


def learning_curve_figure(stages: list[Any]) -> Figure:
    """The demo's learning curve from a training run's `TrainingResult.stages`.

    The curriculum stages' moving success is on the left axis (0 to 1); a lifelong stage, whose
    measure is deliveries per 100 ticks (its success stays 0), is drawn on a right axis of its own.
    Dotted lines separate the stages and each is labelled with its name at the top.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from curricula.experiments import moving_mean

    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.set(xlabel="training episode", ylabel="success (last 10 episodes)", ylim=(-0.02, 1.02))
    ax.grid(alpha=0.3)
    lifelong_ax: Any = None
    start = 0
    for st in stages:
        n = len(st.success)
        x = np.arange(start + 1, start + n + 1)
        if st.spec.lifelong:
            if lifelong_ax is None:
                lifelong_ax = ax.twinx()
                lifelong_ax.set_ylabel("deliveries per 100 ticks (lifelong, last 10 episodes)", color="tab:orange")
                lifelong_ax.tick_params(axis="y", colors="tab:orange")
            values = np.asarray(st.throughput if st.throughput is not None else np.zeros(n), dtype=float)
            lifelong_ax.plot(x, moving_mean(values), color="tab:orange", linewidth=1.2)
            lifelong_ax.set_ylim(bottom=0)
        else:
            ax.plot(x, moving_mean(np.asarray(st.success, dtype=float)), color="tab:blue", linewidth=1.2)
        if start:
            ax.axvline(start + 0.5, color="grey", linestyle=":", linewidth=1)
        ax.text(start + n / 2, 1.0, _stage_name(st.spec.stage, st.spec.lifelong), ha="center", va="bottom",
                fontsize=8, transform=ax.get_xaxis_transform())
        start += n
    ax.set_xlim(0, max(start, 1))
    ax.set_title("TL+CL training on the default warehouse", pad=18)
    fig.tight_layout()
    return fig


def save_learning_curve(path: Path, stages: list[Any]) -> None:
    """Write `learning_curve_figure(stages)` as a PNG."""
    import matplotlib.pyplot as plt

    fig = learning_curve_figure(stages)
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
    warm_up(str(policy.q_tables.dtype))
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
    """Run the demo; returns a process exit code (0: every delivery completed without a collision).

    Raises `warehouse.cli.serve.DatabaseInUse` before any work when a server holds `out_dir/demo.db`.
    """
    from warehouse.cli.serve import replacing

    out = Path(out_dir)
    db_path = (out / "demo.db").resolve()
    with replacing(db_path):
        return _demo(policy_path, out, db_path)


def _demo(policy_path: str | None, out: Path, db_path: Path) -> int:
    from api.server import start_server_process
    from warehouse.layout import default_layout

    policy_file = _policy_file(policy_path, out)
    out.mkdir(parents=True, exist_ok=True)
    _evaluate_and_render(policy_file, out)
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
    from warehouse.cli.serve import DatabaseInUse

    try:
        sys.exit(main(*sys.argv[1:2]))
    except DatabaseInUse as exc:
        print(f"warehouse demo: error: {exc}", file=sys.stderr)
        sys.exit(2)
