#!/usr/bin/env python3
"""Write the interoperability fixtures: demonstration logs made by writers other than tpgp.

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install mcap mcap-ros2-support rosbags foxglove-sdk
    /tmp/venv/bin/python tests/interop/make_fixtures.py tests/interop/fixtures

Made with mcap 1.6.0, mcap-ros2-support 0.6.0, rosbags 0.11.9, foxglove-sdk 0.30.3.

Every recording is the same kind of planar two-frame skill (start at the origin, pass frame1's
origin, end at frame2's origin), 60 samples at 20 Hz, with frame poses drawn from a seeded RNG:

    mcap_ros2/          mcap-ros2-support: PoseStamped on /pose + TFMessage on /tf_static (zstd chunks)
    rosbags/bag_N/      rosbags rosbag2 directories (version 9, MCAP storage)
    foxglove_protobuf/  foxglove-sdk: foxglove.PoseInFrame on /ee_pose + foxglove.FrameTransforms on /tf
    json_plain/         plain mcap writer, json + jsonschema: PoseInFrame, FrameTransforms, /gripper {"value"}
    layouts/            mcap writer + mcap-ros2-support's CDR encoder: uncompressed chunks,
                        zstd chunks, and no chunks at all ("fastwrite")
    bad/per_message_zstd/  rosbags bag with per-message zstd compression (must be refused clearly)
"""

import json
import math
import random
import shutil
import sys
from pathlib import Path

N = 60
DT_NS = 50_000_000
T0 = 1_700_000_000_000_000_000

# The standard definitions (dependencies appended as rosbag2 writes them), shared with the reader.
MSG_DIR = Path(__file__).resolve().parents[2] / "crates/tpgp-core/src/mcap/msg"

POSE_STAMPED = (MSG_DIR / "geometry_msgs_PoseStamped.msg").read_text()
TF_MESSAGE = (MSG_DIR / "tf2_msgs_TFMessage.msg").read_text()


def demo(seed):
    """Frames {name: (x, y, yaw)} and N samples (t_ns, x, y, gripper)."""
    rng = random.Random(seed)
    f1 = (rng.uniform(2, 5), rng.uniform(-4, 4), rng.uniform(-math.pi, math.pi))
    f2 = (rng.uniform(6, 9), rng.uniform(-4, 4), rng.uniform(-math.pi, math.pi))
    frames = {"frame1": f1, "frame2": f2}
    samples = []
    for i in range(N):
        s = i / (N - 1)
        if s < 0.5:
            a, b, u = (0.0, 0.0), f1[:2], s / 0.5
        else:
            a, b, u = f1[:2], f2[:2], (s - 0.5) / 0.5
        w = 0.5 - 0.5 * math.cos(math.pi * u)  # slow at each end, as a person moves
        bend = 0.4 * math.sin(math.pi * u)
        x = a[0] + w * (b[0] - a[0]) - bend * (b[1] - a[1]) * 0.1
        y = a[1] + w * (b[1] - a[1]) + bend * (b[0] - a[0]) * 0.1
        samples.append((T0 + seed * 10**12 + i * DT_NS, x, y, 1.0 if s > 0.5 else 0.0))
    return frames, samples


def yaw_quat(yaw):
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def stamp(ns):
    return {"sec": ns // 10**9, "nanosec": ns % 10**9}


def ros_pose_msg(t, x, y):
    return {
        "header": {"stamp": stamp(t), "frame_id": "world"},
        "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": yaw_quat(0.0)},
    }


def ros_tf_msg(t, frames):
    return {
        "transforms": [
            {
                "header": {"stamp": stamp(t), "frame_id": "world"},
                "child_frame_id": name,
                "transform": {
                    "translation": {"x": f[0], "y": f[1], "z": 0.0},
                    "rotation": yaw_quat(f[2]),
                },
            }
            for name, f in frames.items()
        ]
    }


