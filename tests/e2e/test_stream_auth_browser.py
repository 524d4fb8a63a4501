"""What a browser sees of a refused stream: headless Chromium opens the WebSocket from a page and reports back.

The page comes from another origin listed in WAREHOUSE_CORS_ORIGINS (so that the Origin check lets it
through and the key decides); it reports each stream's close code, chosen subprotocol and first message.
"""

from __future__ import annotations

import json
import queue
import shutil
import subprocess
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from api.server import free_port

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
KEY = "wh_browser-key-123"
PAGE = """<!doctype html><html><body><script>
async function open(url, protocols) {
  return new Promise((resolve) => {
    const ws = protocols ? new WebSocket(url, protocols) : new WebSocket(url);
    let first = null;
    ws.onmessage = (e) => { if (first === null) first = JSON.parse(e.data); };
    ws.onclose = (e) => resolve({code: e.code, protocol: ws.protocol, first});
  });
}
(async () => {
  const url = "WS_URL";
  const results = {
    none: await open(url),
    wrong: await open(url, ["warehouse", "warehouse.api-key.nope"]),
    right: await open(url, ["warehouse", "warehouse.api-key.KEY"]),
  };
  await fetch("/report?" + encodeURIComponent(JSON.stringify(results)));
})();
</script></body></html>
"""


def _page_server(port: int, page: str, reports: queue.Queue[str]) -> ThreadingHTTPServer:
    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 - http.server's naming
            parts = urlsplit(self.path)
            if parts.path == "/report":
                reports.put(unquote(parts.query))
            body = page.encode() if parts.path == "/" else b""
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *_args: object) -> None:
            return

    server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium package")
def test_a_browser_sees_close_code_1008_and_the_reason(start_server, tmp_path):
    page_port = free_port()
    api = start_server(WAREHOUSE_API_KEY=KEY, WAREHOUSE_CORS_ORIGINS=f"http://127.0.0.1:{page_port}")
    ws_url = api.url.replace("http://", "ws://") + "/fleets/1/stream"
    reports: queue.Queue[str] = queue.Queue()
    page = _page_server(page_port, PAGE.replace("WS_URL", ws_url).replace("KEY", KEY), reports)
    browser = subprocess.Popen(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path / 'chromium'}",
         "--remote-debugging-port=0", f"http://127.0.0.1:{page_port}/"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        results = json.loads(reports.get(timeout=60))
    finally:
        browser.terminate()
        try:
            browser.wait(10)
        except subprocess.TimeoutExpired:
            browser.kill()
            browser.wait()
        page.shutdown()
        page.server_close()
    # Without a key, or with a wrong one: the page gets the reason and close code 1008 (not a bare 1006).
    for case in ("none", "wrong"):
        assert results[case]["code"] == 1008, results
        assert results[case]["first"]["status"] == 401 and results[case]["first"]["field"] == "X-API-Key"
    assert results["wrong"]["protocol"] == "warehouse"
    # With the key as a subprotocol it is let in (and told there is no fleet 1).
    assert results["right"]["protocol"] == "warehouse" and results["right"]["code"] == 4404
    assert results["right"]["first"]["field"] == "fleet_id"

