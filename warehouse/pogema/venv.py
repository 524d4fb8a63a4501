"""The POGEMA 1.3.0 environment in a virtual environment of its own, built once under the user's cache.

POGEMA 1.3.0 (the version the published results were produced with) needs
pydantic 1.x and gymnasium 0.28.1, which cannot live beside this project's
pydantic 2 and gymnasium 1.x, so it runs in a separate interpreter
(`warehouse.pogema.child`). `ensure_venv` builds that interpreter from the
package registry with pip the first time it is needed and reuses it after.

Where: ``$XDG_CACHE_HOME/warehouse/pogema-1.3.0`` (``~/.cache/warehouse/...``
when XDG_CACHE_HOME is unset); ``WAREHOUSE_POGEMA_VENV`` names another folder.
A build holds a lock file beside the folder, so parallel jobs and test runs
wait for one build instead of racing; the folder counts as built only once
the marker file ``warehouse-ready.json`` (the requirements it was built
with) is written last, so an interrupted build is thrown away and redone.

Pins. POGEMA 1.3.0 declares numpy <= 1.23.1 and pydantic <= 1.9.1, for which
no wheels exist on Python 3.11 (pip would compile numpy from source); it is
installed without its declared dependencies, next to numpy <= 1.26.4 and
pydantic 1.x with wheels, which run its code unchanged (it uses neither the
numpy aliases removed in 1.24 nor any pydantic API changed within 1.x).
PyYAML reads the benchmark's stored ``config.yaml`` and ``maps.yaml`` there.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

POGEMA_VERSION = "1.3.0"
REQUIREMENTS: tuple[str, ...] = ("numpy>=1.19.2,<=1.26.4", "pydantic>=1.10,<2", "gymnasium==0.28.1",
                                 "pyyaml>=6,<7")
"""Installed beside ``pogema==1.3.0`` (which goes in with ``--no-deps``, see the module docstring)."""
PYTHONS = ("python3.12", "python3.11", "python3.10")
"""Interpreters tried, in order, when the running one is too new for POGEMA's pins (3.13 and later)."""
MARKER = "warehouse-ready.json"


class VenvError(RuntimeError):
    """The POGEMA environment could not be built or used; the message says which step failed and why."""


def venv_dir() -> Path:
    """Where the POGEMA environment lives (see the module docstring)."""
    override = os.environ.get("WAREHOUSE_POGEMA_VENV")
    if override:
        return Path(override).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache).expanduser() / "warehouse" / f"pogema-{POGEMA_VERSION}"


def venv_python(root: Path) -> Path:
    return root / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _spec() -> dict[str, object]:
    return {"pogema": POGEMA_VERSION, "requirements": list(REQUIREMENTS)}


def is_ready(root: Path | None = None) -> bool:
    """True when `root` (default `venv_dir()`) holds a finished build of the current requirements."""
    root = venv_dir() if root is None else root
    try:
        return bool(json.loads((root / MARKER).read_text()) == _spec()) and venv_python(root).exists()
    except (OSError, ValueError):
        return False


def base_python() -> str:
    """An interpreter older than 3.13 to build the environment from: this one, or one on PATH."""
    if sys.version_info < (3, 13):
        return sys.executable
    for name in PYTHONS:
        found = shutil.which(name)
        if found:
            return found
    raise VenvError(f"POGEMA {POGEMA_VERSION} needs Python < 3.13 and this is {sys.version.split()[0]}; "
                    f"none of {', '.join(PYTHONS)} is on PATH (install one, or set WAREHOUSE_POGEMA_VENV "
                    "to a folder holding a built environment)")


def ensure_venv(progress: Callable[[str], None] | None = None, root: Path | None = None) -> Path:
    """The POGEMA environment's python, building the environment first if it is not there yet.

    `progress` gets one line when a build starts and one when it ends. Raises
    `VenvError` naming the failed step (venv, pip) with the end of its output.
    """
    root = venv_dir() if root is None else root
    if is_ready(root):
        return venv_python(root)
    say = progress or (lambda line: None)
    try:
        root.parent.mkdir(parents=True, exist_ok=True)
        lock = open(root.parent / f".{root.name}.lock", "w")  # noqa: SIM115 (held for the whole build)
    except OSError as exc:
        raise VenvError(f"cannot create the POGEMA environment's folder {root.parent}: {exc.strerror}") from None
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if is_ready(root):  # another process built it while this one waited
            return venv_python(root)
        say(f"building the POGEMA {POGEMA_VERSION} environment in {root} (once; about a minute)...")
        start = time.monotonic()
        if root.exists():
            shutil.rmtree(root)  # an unfinished build
        python = base_python()
        _run([python, "-m", "venv", str(root)], "create the virtual environment")
        pip = [str(venv_python(root)), "-m", "pip", "install", "--disable-pip-version-check", "--quiet"]
        _run([*pip, "--no-deps", f"pogema=={POGEMA_VERSION}"], f"install pogema=={POGEMA_VERSION}")
        _run([*pip, *REQUIREMENTS], "install " + " ".join(REQUIREMENTS))
        _run([str(venv_python(root)), "-c", "import pogema, yaml; print(pogema.__version__)"],
             "import pogema in the new environment", expect=POGEMA_VERSION)
        (root / MARKER).write_text(json.dumps(_spec()))
        say(f"built the POGEMA {POGEMA_VERSION} environment in {time.monotonic() - start:.0f} s")
    return venv_python(root)


def _run(cmd: list[str], what: str, expect: str | None = None) -> None:
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise VenvError(f"building the POGEMA environment: could not {what}: {exc}") from None
    if done.returncode != 0 or (expect is not None and done.stdout.strip() != expect):
        lines = [ln for ln in (done.stderr + done.stdout).splitlines()
                 if ln.strip() and not ln.startswith("WARNING: Location")]
        tail = "\n  ".join(lines[-8:]) or f"exit code {done.returncode}"
        raise VenvError(f"building the POGEMA environment: could not {what}:\n  {tail}")
