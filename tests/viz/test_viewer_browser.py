"""The live viewer in a real headless Chromium: the page is loaded during a run, screenshotted, and the
screenshot must show the 3D view with the estimated path (its colour, in the canvas, outside the side panel)
and the ground truth; the recording plays back the same scene."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import cuvo
from cuvo.viz import scene
from cuvo.viz.viewer import REDRAW_SCALE_CHANGE, LiveViewer

KITTI_INTRINSICS = (718.856, 718.856, 607.1928, 185.2157)


def _arc(n, radius=20.0):
    """(n,4,4) poses on a quarter-and-more circle in the x-z plane, looking along the path."""
    angles = np.linspace(0.0, 1.6 * np.pi, n)
    poses = np.tile(np.eye(4), (n, 1, 1))
    for i, a in enumerate(angles):
        c, s = np.cos(a), np.sin(a)
        poses[i, :3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        poses[i, :3, 3] = [radius * (1 - c), 0.0, radius * s]
    return poses


def test_live_page_draws_the_path_as_it_grows_and_the_recording_replays_it(browser, free_port, tmp_path):
    gt = _arc(80)
    # the estimate: the first 50 poses of an ellipse (not a similar copy of the circle: the paths stay apart),
    # in another frame and at another scale (what the viewer's Sim(3) takes out)
    est = gt[:50].copy()
    est[:, 2, 3] *= 0.8
    G = np.eye(4)
    G[:3, :3] = [[np.cos(0.7), 0, np.sin(0.7)], [0, 1, 0], [-np.sin(0.7), 0, np.cos(0.7)]]
    G[:3, 3] = [5.0, 1.0, -3.0]
    est = G @ est
    est[:, :3, 3] *= 0.25
    rng = np.random.default_rng(0)
    record = tmp_path / "run.html"
    viewer = LiveViewer(port=free_port, record=record)
    viewer.set_camera(KITTI_INTRINSICS, (370, 1226))
    viewer.set_ground_truth(gt[:, :3, 3])

    def feed(frames):
        for i in frames:
            viewer.add_frame(i, est[i], timestamp=0.1 * i, image=rng.integers(0, 255, (370, 1226), dtype=np.uint8),
                             flow=rng.normal(size=(2, 112, 160)), uncertainty=np.exp(rng.normal(size=(112, 160))),
                             gt_position=gt[i, :3, 3])

    try:
        feed(range(25))
        browser.open(viewer.url)
        half = browser.page()
        feed(range(25, 50))
        full = browser.page()
        panel = browser.driver.find_element("tag name", "body").text
    finally:
        written = viewer.close()
    (tmp_path / "live.png").write_bytes(full.png)
    (tmp_path / "live-half.png").write_bytes(half.png)

    # drawn Sim(3)-aligned to the ground truth (Umeyama over all 50 frames), the scale at most 2 % behind
    R, t, s = scene.sim3_to_ground_truth(est[:, :3, 3], gt[:50, :3, 3])
    expected = s * est[:, :3, 3] @ R.T + t
    lag = REDRAW_SCALE_CHANGE * s * np.linalg.norm(est[:, :3, 3], axis=1).max()
    assert np.abs(viewer.aligned_positions() - expected).max() <= lag + 1e-9
    assert np.abs(expected - gt[:50, :3, 3]).max() > 1.0  # the two paths are apart on screen
    # the 3D view fills most of the window and is drawn on
    assert full.view.mean() > 0.4 and full.drawn_fraction() > 0.002
    # the estimate's colour in the view, more of it after the page saw frames 25..49 arrive
    assert full.count(scene.ESTIMATE_RGB) > 400, full.count(scene.ESTIMATE_RGB)
    assert full.count(scene.ESTIMATE_RGB) > 1.4 * half.count(scene.ESTIMATE_RGB) > 0
    assert full.count(scene.GROUND_TRUTH_RGB) > 150  # frames 50..79 have only ground truth
    assert full.count(scene.CURRENT_RGB, tolerance=70) > 20  # the current camera (its lines are shaded)
    assert "frame 49" in panel and "U from" in panel and "aligned to the ground truth" in panel

    # the recording: one page that plays the scene back without a server
    assert written == record and record.stat().st_size > 100_000
    browser.open(record.as_uri())
    counts = [browser.page(settle=0.3, steady=False).count(scene.ESTIMATE_RGB) for _ in range(8)]
    assert max(counts) > 150, counts


def _reader(stream, lines):
    for line in stream:
        lines.append(line)


@pytest.mark.slow
def test_cuvo_run_viz_serves_the_run_to_a_browser(browser, free_port, tmp_path, shared_dir):
    """`cuvo run --viz` on six real KITTI frames with the bundled model: the page is opened as soon as the
    run prints its address and is screenshotted while the run serves it; Ctrl+C ends it and writes .viser."""
    clip = shared_dir / "data" / "kitti_odom_06_clip"
    record = tmp_path / "run.viser"
    env = {**os.environ, "PYTHONPATH": str(Path(cuvo.__file__).parents[1])}
    command = [sys.executable, "-m", "cuvo", "run", "--input", str(clip / "image_0"), "--camera",
               str(clip / "calib.txt"), "--gt", str(clip / "poses.txt"), "--out", str(tmp_path / "out"),
               "--max-frames", "6", "--threads", "1", "--no-progress", "--no-plot", "--viz", "--viz-port",
               str(free_port), "--viz-record", str(record), "--viz-wait"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    err, out = [], []
    threads = [threading.Thread(target=_reader, args=(process.stderr, err), daemon=True),
               threading.Thread(target=_reader, args=(process.stdout, out), daemon=True)]
    for thread in threads:
        thread.start()

    def wait_for(text, timeout=240.0):
        deadline = time.monotonic() + timeout
        while not any(text in line for line in err):
            assert process.poll() is None, f"cuvo run ended (rc {process.returncode}): {''.join(err)[-2000:]}"
            assert time.monotonic() < deadline, f"no {text!r} after {timeout} s: {''.join(err)[-2000:]}"
            time.sleep(0.1)

    try:
        wait_for("viewer: http://127.0.0.1:")
        url = next(line for line in err if line.startswith("viewer: ")).split()[1]  # the port viser got
        browser.open(url)  # during the run
        wait_for("Ctrl+C to stop")  # all six poses are written; the page is still served
        page = browser.page()
        panel = browser.driver.find_element("tag name", "body").text
        process.send_signal(signal.SIGINT)
        rc = process.wait(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    for thread in threads:
        thread.join(timeout=5)
    (tmp_path / "cli.png").write_bytes(page.png)
    assert rc == 0, "".join(err)[-2000:]
    assert any("6 poses" in line for line in out) and any(f"viewer recording -> {record}" in line for line in out)
    assert page.drawn_fraction() > 0.002
    assert page.count(scene.ESTIMATE_RGB) > 30, page.count(scene.ESTIMATE_RGB)
    assert page.count(scene.GROUND_TRUTH_RGB) > 100  # the clip's 51 ground-truth poses
    assert "frame 5" in panel and "U from" in panel and "mean flow U" in panel

    # the .viser file holds the scene: the path, the kept frusta, the ground truth
    import msgspec
    import zstandard

    data = record.read_bytes()
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=int.from_bytes(data[:8], "little"))
    length = int.from_bytes(inner[:8], "little")
    recording = msgspec.msgpack.decode(inner[8:8 + length])
    names = {message.get("name") for _, message in recording["messages"]}
    assert {"/ground_truth", "/estimate/path/00000", "/estimate/current", "/estimate/frusta/000000"} <= names
    assert recording["durationSeconds"] > 0
