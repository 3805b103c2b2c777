"""ROS 1 and ROS 2 bags written here with `rosbags` itself: frames, header-stamp timestamps, CameraInfo
intrinsics, encodings, and `cuvo run --input BAG --topic T` end to end."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the [ros] extra")  # in the dev extra; a core install has no bags

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from cuvo.data.rosbag import decode_image_message, is_bag, open_sequence  # noqa: E402
from cuvo.errors import UserError  # noqa: E402

TOPIC = "/cam/image_raw"
STAMPS = [(100, 250_000_000), (100, 350_000_000), (100, 450_000_000), (100, 550_000_000)]
K = (300.0, 301.0, 279.5, 149.5)


def _frames(count=4, h=300, w=560):
    rng = np.random.default_rng(1)
    texture = cv2.resize(rng.integers(0, 255, (60, 112, 3), dtype=np.uint8), (2 * w, 2 * h), interpolation=cv2.INTER_CUBIC)
    out = []
    for k in range(count):
        s = 1.0 + 0.03 * k
        crop = texture[int(h - h / 2 / s):int(h + h / 2 / s), int(w - w / 2 / s):int(w + w / 2 / s)]
        out.append(cv2.resize(crop, (w, h), interpolation=cv2.INTER_LINEAR))
    return out


def write_bag(path, ros: int, frames, encoding="rgb8", compressed=False, camera_info=True, stamps=STAMPS, topic=TOPIC):
    """A bag with `frames` on TOPIC (and a CameraInfo of K on /cam/camera_info), receive times 1 s apart."""
    store = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    types = store.types
    Header, Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    serialize = store.serialize_ros1 if ros == 1 else store.serialize_cdr

    def header(k):
        stamp = Time(sec=stamps[k][0], nanosec=stamps[k][1])
        return Header(seq=k, stamp=stamp, frame_id="cam") if ros == 1 else Header(stamp=stamp, frame_id="cam")

    writer = Writer1(path) if ros == 1 else Writer2(path, version=9)
    with writer:
        msgtype = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
        images = writer.add_connection(topic, msgtype, typestore=store)
        if camera_info:
            info_type = "sensor_msgs/msg/CameraInfo"
            info = writer.add_connection("/cam/camera_info", info_type, typestore=store)
            h, w = frames[0].shape[:2]
            Roi = types["sensor_msgs/msg/RegionOfInterest"]
            fields = dict(header=header(0), height=h, width=w, distortion_model="plumb_bob",
                          binning_x=0, binning_y=0, roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
            matrices = dict(D=np.zeros(5), K=np.array([K[0], 0, K[2], 0, K[1], K[3], 0, 0, 1.0]), R=np.eye(3).ravel(),
                            P=np.array([K[0], 0, K[2], 0, 0, K[1], K[3], 0, 0, 0, 1.0, 0]))
            fields.update(matrices if ros == 1 else {k.lower(): v for k, v in matrices.items()})
            writer.write(info, 5, serialize(types[info_type](**fields), info_type))
        for k, frame in enumerate(frames):
            if compressed:
                ok, png = cv2.imencode(".png", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
                msg = types[msgtype](header=header(k), format="png", data=png.reshape(-1))
            else:
                if encoding == "bgr8":
                    data = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
                elif encoding == "mono8":
                    data = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)
                else:
                    data = frame
                channels = 1 if data.ndim == 2 else 3
                msg = types[msgtype](header=header(k), height=frame.shape[0], width=frame.shape[1], encoding=encoding,
                                     is_bigendian=0, step=frame.shape[1] * channels, data=data.reshape(-1))
            writer.write(images, 1_000_000_000 * (k + 1), serialize(msg, msgtype))
    return path


@pytest.fixture(scope="module")
def frames():
    return _frames()


@pytest.mark.parametrize("ros", [1, 2])
def test_bag_frames_timestamps_and_camera_info(tmp_path, frames, ros):
    path = write_bag(tmp_path / ("log.bag" if ros == 1 else "log"), ros, frames)
    assert is_bag(path)
    seq = open_sequence(path, topic=TOPIC)
    assert len(seq) == 4 and seq.meta["timestamps"] == "message header stamps"
    # the header stamps, not the receive times (1, 2, 3, 4 s)
    np.testing.assert_allclose(seq.timestamps, [s + 1e-9 * ns for s, ns in STAMPS], rtol=0, atol=1e-9)
    assert tuple(seq.intrinsics) == K and seq.image_size == (300, 560)
    for k in (0, 1, 3, 2):  # out of order restarts the walk
        np.testing.assert_array_equal(seq.image(k), frames[k])
    assert [t for t, _ in seq.frames()] == list(seq.timestamps)


@pytest.mark.parametrize("encoding", ["bgr8", "mono8"])
def test_encodings_and_compressed_images(tmp_path, frames, encoding):
    seq = open_sequence(write_bag(tmp_path / "a.bag", 1, frames[:2], encoding=encoding), camera=",".join(map(str, K)))
    expected = frames[1] if encoding == "bgr8" else np.repeat(cv2.cvtColor(frames[1], cv2.COLOR_RGB2GRAY)[..., None], 3, 2)
    np.testing.assert_array_equal(seq.image(1), expected)
    seq = open_sequence(write_bag(tmp_path / "c", 2, frames[:2], compressed=True), topic=TOPIC)
    np.testing.assert_array_equal(seq.image(1), frames[1])


@pytest.mark.parametrize("ros", [1, 2])
def test_compressed_topic_finds_camera_info_by_ros_convention(tmp_path, frames, ros):
    # image_transport publishes /cam/image_raw/compressed; the camera's CameraInfo is /cam/camera_info
    topic = TOPIC + "/compressed"
    seq = open_sequence(write_bag(tmp_path / ("c.bag" if ros == 1 else "c"), ros, frames[:2], compressed=True,
                                  topic=topic), topic=topic)
    assert tuple(seq.intrinsics) == K
    np.testing.assert_array_equal(seq.image(1), frames[1])


def test_bad_bags_are_one_line_errors(tmp_path, frames):
    path = write_bag(tmp_path / "b.bag", 1, frames[:2], camera_info=False)
    with pytest.raises(UserError, match="no image topic '/other'.*image topics in the bag: /cam/image_raw"):
        open_sequence(path, topic="/other", camera=",".join(map(str, K)))
    with pytest.raises(UserError, match="no intrinsics.*no CameraInfo on /cam/camera_info"):
        open_sequence(path)
    zero = write_bag(tmp_path / "z.bag", 1, frames[:2], camera_info=False, stamps=[(0, 0), (0, 0)])
    seq = open_sequence(zero, camera=",".join(map(str, K)))
    assert seq.meta["timestamps"].startswith("bag receive times") and seq.timestamps.tolist() == [1.0, 2.0]
    with pytest.raises(UserError, match="not a ROS bag"):
        open_sequence(tmp_path)


def test_message_with_short_data_is_refused():
    from types import SimpleNamespace

    msg = SimpleNamespace(encoding="rgb8", height=4, width=5, step=15, is_bigendian=0, data=np.zeros(10, np.uint8))
    with pytest.raises(Exception, match="does not hold 4x5 rgb8"):
        decode_image_message(msg, "x.bag#/cam[0]")


@pytest.mark.usefixtures("one_thread")
def test_cuvo_run_reads_a_ros2_bag(tmp_path, frames, capsys):
    from cuvo.cli.main import main
    from cuvo.trajectory.io import read_trajectory

    bag = write_bag(tmp_path / "log", 2, frames[:3])
    out = tmp_path / "out"
    rc = main(["run", "--input", str(bag), "--topic", TOPIC, "--out", str(out), "--weights", "random",
               "--size", "288x544", "--flow-iters", "1", "--no-progress", "--no-plot"])
    assert rc == 0, capsys.readouterr().err
    est = read_trajectory(out / "trajectory.txt", "tum")
    np.testing.assert_allclose(est.timestamps, [100.25, 100.35, 100.45], atol=1e-6)
    meta = json.loads((out / "run.json").read_text())
    assert meta["intrinsics"] == list(K) and meta["open_args"]["topic"] == TOPIC
    rc = main(["run", "--input", str(tmp_path), "--topic", TOPIC, "--intrinsics", "1,1,1,1", "--out", str(out)])
    assert rc == 1 and "--topic applies to ROS bags" in capsys.readouterr().err
