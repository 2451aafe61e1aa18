"""Open pages of the built site in headless Chromium: screenshots, broken images, unrendered math.

Serves the built site (``mkdocs build``) on 127.0.0.1, drives Chromium through its DevTools
protocol (on loopback only), and for each page: waits until it has loaded, scrolls to the
page's #anchor if it has one, counts the math that KaTeX did not typeset or could not parse,
lists the images that did not load, and saves a screenshot. Exits with status 1 if any page
has a problem. The screenshots are evidence for a review, not site content: they go to
``--out`` (default: a new temporary folder), never into docs/.

Usage::

    mkdocs build --strict
    python docs/scripts/browser_check.py [--site site] [--out FOLDER] [PAGE ...]

PAGE is a path of the site, e.g. ``api/controllers/#lurempc.RobustMPC`` (default: the home
page, the API reference of RobustMPC and two tutorials). Needs Chromium
(``apt-get install chromium``); the only other dependency is tornado (installed with
Dask's distributed).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import functools
import http.server
import json
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

from tornado.websocket import websocket_connect

PAGES = ("", "api/controllers/#lurempc.RobustMPC", "getting-started/", "model/", "deploy-c/")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,1000",
    "--remote-debugging-address=127.0.0.1",
    "--remote-debugging-port=0",
)
PROBE = """(() => {
  const broken = [...document.images].filter(i => !i.complete || i.naturalWidth === 0).map(i => i.src);
  return JSON.stringify({
    title: document.title,
    math: document.querySelectorAll('.katex').length,
    untypeset: document.querySelectorAll('.arithmatex:not([data-typeset])').length,
    katex_errors: document.querySelectorAll('.katex-error').length,
    images: document.images.length,
    broken_images: broken,
  });
})()"""
SETTLE_S = 1.0
"""Wait after the load event, for the math script and the web fonts (a fixed pause; the page is local)."""
TIMEOUT_S = 60.0


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
        pass


def _serve(site: Path) -> tuple[http.server.ThreadingHTTPServer, str]:
    handler = functools.partial(_Quiet, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/"


def _devtools_port(profile: Path) -> int:
    deadline = time.monotonic() + TIMEOUT_S
    marker = profile / "DevToolsActivePort"
    while time.monotonic() < deadline:
        if marker.exists() and marker.read_text().strip():
            return int(marker.read_text().split()[0])
        time.sleep(0.1)
    raise RuntimeError("Chromium did not open its DevTools port")


class _Tab:
    """One page target, spoken to through the DevTools protocol."""

    def __init__(self, connection: Any) -> None:
        self._ws, self._next = connection, 0

    async def call(self, method: str, **params: Any) -> dict[str, Any]:
        self._next += 1
        await self._ws.write_message(json.dumps({"id": self._next, "method": method, "params": params}))
        while True:
            message = await asyncio.wait_for(self._ws.read_message(), TIMEOUT_S)
            if message is None:
                raise RuntimeError("Chromium closed the connection")
            reply = json.loads(message)
            if reply.get("id") == self._next:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    async def evaluate(self, expression: str) -> Any:
        result = await self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result["result"].get("value")

    async def open(self, url: str) -> dict[str, Any]:
        await self.call("Page.navigate", url=url)
        deadline = time.monotonic() + TIMEOUT_S
        while await self.evaluate("document.readyState") != "complete":
            if time.monotonic() > deadline:
                raise RuntimeError(f"{url} did not finish loading")
            await asyncio.sleep(0.1)
        await asyncio.sleep(SETTLE_S)
        if "#" in url:
            anchor = json.dumps(url.split("#", 1)[1])
            await self.evaluate(f"document.getElementById(decodeURIComponent({anchor}))?.scrollIntoView()")
            await asyncio.sleep(0.2)
        return json.loads(await self.evaluate(PROBE))

    async def screenshot(self, path: Path) -> None:
        shot = await self.call("Page.captureScreenshot", format="png")
        path.write_bytes(base64.b64decode(shot["data"]))


async def _check(port: int, base: str, pages: list[str], out: Path) -> list[str]:
    targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=TIMEOUT_S).read())
    page = next(t for t in targets if t.get("type") == "page")
    tab = _Tab(await websocket_connect(page["webSocketDebuggerUrl"], max_message_size=1 << 28))
    await tab.call("Emulation.setDeviceMetricsOverride", width=1400, height=1000, deviceScaleFactor=1, mobile=False)
    problems: list[str] = []
    for k, path in enumerate(pages):
        report = await tab.open(base + path)
        name = f"{k:02d}-{(path.split('#')[0].strip('/') or 'home').replace('/', '-')}.png"
        await tab.screenshot(out / name)
        print(f"{path or '/'}: {json.dumps(report)} -> {out / name}")
        if report["untypeset"] or report["katex_errors"] or report["broken_images"]:
            problems.append(f"{path or '/'}: {report}")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="*", default=list(PAGES), help="site paths (default: a few key pages)")
    parser.add_argument("--site", type=Path, default=Path("site"), help="the built site (default ./site)")
    parser.add_argument("--out", type=Path, help="folder for the screenshots (default: a new temporary one)")
    parser.add_argument("--chromium", default="chromium", help="the browser's command (default chromium)")
    args = parser.parse_args()
    if not (args.site / "index.html").is_file():
        parser.error(f"{args.site} holds no built site; run `mkdocs build` first")
    out = args.out or Path(tempfile.mkdtemp(prefix="lurempc-site-shots-"))
    out.mkdir(parents=True, exist_ok=True)
    server, base = _serve(args.site)
    with tempfile.TemporaryDirectory() as profile:
        browser = subprocess.Popen(
            [args.chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            problems = asyncio.run(_check(_devtools_port(Path(profile)), base, args.pages, out))
        finally:
            browser.terminate()
            browser.wait(timeout=TIMEOUT_S)
            server.shutdown()
    for problem in problems:
        print(f"PROBLEM {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
