"""Sweep engine: run repetitions on a local process pool or on Ray, caching each finished one on disk.

A repetition is a frozen dataclass (its configuration and seed) handed to a
pure function that returns a result dataclass. Finished results are stored
as JSON under `cache_dir`, keyed by the function, the repetition's fields
(its configuration), the package version and a fingerprint of the training
code (`code_fingerprint`), so an interrupted sweep resumes where it stopped
and a sweep after a code change or upgrade recomputes instead of returning
old results. `cache_dir/fingerprint.json` records what made the cache; when
it differs, the sweep says so on stderr. The same seeds
give the same results whichever backend ran them: each repetition builds
all of its randomness from its own seed.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

Backend = Literal["process", "ray"]
BACKENDS: tuple[Backend, ...] = ("process", "ray")
CACHE_VERSION = 1

T = TypeVar("T")
R = TypeVar("R")


# Modules and subpackages whose code cannot change a repetition's result (front ends and pictures).
NOT_FINGERPRINTED = frozenset({"cli", "render.py", "client.py", "demo.py", "report.py", "palette.py"})


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 (first 16 hex digits) of the training and simulation code: every module of the
    `warehouse` and `curricula` packages but the front ends in `NOT_FINGERPRINTED`."""
    import curricula
    import warehouse

    return fingerprint_of([Path(p.__file__ or "").parent for p in (warehouse, curricula)])


def fingerprint_of(roots: list[Path]) -> str:
    """The fingerprint of the ``*.py`` modules in `roots` and their subpackages (names and bytes), front
    ends left out: a top-level module or subpackage named in `NOT_FINGERPRINTED`."""
    digest = hashlib.sha256()
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            rel = path.relative_to(root)
            if rel.parts[0] in NOT_FINGERPRINTED or "__pycache__" in rel.parts:
                continue
            digest.update(f"{root.name}/{rel.as_posix()}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def package_version() -> str:
    from warehouse import __version__

    return str(__version__)


def cache_identity() -> dict[str, str | int]:
    """What a cached result was made with; part of every key and of `fingerprint.json`."""
    return {"package_version": package_version(), "code_fingerprint": code_fingerprint(), "cache_version": CACHE_VERSION}


def cache_key(fn: Callable[..., Any], item: Any) -> str:
    """Stable key of (function, repetition, package version, code fingerprint): its cache file name."""
    payload = asdict(item) if is_dataclass(item) and not isinstance(item, type) else item
    text = json.dumps({"fn": f"{fn.__module__}.{fn.__qualname__}", "item": payload, "v": cache_identity()},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def check_cache_identity(cache: Path) -> str | None:
    """Compare `cache/fingerprint.json` with this code; record the current identity.

    Returns a message when the cache was made by another version or other code (its results
    will not be reused), else None.
    """
    manifest = cache / "fingerprint.json"
    now = cache_identity()
    message = None
    try:
        before = json.loads(manifest.read_text())
    except (OSError, ValueError):
        before = None
    old_results = [p for p in cache.glob("*.json") if p.name != manifest.name]
    if old_results and before != now:
        if isinstance(before, dict):
            made = (f"warehouse-sim {before.get('package_version')}, code {before.get('code_fingerprint')}")
        else:
            made = "an older version that recorded no fingerprint"
        message = (f"sweep cache {cache}: {len(old_results)} cached result(s) were made by {made}; this is "
                   f"warehouse-sim {now['package_version']}, code {now['code_fingerprint']}: recomputing "
                   "(the old files are not reused)")
    if before != now:
        manifest.write_text(json.dumps(now, sort_keys=True))
    return message


def _load(path: Path, result_type: type[R]) -> R | None:
    try:
        return result_type(**json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        return None  # missing or unreadable: run it again


def _store(path: Path, result: Any) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(asdict(result)))
    tmp.replace(path)  # atomic: a killed sweep never leaves half a result


def run_sweep(
    fn: Callable[[T], R],
    items: Sequence[T],
    result_type: type[R],
    *,
    backend: Backend = "process",
    workers: int | None = None,
    cache_dir: str | Path | None = None,
    on_done: Callable[[R], None] | None = None,
) -> list[R]:
    """`[fn(item) for item in items]`, in parallel, cached; results in the order of `items`."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    cache = Path(cache_dir) if cache_dir is not None else None
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        note = check_cache_identity(cache)
        if note is not None:
            print(note, file=sys.stderr, flush=True)
    results: dict[int, R] = {}
    todo: list[int] = []
    for k, item in enumerate(items):
        hit = _load(cache / f"{cache_key(fn, item)}.json", result_type) if cache is not None else None
        if hit is not None:
            results[k] = hit
            if on_done:
                on_done(hit)
        else:
            todo.append(k)

    def finish(k: int, res: R) -> None:
        results[k] = res
        if cache is not None:
            _store(cache / f"{cache_key(fn, items[k])}.json", res)
        if on_done:
            on_done(res)

    if todo:
        n = workers if workers is not None else min(len(todo), os.cpu_count() or 1)
        if backend == "ray":
            _run_ray(fn, items, todo, n, finish)
        elif n <= 1:
            for k in todo:
                finish(k, fn(items[k]))
        else:
            with ProcessPoolExecutor(max_workers=n) as pool:
                futures = {pool.submit(fn, items[k]): k for k in todo}
                for fut in as_completed(futures):
                    finish(futures[fut], fut.result())
    return [results[k] for k in range(len(items))]


def _run_ray(fn: Callable[[T], R], items: Sequence[T], todo: list[int], workers: int,
             finish: Callable[[int, R], None]) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError("backend ray: Ray is not installed (pip install -e '.[ray]')") from None
    started_here = not ray.is_initialized()
    if started_here:
        address = os.environ.get("RAY_ADDRESS")
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(fn)
        pending = {remote.remote(items[k]): k for k in todo}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                finish(pending.pop(ref), ray.get(ref))
    finally:
        if started_here:
            ray.shutdown()
