"""`cuvo synth`: bad input gives one clear error line; a small run writes a readable TartanAir folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cuvo.cli.main import main


def _run(capsys, *argv):
    rc = main(["synth", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("argv,message", [
    (["--frames", "0"], "frames must be a positive integer"),
    (["--frames", "-3"], "frames must be a positive integer"),
    (["--style", "flying"], "unknown style 'flying'"),
    (["--scene", "moon"], "unknown scene 'moon'"),
    (["--layout", "euroc"], "unknown layout 'euroc'"),
    (["--moving-objects", "-1"], "moving objects"),
    (["--intrinsics", "1,2,3"], "four numbers"),
    (["--intrinsics", "0,320,320,240"], "focal lengths must be positive"),
])
def test_bad_input_is_one_clear_error(tmp_path, capsys, argv, message):
    rc, out, err = _run(capsys, "--out", str(tmp_path / "seq"), "--quiet", *argv)
    assert rc == 1
    assert message in err
    assert err.startswith("cuvo synth: error:") and err.count("\n") == 1
    assert not (tmp_path / "seq").exists(), "nothing is written on bad input"


@pytest.mark.parametrize("size", ["0x480", "480x-2", "big", "480x640x3"])
def test_bad_size_is_a_usage_error(tmp_path, capsys, size):
    with pytest.raises(SystemExit) as stop:
        main(["synth", "--out", str(tmp_path / "seq"), "--quiet", "--size", size])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1 and "argument --size: expected" in err
    assert not (tmp_path / "seq").exists()


def test_size_is_height_by_width_like_every_command(tmp_path, capsys):
    import cv2

    rc, _, err = _run(capsys, "--out", str(tmp_path / "s"), "--frames", "2", "--size", "24x40", "--quiet")
    assert rc == 0, err
    image = cv2.imread(str(tmp_path / "s" / "image_left" / "000000_left.png"), cv2.IMREAD_UNCHANGED)
    assert image.shape[:2] == (24, 40)


def test_existing_non_empty_folder_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "seq"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    rc, _, err = _run(capsys, "--out", str(out), "--frames", "2", "--size", "24x32", "--quiet")
    assert rc == 1 and "not empty" in err and "--overwrite" in err
    rc, _, err = _run(capsys, "--out", str(out), "--frames", "2", "--size", "24x32", "--quiet", "--overwrite")
    assert rc == 0, err
    assert (out / "notes.txt").read_text() == "keep me", "overwrite only replaces the generator's own files"
    assert (out / "image_left" / "000001_left.png").is_file()
    (out / "image_left").joinpath("000007_left.png").write_bytes(b"stale")
    rc, _, err = _run(capsys, "--out", str(out), "--frames", "2", "--size", "24x32", "--quiet", "--overwrite")
    assert rc == 0 and not (out / "image_left" / "000007_left.png").exists()
    file = tmp_path / "file.txt"
    file.write_text("x")
    rc, _, err = _run(capsys, "--out", str(file), "--quiet")
    assert rc == 1 and "not a folder" in err


def test_small_run_with_contact_sheet(tmp_path, capsys):
    import cv2

    out = tmp_path / "P000"
    sheet = tmp_path / "sheet.png"
    rc, stdout, err = _run(capsys, "--out", str(out), "--frames", "4", "--seed", "7", "--style", "driving",
                           "--size", "120x160", "--moving-objects", "1", "--contact-sheet", str(sheet), "--quiet")
    assert rc == 0, err
    assert "wrote 4 frames" in stdout
    assert len(list((out / "image_left").glob("*_left.png"))) == 4
    assert len(list((out / "depth_left").glob("*_left_depth.npy"))) == 4
    assert len(list((out / "flow").glob("*_flow.npy"))) == 3 and len(list((out / "flow").glob("*_mask.npy"))) == 3
    image = cv2.imread(str(out / "image_left" / "000000_left.png"), cv2.IMREAD_UNCHANGED)
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    meta = json.loads((out / "scene.json").read_text())
    assert meta["seed"] == 7 and meta["style"] == "driving" and meta["intrinsics"]["fx"] == 80.0
    assert len(meta["moving_objects"]) == 1
    assert len((out / "pose_left.txt").read_text().splitlines()) == 4
    s = cv2.imread(str(sheet))
    assert s is not None and s.shape[0] > 4 * 60 and s.shape[1] == 4 * 320
