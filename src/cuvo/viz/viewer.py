"""`LiveViewer`: a viser server showing a VO run as it is estimated (see docs/viewer.md).

The 3D view holds the estimated camera path (red-orange) with a small frustum every `frustum_every` frames,
the current camera (yellow frustum textured with the current frame), and the ground-truth path (blue) when
one is given. With ground truth, the estimate is drawn Sim(3)-aligned to it, the alignment re-estimated from
all frames so far at every frame (monocular VO has no scale or world frame of its own). The rotation and
translation of the alignment move one parent node; its scale is baked into the drawn points (viser's nodes
do not scale their children), so the estimate is redrawn only when the scale moves by more than
`REDRAW_SCALE_CHANGE`. The side panel shows
the current frame, its flow (Middlebury colours), SEA-RAFT's per-pixel uncertainty U (magma, log scale) and
the frame's numbers.

`record=PATH` also records the 3D scene frame by frame (at the pace of the run): `PATH.html` is one
self-contained page that plays it back in any browser, `PATH.viser` is viser's recording file. The side
panel is live only (viser records the scene, not the panel).
"""

from __future__ import annotations

import contextlib
import io
import time
from pathlib import Path

import numpy as np

from cuvo.errors import UserError
from cuvo.viz import scene

RECORD_SUFFIXES = (".html", ".viser")
REDRAW_SCALE_CHANGE = 0.02
"""Relative change of the alignment's scale that redraws the estimate (smaller changes are drawn at the old
scale: at most this much off)."""
PATH_CHUNK = 128
"""Path segments per scene node: finished chunks are never sent again, so each frame costs O(PATH_CHUNK)."""


def _import_viser():
    try:
        import viser
    except ImportError:
        raise UserError("the live viewer needs viser: pip install 'cuvo[viz]'") from None
    return viser


def check_record_path(record: str | Path) -> Path:
    """The recording's path, refused when it exists (nothing a user wrote is overwritten), has another
    suffix than .html / .viser, or its folder does not exist."""
    path = Path(record)
    if path.suffix.lower() not in RECORD_SUFFIXES:
        raise UserError(f"--viz-record {path}: the recording must end in .html (a page that plays it) or .viser")
    if path.exists():
        raise UserError(f"--viz-record {path}: the file exists; choose a new name")
    if not path.parent.is_dir():
        raise UserError(f"--viz-record {path}: no such folder {path.parent}")
    return path


@contextlib.contextmanager
def _quiet():
    with contextlib.redirect_stdout(io.StringIO()):
        yield


