#!/usr/bin/env python3
"""Renders a workbench recording in the real rerun web viewer and checks what a user sees.

usage: viewer_check.py KIND RECORDING.rrd OUT.png
  KIND is run, eval or compare (which views the recording's blueprint lays out).

The viewer (`rerun --serve-web`, from the rerun-sdk the CI installs) serves the recording
on loopback; headless Chromium with a software GPU renders it and saves a screenshot. The
checks look for each view's own colours in the part of the window where the blueprint puts
that view: plot lines must span most of their plot's width (the whole training is visible,
not the viewer's follow window), the airspace must show obstacles and flown paths. The page is
screenshotted every few seconds until the checks pass twice in a row or the time is up.
"""

import base64
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

import numpy as np
from PIL import Image

WIDTH, HEIGHT = 1600, 1000
# How long the viewer may take to draw everything (it loads a 30 MB WebAssembly bundle and
# renders with a software GPU).
RENDER_TIMEOUT_S = 240

# Colours the recordings use (src/app/recording): series colours, and the airspace's.
TRAIN_RETURN = (31, 119, 180)     # train/episode_return_mean
TRAIN_SUCCESS = (44, 160, 44)     # train/success_rate
LOSS = (214, 39, 40)              # train/policy_loss
VALIDATION = (255, 127, 14)       # validation/success_rate
EVAL_SEPARATION = (23, 190, 207)  # eval/separation
GOAL = (30, 150, 60)
YARDSTICK = (255, 140, 0)         # the 75 m / 150 m line of the minimum-separation view
COMPARE = [(31, 119, 180), (255, 127, 14)]  # the first two variants (figures::curves::PALETTE)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def viewer_binary():
    """The native viewer inside the rerun-sdk wheel (the `rerun` launcher wraps it)."""
    launcher = shutil.which("rerun")
    if launcher is None:
        sys.exit("viewer_check: no `rerun` on PATH (pip install rerun-sdk==0.36.3)")
    import rerun_cli  # noqa: F401  (the wheel's package holding the binary)
    native = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
    return native if os.access(native, os.X_OK) else launcher


