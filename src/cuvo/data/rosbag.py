"""ROS 1 (`.bag`) and ROS 2 (a folder with `metadata.yaml`, or its `.db3` / `.mcap` file) bags as a
`FrameSequence`, read through the `rosbags` package (no ROS installation; `pip install 'cuvo[ros]'`).

- Frames: the `sensor_msgs/Image` or `sensor_msgs/CompressedImage` messages of one topic, in bag order.
  Encodings `rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`, `mono16`, `8UC1`, `8UC3` (taken as BGR), `16UC1`;
  compressed images are decoded with OpenCV.
- Timestamps: each message's `header.stamp` (seconds). A topic whose stamps are all zero (some drivers leave
  them unset) uses the bag's receive times instead, and says so in `meta["timestamps"]`.
- Intrinsics: given by the caller, else the first `sensor_msgs/CameraInfo` on `<namespace>/camera_info`
  (`K`, and `D` for `plumb_bob` / `equidistant` distortion, undistorted to the same `fx, fy, cx, cy`).

Frames are decoded when asked for: sequential reads (`frames()`, the runner) walk the bag once; a read out of
order starts the walk again.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from cuvo.data.cameras import Camera, make_camera
from cuvo.data.sequence import FrameSequence
from cuvo.errors import DataFormatError, UserError

NAME = "rosbag"
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
DISTORTION_MODELS = {"plumb_bob": "radtan", "rational_polynomial": "radtan", "equidistant": "equidistant"}


def is_bag(path: str | os.PathLike) -> bool:
    """True for a ROS 1 `.bag`, a ROS 2 storage file (`.db3`, `.mcap`) or a ROS 2 bag folder."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.is_file() and path.suffix.lower() in BAG_SUFFIXES


def _bag_path(path: Path) -> Path:
    """What `rosbags` opens: a ROS 1 file, or a ROS 2 bag's folder (a `.db3`/`.mcap` inside one -> its folder)."""
    if path.is_file() and path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


def _any_reader(path: Path):
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise UserError(f"{path}: reading ROS bags needs the 'rosbags' package (pip install 'cuvo[ros]')") from None
    # message definitions come from the bag itself; the store only fills in ROS 2 bags that lack them
    return AnyReader([path], default_typestore=get_typestore(Stores.LATEST))


def _stamp(message) -> float:
    stamp = message.header.stamp
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def decode_image_message(message, where: str) -> np.ndarray:
    """A deserialized `sensor_msgs/Image` or `CompressedImage` -> (H,W,3) uint8 RGB."""
    from cuvo.data.images import to_rgb

    data = np.asarray(message.data, dtype=np.uint8)
    if hasattr(message, "format") and not hasattr(message, "encoding"):  # CompressedImage
        array = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if array is None:
            raise DataFormatError(where, f"cannot decode the compressed image ({message.format!r})")
        return to_rgb(array, where)
    encoding = str(message.encoding).lower()
    height, width, step = int(message.height), int(message.width), int(message.step)
    layouts = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "8uc3": (np.uint8, 3), "rgba8": (np.uint8, 4),
               "bgra8": (np.uint8, 4), "mono8": (np.uint8, 1), "8uc1": (np.uint8, 1), "mono16": (np.uint16, 1),
               "16uc1": (np.uint16, 1)}
    if encoding not in layouts:
        raise DataFormatError(where, f"unsupported image encoding {message.encoding!r} "
                                     f"(supported: {', '.join(sorted(layouts))})")
    dtype, channels = layouts[encoding]
    dtype = np.dtype(dtype)
    itemsize = dtype.itemsize
    if data.size < height * step or step < width * channels * itemsize:
        raise DataFormatError(where, f"image data of {data.size} bytes does not hold {height}x{width} {encoding} "
                                     f"with step {step}")
    rows = data[:height * step].reshape(height, step)[:, :width * channels * itemsize]
    array = np.ascontiguousarray(rows).view(dtype.newbyteorder(">") if itemsize > 1 and message.is_bigendian
                                           else dtype).reshape(height, width, channels).astype(dtype)
    if encoding in ("rgb8", "rgba8"):
        return np.ascontiguousarray(array[:, :, :3])
    return to_rgb(array if channels > 1 else array[:, :, 0], where)


class BagFrames:
    """The image messages of one topic as a `FrameSource` (decoded on demand, see the module docstring)."""

    def __init__(self, path: Path, topic: str, count: int):
        self.path, self.topic, self.count = path, topic, count
        self._reader = None
        self._messages = None
        self._next = 0

    def __len__(self) -> int:
        return self.count

    def describe(self, index: int) -> str:
        return f"{self.path}#{self.topic}[{index}]"

    def _restart(self) -> None:
        self.close()
        self._reader = _any_reader(self.path)
        self._reader.open()
        connections = [c for c in self._reader.connections if c.topic == self.topic]
        self._messages = self._reader.messages(connections=connections)
        self._next = 0

    def read(self, index: int) -> np.ndarray:
        if not 0 <= index < self.count:
            raise IndexError(f"frame {index} out of range for {self.count} frames")
        if self._messages is None or index < self._next:
            self._restart()
        while True:
            connection, _, raw = next(self._messages)
            current = self._next
            self._next += 1
            if current == index:
                message = self._reader.deserialize(raw, connection.msgtype)
                return decode_image_message(message, self.describe(index))

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
        self._reader, self._messages, self._next = None, None, 0

    def __getstate__(self):
        return {"path": self.path, "topic": self.topic, "count": self.count}

    def __setstate__(self, state):
        self.__init__(state["path"], state["topic"], state["count"])


