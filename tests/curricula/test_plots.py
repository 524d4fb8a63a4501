"""The result plots: scalability with median and interquartile range, learning curves in panels."""

from pathlib import Path

import numpy as np

from curricula import scalability as sc
from curricula.experiments import RepetitionResult, plot_curves

RESULTS = Path(__file__).resolve().parents[2] / "tests" / "data" / "scalability_runs.csv"
"""A recorded scalability CSV (5 methods, 2-7 robots, 15 repetitions), read as a fixture: its figures
are fixed, whatever the current results under docs/results/ say."""


def test_scalability_summary_has_median_and_iqr_and_the_csv_reads_back(tmp_path):
    results = sc.read_csv(RESULTS)
    assert len(results) == 6 * 5 * 15 and isinstance(results[0].finished, bool)  # the fixture's 5 methods
    rows = sc.summarise(results)
    for row in rows:
        group = [r.ticks for r in results if r.robots == row["robots"] and r.method == row["method"]]
        assert row["ticks_median"] == np.median(group)
        assert row["ticks_min"] <= row["ticks_q1"] <= row["ticks_median"] <= row["ticks_q3"] <= row["ticks_max"]
    sc.write_csv(tmp_path / "again.csv", results)
    assert sc.read_csv(tmp_path / "again.csv") == results
    sc.plot(tmp_path / "s.png", rows)
    assert (tmp_path / "s.png").stat().st_size > 10_000
    assert "| 7 | tl-cl | 15 | 86.5 ± 6.0 | 85 [82–90] |" in sc.markdown(rows)
    assert "| 7 | tl-cl-greedy | 15 | 173.1 ± 119.9 | 117 [104–230] |" in sc.markdown(rows)


def _result(strategy: str, seed: int, schedule: list[int]) -> RepetitionResult:
    n = sum(schedule)
    return RepetitionResult(
        strategy=strategy, config="tuned", seed=seed, schedule=",".join(map(str, schedule)), train_seconds=0.0,
        agent_steps=0, final_training_success=0.0, success_rate=0.0, episode_success_rate=0.0,
        collision_rate=0.0, truncation_rate=0.0, mean_steps=0.0, stage_ends=list(np.cumsum(schedule)),
        curve=list(np.random.default_rng(seed).random(n).round()),
    )


def test_learning_curves_one_panel_per_strategy(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = [_result("tl-cl", s, [10, 10, 10, 10]) for s in range(2)] + [_result("rl", 0, [40])]
    made = []
    orig = plt.Figure.savefig

    def spy(self, *args, **kwargs):
        made.append([ax for ax in self.axes if ax.get_visible()])
        return orig(self, *args, **kwargs)

    plt.Figure.savefig = spy
    try:
        plot_curves(tmp_path / "c.png", results, "tuned")
    finally:
        plt.Figure.savefig = orig
    axes = made[0]
    assert [ax.get_title().split()[0] for ax in axes] == ["tl-cl", "rl"]
    # tl-cl: three labelled stage boundaries; rl: none.
    assert sorted(t.get_text().strip() for t in axes[0].texts) == ["stage 2", "stage 3", "stage 4"]
    assert not axes[1].texts
    assert (tmp_path / "c.png").stat().st_size > 10_000
