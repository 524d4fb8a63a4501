"""scripts/ensure_chromium.sh and scripts/ensure_postgres.sh, run with a fake apt-get on PATH.

`make test` runs both. When the binary is already there they must not call apt at all; when it is
missing they install only the one package, without recommended packages and without upgrading
anything already installed. The fake apt-get records its arguments (and, when asked to install,
puts the binary where the script looks, as the real package would); a fake `id` says root.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
BASH = "/bin/bash"
CHMOD = "/bin/chmod"


def _fake_bin(tmp_path: Path, installs: Path | None) -> tuple[Path, Path]:
    """A folder holding only `apt-get` and `id`; returns (folder, the file apt-get's calls go to)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    calls = tmp_path / "apt-calls.txt"
    make = ""
    if installs is not None:
        make = (f'if [ "$1" = install ]; then printf "#!/bin/sh\\n" > "{installs}"; '
                f'{CHMOD} +x "{installs}"; fi\n')
    (bin_dir / "apt-get").write_text(f'#!/bin/sh\necho "$*" >> "{calls}"\n{make}')
    (bin_dir / "id").write_text("#!/bin/sh\necho 0\n")
    for tool in ("apt-get", "id"):
        (bin_dir / tool).chmod(0o755)
    return bin_dir, calls


def _run(script: str, bin_dir: Path, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [BASH, str(SCRIPTS / script)], env={"PATH": str(bin_dir), **env},
        capture_output=True, text=True, timeout=60, check=False,
    )


def _calls(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def _assert_installs_only(calls: list[str], package: str) -> None:
    assert calls[0] == "update -q", calls
    assert len(calls) == 2, calls
    words = calls[1].split()
    assert words[0] == "install" and words[-1] == package, calls
    assert "--no-install-recommends" in words and "--no-upgrade" in words, calls
    assert [w for w in words[1:] if not w.startswith("-")] == [package], calls
    assert not any(c.split()[0] in ("upgrade", "dist-upgrade", "full-upgrade") for c in calls), calls


def test_chromium_present_leaves_apt_alone(tmp_path: Path) -> None:
    chromium = tmp_path / "chromium"
    chromium.write_text("#!/bin/sh\n")
    chromium.chmod(0o755)
    bin_dir, calls = _fake_bin(tmp_path, installs=None)
    done = _run("ensure_chromium.sh", bin_dir, WAREHOUSE_CHROMIUM=str(chromium))
    assert done.returncode == 0, done.stderr
    assert _calls(calls) == []


def test_chromium_missing_installs_only_chromium(tmp_path: Path) -> None:
    chromium = tmp_path / "chromium"
    bin_dir, calls = _fake_bin(tmp_path, installs=chromium)
    done = _run("ensure_chromium.sh", bin_dir, WAREHOUSE_CHROMIUM=str(chromium))
    assert done.returncode == 0, done.stderr
    _assert_installs_only(_calls(calls), "chromium")


def test_chromium_still_missing_after_apt_is_an_error(tmp_path: Path) -> None:
    chromium = tmp_path / "chromium"
    bin_dir, calls = _fake_bin(tmp_path, installs=None)
    done = _run("ensure_chromium.sh", bin_dir, WAREHOUSE_CHROMIUM=str(chromium))
    assert done.returncode == 1
    assert f"{chromium} is still missing" in done.stderr
    _assert_installs_only(_calls(calls), "chromium")


def test_postgres_present_leaves_apt_alone(tmp_path: Path) -> None:
    # Found under the PostgreSQL library folder (Debian's layout) ...
    lib = tmp_path / "postgresql"
    (lib / "15" / "bin").mkdir(parents=True)
    initdb = lib / "15" / "bin" / "initdb"
    initdb.write_text("#!/bin/sh\n")
    initdb.chmod(0o755)
    bin_dir, calls = _fake_bin(tmp_path, installs=None)
    done = _run("ensure_postgres.sh", bin_dir, WAREHOUSE_POSTGRES_LIB=str(lib))
    assert done.returncode == 0, done.stderr
    assert _calls(calls) == []
    # ... or on PATH.
    initdb.unlink()
    (bin_dir / "initdb").write_text("#!/bin/sh\n")
    (bin_dir / "initdb").chmod(0o755)
    done = _run("ensure_postgres.sh", bin_dir, WAREHOUSE_POSTGRES_LIB=str(lib))
    assert done.returncode == 0, done.stderr
    assert _calls(calls) == []


def test_postgres_missing_installs_only_postgresql(tmp_path: Path) -> None:
    lib = tmp_path / "postgresql"
    (lib / "15" / "bin").mkdir(parents=True)
    bin_dir, calls = _fake_bin(tmp_path, installs=lib / "15" / "bin" / "initdb")
    done = _run("ensure_postgres.sh", bin_dir, WAREHOUSE_POSTGRES_LIB=str(lib))
    assert done.returncode == 0, done.stderr
    _assert_installs_only(_calls(calls), "postgresql")


def test_postgres_missing_without_root_says_what_to_install(tmp_path: Path) -> None:
    lib = tmp_path / "postgresql"
    bin_dir, calls = _fake_bin(tmp_path, installs=None)
    (bin_dir / "id").write_text("#!/bin/sh\necho 1000\n")
    done = _run("ensure_postgres.sh", bin_dir, WAREHOUSE_POSTGRES_LIB=str(lib))
    assert done.returncode == 1
    assert "install postgresql" in done.stderr
    assert _calls(calls) == []
