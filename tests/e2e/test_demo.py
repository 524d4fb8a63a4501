"""`warehouse demo` end to end, with a pre-trained policy so the test stays short."""

from warehouse.demo import main


def test_demo_runs_ten_deliveries(trained_policy_file, tmp_path, capsys):
    assert main(str(trained_policy_file), out_dir=str(tmp_path / "demo")) == 0
    out = capsys.readouterr().out
    assert out.count(" completed\n") == 10
    assert "collisions 0" in out and "Demo OK" in out
    assert "queued@" in out and "completed@" in out
    # The database and the info-level server log stay where the demo said, and it says what to do next.
    demo = tmp_path / "demo"
    assert f"sqlite:///{(demo / 'demo.db').resolve()}" in out and (demo / "demo.db").stat().st_size > 0
    log = (demo / "server.log").read_text()
    assert "INFO" in log and "Application startup complete" in log
    assert "What next:" in out and "http://127.0.0.1:8000/" in out and "source .venv/bin/activate" in out
