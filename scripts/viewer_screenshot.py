"""A recording's default layout in the Rerun web viewer, as a PNG: what a reviewer sees on opening it.

    python scripts/viewer_screenshot.py out/spin.rrd docs/viewer.png [--wait 40]

Serves the recording with ``rerun --serve-web`` (the viewer from rerun-sdk) on
localhost, opens it in headless Chromium (Debian's ``chromium``; WebGL on the
SwiftShader software rasteriser) through the DevTools protocol, waits ``--wait``
seconds of wall time for the viewer to load and lay out, and saves the window,
1600 x 1000. Needs ``chromium`` on the PATH and ``websockets`` (installed with
mujoco, by mujoco-studio).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

WINDOW = (1600, 1000)
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--use-gl=angle", "--use-angle=swiftshader",
                  "--enable-unsafe-swiftshader")


def _wait_for(url: str, timeout_s: float) -> bytes:
    end = time.monotonic() + timeout_s
    while True:
        try:
            return urllib.request.urlopen(url, timeout=2).read()
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


async def _screenshot(ws_url: str, page_url: str, wait_s: float) -> bytes:
    import websockets

    async with websockets.connect(ws_url, max_size=64 << 20) as ws:
        ids = iter(range(1, 1 << 30))

        async def call(method: str, **params):
            n = next(ids)
            await ws.send(json.dumps({"id": n, "method": method, "params": params}))
            while True:
                message = json.loads(await ws.recv())
                if message.get("id") == n:
                    return message.get("result", {})

        await call("Emulation.setDeviceMetricsOverride", width=WINDOW[0], height=WINDOW[1], deviceScaleFactor=1,
                   mobile=False)
        await call("Page.navigate", url=page_url)
        await asyncio.sleep(wait_s)
        return base64.b64decode((await call("Page.captureScreenshot", format="png"))["data"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", help="a .rrd file")
    parser.add_argument("png", help="where the screenshot goes")
    parser.add_argument("--wait", type=float, default=40.0, help="seconds for the viewer to load (default 40)")
    parser.add_argument("--port", type=int, default=9090, help="the web viewer's port (gRPC: 9876)")
    args = parser.parse_args(argv)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        print("viewer_screenshot: error: no chromium on the PATH (apt-get install chromium)", file=sys.stderr)
        return 2
    rerun = Path(sys.executable).with_name("rerun")
    server = subprocess.Popen([str(rerun if rerun.exists() else "rerun"), "--serve-web", args.recording,
                               "--web-viewer-port", str(args.port)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile:
        chrome = subprocess.Popen([browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                                   f"--window-size={WINDOW[0]},{WINDOW[1]}", "--remote-debugging-port=9222",
                                   "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        try:
            _wait_for(f"http://127.0.0.1:{args.port}/", 30.0)
            tabs = json.loads(_wait_for("http://127.0.0.1:9222/json", 30.0))
            ws_url = next(t["webSocketDebuggerUrl"] for t in tabs if t["type"] == "page")
            page = f"http://127.0.0.1:{args.port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Frelay"
            Path(args.png).write_bytes(asyncio.run(_screenshot(ws_url, page, args.wait)))
        finally:
            for process in (chrome, server):  # each with its children (the rerun wrapper starts the viewer)
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    print(args.png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
