"""The shared harness of `benchmarks` and `experiments`: arguments, timing, machine load, CSV and manifest.

A script makes its parser with `parser`, opens a `Session` (which notes the command and the machine's
load average when it starts), times its work with `measure` (warm-up calls, then clocked repeats,
wall and CPU time), prints its figures with `print_table` and writes them with `Session.write_csv`:
the CSV, and beside it ``NAME.manifest.json`` with the command, the git commit, the date and the load
average at the start and at the end of the run. Every script runs from the repository root as
``python -m benchmarks.NAME`` or ``python -m experiments.NAME``.

On a shared machine figures move with the load; the manifest's load average says how busy the
machine was, so that figures from different runs can be judged against each other.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

from warehouse.layout import Layout, resolve_layout

ROOT = Path(__file__).resolve().parents[1]
"""The repository root (the folder holding ``benchmarks/`` and ``experiments/``)."""

T = TypeVar("T")


# --- arguments -------------------------------------------------------------------------------------


def parser(doc: str | None, *, csv_default: str | None = None) -> argparse.ArgumentParser:
    """An argument parser showing `doc` (the script's module docstring) as written.

    With `csv_default` (a path such as ``out/benchmarks/train_speed.csv``, or ``""`` for none by default)
    it has ``--csv PATH``, where `Session.write_csv` writes the figures (and the manifest beside them);
    ``--csv ''`` writes nothing.
    """
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    if csv_default is not None:
        shown = csv_default or "none"
        ap.add_argument("--csv", default=csv_default, metavar="PATH",
                        help=f"CSV of the figures, a manifest JSON beside it (default: {shown}; '' for none)")
    return ap


def positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def read_layout(name: str, flag: str = "--layouts") -> Layout:
    """A built-in layout by name, or a layout / MovingAI ``.map`` file by path (`resolve_layout`);
    anything else is refused with a `LayoutError` naming `flag`."""
    return resolve_layout(name, flag)


# --- timing ----------------------------------------------------------------------------------------


@dataclass
class Measured(Generic[T]):
    """The clocked repeats of one measurement: wall and CPU seconds and the result of each call."""

    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    results: list[T] = field(default_factory=list)

    @property
    def median_wall(self) -> float:
        return statistics.median(self.wall)

    @property
    def median_cpu(self) -> float:
        return statistics.median(self.cpu)

    @property
    def best_wall(self) -> float:
        """The fastest repeat: on a shared machine, the least disturbed one."""
        return min(self.wall)


def measure(fn: Callable[[int], T], reps: int, *, warmup: int = 1,
            warmup_fn: Callable[[], object] | None = None) -> Measured[T]:
    """Calls ``fn(i)`` for i in 0..reps-1 under the clocks (perf_counter and process_time), after
    `warmup` unclocked calls of `warmup_fn` (default ``fn(0)``) that load the compiled kernels and warm
    the caches. `fn` gets the repeat's index, so a repeat can use its own seed."""
    if reps < 1:
        raise ValueError(f"measure: reps must be at least 1, got {reps}")
    if warmup < 0:
        raise ValueError(f"measure: warmup must not be negative, got {warmup}")
    for _ in range(warmup):
        (warmup_fn or (lambda: fn(0)))()
    out: Measured[T] = Measured()
    for i in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        result = fn(i)
        out.wall.append(time.perf_counter() - t0)
        out.cpu.append(time.process_time() - c0)
        out.results.append(result)
    return out


def load_average() -> tuple[float, float, float]:
    """The machine's load average over 1, 5 and 15 minutes (`os.getloadavg`)."""
    one, five, fifteen = os.getloadavg()
    return (round(one, 2), round(five, 2), round(fifteen, 2))


def machine_line() -> str:
    """One line on the machine: Python, CPU count and the load average now."""
    one, five, _ = load_average()
    return (f"python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} CPUs, "
            f"load average {one:.2f} (5 min {five:.2f})")


# --- output ----------------------------------------------------------------------------------------


def git_commit(root: Path = ROOT) -> str | None:
    """The checkout's HEAD commit, with ``-dirty`` when tracked files differ from it; None outside git."""
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("-dirty" if dirty else "")


def manifest_path(csv_path: Path) -> Path:
    """Where the manifest of `csv_path` goes: ``NAME.manifest.json`` beside ``NAME.csv``."""
    return csv_path.with_name(csv_path.stem + ".manifest.json")


class Session:
    """One run of a script: the command and the load average at its start, for the manifests it writes."""

    def __init__(self, argv: Sequence[str] | None = None, module: str | None = None) -> None:
        args = list(sys.argv[1:] if argv is None else argv)
        main = sys.modules.get("__main__")
        name = module or getattr(getattr(main, "__spec__", None), "name", None)
        head = ["python", "-m", name] if name else ["python", *sys.argv[:1]]
        self.command = shlex.join([*head, *args])
        self.started = datetime.datetime.now(datetime.UTC).replace(microsecond=0)
        self.load_start = load_average()

    def manifest(self, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The manifest as a dict: command, commit, start date (UTC), load at start and now, machine."""
        doc: dict[str, Any] = {
            "command": self.command,
            "git_commit": git_commit(),
            "date": self.started.isoformat(),
            "load_average_start": list(self.load_start),
            "load_average_end": list(load_average()),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
        }
        doc.update(extra or {})
        return doc

    def write_manifest(self, csv_path: str | Path, extra: Mapping[str, Any] | None = None) -> Path:
        """Writes the manifest beside `csv_path` (a CSV the script wrote itself); returns its path."""
        path = manifest_path(Path(csv_path))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.manifest(extra), indent=2) + "\n")
        return path

    def write_csv(self, path: str | Path | None, rows: Iterable[Mapping[str, Any]],
                  fields: Sequence[str] | None = None, extra: Mapping[str, Any] | None = None) -> Path | None:
        """Writes `rows` as a CSV at `path` (columns `fields`, default the first row's keys) and the
        manifest beside it; returns the CSV's path. None or ``""`` as `path`: writes nothing."""
        if not path:
            return None
        rows = list(rows)
        columns = list(fields) if fields is not None else (list(rows[0]) if rows else [])
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)
        self.write_manifest(out, extra)
        return out


def _cell(value: Any, fmt: str | None) -> str:
    if value is None:
        return ""
    if fmt is not None:
        return format(value, fmt)
    if isinstance(value, float):
        return f"{value:,.4g}" if abs(value) < 1000 else f"{value:,.0f}"
    if isinstance(value, int) and not isinstance(value, bool):
        return f"{value:,}"
    return str(value)


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None,
                 formats: Mapping[str, str] | None = None) -> str:
    """`rows` as a markdown table (columns `columns`, default the first row's keys); `formats` maps a
    column to a format spec (``",.0f"``); numbers are right-aligned."""
    if not rows:
        return "(no rows)"
    cols = list(columns) if columns is not None else list(rows[0])
    fmts = formats or {}
    cells = [[_cell(r.get(c), fmts.get(c)) for c in cols] for r in rows]
    numeric = [all(isinstance(r.get(c), int | float) or r.get(c) is None for r in rows) for c in cols]
    lines = ["| " + " | ".join(cols) + " |",
             "|" + "|".join("---:" if num else "---" for num in numeric) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in cells]
    return "\n".join(lines)


def print_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None,
                formats: Mapping[str, str] | None = None, title: str | None = None) -> None:
    """Prints `format_table` of `rows`, after `title` if given."""
    if title:
        print(title)
    print(format_table(rows, columns, formats), flush=True)