class Browser:
    """Headless Chromium driven over the DevTools protocol: the viewer is given real time
    (its WebAssembly compiles off the page's clock, so a virtual-time budget can run out
    on a busy machine before anything is drawn) and screenshots are taken until the views
    check out or the time is up."""

    def __init__(self, url):
        import websocket  # websocket-client
        self.profile = tempfile.mkdtemp()
        port = free_port()
        self.proc = subprocess.Popen(
            ["chromium", "--headless", "--no-sandbox", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={self.profile}", "--enable-unsafe-swiftshader",
             "--use-angle=swiftshader", f"--window-size={WIDTH},{HEIGHT}",
             f"--remote-debugging-port={port}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.time() + 60
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list") as r:
                    pages = [t for t in json.load(r) if t["type"] == "page"]
                if pages:
                    break
            except OSError:
                pass
            if time.time() > deadline:
                raise RuntimeError("chromium did not start")
            time.sleep(0.3)
        self.ws = websocket.create_connection(pages[0]["webSocketDebuggerUrl"], timeout=120)
        self.next_id = 0
        self.call("Emulation.setDeviceMetricsOverride",
                  width=WIDTH, height=HEIGHT, deviceScaleFactor=1, mobile=False)
        # The viewer follows the system theme; the checks expect its light one.
        self.call("Emulation.setEmulatedMedia",
                  features=[{"name": "prefers-color-scheme", "value": "light"}])
        self.call("Page.navigate", url=url)

    def call(self, method, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg["result"]

    def screenshot(self, out):
        data = self.call("Page.captureScreenshot", format="png")["data"]
        with open(out, "wb") as f:
            f.write(base64.b64decode(data))

    def close(self):
        try:
            self.ws.close()
        finally:
            self.proc.terminate()
            self.proc.wait(timeout=10)
            shutil.rmtree(self.profile, ignore_errors=True)


def render_and_check(rrd, out, kind):
    """Serves `rrd`, opens it in the browser, and checks a screenshot every few seconds
    until every view is as expected (then waits a little and checks once more, so that
    the picture is a settled one) or the time is up. Returns the failed checks."""
    web, grpc = free_port(), free_port()
    log = tempfile.TemporaryFile()
    server = subprocess.Popen(
        [viewer_binary(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
         "--port", str(grpc), rrd],
        stdout=log, stderr=subprocess.STDOUT)
    browser = None
    failures = ["the viewer did not start"]
    try:
        deadline = time.time() + 30
        while time.time() < deadline:
            log.seek(0)
            if b"Hosting a web-viewer" in log.read():
                break
            time.sleep(0.2)
        time.sleep(3)  # the server loads the recording before the viewer connects
        url = f"http://127.0.0.1:{web}?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        browser = Browser(url)
        start = time.time()
        passed_once = False
        while time.time() - start < RENDER_TIMEOUT_S:
            time.sleep(5)
            browser.screenshot(out)
            img = np.asarray(Image.open(out).convert("RGB"))
            print(f"  after {time.time() - start:.0f} s:")
            failures = check(img, kind)
            if not failures:
                if passed_once:
                    break
                passed_once = True
    finally:
        if browser is not None:
            browser.close()
        server.terminate()
        server.wait(timeout=10)
    return failures


def near(color, tol=40):
    """Pixels within `tol` of `color` in every channel."""
    return lambda px: (np.abs(px - np.array(color)) <= tol).all(axis=2)


def obstacle(px):
    """The obstacles' shaded dark blue."""
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (b >= 80) & (b <= 170) & (r <= 70) & (b - r >= 50)


def light_path(px):
    """The successful test trajectories: thin translucent blue over the light map."""
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (b >= 180) & (r >= 110) & (b - r >= 12) & (b - g >= 8)


def light_failure_path(px):
    """The failed test trajectories: thin translucent red over the light map."""
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (r >= 180) & (r - g >= 40) & (r - b >= 40)


def any_path(px):
    """Test trajectories of either outcome: a barely trained policy may fail every one
    (how it fails depends on the CPU's rounding), and its paths must still be drawn."""
    return light_path(px) | light_failure_path(px)


def find(img, box, mask):
    """Pixels matching `mask` inside `box` (fractions x0, y0, x1, y1 of the window): their
    count and the fraction of the box's width their x positions span."""
    h, w, _ = img.shape
    x0, y0, x1, y1 = int(box[0] * w), int(box[1] * h), int(box[2] * w), int(box[3] * h)
    hit = mask(img[y0:y1, x0:x1].astype(int))
    xs = np.nonzero(hit.any(axis=0))[0]
    if len(xs) == 0:
        return 0, 0.0
    return int(hit.sum()), float(xs.max() - xs.min()) / max(1, x1 - x0)


# Each check: (what, box, pixel test, minimum pixels, minimum width fraction spanned).
# Boxes follow the blueprints (src/app/recording/mod.rs `layout`, compare.rs): the window's
# left 60 % holds the airspace (top 60 % of the views) over the minimum-separation tab, the
# right 40 % the time series stacked; the side panels start folded. Training plots must span
# most of their width: the whole run is visible, not the viewer's follow window.
AIRSPACE = (0.0, 0.03, 0.6, 0.5)
MIN_SEP = (0.0, 0.5, 0.6, 0.85)
SERIES = (0.6, 0.03, 1.0, 0.85)
CHECKS = {
    "run": [
        ("airspace: goal region", AIRSPACE, near(GOAL), 30, 0.0),
        ("airspace: obstacles", AIRSPACE, obstacle, 2000, 0.2),
        ("airspace: test trajectories", AIRSPACE, any_path, 300, 0.15),
        ("min separation: yardstick line", MIN_SEP, near(YARDSTICK), 50, 0.45),
        ("plot: training return", SERIES, near(TRAIN_RETURN), 40, 0.6),
        ("plot: training success", SERIES, near(TRAIN_SUCCESS), 40, 0.6),
        ("plot: losses", SERIES, near(LOSS), 40, 0.6),
        ("plot: validation success", SERIES, near(VALIDATION), 40, 0.6),
    ],
    "eval": [
        ("airspace: goal region", AIRSPACE, near(GOAL), 30, 0.0),
        ("airspace: test trajectories", AIRSPACE, light_path, 300, 0.15),
        ("airspace: the last episode's path", AIRSPACE, near((40, 90, 200)), 100, 0.05),
        ("min separation: yardstick line", MIN_SEP, near(YARDSTICK), 50, 0.45),
        ("plot: separation per step", SERIES, near(EVAL_SEPARATION), 40, 0.6),
    ],
    # A multi-agent evaluation: every aircraft in its own colour (src/app/figures/multi.rs
    # `aircraft_rgb`: 1 orange, 2 green, 3 purple), on the map and as its own series.
    "multi": [
        ("airspace: goal region", AIRSPACE, near(GOAL), 30, 0.0),
        ("min separation: yardstick line", MIN_SEP, near(YARDSTICK), 50, 0.45),
    ] + [
        (f"{where}: aircraft {k}", box, near(c, 30), n, span)
        for k, c in ((1, (255, 127, 14)), (2, (44, 160, 44)), (3, (148, 103, 189)))
        for where, box, n, span in (("airspace", AIRSPACE, 100, 0.05),
                                    # (each line broken where its aircraft left, and
                                    # partly under the legend)
                                    ("plot: separation per aircraft", SERIES, 40, 0.4))
    ],
    "compare": [
        (f"plot {side}: variant {k + 1}", box, near(c), 40, 0.6)
        for k, c in enumerate(COMPARE)
        for side, box in (("left", (0.0, 0.03, 0.5, 0.85)), ("right", (0.5, 0.03, 1.0, 0.85)))
    ],
}


def check(img, kind):
    failures = []
    for what, box, mask, min_pixels, min_span in CHECKS[kind]:
        n, span = find(img, box, mask)
        ok = n >= min_pixels and span >= min_span
        print(f"  {'ok  ' if ok else 'FAIL'} {what}: {n} pixels, spanning {span:.0%} of the view"
              f" (need {min_pixels}, {min_span:.0%})")
        if not ok:
            failures.append(what)
    return failures


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in CHECKS:
        sys.exit(__doc__)
    kind, rrd, out = sys.argv[1], os.path.abspath(sys.argv[2]), os.path.abspath(sys.argv[3])
    os.makedirs(os.path.dirname(out), exist_ok=True)
    print(f"{kind}: rendering {rrd}")
    failures = render_and_check(rrd, out, kind)
    if failures:
        sys.exit(f"{kind}: views not as expected: {', '.join(failures)} (screenshot {out})")
    print(f"{kind}: every view as expected ({out})")


if __name__ == "__main__":
    main()
