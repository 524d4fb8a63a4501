import json
from dataclasses import asdict, dataclass

import pytest

from curricula.experiments import Repetition, RepetitionResult, run_repetition
from curricula.sweeps import cache_key, run_sweep

TIMING = ("train_seconds",)


def small_reps():
    return [Repetition("tl-cl", "tuned", seed, (4, 4, 4, 6), eval_episodes=5) for seed in range(3)] + [
        Repetition("rl", "faithful", 0, (8,), eval_episodes=5)
    ]


def strip(results):
    return [{k: v for k, v in asdict(r).items() if k not in TIMING} for r in results]


@pytest.fixture(scope="module")
def inline():
    return run_sweep(run_repetition, small_reps(), RepetitionResult, workers=1)


def test_process_pool_matches_inline(inline):
    pooled = run_sweep(run_repetition, small_reps(), RepetitionResult, workers=2)
    assert strip(pooled) == strip(inline)


def test_ray_matches_the_process_pool(inline):
    pytest.importorskip("ray")
    on_ray = run_sweep(run_repetition, small_reps(), RepetitionResult, backend="ray", workers=2)
    assert strip(on_ray) == strip(inline)


@dataclass(frozen=True)
class Item:
    x: int


@dataclass
class Out:
    y: int


calls: list[int] = []


def square(item: Item) -> Out:
    calls.append(item.x)
    return Out(item.x * item.x)


def test_cache_resumes_a_sweep(tmp_path):
    calls.clear()
    first = run_sweep(square, [Item(1), Item(2)], Out, workers=1, cache_dir=tmp_path)
    assert [o.y for o in first] == [1, 4] and calls == [1, 2]
    # An interrupted sweep: one result file is lost, another is corrupt.
    (tmp_path / f"{cache_key(square, Item(2))}.json").unlink()
    (tmp_path / f"{cache_key(square, Item(1))}.json").write_text("{not json")
    again = run_sweep(square, [Item(1), Item(2), Item(3)], Out, workers=1, cache_dir=tmp_path)
    assert [o.y for o in again] == [1, 4, 9]
    assert calls == [1, 2, 1, 2, 3]
    calls.clear()
    run_sweep(square, [Item(1), Item(2), Item(3)], Out, workers=1, cache_dir=tmp_path)
    assert calls == []
    assert json.loads((tmp_path / f"{cache_key(square, Item(3))}.json").read_text()) == {"y": 9}


def test_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        run_sweep(square, [Item(1)], Out, backend="dask")  # type: ignore[arg-type]


def test_a_code_change_or_new_version_invalidates_the_cache_and_says_so(tmp_path, monkeypatch, capsys):
    from curricula import sweeps

    calls.clear()
    run_sweep(square, [Item(3)], Out, workers=1, cache_dir=tmp_path)
    run_sweep(square, [Item(3)], Out, workers=1, cache_dir=tmp_path)
    assert calls == [3]  # the second run is a cache hit, silently
    assert capsys.readouterr().err == ""
    ident = json.loads((tmp_path / "fingerprint.json").read_text())
    assert ident["code_fingerprint"] == sweeps.code_fingerprint() and ident["package_version"]

    monkeypatch.setattr(sweeps, "code_fingerprint", lambda: "0123456789abcdef")
    run_sweep(square, [Item(3)], Out, workers=1, cache_dir=tmp_path)
    assert calls == [3, 3]
    err = capsys.readouterr().err
    assert "1 cached result(s) were made by" in err and "code 0123456789abcdef: recomputing" in err

    monkeypatch.setattr(sweeps, "package_version", lambda: "9.9.9")
    run_sweep(square, [Item(3)], Out, workers=1, cache_dir=tmp_path)
    assert calls == [3, 3, 3] and "this is warehouse-sim 9.9.9" in capsys.readouterr().err


def test_the_fingerprint_covers_the_training_code_but_not_the_front_ends(tmp_path):
    import shutil
    from pathlib import Path

    from curricula import sweeps

    root = Path(sweeps.__file__).resolve().parents[1]
    for pkg in ("warehouse", "curricula"):
        shutil.copytree(root / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    roots = [tmp_path / "warehouse", tmp_path / "curricula"]
    assert sweeps.fingerprint_of(roots) == sweeps.code_fingerprint()
    for front_end in ("cli/train.py", "render.py"):
        with (tmp_path / "warehouse" / front_end).open("a") as fh:
            fh.write("\n# a front-end edit\n")
        assert sweeps.fingerprint_of(roots) == sweeps.code_fingerprint()
    for training_code in ("qlearning.py", "core/world.py"):
        edited = [tmp_path / "edited" / pkg for pkg in ("warehouse", "curricula")]
        for src, dst in zip(roots, edited, strict=True):
            shutil.copytree(src, dst)
        with (tmp_path / "edited" / "warehouse" / training_code).open("a") as fh:
            fh.write("\n# a training-code edit\n")
        assert sweeps.fingerprint_of(edited) != sweeps.code_fingerprint(), training_code
        shutil.rmtree(tmp_path / "edited")
