"""Control for Table 12: `rl` (plain Q-learning on stage 4) with only the stage-4 episodes tl-cl gets.

    .venv/bin/python -m experiments.stage4_only [--layouts default,pockets_21] [--seeds 5]
        [--config tuned[,faithful]] [--scale 1] [--out out/stage4_only]

Table 12's `rl` trains 6,000 episodes (times the map's factor) on stage 4; tl-cl
spends most of its budget on the easier stages 1–3 and only its last stage
(1,900 episodes on the default layout) on stage 4. Training `rl` with just
those stage-4 episodes separates what the curriculum (stages 1–3 and the
transfer) adds from what the stage-4 episodes alone give. Each repetition is
a Table 12 repetition (`curricula.experiments.run_repetition`: the same
training, step limit from the map, and plain greedy evaluation on 200 unseen
episodes seeded by the training seed), so the figures sit beside
`warehouse experiment table12 --layout NAME`'s. Writes ``stage4_only.csv`` and
``stage4_only.md`` to ``--out`` (cached under ``--out/cache``).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

from benchmarks.harness import Session, parser
from curricula.experiments import (
    RepetitionResult,
    markdown_table,
    parse_configs,
    run_all,
    summarise,
    table12_repetitions,
    write_csv,
)
from warehouse.layout import LayoutError, resolve_layout


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "experiments.stage4_only")
    ap = parser(__doc__)
    ap.add_argument("--layouts", default="default,pockets_21", help="comma-separated layout names or files")
    ap.add_argument("--seeds", type=int, default=5, help="training seeds per layout (0..N-1)")
    ap.add_argument("--config", default="tuned", help="configuration(s) from curricula.experiments.CONFIGS")
    ap.add_argument("--scale", type=float, default=1.0, help="multiply every schedule (smoke runs only)")
    ap.add_argument("--workers", type=int, help="parallel repetitions (default: one per core)")
    ap.add_argument("--out", default="out/stage4_only", help="output folder")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        sys.exit("--seeds: must be at least 1")
    if args.scale <= 0:
        sys.exit("--scale: must be positive")
    try:
        configs = parse_configs(args.config)
        layouts = [resolve_layout(n.strip(), "--layouts") for n in args.layouts.split(",") if n.strip()]
    except (ValueError, LayoutError) as exc:
        sys.exit(str(exc))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    sections: list[str] = []
    results: list[RepetitionResult] = []
    for layout in layouts:
        reps = []
        for config in configs:
            stage4 = table12_repetitions(1, [config], args.scale, ["tl-cl"], layout=layout)[0].episodes[-1]
            base = table12_repetitions(args.seeds, [config], args.scale, ["rl"], layout=layout)
            reps += [replace(r, episodes=(stage4,)) for r in base]
        done = run_all(reps, workers=args.workers, cache_dir=out / "cache",
                       on_done=lambda r: print(f"{r.layout} {r.config} rl {r.schedule} seed {r.seed}: "
                                               f"success {r.success_rate:.3f}", file=sys.stderr, flush=True))
        results += done
        sections.append(f"layout {layout.name}: rl with tl-cl's stage-4 episodes\n\n"
                        + markdown_table(summarise(done)))
    write_csv(out / "stage4_only.csv", results)
    session.write_manifest(out / "stage4_only.csv")
    md = "\n".join(sections)
    (out / "stage4_only.md").write_text(md)
    print(md)
    print(f"{len(results)} repetitions in {time.perf_counter() - t0:.0f} s; wrote {out}/stage4_only.csv, stage4_only.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
