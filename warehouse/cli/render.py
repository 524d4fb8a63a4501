"""`warehouse render`: a greedy episode of a policy as a PNG or JPEG frame, or a GIF."""

from __future__ import annotations

import argparse
from pathlib import Path

from warehouse.cli import UsageError, add_command, check_writable, examples, warm_up


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    r = add_command(sub, "render", "render a greedy episode of a policy: a PNG or JPEG frame, or a GIF",
                    epilog=examples("warehouse render policy.npz --out episode.gif",
                                    "warehouse render policy.npz --out tick5.png --frame 5 --cell-px 24"))
    r.add_argument("policy", help="policy file (.npz)")
    r.add_argument("--out", required=True, help="FILE.png, FILE.jpg or FILE.gif")
    r.add_argument("--seed", type=int, default=0, help="seed of the episode")
    r.add_argument("--robots", type=int, help="robots (default: as trained)")
    r.add_argument("--frame", type=int, default=0, help="which tick a PNG or JPEG shows")
    r.add_argument("--fps", type=int, default=8, help="GIF frames per second")
    r.add_argument("--cell-px", type=int, default=24, help="pixels per grid cell (numbers from 12)")
    r.set_defaults(func=run)


IMAGE_SUFFIXES = {".png": "PNG", ".gif": "GIF", ".jpg": "JPEG", ".jpeg": "JPEG"}


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from warehouse.policy import load_policy
    from warehouse.qlearning import run_episodes
    from warehouse.render import frame_picture, save_gif, save_image
    from warehouse.sim import WarehouseConfig

    out = Path(args.out)
    kind = IMAGE_SUFFIXES.get(out.suffix.lower())
    if kind is None:
        raise UsageError(f"--out: expected a .png, .jpg or .gif file name, got {out.name!r}")
    if args.frame < 0:
        raise UsageError(f"--frame: must be 0 or more, got {args.frame}")
    if args.cell_px < 4:
        raise UsageError(f"--cell-px: must be at least 4, got {args.cell_px}")
    if args.fps <= 0:
        raise UsageError(f"--fps: must be positive, got {args.fps}")
    check_writable(out)
    policy = load_policy(args.policy)
    warm_up(str(policy.q_tables.dtype))
    env = WarehouseConfig(layout=policy.layout, stage=4, robots=args.robots or int(policy.metadata["robots"]),
                          max_steps=int(policy.metadata.get("max_steps", 200)), wait=policy.wait)
    frames: list[np.ndarray] = []
    stats = run_episodes(
        policy.q_tables.copy(), [i % len(policy.q_tables) for i in range(env.n_robots)], env,
        policy.hyperparameters, 1, np.random.default_rng([2, args.seed]), learn=False,
        on_tick=lambda sim: frames.append(frame_picture(sim, args.cell_px)),
    )
    if kind == "GIF":
        save_gif(out, frames, fps=args.fps)
        what = f"{len(frames)} frames"
    else:
        if args.frame >= len(frames):
            raise UsageError(f"--frame: this episode has {len(frames)} frames (0 to {len(frames) - 1}), "
                             f"got {args.frame}")
        save_image(out, frames[args.frame])
        what = f"frame {args.frame} of {len(frames)}"
    s = stats[0]
    print(f"wrote {out} ({what}); episode: {s.steps} ticks, success {sum(s.success)}/{len(s.success)} robots")
    return 0
