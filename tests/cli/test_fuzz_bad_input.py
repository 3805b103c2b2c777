"""Bad input to every subcommand: exit 1 (2 for a usage error), exactly one line on stderr, no traceback, and
nothing written outside the output folder.

Each case is an argv with placeholders filled from a workspace of bad files (`_workspace`); the CLI runs
in-process with the workspace as the working directory, so a default output folder would show up as a change.
Cases that fail only after a model is loaded use `--weights random` or fail before it.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest

from cuvo.cli.main import main

pytestmark = pytest.mark.usefixtures("one_thread")

REPO = Path(__file__).resolve().parents[2]
SMOKE = str(REPO / "configs" / "smoke" / "stage1.yaml")
K = "707,707,601,183"  # fits the KITTI clip's 1226x370 frames

# (subcommand, argv after the subcommand); {name} is a workspace path, {out} the output folder
CASES = {
    "eval": [
        "--est {missing} --gt {traj}",
        "--est {traj} --gt {missing}",
        "--est {bad} --gt {traj}",
        "--est {empty} --gt {traj}",
        "--est {traj_words} --gt {traj}",
        "--est {dir} --gt {traj}",
        "--est {traj} --gt {traj_words}",
        "--est {traj} --gt {empty}",
        "--est {traj} --gt {traj} --protocol bogus",
        "--est {traj} --gt {traj} --format bogus",
        "--est {traj} --gt {traj} --max-diff abc",
        "--est {traj} --gt {traj} --max-diff nan",
        "--est {traj} --gt {traj} --rpe-delta 0",
        "--est {traj} --gt {traj} --gt-scale bogus",
        "--est {traj}",
        "--gt {traj}",
        "--est {traj} --gt {traj} --no-such-flag",
        "--est {random_pth} --gt {traj}",
    ],
    "run": [
        "--input {missing} --out {out}",
        "--input {dir} --intrinsics " + K + " --out {out}",
        "--input {frames} --out {out}",
        "--input {frames} --intrinsics 1,2 --out {out}",
        "--input {frames} --intrinsics abc --out {out}",
        "--input {frames} --intrinsics -707,707,601,183 --out {out}",
        "--input {frames} --intrinsics 707,707,5000,183 --out {out}",
        "--input {frames} --intrinsics 1e-9,707,601,183 --out {out}",
        "--input {frames} --camera {bad} --out {out}",
        "--input {frames} --camera {missing} --out {out}",
        "--input {frames} --camera {garbage_yaml} --out {out}",
        "--input {frames} --intrinsics " + K + " --timestamps {bad} --out {out}",
        "--input {frames} --intrinsics " + K + " --timestamps {empty} --out {out}",
        "--input {frames} --intrinsics " + K + " --format bogus --out {out}",
        "--input {frames} --intrinsics " + K + " --max-frames 0 --out {out}",
        "--input {frames} --intrinsics " + K + " --fps -1 --out {out}",
        "--input {frames} --intrinsics " + K + " --size 100 --out {out}",
        "--input {frames} --intrinsics " + K + " --out {blocker}",
        "--input {frames} --intrinsics " + K + " --out {blocker}/sub",
        "--input {frames} --intrinsics " + K + " --out {nonempty}",
        "--input {frames} --intrinsics " + K + " --gt {missing} --out {out}",
        "--input {frames} --intrinsics " + K + " --weights {missing}.safetensors --out {out}",
        "--input {frames} --intrinsics " + K + " --weights {random_pth} --out {out}",
        "--input {frames} --intrinsics " + K + " --weights random --weights-sha256 00 --out {out}",
        "--input kitti:99 --root {dir} --out {out}",
        "--input {frames} --intrinsics " + K + " --threads 0 --out {out}",
    ],
    "demo": [
        "--frames 0 --out {out}",
        "--frames 2 --out {out}",
        "--frames abc --out {out}",
        "--seed abc --out {out}",
        "--out {blocker}",
        "--out {blocker}/sub",
        "--out {nonempty}",
        "--weights {missing}.safetensors --out {out}",
        "--weights {random_pth} --out {out}",
        "--weights {bad} --out {out}",
        "--weights cuvo_synthetic --weights-sha256 " + "0" * 64 + " --out {out}",
        "--weights random --weights-sha256 00 --out {out}",
        "--threads 0 --out {out}",
        "--flow-weights {missing}.pth --out {out}",
        "--no-such-flag --out {out}",
        "--quick --frames -1 --out {out}",
    ],
    "report": [
        "tables",
        "tables --results {dir}",
        "tables --results {dir} --gt-dir {missing} --layout kitti",
        "tables --results {dir} --gt-dir {dir} --layout kitti",
        "tables --results {dir} --gt-dir {dir}",
        "tables --results =x --gt-dir {dir} --layout kitti",
        "tables --results {dir} --gt-dir {dir} --layout bogus",
        "tables --results {dir} --gt-dir {dir} --layout kitti --metric bogus",
        "tables --results {dir} --gt-dir {dir} --layout kitti --protocol bogus",
        "tables --results {dir} --gt-dir {dir} --layout kitti --max-diff abc",
        "tables --results {dir} --dataset bogus",
        "tables --results {dir} --gt-dir {dir} --dataset kitti",
        "figures --out {out}",
        "figures --run {dir} --out {out}",
        "figures --run {missing} --out {out}",
        "figures --run {bad_run} --out {out}",
        "figures --run {binary_run} --out {out}",
        "figures --run {dir} --compare nothing --out {out}",
        "figures --run {dir} --out {blocker}",
        "figures --run {dir} --out {blocker}/sub",
        "figures --run {dir} --frame abc --out {out}",
    ],
    "profile": [
        "--size 100",
        "--size 300x600",
        "--size 224x320",
        "--batch 0",
        "--repeats 0",
        "--threads 0",
        "--variant bogus",
        "--flow-variant X",
        "--warmup -1",
        "--flow-iters -1",
        "--weights {missing}.safetensors",
        "--weights {random_pth}",
        "--weights {bad}",
        "--weights {dir}",
        "--batch abc",
        "--no-such-flag",
    ],
    "train": [
        "",
        "--config {missing} --print-config",
        "--config {bad} --print-config",
        "--config {garbage_yaml} --print-config",
        "--config {list_yaml} --print-config",
        "--config " + SMOKE + " trainer.batch_size=abc --print-config",
        "--config " + SMOKE + " no_equals_sign --print-config",
        "--config " + SMOKE + " foo.bar=1 --print-config",
        "--config " + SMOKE + " optim.lr=-1 --print-config",
        "--config " + SMOKE + " optim.lr=.nan --print-config",
        "--config " + SMOKE + " optim.grad_clip=-5 --print-config",
        "--config " + SMOKE + " trainer.threads=0 --print-config",
        "--config " + SMOKE + " trainer.epochs=0 --print-config",
        "--config " + SMOKE + " trainer.amp=bogus --print-config",
        "--config " + SMOKE + " optim.betas=[1] --print-config",
        "--config " + SMOKE + " model.cuvo.variant=bogus --print-config",
        "--resume {missing}",
        "--resume",
        "--resume {dir}",
        "--config {dir} --print-config",
    ],
    "synth": [
        "--frames 2",
        "--out {out} --frames 0",
        "--out {out} --frames -3",
        "--out {out} --frames abc",
        "--out {out} --style flying",
        "--out {out} --scene moon",
        "--out {out} --layout euroc",
        "--out {out} --moving-objects -1",
        "--out {out} --intrinsics 1,2,3",
        "--out {out} --intrinsics 0,320,320,240",
        "--out {out} --size 0x480",
        "--out {out} --size big",
        "--out {blocker}",
        "--out {blocker}/sub",
        "--out {nonempty}",
        "--out {out} --layout kitti --contact-sheet {out}/sheet.png",
        "--out {out} --fps abc",
        "--out {out} --noise abc",
    ],
    "data": [
        "check",
        "check --dataset bogus --root {dir}",
        "check --dataset kitti --root {missing}",
        "check --dataset kitti --root {blocker}",
        "check --dataset folder --root {frames} --intrinsics abc",
        "check --dataset folder --root {frames} --camera image_0",
        "check --dataset kitti --root {dir} --intrinsics " + K,
        "check --dataset kitti --config {missing}",
        "check --dataset kitti --config {garbage_yaml}",
        "check --dataset kitti --config {bad}",
        "check --dataset kitti",
        "check --dataset video --root {missing}",
        "check --dataset video --root {bad}",
        "list extra",
        "check --dataset kitti --root {dir} --no-such-flag",
        "bogus",
    ],
    "experiment": [
        "bogus",
        "stage1-augmentation --sizes abc --report-only --out {out}",
        "stage1-augmentation --seeds x --report-only --out {out}",
        "stage1-augmentation --steps 0 --report-only --out {out}",
        "stage1-augmentation --merge {missing} --report-only --out {out}",
        "stage1-augmentation --merge {not_json} --report-only --out {out}",
        "stage1-augmentation --merge {bad} --report-only --out {out}",
        "stage1-augmentation --merge {no_records} --report-only --out {out}",
        "stage1-augmentation --config {missing} --report-only --out {out}",
        "stage1-augmentation --rows bogus --report-only --out {out}",
        "stage1-augmentation --report-only --out {blocker}",
        "stage1-augmentation --set foo.bar=1 --report-only --out {out}",
        "stage2-modules --report-only --out {out}",
        "stage2-modules --init {missing} --report-only --out {out}",
        "kitti-baselines --out {out}",
        "kitti-baselines --clip {missing} --out {out}",
        "kitti-baselines --clip {dir} --out {out}",
        "kitti-baselines --clip {dir} --max-frames 0 --out {out}",
        "synthetic-baselines --frames 0 --out {out}",
        "synthetic-baselines --size abc --out {out}",
        "synthetic-baselines --seeds x --out {out}",
        "error-sources --seeds x --out {out}",
        "error-sources --frames 0 --out {out}",
        "error-sources --weights {missing} --seeds 5004 --out {out}",
        "error-sources --clip {dir} --seeds 5004 --weights {random_pth} --out {out}",
        "error-sources --dis-preset bogus --out {out}",
        "flow-epe --out {out}",
        "flow-epe --middlebury {missing} --out {out}",
        "flow-epe --middlebury {dir} --out {out}",
        "flow-epe --middlebury {blocker} --out {out}",
    ],
    "export": [
        "",
        "--out {out}",
        "--format onnx",
        "--format bogus --out {out}",
        "--format onnx --part bogus --out {out}",
        "--format onnx --size abc --out {out}",
        "--format onnx --size 0x0 --out {out}",
        "--format onnx --flow-iters x --out {out}",
        "--format onnx --flow-iters -1 --out {out}",
        "--format onnx --weights {missing} --out {out}",
        "--format onnx --weights {random_pth} --out {out}",
        "--format torchscript --weights {bad} --out {out}",
        "--format onnx --weights {dir} --out {out}",
        "--format onnx --out {blocker}",
        "--format torchscript --out {blocker}/sub",
        "--format onnx --bogus --out {out}",
    ],
}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, shared_dir):
    root = tmp_path_factory.mktemp("fuzz")
    clip = shared_dir / "data" / "kitti_odom_06_clip"
    (root / "frames").mkdir()
    for i in range(2):
        shutil.copy(clip / "image_0" / f"{i:06d}.png", root / "frames" / f"{i:06d}.png")
    (root / "bad.txt").write_bytes(b"\xff\xfe\x00 not UTF-8 \xe9\n")
    (root / "empty.txt").write_text("")
    (root / "garbage.yaml").write_text("a: [1, 2\nb: : :\n")
    (root / "list.yaml").write_text("- 1\n- 2\n")
    (root / "blocker").write_text("a regular file\n")
    (root / "dir").mkdir()
    (root / "nonempty").mkdir()
    (root / "nonempty" / "notes.txt").write_text("mine\n")
    (root / "traj.txt").write_text("".join(f"{i}.0 {0.1 * i} 0 0 0 0 0 1\n" for i in range(5)))
    (root / "traj_words.txt").write_text("0.0 one two three 0 0 0 1\n")
    (root / "random.pth").write_bytes(bytes((i * 97 + 13) % 256 for i in range(4096)))
    (root / "not.json").write_text("{")
    (root / "no_records.json").write_text('{"a": 1}\n')
    (root / "bad_run").mkdir()
    (root / "bad_run" / "run.json").write_text("{not json")
    (root / "binary_run").mkdir()
    (root / "binary_run" / "run.json").write_bytes(b"\xff\xfe{}")
    return root


def _snapshot(root: Path, out: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(root.rglob("*")) if out not in (p, *p.parents)}


def _argv(template: str, workspace: Path, out: Path) -> list[str]:
    names = {"missing": workspace / "missing", "out": out, "bad": workspace / "bad.txt",
             "empty": workspace / "empty.txt", "garbage_yaml": workspace / "garbage.yaml",
             "list_yaml": workspace / "list.yaml", "blocker": workspace / "blocker", "dir": workspace / "dir",
             "nonempty": workspace / "nonempty", "traj": workspace / "traj.txt",
             "traj_words": workspace / "traj_words.txt", "random_pth": workspace / "random.pth",
             "not_json": workspace / "not.json", "no_records": workspace / "no_records.json",
             "frames": workspace / "frames", "bad_run": workspace / "bad_run", "binary_run": workspace / "binary_run"}
    return template.format(**{k: str(v) for k, v in names.items()}).split()


@pytest.mark.parametrize("command,template", [(c, t) for c, ts in CASES.items() for t in ts])
def test_bad_input(command, template, workspace, monkeypatch, capsys):
    monkeypatch.chdir(workspace)
    monkeypatch.delenv("CUVO_DATA_ROOT", raising=False)
    out = workspace / "out"
    before = _snapshot(workspace, out)
    try:
        rc = main([command, *_argv(template, workspace, out)])
    except SystemExit as stop:
        rc = stop.code
    finally:
        shutil.rmtree(out, ignore_errors=True)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc in (1, 2), (rc, err)
    assert len(lines) == 1, err
    assert lines[0].startswith(f"cuvo {command}") and "error" in lines[0], err
    assert "Traceback" not in err
    assert _snapshot(workspace, out) == before, "a file outside the output folder changed"


def test_every_subcommand_has_at_least_15_cases():
    from cuvo.cli.main import SUBCOMMANDS

    assert set(CASES) == set(SUBCOMMANDS)
    assert min(len(cases) for cases in CASES.values()) >= 15
