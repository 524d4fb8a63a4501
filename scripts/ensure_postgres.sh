#!/usr/bin/env bash
# Make sure PostgreSQL server binaries (initdb, pg_ctl) exist; the test suite starts its own
# throwaway cluster with them. When they are there (on PATH or under /usr/lib/postgresql/*/bin),
# apt is not touched at all. When they are missing and we are root, only the postgresql package is
# installed: no recommended packages, nothing already installed upgraded.
# WAREHOUSE_POSTGRES_LIB names another folder to look under (the script's own test uses it).
set -euo pipefail
PG_LIB="${WAREHOUSE_POSTGRES_LIB:-/usr/lib/postgresql}"

have_initdb() {
    command -v initdb >/dev/null 2>&1 && return 0
    local candidate
    for candidate in "$PG_LIB"/*/bin/initdb; do
        [ -x "$candidate" ] && return 0
    done
    return 1
}

if have_initdb; then
    exit 0
fi
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "PostgreSQL server binaries missing: installing Debian's postgresql package" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q --no-install-recommends --no-upgrade postgresql
    if have_initdb; then
        exit 0
    fi
    echo "error: apt-get installed postgresql but initdb is still not found (PATH or $PG_LIB/*/bin)" >&2
    exit 1
fi
echo "error: PostgreSQL server binaries (initdb, pg_ctl) not found; install postgresql (apt-get install --no-install-recommends postgresql)" >&2
exit 1
