"""TartanAir training layout: trajectories with images, depth, ground-truth flow + mask and NED poses.

```
ROOT/ENV/Easy|Hard/P000/            (also ROOT/ENV/ENV/Easy/P000/, as the archives unpack)
    image_left/000000_left.png ...
    depth_left/000000_left_depth.npy ...       (H,W) float32 metres
    flow/000000_000001_flow.npy ...            (H,W,2) float32 (u, v) px, frame i -> i+1
    flow/000000_000001_mask.npy ...            (H,W) uint8: 0 valid, 1 / 10 / 100 invalid (occluded by
                                                another surface / by itself / out of view); valid =
                                                (mask & 127) == 0, dynamic = mask & 128 (moving-object flag
                                                of cuvo's synthetic sequences)
    pose_left.txt                              tx ty tz qx qy qz qw per frame, NED (read by
                                                cuvo.trajectory.io.read_tartanair -> OpenCV)
```

Camera: 640x480, fx = fy = 320, cx = 320, cy = 240 unless the trajectory folder holds an intrinsics file
(`intrinsics.txt` / `camera.yaml`, read by `cameras.read_intrinsics_file`) or a `camera` is passed.

`TartanAirPairs` is the training Dataset: environment/difficulty/trajectory selection, frame gaps (flow for
pairs (i, i+g) is read from `flow/{i:06d}_{j:06d}_flow.npy`; TartanAir ships only g = 1, other gaps need
those files or `flow_from_depth=True`, which renders the rigid flow from depth and poses), which fields
to load, and a deterministic subset of a given size (the paper's 27k / 90k / 270k pairs): the first
`size` pairs of a seeded permutation of all pairs, so smaller subsets of one seed nest in larger ones.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from cuvo.data.cameras import Camera, make_camera, read_intrinsics_file
from cuvo.data.images import DecodedCache, image_to_tensor, read_image, read_npy
from cuvo.data.sample import PairSample
from cuvo.data.sequence import FrameSequence, ImageFiles, filter_readable, relative_pose
from cuvo.errors import DataFormatError, UserError
from cuvo.geometry import backproject, in_view, rigid_flow, se3_inverse, transform_points
from cuvo.trajectory.io import read_tartanair

NAME = "tartanair"
DESCRIPTION = "TartanAir training set (ENV/Easy|Hard/P0XX with images, depth, flow + mask, NED poses)"
LAYOUT = """ROOT/ENV/Easy|Hard/P000/
    image_left/000000_left.png            one per frame, numbered from 0
    depth_left/000000_left_depth.npy      (H,W) float32 depth in metres        [for depth / flow_from_depth]
    flow/000000_000001_flow.npy           (H,W,2) float32 flow frame i -> i+1   [for flow]
    flow/000000_000001_mask.npy           (H,W) uint8, 0 = valid                [for flow]
    pose_left.txt                         one 'tx ty tz qx qy qz qw' line per frame (NED)
