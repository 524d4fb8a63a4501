"""Take the README's dashboard screenshot (docs/img/dashboard.png) of a live fleet.

    .venv/bin/python scripts/dashboard_screenshot.py [--policy POLICY.npz] [--out docs/img/dashboard.png]

Starts the service on a throwaway SQLite file, uploads the policy (or trains
a short one), starts a fleet of 3 robots and 2 humans, queues deliveries,
opens the dashboard in Debian's headless Chromium (through Playwright, as the
browser tests do) and saves the picture. Needs the `test` extra and
/usr/bin/chromium (scripts/ensure_chromium.sh).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import httpx
from playwright.sync_api import sync_playwright

from api.server import start_server_process

CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, default=None, help="a policy file (default: train one, about 20 s)")
    parser.add_argument("--out", type=Path, default=Path("docs/img/dashboard.png"))
    parser.add_argument("--seconds", type=float, default=9.0, help="how long the fleet runs before the picture")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="dashboard-shot-"))
    policy_path = args.policy
    if policy_path is None:
        from curricula.train import train_policy

        policy, _ = train_policy(strategy="tl-cl", episodes=(300, 300, 300, 600), seed=0)
        policy_path = work / "policy.npz"
        policy.save(policy_path)
    server = start_server_process(f"sqlite:///{work / 'shot.db'}", log_path=work / "server.log")
    try:
        with httpx.Client(base_url=server.url, timeout=30) as api:
            with open(policy_path, "rb") as f:
                policy_row = api.post("/policies", files={"file": ("policy.npz", f)}).json()
            fleet = api.post("/fleets", json={"policy_id": policy_row["id"], "robots": 3, "humans": 2, "tick_rate_hz": 6, "seed": 3}).json()
            for i in range(9):
                api.post("/tasks", json={"fleet_id": fleet["id"], "desk": i % 3, "goal": (i * 2 + 1) % 3, "priority": (i * 7) % 3})
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS, headless=True)
            page = browser.new_page(viewport={"width": 1440, "height": 900}, device_scale_factor=1)
            page.goto(f"{server.url}/")
            page.wait_for_selector("#connection[data-state=live]")
            time.sleep(args.seconds / 2)
            queued = page.locator("#tasks-body tr[data-status='queued'] button[data-cancel]")
            if queued.count():
                queued.last.click()
            time.sleep(args.seconds / 2)
            in_flight = page.locator("#tasks-body tr[data-status='delivering'], #tasks-body tr[data-status='returning']")
            (in_flight.first if in_flight.count() else page.locator("#tasks-body tr").first).click()
            page.wait_for_selector("#timeline:not([hidden]) #timeline-list li")
            time.sleep(0.5)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(args.out))
            browser.close()
        print(f"wrote {args.out}")
    finally:
        server.stop()


if __name__ == "__main__":
    main()
