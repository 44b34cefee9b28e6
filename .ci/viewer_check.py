#!/usr/bin/env python3
"""Renders a workbench recording in the real rerun web viewer and checks what a user sees.

usage: viewer_check.py KIND RECORDING.rrd OUT.png
  KIND is run, eval or compare (which views the recording's blueprint lays out).

The viewer (`rerun --serve-web`, from the rerun-sdk the CI installs) serves the recording
on loopback; headless Chromium with a software GPU renders it and saves a screenshot. The
checks look for each view's own colours in the part of the window where the blueprint puts
that view: plot lines must span most of their plot's width (the whole training is visible,
not the viewer's follow window), the airspace must show obstacles and flown paths. A render
that is still loading fails the checks and is retried with a longer wait.
"""

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np
from PIL import Image

WIDTH, HEIGHT = 1600, 1000
WAITS_MS = [30000, 60000, 120000]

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


def screenshot(rrd, out, wait_ms):
    web, grpc = free_port(), free_port()
    log = tempfile.TemporaryFile()
    server = subprocess.Popen(
        [viewer_binary(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
         "--port", str(grpc), rrd],
        stdout=log, stderr=subprocess.STDOUT)
    profile = tempfile.mkdtemp()
    try:
        deadline = time.time() + 30
        while time.time() < deadline:
            log.seek(0)
            if b"Hosting a web-viewer" in log.read():
                break
            time.sleep(0.2)
        time.sleep(3)  # the server loads the recording before the viewer connects
        url = f"http://127.0.0.1:{web}?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        if os.path.exists(out):
            os.remove(out)
        subprocess.run(
            ["chromium", "--headless", "--no-sandbox", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
             f"--window-size={WIDTH},{HEIGHT}", f"--virtual-time-budget={wait_ms}",
             f"--screenshot={out}", url],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=wait_ms / 1000 + 180)
    finally:
        server.terminate()
        server.wait(timeout=10)
        shutil.rmtree(profile, ignore_errors=True)
    return os.path.exists(out)


def find(img, box, color, tol=40):
    """Pixels of `color` (each channel within `tol`) inside `box` (fractions x0, y0, x1, y1
    of the window): their count and the fraction of the box's width their x positions span."""
    h, w, _ = img.shape
    x0, y0, x1, y1 = int(box[0] * w), int(box[1] * h), int(box[2] * w), int(box[3] * h)
    part = img[y0:y1, x0:x1].astype(int)
    hit = (np.abs(part - np.array(color)) <= tol).all(axis=2)
    xs = np.nonzero(hit.any(axis=0))[0]
    if len(xs) == 0:
        return 0, 0.0
    return int(hit.sum()), float(xs.max() - xs.min()) / max(1, x1 - x0)


# Each check: (what, box, colour, minimum pixels, minimum width fraction spanned).
# Boxes follow the blueprints (src/app/recording/mod.rs `layout`, compare.rs): the window's
# left 60 % holds the airspace (top 60 % of the views) over the minimum-separation tab, the
# right 40 % the time series stacked; the side panels start folded.
CHECKS = {
    "run": [
        ("airspace: goal region", (0.0, 0.03, 0.6, 0.5), GOAL, 30, 0.0),
        ("airspace: test trajectories", (0.0, 0.03, 0.6, 0.5), (40, 90, 200), 300, 0.3),
        ("min separation: yardstick line", (0.0, 0.45, 0.6, 0.85), YARDSTICK, 50, 0.6),
        ("plot: training return", (0.6, 0.03, 1.0, 0.85), TRAIN_RETURN, 40, 0.6),
        ("plot: training success", (0.6, 0.03, 1.0, 0.85), TRAIN_SUCCESS, 40, 0.6),
        ("plot: losses", (0.6, 0.03, 1.0, 0.85), LOSS, 40, 0.6),
        ("plot: validation success", (0.6, 0.03, 1.0, 0.85), VALIDATION, 40, 0.6),
    ],
    "eval": [
        ("airspace: goal region", (0.0, 0.03, 0.6, 0.5), GOAL, 30, 0.0),
        ("airspace: test trajectories", (0.0, 0.03, 0.6, 0.5), (40, 90, 200), 300, 0.3),
        ("min separation: yardstick line", (0.0, 0.45, 0.6, 0.85), YARDSTICK, 50, 0.6),
        ("plot: separation per step", (0.6, 0.03, 1.0, 0.85), EVAL_SEPARATION, 40, 0.6),
    ],
    "compare": [
        (f"plot {side}: variant {k + 1}", box, c, 40, 0.6)
        for k, c in enumerate(COMPARE)
        for side, box in (("left", (0.0, 0.03, 0.5, 0.85)), ("right", (0.5, 0.03, 1.0, 0.85)))
    ],
}


def check(img, kind):
    failures = []
    for what, box, color, min_pixels, min_span in CHECKS[kind]:
        n, span = find(img, box, color)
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
    for wait in WAITS_MS:
        print(f"{kind}: rendering {rrd} ({wait / 1000:.0f} s of viewer time)")
        if not screenshot(rrd, out, wait):
            print("  no screenshot")
            continue
        img = np.asarray(Image.open(out).convert("RGB"))
        failures = check(img, kind)
        if not failures:
            print(f"{kind}: every view as expected ({out})")
            return
    sys.exit(f"{kind}: views not as expected: {', '.join(failures)} (screenshot {out})")


if __name__ == "__main__":
    main()