def _camera_from_info(message, where: str) -> Camera:
    K = np.asarray(getattr(message, "k", None) if hasattr(message, "k") else message.K, dtype=np.float64).reshape(3, 3)
    D = tuple(float(v) for v in (getattr(message, "d", None) if hasattr(message, "d") else message.D))
    model = str(message.distortion_model or "").lower()
    if any(D) and model not in DISTORTION_MODELS:
        raise DataFormatError(where, f"unsupported distortion model {message.distortion_model!r}")
    return make_camera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], width=int(message.width) or None,
                       height=int(message.height) or None, distortion=D[:5] if any(D) else (),
                       distortion_model=DISTORTION_MODELS.get(model) if any(D) else None, path=where)


IMAGE_TRANSPORTS = ("compressed", "compressedDepth", "theora")
"""image_transport's sub-topics: `<image topic>/compressed` carries `<image topic>`'s frames."""


def _info_topic(topic: str) -> str:
    """The CameraInfo topic of an image topic, by ROS convention: beside the image topic in the camera's
    namespace (`/cam/image_raw` and `/cam/image_raw/compressed` -> `/cam/camera_info`)."""
    base = topic.rstrip("/")
    if base.rsplit("/", 1)[-1] in IMAGE_TRANSPORTS:
        base = base.rsplit("/", 1)[0]
    return base.rsplit("/", 1)[0] + "/camera_info"


def open_sequence(root: str | os.PathLike, sequence: str | None = None, camera: Camera | str | os.PathLike | None = None,
                  topic: str | None = None, camera_info_topic: str | None = None, max_frames: int | None = None,
                  undistort: bool = True) -> FrameSequence:
    """The image topic `topic` of the bag `root` as a `FrameSequence` (see the module docstring).

    `topic` may be left out when the bag has exactly one image topic. `camera` (a `Camera`, `fx,fy,cx,cy`
    text or an intrinsics file) takes precedence over the bag's CameraInfo."""
    from cuvo.data.folder import resolve_camera

    path = Path(root) if sequence in (None, ".") else Path(root) / sequence
    if not is_bag(path):
        raise UserError(f"{path}: not a ROS bag (a .bag file, or a ROS 2 bag folder with metadata.yaml)")
    bag = _bag_path(path)
    try:
        reader = _any_reader(bag)
        reader.open()
    except UserError:
        raise
    except Exception as exc:  # rosbags raises its own reader errors for corrupt or unknown files
        raise DataFormatError(path, f"cannot open the bag ({exc})") from None
    try:
        images = {c.topic: c for c in reader.connections if c.msgtype in IMAGE_TYPES}
        if topic is None:
            if len(images) != 1:
                raise UserError(f"{path}: pass --topic; image topics in the bag: {', '.join(sorted(images)) or 'none'}")
            topic = next(iter(images))
        if topic not in images:
            raise UserError(f"{path}: no image topic {topic!r}; image topics in the bag: "
                            f"{', '.join(sorted(images)) or 'none'}")
        stamps, received = [], []
        for connection, t_ns, raw in reader.messages(connections=[c for c in reader.connections if c.topic == topic]):
            if max_frames is not None and len(stamps) >= max_frames:
                break
            stamps.append(_stamp(reader.deserialize(raw, connection.msgtype)))
            received.append(t_ns * 1e-9)
        bag_camera = None
        if camera is None:
            info_topic = camera_info_topic or _info_topic(topic)
            infos = [c for c in reader.connections if c.topic == info_topic and c.msgtype == CAMERA_INFO_TYPE]
            # rosbags reads every topic for an empty connection list
            for connection, _, raw in reader.messages(connections=infos) if infos else ():
                bag_camera = _camera_from_info(reader.deserialize(raw, connection.msgtype), f"{path}#{info_topic}")
                break
            if bag_camera is None:
                raise UserError(f"{path}: no intrinsics: pass --intrinsics / --camera (no CameraInfo on {info_topic})")
    finally:
        reader.close()
    if not stamps:
        raise UserError(f"{path}: topic {topic} has no messages")
    times, how = np.array(stamps, dtype=np.float64), "message header stamps"
    if not np.any(times):
        times, how = np.array(received, dtype=np.float64), "bag receive times (header stamps are all zero)"
    source = BagFrames(bag, topic, len(times))
    cam = bag_camera if bag_camera is not None else resolve_camera(camera, None)
    if cam.size is None:
        cam = cam.with_size(*source.read(0).shape[:2])
    undistorter = cam.undistorter() if undistort else None
    name = topic.strip("/").replace("/", "_") or "image"
    return FrameSequence(NAME, name, times, source, cam.undistorted() if undistorter is not None else cam,
                         undistorter=undistorter, meta={"timestamps": how, "topic": topic, "bag": str(path)})
