"""Load mocapd's live 3D view in headless Chromium and report what a viewer sees.

Drives a real Chromium through the DevTools protocol (the `websockets` package): opens the
page, waits until it has drawn frames of a calibrated skeleton, takes two screenshots some
frames apart, and collects every console error, uncaught exception and failed load.
Compares the screenshots with Pillow in the skeleton region (the canvas outside the
status panel). Prints one JSON object.

usage: live_view.py CHROMIUM URL OUT_DIR
"""

import base64
import io
import json
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from PIL import Image, ImageChops
from websockets.sync.client import connect

WIDTH, HEIGHT = 1280, 720
# The status panel (top left) is left out of the skeleton region.
PANEL = (0, 0, 310, 470)


class Page:
    def __init__(self, ws):
        self.ws = ws
        self.next_id = 0
        self.problems = []

    def _note(self, event):
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in params.get("args", []))
            self.problems.append(f"console.{params['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            text = details.get("exception", {}).get("description") or details.get("text")
            self.problems.append(f"exception: {text}")
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            entry = params["entry"]
            self.problems.append(f"log: {entry.get('text')} {entry.get('url', '')}".strip())

    def call(self, method, **params):
        self.next_id += 1
        ident = self.next_id
        self.ws.send(json.dumps({"id": ident, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv(timeout=30))
            if message.get("id") == ident:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            self._note(message)

    def evaluate(self, expression):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    def drain(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                self._note(json.loads(self.ws.recv(timeout=max(0.01, end - time.monotonic()))))
            except TimeoutError:
                break

    def screenshot(self):
        data = self.call("Page.captureScreenshot", format="png")["data"]
        return Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB")


def skeleton_region(image):
    """The canvas without the status panel: the panel's area painted black."""
    region = image.copy()
    region.paste((0, 0, 0), PANEL)
    return region


def changed_pixels(a, b, threshold=40):
    diff = ImageChops.difference(skeleton_region(a), skeleton_region(b)).convert("L")
    return sum(diff.histogram()[threshold + 1:])


def bright_pixels(image, threshold=150):
    gray = skeleton_region(image).convert("L")
    return sum(gray.histogram()[threshold + 1:])


def main():
    chromium, url, out_dir = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    out_dir.mkdir(parents=True, exist_ok=True)
    profile = tempfile.mkdtemp(prefix="mocapd-chromium-")
    browser = subprocess.Popen(
        [
            chromium,
            "--headless=new",
            "--no-sandbox",
            "--no-first-run",
            "--disable-dev-shm-usage",
            # WebGL in software: no GPU on a CI machine.
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            f"--window-size={WIDTH},{HEIGHT}",
            "--remote-debugging-port=0",
            f"--user-data-dir={profile}",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    report = {}
    try:
        port_file = Path(profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().count("\n") >= 1):
            if time.monotonic() > deadline or browser.poll() is not None:
                raise RuntimeError("Chromium did not start its DevTools endpoint")
            time.sleep(0.1)
        port = int(port_file.read_text().splitlines()[0])
        targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list"))
        page_target = next(t for t in targets if t.get("type") == "page")
        with connect(page_target["webSocketDebuggerUrl"], max_size=64 * 1024 * 1024) as ws:
            page = Page(ws)
            for domain in ("Page", "Runtime", "Log"):
                page.call(f"{domain}.enable")
            page.call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT,
                      deviceScaleFactor=1, mobile=False)
            page.call("Page.navigate", url=url)
            deadline = time.monotonic() + 40
            state = None
            while time.monotonic() < deadline:
                state = page.evaluate(
                    "window.mocapd ? {drawn: window.mocapd.drawn, frames: window.mocapd.frames,"
                    " calibrated: !!(window.mocapd.last && window.mocapd.last.calibrated"
                    " && window.mocapd.last.segments)} : null"
                )
                if state and state["calibrated"] and state["drawn"] >= 30:
                    break
                page.drain(0.2)
            report["before"] = state
            page.drain(0.5)
            first = page.screenshot()
            frame_1 = page.evaluate("window.mocapd.last.frame")
            page.drain(0.8)
            second = page.screenshot()
            frame_2 = page.evaluate("window.mocapd.last.frame")
            first.save(out_dir / "live-1.png")
            second.save(out_dir / "live-2.png")
            report.update(
                frame_1=frame_1,
                frame_2=frame_2,
                changed_pixels=changed_pixels(first, second),
                bright_pixels=bright_pixels(second),
                state=page.evaluate("document.getElementById('state').textContent"),
                fps=page.evaluate("document.getElementById('fps').textContent"),
                joints=page.evaluate("document.querySelectorAll('#joints > div').length"),
                webgl=page.evaluate("!!document.createElement('canvas').getContext('webgl2')"),
            )
            page.drain(0.3)
            report["problems"] = page.problems
    finally:
        browser.terminate()
        try:
            browser.wait(timeout=10)
        except subprocess.TimeoutExpired:
            browser.kill()
    print(json.dumps(report))


if __name__ == "__main__":
    main()
