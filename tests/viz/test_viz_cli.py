"""`cuvo run --viz*` options: bad input gets one line before any model is loaded, and a run without --viz never
imports the viewer (viser is an optional extra)."""

import sys

import pytest

from cuvo.cli.main import main
from cuvo.errors import UserError


def _error_line(capsys, rc):
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert len(err) == 1 and err[0].startswith("cuvo run: error: "), err
    return err[0]


@pytest.mark.parametrize("name, expect", [("keep.html", "the file exists"), ("run.txt", "must end in .html"),
                                          ("missing/run.html", "no such folder")])
def test_bad_recording_paths(kitti_clip, tmp_path, capsys, name, expect):
    (tmp_path / "keep.html").write_text("mine")
    rc = main(["run", "--input", str(kitti_clip / "image_0"), "--camera", str(kitti_clip / "calib.txt"), "--out",
               str(tmp_path / "out"), "--viz", "--viz-record", str(tmp_path / name), "--no-progress"])
    line = _error_line(capsys, rc)
    assert expect in line, line
    assert (tmp_path / "keep.html").read_text() == "mine"


def test_viewer_without_viser_says_what_to_install(monkeypatch):
    from cuvo.viz.viewer import LiveViewer

    monkeypatch.setitem(sys.modules, "viser", None)  # import viser -> ImportError
    with pytest.raises(UserError, match=r"pip install 'cuvo\[viz\]'"):
        LiveViewer()


def test_a_run_without_viz_does_not_import_the_viewer(kitti_clip, tmp_path, capsys, monkeypatch):
    for name in ("viser", "cuvo.viz", "cuvo.viz.feed", "cuvo.viz.viewer", "cuvo.viz.scene"):  # importing one raises
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ImportError):
        import cuvo.viz.feed  # noqa: F401
    rc = main(["run", "--input", str(kitti_clip / "image_0"), "--camera", str(kitti_clip / "calib.txt"), "--out",
               str(tmp_path / "out"), "--max-frames", "2", "--threads", "1", "--no-progress", "--no-plot"])
    assert rc == 0 and "2 poses" in capsys.readouterr().out
