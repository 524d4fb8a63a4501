"""`warehouse experiment table12 / ablation --layout` and `--config` lists."""

import csv

from warehouse.cli import main


def _rows(path):
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_table12_on_a_builtin_layout_trains_there(tmp_path, capsys):
    out = tmp_path / "t12"
    rc = main(["experiment", "table12", "--seeds", "1", "--scale", "0.05", "--config", "tuned",
               "--layout", "aisles_31", "--out", str(out), "--workers", "1"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    # Printed at the start: the layout, its route, the map-scaled schedule and the map's step limit.
    assert captured.err.splitlines()[0].startswith("layout aisles_31 (31x31, 6 robots, 3 humans), L = 109")
    assert "thesis x2.32" in captured.err and "max steps 327" in captured.err
    rows = _rows(out / "table12.csv")
    assert len(rows) == 6
    assert {r["layout"] for r in rows} == {"aisles_31"} and {r["max_steps"] for r in rows} == {"327"}
    tl_cl = next(r for r in rows if r["strategy"] == "tl-cl")
    # thesis 900,1400,1800,1900 x 109/47, rounded up, then x0.05 (--scale)
    assert tl_cl["schedule"] == "104,162,209,220"
    assert float(tl_cl["mean_steps"]) > 200  # episodes ran past the default layout's 200-step limit
    md = (out / "table12.md").read_text()
    assert md.startswith("layout aisles_31 (31x31") and "| tuned | tl-cl | 104,162,209,220 | 1 |" in md


def test_ablation_layout_file_and_config_list(tmp_path, capsys):
    from warehouse.layout import resolve_layout

    layout_file = tmp_path / "pockets.txt"
    layout_file.write_text(resolve_layout("pockets_21").text + "\n")
    out = tmp_path / "ab"
    rc = main(["experiment", "ablation", "--seeds", "1", "--scale", "0.05", "--layout", str(layout_file),
               "--out", str(out), "--quiet", "--workers", "2"])
    assert rc == 0, capsys.readouterr().err
    rows = _rows(out / "ablation.csv")
    assert {r["strategy"] for r in rows} == {"tl-cl"} and {r["layout"] for r in rows} == {str(layout_file)}
    assert (out / "ablation.md").read_text().startswith(f"layout {layout_file} (21x21")

    out2 = tmp_path / "t12"
    rc = main(["experiment", "table12", "--seeds", "1", "--scale", "0.02", "--out", str(out2), "--quiet",
               "--config", "faithful,without no-reversal", "--workers", "2"])
    assert rc == 0, capsys.readouterr().err
    rows = _rows(out2 / "table12.csv")
    assert [r["config"] for r in rows[::6]] == ["faithful", "without no-reversal"]
    assert "layout" not in rows[0]  # the default layout's CSV keeps its columns
    assert (out2 / "learning_curves_without no-reversal.png").exists()


def test_unknown_layout_and_config_are_refused(tmp_path, capsys):
    for sub in ("table12", "ablation"):
        out = tmp_path / sub
        rc = main(["experiment", sub, "--seeds", "1", "--scale", "0.05", "--layout", "pockets_22",
                   "--out", str(out), "--quiet"])
        err = capsys.readouterr().err
        assert rc == 2 and len(err.strip().splitlines()) == 1
        assert "--layout: 'pockets_22' is neither a built-in layout (" in err and "pockets_21" in err
        assert not out.exists()
    rc = main(["experiment", "table12", "--seeds", "1", "--config", "tuned,tuned5", "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert rc == 2 and "--config: unknown configuration 'tuned5'" in err and "'faithful'" in err
    assert not (tmp_path / "c").exists()