(ROOT/ENV/ENV/Easy/P000/ is accepted too)"""

TARTANAIR_CAMERA = make_camera(320.0, 320.0, 320.0, 240.0, 640, 480)
"""The TartanAir (V1) pinhole camera: 640x480, 90 degree horizontal field of view."""

DIFFICULTIES = ("Easy", "Hard")
MASK_MOVING = 128
"""Flag bit of pixels on independently moving objects (written by cuvo's synthetic generator; TartanAir's own
masks do not carry it, so `dynamic` is all False for them)."""
MASK_CODE_BITS = 127
"""The TartanAir code part of a mask value: 0 valid, 1 / 10 / 100 invalid."""
LOADABLE = ("image", "flow", "depth")
INTRINSICS_FILES = ("intrinsics.txt", "intrinsics.yaml", "camera.yaml", "camera.txt")
_IMAGE_RE = re.compile(r"^(\d+)_left\.png$")
_TRAJ_RE = re.compile(r"^P\d+$")


@dataclass
class TartanAirTrajectory:
    """One trajectory folder: its place in the tree, frames, poses (OpenCV) and camera."""

    root: Path
    environment: str
    difficulty: str
    name: str
    images: list[Path]
    poses: np.ndarray
    camera: Camera
    flow_files: set[str] = field(default_factory=set)

    @property
    def id(self) -> str:
        return f"{self.environment}/{self.difficulty}/{self.name}"

    def image_path(self, i: int) -> Path:
        return self.images[i]

    def depth_path(self, i: int) -> Path:
        return self.root / "depth_left" / f"{i:06d}_left_depth.npy"

    def flow_paths(self, i: int, j: int) -> tuple[Path, Path]:
        stem = f"{i:06d}_{j:06d}"
        return self.root / "flow" / f"{stem}_flow.npy", self.root / "flow" / f"{stem}_mask.npy"

    def has_flow(self, i: int, j: int) -> bool:
        stem = f"{i:06d}_{j:06d}"
        return f"{stem}_flow.npy" in self.flow_files and f"{stem}_mask.npy" in self.flow_files


def _trajectory_dirs(root: Path) -> list[tuple[str, str, Path]]:
    """(environment, difficulty, folder) of every ENV/[ENV/]Easy|Hard/P### under root (sorted)."""
    if not root.is_dir():
        raise UserError(f"{root}: TartanAir root not found")
    found = []
    for env in sorted(p for p in root.iterdir() if p.is_dir()):
        bases = [env] + [p for p in (env / env.name,) if p.is_dir()]
        for base in bases:
            for diff in DIFFICULTIES:
                level = base / diff
                if not level.is_dir():
                    level = base / diff.lower()
                if level.is_dir():
                    for traj in sorted(p for p in level.iterdir() if p.is_dir() and _TRAJ_RE.match(p.name)):
                        found.append((env.name, diff, traj))
    # a root that is itself one trajectory (image_left/ inside)
    if not found and (root / "image_left").is_dir():
        found.append(("", "", root))
    return found


def list_sequences(root: str | os.PathLike) -> list[str]:
    """Ids `ENV/Easy/P000` of every trajectory under `root`."""
    return [f"{env}/{diff}/{p.name}" if env else p.name for env, diff, p in _trajectory_dirs(Path(root))]


def _camera_for(folder: Path, camera: Camera | None) -> Camera:
    if camera is not None:
        return camera
    for name in INTRINSICS_FILES:
        if (folder / name).is_file():
            return read_intrinsics_file(folder / name)
    return TARTANAIR_CAMERA


def load_trajectory(folder: str | os.PathLike, environment: str = "", difficulty: str = "",
                    camera: Camera | None = None) -> TartanAirTrajectory:
    """Read one trajectory folder's frame list, poses (NED -> OpenCV) and camera; checks that frames are
    numbered 0..N-1 without holes and that `pose_left.txt` has one pose per frame."""
    folder = Path(folder)
    image_dir = folder / "image_left"
    if not image_dir.is_dir():
        raise UserError(f"{image_dir}: missing image folder (expected image_left/000000_left.png ...)")
    numbered = []
    for entry in os.listdir(image_dir):
        m = _IMAGE_RE.match(entry)
        if m:
            numbered.append((int(m.group(1)), entry))
    numbered.sort()
    if not numbered:
        raise UserError(f"{image_dir}: no frames named 000000_left.png")
    indices = [n for n, _ in numbered]
    if indices != list(range(len(indices))):
        hole = next(k for k, n in enumerate(indices) if n != k)
        raise UserError(f"{image_dir}: frames must be numbered 0..N-1; frame {hole:06d}_left.png is missing")
    pose_file = folder / "pose_left.txt"
    if not pose_file.is_file():
        raise UserError(f"{pose_file}: ground-truth pose file not found")
    traj = read_tartanair(pose_file)
    if len(traj) != len(numbered):
        raise DataFormatError(pose_file, f"has {len(traj)} poses but {image_dir} has {len(numbered)} frames")
    flow_dir = folder / "flow"
    flow_files = set(os.listdir(flow_dir)) if flow_dir.is_dir() else set()
    return TartanAirTrajectory(folder, environment or folder.parent.parent.name, difficulty or folder.parent.name,
                               folder.name, [image_dir / e for _, e in numbered], np.array(traj.T_w_c),
                               _camera_for(folder, camera), flow_files)