class LiveViewer:
    """A local web page (viser) that shows the run as frames arrive.

    Args:
        host: address to listen on (default loopback only).
        port: TCP port; viser takes the next free one when it is busy (see `url`).
        record: a recording to write at `close` (.html or .viser); must not exist.
        frustum_every: a frustum is kept every this many frames (the current one is always shown).
        image_width: frames are sent at most this wide (pixels), flow and uncertainty maps this wide.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, record: str | Path | None = None,
                 frustum_every: int = 10, image_width: int = 480, title: str = "cuvo run"):
        viser = _import_viser()
        self.record_path = None if record is None else check_record_path(record)
        if frustum_every < 1:
            raise UserError(f"frustum_every must be at least 1, got {frustum_every}")
        self.frustum_every = int(frustum_every)
        self.image_width = int(image_width)
        try:
            with _quiet():  # viser prints a banner whatever `verbose` says; we print the address ourselves
                self.server = viser.ViserServer(host=host, port=int(port), label=title, verbose=False)
        except OSError as exc:
            raise UserError(f"--viz-port {port}: cannot serve on {host}: {exc.strerror or exc}") from None
        self.host = host
        self.server.scene.set_up_direction("-y")  # OpenCV world: y points down
        self.server.scene.world_axes.visible = False
        self._serializer = self.server.get_scene_serializer() if self.record_path is not None else None
        self._last_wall = time.perf_counter()
        self._fov_aspect = (np.deg2rad(50.0), 4.0 / 3.0)
        self._frustum_scale: float | None = None
        self._est: list[np.ndarray] = []  # positions, estimate's own frame
        self._wxyz: list[np.ndarray] = []  # orientations, estimate's own frame
        self._draw_scale = 1.0  # the alignment's scale as baked into the drawn points
        self._gt_at_est: list[np.ndarray] = []  # the ground-truth position of each frame (NaN where unknown)
        self._gt_path: np.ndarray | None = None
        self._alignment = None
        self._estimate_node = self.server.scene.add_frame("/estimate", show_axes=False)
        gui = self.server.gui
        self._status = gui.add_markdown("**cuvo run**: waiting for the first frame")
        self._fit_button = gui.add_button("Fit view to the path")
        self._fit_button.on_click(lambda event: self._fit_client(event.client))
        blank = np.zeros((8, 8, 3), dtype=np.uint8)
        self._frame_image = gui.add_image(blank, label="frame")
        self._flow_image = gui.add_image(blank, label="flow (colour = direction, saturation = length)")
        self._uncertainty_image = gui.add_image(blank, label="flow uncertainty U (log scale)")
        self.server.on_client_connect(self._fit_client)

    # -- set-up --------------------------------------------------------------------------------------

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://{self.host}:{self.server.get_port()}"

    def set_camera(self, intrinsics, view: tuple[int, int]) -> None:
        """The frusta's shape: pinhole `fx, fy, cx, cy` seen through a (H, W) window of the frame."""
        self._fov_aspect = scene.frustum_fov_aspect(intrinsics, view)

    def set_ground_truth(self, positions: np.ndarray) -> None:
        """(M,3) ground-truth camera positions (world frame of the ground truth), drawn as one path."""
        p = np.asarray(positions, dtype=np.float64)
        p = p[np.isfinite(p).all(axis=1)] if p.ndim == 2 and p.shape[1:] == (3,) else p
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
            raise UserError(f"ground truth for the viewer must be (M>=2,3) positions, got shape {np.shape(positions)}")
        self._gt_path = p
        self.server.scene.add_line_segments("/ground_truth", scene.path_segments(p), scene.GROUND_TRUTH_RGB,
                                            thickness=3.0, thickness_units="screen")
        self._update_view()

    # -- frames --------------------------------------------------------------------------------------

    def add_frame(self, index: int, T_w_c: np.ndarray, timestamp: float | None = None, image=None,
                  flow: np.ndarray | None = None, uncertainty: np.ndarray | None = None,
                  gt_position: np.ndarray | None = None, info: dict | None = None) -> None:
        """Show frame `index` (0, 1, 2, ...): its pose `T_w_c` (4,4), and optionally its image (any frame form
        of `cuvo.vo.frames.image_to_rgb_array`), the flow (2,H,W) and uncertainty (H,W) of the pair that ends
        at it, its ground-truth position (3,) and numbers to print (`info`, name -> value)."""
        if index != len(self._est):
            raise UserError(f"viewer: frame {index} arrived after {len(self._est)} frames (frames come in order)")
        wxyz, position = scene.pose_wxyz_position(T_w_c)
        self._est.append(position)
        self._wxyz.append(wxyz)
        self._gt_at_est.append(np.full(3, np.nan) if gt_position is None else np.asarray(gt_position, float).reshape(3))
        if self._frustum_scale is None and len(self._est) >= 2:
            step = float(np.linalg.norm(self._est[1] - self._est[0]))
            self._frustum_scale = step if step > 0 else 0.1
            self._draw_frustum(0)  # drawn before the size was known
        if gt_position is not None and self._align():
            self._redraw()
        else:
            if index % self.frustum_every == 0:
                self._draw_frustum(index)
            if len(self._est) >= 2:
                self._draw_path_chunk((len(self._est) - 2) // PATH_CHUNK)
        texture = None if image is None else scene.to_rgb_uint8(image, max_width=min(self.image_width, 320))
        self._draw_frustum(index, current=True, texture=texture)
        self._update_view()
        self._update_panel(index, timestamp, image, flow, uncertainty, info)
        self._tick()

    def _draw_frustum(self, index: int, current: bool = False, texture: np.ndarray | None = None) -> None:
        fov, aspect = self._fov_aspect
        size = self._draw_scale * (self._frustum_scale or 0.1)
        name, color, scale, width = ((f"/estimate/frusta/{index:06d}", scene.ESTIMATE_RGB, 0.6 * size, 1.5) if not current
                                     else ("/estimate/current", scene.CURRENT_RGB, size, 3.0))
        self.server.scene.add_camera_frustum(name, fov, aspect, scale=scale, color=color, image=texture,
                                             wxyz=self._wxyz[index], position=self._draw_scale * self._est[index],
                                             thickness=width, thickness_units="screen")

    def _draw_path_chunk(self, chunk: int) -> None:
        """Chunk `chunk` of the path: segments chunk*PATH_CHUNK ... up to the newest frame."""
        start, stop = chunk * PATH_CHUNK, min((chunk + 1) * PATH_CHUNK + 1, len(self._est))
        if stop - start < 2:
            return
        points = self._draw_scale * np.stack(self._est[start:stop])
        self.server.scene.add_line_segments(f"/estimate/path/{chunk:05d}", scene.path_segments(points),
                                            scene.ESTIMATE_RGB, thickness=4.0, thickness_units="screen")

    def _redraw(self) -> None:
        """Every chunk and kept frustum at the current `_draw_scale`."""
        for chunk in range(max(len(self._est) - 2, 0) // PATH_CHUNK + 1):
            self._draw_path_chunk(chunk)
        for index in range(0, len(self._est), self.frustum_every):
            self._draw_frustum(index)

    def _align(self) -> bool:
        """Re-estimate the alignment and move the estimate's node; True when the points must be redrawn."""
        found = scene.sim3_to_ground_truth(np.stack(self._est), np.stack(self._gt_at_est))
        if found is None:
            return False
        R, t, s = found
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        wxyz, position = scene.pose_wxyz_position(T)
        self._estimate_node.wxyz, self._estimate_node.position = wxyz, position
        redraw = self._alignment is None or abs(s / self._draw_scale - 1.0) > REDRAW_SCALE_CHANGE
        if redraw:
            self._draw_scale = s
        self._alignment = (R, t, s)
        return redraw

    def aligned_positions(self) -> np.ndarray:
        """(N,3) estimated positions as drawn (Sim(3)-aligned to the ground truth when there is one)."""
        p = self._draw_scale * (np.stack(self._est) if self._est else np.zeros((0, 3)))
        if self._alignment is None:
            return p
        R, t, _ = self._alignment
        return p @ R.T + t

    def _update_view(self) -> None:
        points = [self.aligned_positions()]
        if self._gt_path is not None:
            points.append(self._gt_path)
        position, look_at = scene.viewing_camera(np.concatenate(points))
        camera = self.server.initial_camera
        camera.position, camera.look_at = position, look_at
        camera.far = max(1000.0, 20.0 * float(np.linalg.norm(position - look_at)))

    def _fit_client(self, client) -> None:
        camera = self.server.initial_camera
        client.camera.position, client.camera.look_at = camera.position, camera.look_at
        client.camera.far = camera.far

    def _update_panel(self, index, timestamp, image, flow, uncertainty, info) -> None:
        width = self.image_width
        if image is not None:
            self._frame_image.image = scene.to_rgb_uint8(image, width)
        if flow is not None:
            self._flow_image.image = scene.flow_image(flow, width)
        lines = [f"**frame {index}**" + ("" if timestamp is None else f", t = {timestamp:.3f} s")]
        if uncertainty is not None:
            picture, (lo, hi) = scene.uncertainty_image(uncertainty, width)
            self._uncertainty_image.image = picture
            lines.append(f"U from {lo:.3g} (dark) to {hi:.3g} (bright)")
        if self._alignment is not None:
            lines.append(f"aligned to the ground truth (Sim(3), scale {self._alignment[2]:.3g})")
        for name, value in (info or {}).items():
            lines.append(f"{name}: {value:.4g}" if isinstance(value, float) else f"{name}: {value}")
        self._status.content = "  \n".join(lines)

    def _tick(self) -> None:
        now = time.perf_counter()
        if self._serializer is not None:
            # the recording plays at the pace of the run, a frame at most half a second
            self._serializer.insert_sleep(min(now - self._last_wall, 0.5))
        self._last_wall = now

    # -- end -----------------------------------------------------------------------------------------

    @property
    def frames(self) -> int:
        return len(self._est)

    def close(self) -> Path | None:
        """Write the recording (when asked for) and stop the server; returns the recording's path."""
        written = None
        if self._serializer is not None:
            serializer, self._serializer = self._serializer, None
            path = self.record_path
            tmp = path.with_name(path.name + ".tmp")
            if path.suffix.lower() == ".html":
                tmp.write_text(serializer.as_html(), encoding="utf-8")
            else:
                tmp.write_bytes(serializer.serialize())
            tmp.replace(path)
            written = path
        with _quiet():
            self.server.stop()
        return written

    def __enter__(self) -> "LiveViewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
