#!/usr/bin/env bash
# Make sure Debian's chromium is at /usr/bin/chromium: the dashboard's browser tests drive it
# through Playwright (which is never allowed to download a browser of its own).
# When the binary is there, apt is not touched at all. When it is missing and we are root, only
# the chromium package is installed: no recommended packages, nothing already installed upgraded.
# WAREHOUSE_CHROMIUM names another binary to look for (the script's own test uses it).
set -euo pipefail
CHROMIUM="${WAREHOUSE_CHROMIUM:-/usr/bin/chromium}"
if [ -x "$CHROMIUM" ]; then
    exit 0
fi
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "$CHROMIUM missing: installing Debian's chromium package (for the dashboard's browser tests)" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q --no-install-recommends --no-upgrade chromium
    if [ -x "$CHROMIUM" ]; then
        exit 0
    fi
    echo "error: apt-get installed chromium but $CHROMIUM is still missing" >&2
    exit 1
fi
echo "error: $CHROMIUM not found; install Debian's chromium package (apt-get install --no-install-recommends chromium)" >&2
exit 1