def find_trajectories(root: str | os.PathLike, environments: Sequence[str] | None = None,
                      difficulties: Sequence[str] | None = None, trajectories: Sequence[str] | None = None,
                      camera: Camera | None = None) -> list[TartanAirTrajectory]:
    """Load the selected trajectories (names compared case-insensitively; None = all)."""
    root = Path(root)
    want_env = None if environments is None else {e.lower() for e in environments}
    want_diff = None if difficulties is None else {d.lower() for d in difficulties}
    want_traj = None if trajectories is None else {t.lower() for t in trajectories}
    out = []
    dirs = _trajectory_dirs(root)
    for env, diff, folder in dirs:
        if want_env is not None and env.lower() not in want_env:
            continue
        if want_diff is not None and diff and diff.lower() not in want_diff:
            continue
        if want_traj is not None and folder.name.lower() not in want_traj and f"{env}/{diff}/{folder.name}".lower() not in want_traj:
            continue
        out.append(load_trajectory(folder, env, diff, camera))
    if not out:
        what = f"environments={environments}, difficulties={difficulties}, trajectories={trajectories}"
        if not dirs:
            raise UserError(f"{root}: no TartanAir trajectories found; expected layout:\n{LAYOUT}")
        raise UserError(f"{root}: no trajectory matches {what} (found {len(dirs)}: {list_sequences(root)[:5]} ...)")
    return out


def open_sequence(root: str | os.PathLike, sequence: str | None = None, camera: Camera | None = None,
                  skip_bad: bool = False, cache: DecodedCache | None = None) -> FrameSequence:
    """One trajectory (`ENV/Easy/P000`, or the root itself when it is a trajectory folder) as a sequence."""
    root = Path(root)
    if sequence is None or (root / sequence / "image_left").is_dir():
        folder = root if sequence is None else root / sequence
        traj = load_trajectory(folder, camera=camera)
    else:
        matches = [f for env, diff, f in _trajectory_dirs(root)
                   if f"{env}/{diff}/{f.name}".lower() == sequence.lower() or f.name.lower() == sequence.lower()]
        if len(matches) != 1:
            raise UserError(f"{root}: trajectory '{sequence}' {'is ambiguous' if matches else 'not found'} "
                            f"(known: {', '.join(list_sequences(root)[:8])} ...)")
        traj = load_trajectory(matches[0], camera=camera)
    keep, skipped = filter_readable(traj.images, skip_bad)
    return FrameSequence(NAME, traj.id, np.flatnonzero(keep).astype(np.float64), ImageFiles(traj.images, cache).subset(keep),
                         traj.camera, traj.poses[keep],
                         ground_truth_path=traj.root / "pose_left.txt", skipped=skipped,
                         meta={"timestamps": "frame index (TartanAir has no time stamps)"})


def _rigid_flow(depth0: np.ndarray, depth1: np.ndarray, T_c0_c1: np.ndarray, camera: Camera):
    """Rigid flow 0 -> 1 from depth and motion, valid where in view, in front and not occluded in frame 1."""
    d0 = torch.from_numpy(depth0.astype(np.float64))[None]
    K = torch.from_numpy(camera.intrinsics)[None]
    flow, in_front = rigid_flow(d0, torch.from_numpy(T_c0_c1)[None], K)
    valid = in_front & in_view(flow)
    # occlusion: the point's depth in camera 1 must match depth1 at its target (nearest pixel), 2 % tolerance
    H, W = depth0.shape
    pts = backproject(d0, K).reshape(1, -1, 3)
    z1 = transform_points(se3_inverse(torch.from_numpy(T_c0_c1)[None]), pts)[0, :, 2].reshape(H, W)
    u = torch.arange(W, dtype=torch.float64).view(1, W) + flow[0, 0]
    v = torch.arange(H, dtype=torch.float64).view(H, 1) + flow[0, 1]
    ui = u.round().clamp(0, W - 1).long()
    vi = v.round().clamp(0, H - 1).long()
    d1 = torch.from_numpy(depth1.astype(np.float64))[vi, ui]
    valid = valid[0] & ((z1 - d1).abs() <= 0.02 * d1.abs() + 1e-3)
    return flow[0].to(torch.float32), valid