def write_mcap_ros2(path, seed):
    from mcap_ros2.writer import Writer

    frames, samples = demo(seed)
    with open(path, "wb") as f:
        w = Writer(f)
        ps = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        tf = w.register_msgdef("tf2_msgs/msg/TFMessage", TF_MESSAGE)
        w.write_message("/tf_static", tf, ros_tf_msg(samples[0][0], frames), log_time=samples[0][0])
        for t, x, y, _ in samples:
            w.write_message("/pose", ps, ros_pose_msg(t, x, y), log_time=t)
        w.finish()


def write_layout(path, seed, compression, chunked):
    from mcap.writer import CompressionType, Writer
    from mcap_ros2._dynamic import serialize_dynamic

    frames, samples = demo(seed)
    enc_pose = serialize_dynamic("geometry_msgs/msg/PoseStamped", POSE_STAMPED)["geometry_msgs/msg/PoseStamped"]
    enc_tf = serialize_dynamic("tf2_msgs/msg/TFMessage", TF_MESSAGE)["tf2_msgs/msg/TFMessage"]
    with open(path, "wb") as f:
        kind = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD}[compression]
        w = Writer(f, compression=kind, use_chunking=chunked)
        w.start(profile="ros2", library="interop fixture")
        ps = w.register_schema("geometry_msgs/msg/PoseStamped", "ros2msg", POSE_STAMPED.encode())
        tf = w.register_schema("tf2_msgs/msg/TFMessage", "ros2msg", TF_MESSAGE.encode())
        pc = w.register_channel("/pose", "cdr", ps)
        tc = w.register_channel("/tf_static", "cdr", tf)
        t0 = samples[0][0]
        w.add_message(tc, log_time=t0, publish_time=t0, data=enc_tf(ros_tf_msg(t0, frames)))
        for t, x, y, _ in samples:
            w.add_message(pc, log_time=t, publish_time=t, data=enc_pose(ros_pose_msg(t, x, y)))
        w.finish()


def write_rosbag(path, seed, per_message_zstd=False):
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]

    def time(ns):
        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    def quat(yaw):
        q = yaw_quat(yaw)
        return T["geometry_msgs/msg/Quaternion"](x=q["x"], y=q["y"], z=q["z"], w=q["w"])

    frames, samples = demo(seed)
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if per_message_zstd:
        w.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with w:
        tfc = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=store)
        pc = w.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=store)
        t0 = samples[0][0]
        transforms = [
            T["geometry_msgs/msg/TransformStamped"](
                header=Header(stamp=time(t0), frame_id="world"),
                child_frame_id=name,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=f[0], y=f[1], z=0.0), rotation=quat(f[2])
                ),
            )
            for name, f in frames.items()
        ]
        msg = T["tf2_msgs/msg/TFMessage"](transforms=transforms)
        w.write(tfc, t0, store.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
        for t, x, y, _ in samples:
            pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=quat(0.0))
            m = T["geometry_msgs/msg/PoseStamped"](header=Header(stamp=time(t), frame_id="world"), pose=pose)
            w.write(pc, t, store.serialize_cdr(m, "geometry_msgs/msg/PoseStamped"))


