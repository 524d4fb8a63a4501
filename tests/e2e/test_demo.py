"""`warehouse demo` end to end, with a pre-trained policy so the test stays short."""

from warehouse.demo import main


def test_demo_runs_ten_deliveries(trained_policy_file, tmp_path, capsys):
    assert main(str(trained_policy_file), out_dir=str(tmp_path / "demo")) == 0
    out = capsys.readouterr().out
    assert out.count(" completed\n") == 10
    assert "collisions 0" in out and "Demo OK" in out
    assert "queued@" in out and "completed@" in out
