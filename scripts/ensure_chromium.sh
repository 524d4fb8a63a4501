#!/usr/bin/env bash
# Make sure Debian's chromium is at /usr/bin/chromium: the dashboard's browser tests drive it
# through Playwright (which is never allowed to download a browser of its own).
# Installs the package when missing and root.
set -euo pipefail
if [ -x /usr/bin/chromium ]; then
    exit 0
fi
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "chromium missing: installing Debian's chromium package (for the dashboard's browser tests)" >&2
    apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium
    exit 0
fi
echo "error: /usr/bin/chromium not found; install Debian's chromium package (apt-get install chromium)" >&2
exit 1