class TartanAirPairs(torch.utils.data.Dataset):
    """TartanAir training pairs as `PairSample`s (see the module docstring).

    Args:
        root: the TartanAir root (or one trajectory folder).
        environments, difficulties, trajectories: selection (None = all).
        gaps: frame gaps g of the pairs (i, i+g).
        load: which of "image", "flow", "depth" to read ("flow" gives `flow` + `valid`, "depth" gives
            `depth0`/`depth1`). Stage 1 needs ("flow",), stage 2 ("image",).
        size: take a deterministic subset of this many pairs (seeded by `subset_seed`); None = all.
        transform: applied to each sample (e.g. `preprocess.ToNetwork()`).
        flow_from_depth: for pairs without a flow file, render rigid flow from depth and poses (static
            scene) instead of raising.
        skip_missing_flow: leave out pairs without flow files (the count is in `self.skipped_pairs`).
        cache: a `DecodedCache` for the PNG images.
        image_dtype: torch.float32 (the default) or torch.uint8: images as the decoded bytes (the stage-2
            training loader keeps them until after augmentation; `stage2_inputs` passes them on).
    """

    def __init__(self, root: str | os.PathLike, environments: Sequence[str] | None = None,
                 difficulties: Sequence[str] | None = None, trajectories: Sequence[str] | None = None,
                 gaps: Sequence[int] = (1,), load: Sequence[str] = ("image", "flow"), size: int | None = None,
                 subset_seed: int = 0, transform: Callable[[PairSample], PairSample] | None = None,
                 flow_from_depth: bool = False, skip_missing_flow: bool = False, camera: Camera | None = None,
                 cache: DecodedCache | None = None, image_dtype: torch.dtype = torch.float32):
        bad = [x for x in load if x not in LOADABLE]
        if bad or not load:
            raise UserError(f"load must be a non-empty subset of {LOADABLE}, got {tuple(load)}")
        self.load = tuple(load)
        if image_dtype not in (torch.float32, torch.uint8):
            raise UserError(f"image_dtype must be torch.float32 or torch.uint8, got {image_dtype}")
        self.image_dtype = image_dtype
        self.transform = transform
        self.flow_from_depth = flow_from_depth
        self.cache = cache
        self.trajectories = find_trajectories(root, environments, difficulties, trajectories, camera)
        rows = []
        missing: list[Path] = []
        self.skipped_pairs = 0
        for t_id, traj in enumerate(self.trajectories):
            n = len(traj.images)
            for gap in gaps:
                if gap < 1:
                    raise UserError(f"frame gap must be >= 1, got {gap}")
                for i in range(n - gap):
                    j = i + gap
                    if "flow" in self.load and not flow_from_depth and not traj.has_flow(i, j):
                        if skip_missing_flow:
                            self.skipped_pairs += 1
                            continue
                        missing.append(traj.flow_paths(i, j)[0])
                        continue
                    rows.append((t_id, i, j))
        if missing:
            raise UserError(f"{len(missing)} pair(s) have no flow file (first: {missing[0]}); TartanAir ships "
                            f"flow for gap 1 only: use flow_from_depth=True or skip_missing_flow=True")
        if self.skipped_pairs:
            warnings.warn(f"TartanAir: skipped {self.skipped_pairs} pair(s) without a flow file", stacklevel=2)
        index = np.array(rows, dtype=np.int64).reshape(-1, 3)
        self.total_pairs = len(index)
        if size is not None:
            if size > len(index):
                raise UserError(f"asked for a subset of {size} pairs but the selection has only {len(index)}")
            perm = np.random.default_rng(np.random.SeedSequence([int(subset_seed), 0x7A27A1])).permutation(len(index))
            index = index[np.sort(perm[:size])]
        self.index = index

    def __len__(self) -> int:
        return len(self.index)

    def pair_id(self, k: int) -> tuple[str, int, int]:
        t, i, j = self.index[k]
        return self.trajectories[t].id, int(i), int(j)

    def __getitem__(self, k: int) -> PairSample:
        t, i, j = (int(v) for v in self.index[k])
        traj = self.trajectories[t]
        T = relative_pose(traj.poses[i], traj.poses[j])
        fields: dict = {}
        if "image" in self.load:
            fields["image0"] = image_to_tensor(read_image(traj.image_path(i), self.cache), self.image_dtype)
            fields["image1"] = image_to_tensor(read_image(traj.image_path(j), self.cache), self.image_dtype)
        else:
            fields["image0"] = fields["image1"] = None
        depth0 = depth1 = None
        if "depth" in self.load or ("flow" in self.load and self.flow_from_depth and not traj.has_flow(i, j)):
            depth0 = read_npy(traj.depth_path(i), "TartanAir depth", ndim=2).astype(np.float32, copy=False)
            depth1 = read_npy(traj.depth_path(j), "TartanAir depth", ndim=2).astype(np.float32, copy=False)
        if "flow" in self.load:
            if traj.has_flow(i, j):
                flow_path, mask_path = traj.flow_paths(i, j)
                flow = read_npy(flow_path, "TartanAir flow", shape=(None, None, 2), ndim=3)
                if not np.issubdtype(flow.dtype, np.floating):
                    raise DataFormatError(flow_path, f"TartanAir flow must be a float (H,W,2) array, got {flow.dtype}")
                flow = flow.astype(np.float32, copy=False)  # (H,W,2) -> contiguous (2,H,W) below
                mask = read_npy(mask_path, "TartanAir flow mask", ndim=2)
                if mask.shape != flow.shape[:2]:
                    raise DataFormatError(mask_path, f"mask {mask.shape} does not match flow {flow.shape[:2]} of {flow_path}")
                fields["flow"] = torch.from_numpy(np.ascontiguousarray(flow.transpose(2, 0, 1)))
                fields["valid"] = torch.from_numpy((mask & MASK_CODE_BITS) == 0)
                fields["dynamic"] = torch.from_numpy((mask & MASK_MOVING) != 0)
            else:
                flow, valid = _rigid_flow(depth0, depth1, T, traj.camera)
                fields["flow"], fields["valid"] = flow, valid
                fields["dynamic"] = torch.zeros_like(valid)
        if "depth" in self.load:
            fields["depth0"], fields["depth1"] = torch.from_numpy(depth0), torch.from_numpy(depth1)
        sample = PairSample(
            intrinsics=torch.from_numpy(traj.camera.intrinsics.copy()),
            T_c0_c1=torch.from_numpy(T),
            meta={"dataset": NAME, "sequence": traj.id, "indices": (i, j), "timestamps": (float(i), float(j))},
            **fields,
        )
        self._check_sizes(traj, i, j, fields)
        return self.transform(sample) if self.transform is not None else sample

    def _check_sizes(self, traj: TartanAirTrajectory, i: int, j: int, fields: dict) -> None:
        """Every map of the pair has the camera's size (a mixed-up file gives an error naming it)."""
        files = {"image0": traj.image_path(i), "image1": traj.image_path(j), "flow": traj.flow_paths(i, j)[0],
                 "depth0": traj.depth_path(i), "depth1": traj.depth_path(j)}
        want = traj.camera.size
        for name, path in files.items():
            x = fields.get(name)
            if x is None:
                continue
            size = tuple(x.shape[-2:])
            want = want or size
            if size != want:
                raise DataFormatError(path, f"is {size[1]}x{size[0]} but the camera / the pair's other data "
                                            f"is {want[1]}x{want[0]}")