def write_foxglove(path, seed):
    import foxglove
    from foxglove.channels import FrameTransformsChannel, PoseInFrameChannel
    from foxglove.schemas import (
        FrameTransform,
        FrameTransforms,
        Pose,
        PoseInFrame,
        Quaternion,
        Timestamp,
        Vector3,
    )

    def ts(ns):
        return Timestamp(sec=ns // 10**9, nsec=ns % 10**9)

    def q(yaw):
        d = yaw_quat(yaw)
        return Quaternion(x=d["x"], y=d["y"], z=d["z"], w=d["w"])

    frames, samples = demo(seed)
    ctx = foxglove.Context()
    with foxglove.open_mcap(path, allow_overwrite=True, context=ctx):
        tf = FrameTransformsChannel("/tf", context=ctx)
        pose = PoseInFrameChannel("/ee_pose", context=ctx)
        t0 = samples[0][0]
        tf.log(
            FrameTransforms(
                transforms=[
                    FrameTransform(
                        timestamp=ts(t0),
                        parent_frame_id="world",
                        child_frame_id=name,
                        translation=Vector3(x=f[0], y=f[1], z=0.0),
                        rotation=q(f[2]),
                    )
                    for name, f in frames.items()
                ]
            ),
            log_time=t0,
        )
        for t, x, y, _ in samples:
            pose.log(
                PoseInFrame(
                    timestamp=ts(t),
                    frame_id="world",
                    pose=Pose(position=Vector3(x=x, y=y, z=0.0), orientation=q(0.0)),
                ),
                log_time=t,
            )


def write_json(path, seed):
    from mcap.writer import Writer

    frames, samples = demo(seed)
    pose_schema = {
        "type": "object",
        "properties": {
            "timestamp": {"type": "object"},
            "frame_id": {"type": "string"},
            "pose": {"type": "object"},
        },
    }
    tf_schema = {"type": "object", "properties": {"transforms": {"type": "array"}}}
    gripper_schema = {"type": "object", "properties": {"value": {"type": "number"}}}
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ps = w.register_schema("foxglove.PoseInFrame", "jsonschema", json.dumps(pose_schema).encode())
        ts = w.register_schema("foxglove.FrameTransforms", "jsonschema", json.dumps(tf_schema).encode())
        gs = w.register_schema("Gripper", "jsonschema", json.dumps(gripper_schema).encode())
        pc = w.register_channel("/ee_pose", "json", ps)
        tc = w.register_channel("/tf_static", "json", ts)
        gc = w.register_channel("/gripper", "json", gs)
        t0 = samples[0][0]

        def jstamp(ns):
            return {"sec": ns // 10**9, "nsec": ns % 10**9}

        tfs = {
            "transforms": [
                {
                    "timestamp": jstamp(t0),
                    "parent_frame_id": "world",
                    "child_frame_id": name,
                    "translation": {"x": fr[0], "y": fr[1], "z": 0.0},
                    "rotation": yaw_quat(fr[2]),
                }
                for name, fr in frames.items()
            ]
        }
        w.add_message(tc, log_time=t0, publish_time=t0, data=json.dumps(tfs).encode())
        for t, x, y, g in samples:
            msg = {
                "timestamp": jstamp(t),
                "frame_id": "world",
                "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": yaw_quat(0.0)},
            }
            w.add_message(pc, log_time=t, publish_time=t, data=json.dumps(msg).encode())
            w.add_message(gc, log_time=t, publish_time=t, data=json.dumps({"value": g}).encode())
        w.finish()


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent / "fixtures")
    if out.exists():
        shutil.rmtree(out)
    for d in ["mcap_ros2", "rosbags", "foxglove_protobuf", "json_plain", "layouts", "bad"]:
        (out / d).mkdir(parents=True)
    for i in range(3):
        write_mcap_ros2(out / "mcap_ros2" / f"demo_{i}.mcap", 10 + i)
        write_rosbag(out / "rosbags" / f"bag_{i}", 20 + i)
        write_foxglove(str(out / "foxglove_protobuf" / f"demo_{i}.mcap"), 30 + i)
        write_json(out / "json_plain" / f"demo_{i}.mcap", 40 + i)
    write_layout(out / "layouts" / "uncompressed.mcap", 50, "none", True)
    write_layout(out / "layouts" / "zstd_chunked.mcap", 51, "zstd", True)
    write_layout(out / "layouts" / "unchunked.mcap", 52, "none", False)
    write_rosbag(out / "bad" / "per_message_zstd", 60, per_message_zstd=True)
    # Ground truth for the tests: frame poses and first/last sample of every seed used.
    truth = {}
    for seed in [10, 11, 12, 20, 21, 22, 30, 31, 32, 40, 41, 42, 50, 51, 52]:
        frames, samples = demo(seed)
        truth[str(seed)] = {"frames": frames, "first": samples[0][1:3], "last": samples[-1][1:3], "n": len(samples)}
    (out / "truth.json").write_text(json.dumps(truth, indent=1) + "\n")


if __name__ == "__main__":
    main()
