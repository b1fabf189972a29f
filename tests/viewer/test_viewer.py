"""A recording and a live run opened in a real viewer: the Lichtblick web app (the open-source
fork of Foxglove Studio) in headless Chromium, driven by puppeteer-core (``drive.mjs``), with
the shipped layout ``deploy/foxglove/ddr-smc.json``.

Checked as a user would see it: every channel is listed in the Topics tab, the Alerts tab holds
only the alerts listed in :data:`KEPT_ALERTS`, every Plot panel shows data (its legend's
readout holds a current value; the tracking-error and wheel-command series by name), the panel
titles are the layout's, and the 3D panel draws the reference, truth and estimate paths in
their own colours (counted in the screenshot's pixels). Screenshots go to ``out/viewer/``.

``make test-viewer`` runs it (marker ``viewer``). It needs a built Lichtblick web app (the
folder in ``DDR_VIEWER_DIR``, else ``../shared/viewer/lichtblick-web`` beside the checkout),
Debian's ``chromium`` and ``puppeteer-core`` in ``tests/viewer/node_modules`` (the make target
installs both when missing), and skips saying which is absent.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlencode

import pytest
from support import REPO, free_port, stop
from viewer.static_server import serve

from components import contract

#: A browser session takes 1-3 min on two shared cores; the live run adds its start.
pytestmark = [pytest.mark.viewer, pytest.mark.timeout(900)]

HERE = Path(__file__).resolve().parent
LAYOUT = REPO / "deploy" / "foxglove" / "ddr-smc.json"
OUT = REPO / "out" / "viewer"
ROBOT = contract.DEFAULT_ROBOT
#: The simulated clock's epoch (README, "Topics"): a recording's time 0.
EPOCH = "2026-01-01T00:00:{:02d}Z"

#: Alerts the viewer may show, by title, with why each one stays.
KEPT_ALERTS = {
    "High frequency topics detected": (
        "`sim/truth` is the emulator's truth (50 Hz with the realistic camera, 200 Hz with the "
        "ideal one), and the "
        "recording and the live view carry it whole (replay and the summary need every "
        "sample); the layout's panels use `view/truth`, thinned to 25 Hz, instead."
    ),
}
#: The sentence the app shows under that alert (Lichtblick 1.28's wording).
_ALERT_DETAIL = re.compile(r"^The current data source has one or more topics with message")
_TABS = {"Panel", "Topics", "Alerts", "Layouts", "No alerts found"}

#: Path colours of the scene (components/recording/channels.py PATH_STYLES), 0-255.
PATH_RGB = {
    "reference": (38, 217, 64),
    "truth": (64, 128, 255),
    "estimate": (255, 153, 0),
}


def viewer_dir() -> Path:
    env = os.environ.get("DDR_VIEWER_DIR")
    return Path(env) if env else REPO.parent / "shared" / "viewer" / "lichtblick-web"


@pytest.fixture(scope="module")
def tools() -> dict[str, str]:
    app = viewer_dir()
    if not (app / "index.html").is_file():
        pytest.skip(
            f"no built Lichtblick web app in {app} (set DDR_VIEWER_DIR to the folder "
            "holding its index.html)"
        )
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    if not os.access(chromium, os.X_OK):
        pytest.skip("no chromium (Debian's package; `make test-viewer` installs it as root)")
    node = shutil.which("node")
    if node is None:
        pytest.skip("no node (Node.js runs the puppeteer-core driver)")
    if not (HERE / "node_modules" / "puppeteer-core").is_dir():
        pytest.skip("no puppeteer-core in tests/viewer/node_modules (make test-viewer installs it)")
    return {"app": str(app), "chromium": chromium, "node": node}


def layout_titles() -> dict[str, str]:
    panels = json.loads(LAYOUT.read_text())["configById"]
    return {pid: cfg["lichtblickPanelTitle"] for pid, cfg in panels.items()}


def plot_panels() -> list[str]:
    return [pid for pid in layout_titles() if pid.startswith("Plot!")]


def channel_names() -> list[str]:
    return [contract.key(ROBOT, t) for t in (*contract.TOPICS, *contract.VIEWS)]


def drive(tools: dict[str, str], url: str, name: str, timeout_s: int = 300) -> dict:
    """One browser session on ``url``; its report (drive.mjs), also saved beside the
    screenshot ``out/viewer/<name>.png``."""
    OUT.mkdir(parents=True, exist_ok=True)
    cfg = {
        "url": url,
        "screenshot": str(OUT / f"{name}.png"),
        "chromium": tools["chromium"],
        "topics": channel_names(),
        "plots": plot_panels(),
        "panels": list(layout_titles()),
        "timeout_s": timeout_s,
    }
    # its own process group, so that the browser goes with the driver whatever happens
    proc = subprocess.Popen(
        [tools["node"], str(HERE / "drive.mjs"), json.dumps(cfg)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=HERE,
        start_new_session=True,
    )  # fmt: skip
    try:
        out, err = proc.communicate(timeout=cfg["timeout_s"] + 60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == 0, err[-2000:]
    report = json.loads(out.strip().splitlines()[-1])
    (OUT / f"{name}.json").write_text(json.dumps(report, indent=2))
    assert "error" not in report, f"{report['error']} (see {OUT / name}.png and .json)"
    return report


def check_what_the_user_sees(report: dict) -> None:
    assert report["topics_missing"] == []
    alerts = [
        line
        for line in report["alerts_text"].splitlines()
        if line.strip() and line not in _TABS and not line.strip().isdigit()
    ]
    unexpected = [a for a in alerts if a not in KEPT_ALERTS and not _ALERT_DETAIL.match(a)]
    assert unexpected == [], report["alerts_text"]
    assert report["alerts_badge"] == sum(a in KEPT_ALERTS for a in alerts)
    titles = layout_titles()
    for pid, panel in report["plots"].items():
        assert panel["title"] == titles[pid], pid
        assert any(v is not None for v in panel["values"].values()), (pid, panel)
    errors = report["plots"]["Plot!errors"]["values"]
    wheels = report["plots"]["Plot!wheels"]["values"]
    assert errors["e1 x"] is not None and errors["e1 y"] is not None
    assert abs(errors["e1 x"]) < 0.05 and abs(errors["e1 y"]) < 0.05  # m: tracking
    assert wheels["right"] is not None and wheels["left"] is not None
    assert report["panel_titles"] == titles


def path_pixels(png: Path, box: dict) -> dict[str, int]:
    """Pixels of each path colour (within 40 per channel) inside the 3D panel's box."""
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    x0, y0 = int(box["x"]), int(box["y"])
    crop = img[y0 : y0 + int(box["height"]), x0 : x0 + int(box["width"])]
    return {
        name: int((np.abs(crop - np.array(rgb)).max(axis=2) <= 40).sum())
        for name, rgb in PATH_RGB.items()
    }


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A fresh 20 s simulated-clock recording and the shipped layout, in one folder."""
    tmp = tmp_path_factory.mktemp("viewer")
    p = subprocess.run(
        [sys.executable, "-m", "deploy.launcher", "sim", "--clock", "sim", "--duration", "20",
         "--seed", "4", "--record", str(tmp / "run.mcap"), "--run-dir", str(tmp / "out")],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    shutil.copy(LAYOUT, tmp / "ddr-smc.json")
    return tmp


def test_a_recording_in_lichtblick_shows_every_channel_plot_and_path(tools, recording):
    with serve(tools["app"]) as app, serve(recording) as data:
        query = {
            "ds": "remote-file",
            "ds.url": f"{data}/run.mcap",
            "layoutUrl": f"{data}/ddr-smc.json",
            "time": EPOCH.format(18),
        }
        report = drive(tools, f"{app}/?{urlencode(query)}", "recording")
    check_what_the_user_sees(report)
    pixels = path_pixels(OUT / "recording.png", report["boxes"]["3D!ddr"])
    # each path drawn where it is not covered: the reference's wide band on both sides of the
    # truth, the truth's edges on both sides of the estimate, the estimate on top
    assert min(pixels.values()) > 150, pixels


def test_a_live_run_in_lichtblick_shows_every_channel_and_plot(tools, tmp_path):
    port = free_port()
    log = tmp_path / "launch.log"
    with open(log, "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "deploy.launcher", "sim", "--clock", "sim", "--speed", "1",
             "--foxglove", str(port), "--duration", "600", "--run-dir", str(tmp_path / "out")],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        url = f"ws://127.0.0.1:{port}"
        while url not in log.read_text() and proc.poll() is None:
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.2)
        assert proc.poll() is None, log.read_text()
        with serve(tools["app"]) as app, serve(LAYOUT.parent) as data:
            query = {
                "ds": "foxglove-websocket",
                "ds.url": f"ws://127.0.0.1:{port}",
                "layoutUrl": f"{data}/{LAYOUT.name}",
            }
            # the live stream keeps the page busy: its screenshot takes longest
            report = drive(tools, f"{app}/?{urlencode(query)}", "live", timeout_s=480)
        assert proc.poll() is None, "the live run ended before the viewer was done"
    finally:
        stop(proc, timeout=60, group=True)
    check_what_the_user_sees(report)
