#!/usr/bin/env python3
"""Write ROS recordings the way ROS users' tools do (rosbags, mcap-ros2-support), for the CLI
tests in crates/tpgp-cli/tests/ros_inputs.rs. Nothing here is written by tpgp.

    python make_recordings.py OUT_DIR SCENARIO [SCENARIO...]

Every demonstration is one planar skill: start near the origin, pass the frame `pick`, end at
the frame `drop`, 40 samples at 20 Hz, frame poses drawn from a seeded RNG (seed = index).
`truth.json` in OUT_DIR holds, per recording, the first and last positions and the frames.

Scenarios (each writes OUT_DIR/SCENARIO/...):
    sqlite         rosbags rosbag2 bags, sqlite3 storage: PoseStamped /pose, TFMessage /tf_static
    sqlite_file_zstd, sqlite_message_zstd, mcap_file_zstd
                   one bag each, compressed by rosbags (whole files, or each message, zstd)
    pose_frame     mcap-ros2-support: no pose topic; /tf_static world->base_link, /tf
                   base_link->tool0 at 20 Hz; the trajectory is tool0
    joint_gripper  mcap-ros2-support: PoseStamped /pose and sensor_msgs/JointState on
                   /gripper/joint_states with joints [finger_joint, wrist]
    moving         rosbags MCAP bag: `pick` published on /tf, drifting 1.8 m in x
    map            rosbags MCAP bags in frame `map`
    odometry       rosbags sqlite3 bag: nav_msgs/Odometry on /odom
    pose_cov       rosbags sqlite3 bag: PoseWithCovarianceStamped on /amcl_pose and a
                   std_msgs/Bool gripper on /gripper (closed from sample 20 on)
    transform      rosbags MCAP bag: geometry_msgs/TransformStamped on /ee (child tool0)
    ros1           a ROS 1 bag written by rosbags (to be refused naming the converter)
"""

import json
import math
import random
import sys
from pathlib import Path

N = 40
DT_NS = 50_000_000
T0 = 1_700_000_000_000_000_000


def skill(seed):
    """Positions and frames of one demonstration."""
    rng = random.Random(seed)
    pick = (rng.uniform(2.0, 4.0), rng.uniform(-3.0, -1.0), rng.uniform(-1.0, 1.0))
    drop = (rng.uniform(6.0, 8.0), rng.uniform(1.0, 3.0), rng.uniform(-1.0, 1.0))
    start = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))
    half = N // 2
    pts = []
    for i in range(N):
        if i < half:
            s = i / (half - 1)
            a, b = start, pick
        else:
            s = (i - half + 1) / (N - half)
            a, b = pick, drop
        s = 0.5 - 0.5 * math.cos(math.pi * s)
        pts.append((a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])))
    return pts, {"pick": pick, "drop": drop}


def quat_z(yaw):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def stamp(ns):
    return ns // 1_000_000_000, ns % 1_000_000_000


class Rosbags:
    """Messages through rosbags' own type store and CDR serialiser."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.t = self.ts.types

    def header(self, ns, frame):
        sec, nsec = stamp(ns)
        return self.t["std_msgs/msg/Header"](
            stamp=self.t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
        )

    def pose(self, x, y, q=(0.0, 0.0, 0.0, 1.0)):
        t = self.t
        return t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )

    def transform(self, ns, parent, child, xyz, q):
        t = self.t
        return t["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent),
            child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
            ),
        )

    def tf(self, transforms):
        return self.t["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def odometry(self, ns, frame, x, y):
        t = self.t
        cov = __import__("numpy").zeros(36)
        return t["nav_msgs/msg/Odometry"](
            header=self.header(ns, frame),
            child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(x, y), covariance=cov),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](
                    linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                ),
                covariance=cov,
            ),
        )


TOPICS = {
    "pose": ("/pose", "geometry_msgs/msg/PoseStamped"),
    "odometry": ("/odom", "nav_msgs/msg/Odometry"),
    "pose_cov": ("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped"),
    "transform": ("/ee", "geometry_msgs/msg/TransformStamped"),
}


def trajectory_message(rb, kind, ns, frame, x, y):
    t = rb.t
    if kind == "odometry":
        return rb.odometry(ns, frame, x, y)
    if kind == "pose_cov":
        cov = __import__("numpy").zeros(36)
        return t["geometry_msgs/msg/PoseWithCovarianceStamped"](
            header=rb.header(ns, frame),
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=rb.pose(x, y), covariance=cov),
        )
    if kind == "transform":
        return rb.transform(ns, frame, "tool0", (x, y, 0.0), (0.0, 0.0, 0.0, 1.0))
    return t["geometry_msgs/msg/PoseStamped"](header=rb.header(ns, frame), pose=rb.pose(x, y))


def write_bag(path, seed, storage="sqlite3", compression=None, world="world", moving=False,
              kind="pose", bool_gripper=False):
    from rosbags.rosbag2 import StoragePlugin, Writer

    rb = Rosbags()
    pts, frames = skill(seed)
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    writer = Writer(path, version=9, storage_plugin=plugin)
    if compression:
        from rosbags.rosbag2 import CompressionFormat, CompressionMode

        mode = CompressionMode.FILE if compression == "file" else CompressionMode.MESSAGE
        writer.set_compression(mode, CompressionFormat.ZSTD)
    with writer:
        ts = rb.ts
        topic, msgtype = TOPICS[kind]
        pose_conn = writer.add_connection(topic, msgtype, typestore=ts)
        if bool_gripper:
            grip = writer.add_connection("/gripper", "std_msgs/msg/Bool", typestore=ts)
        static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        statics = [
            rb.transform(T0, world, name, f[:2] + (0.0,), quat_z(f[2]))
            for name, f in frames.items()
            if not (moving and name == "pick")
        ]
        writer.write(static, T0, ts.serialize_cdr(rb.tf(statics), "tf2_msgs/msg/TFMessage"))
        if moving:
            dyn = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        for i, (x, y) in enumerate(pts):
            ns = T0 + i * DT_NS
            msg = trajectory_message(rb, kind, ns, world, x, y)
            writer.write(pose_conn, ns, ts.serialize_cdr(msg, msgtype))
            if bool_gripper:
                closed = rb.t["std_msgs/msg/Bool"](data=i >= N // 2)
                writer.write(grip, ns, ts.serialize_cdr(closed, "std_msgs/msg/Bool"))
            if moving:
                p = frames["pick"]
                drift = 1.8 * i / (N - 1)
                t = rb.transform(ns, world, "pick", (p[0] + drift, p[1], 0.0), quat_z(p[2]))
                writer.write(dyn, ns, ts.serialize_cdr(rb.tf([t]), "tf2_msgs/msg/TFMessage"))
    return pts, frames


def write_ros1(path, seed):
    """A ROS 1 bag through rosbags' rosbag1 writer (PoseStamped on /pose)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    t = ts.types
    pts, frames = skill(seed)
    with Writer(path) as writer:
        conn = writer.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        for i, (x, y) in enumerate(pts):
            ns = T0 + i * DT_NS
            sec, nsec = stamp(ns)
            msg = t["geometry_msgs/msg/PoseStamped"](
                header=t["std_msgs/msg/Header"](
                    seq=i, stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                    frame_id="world",
                ),
                pose=t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                    orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            writer.write(conn, ns, ts.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped"))
    return pts, frames


def ros2_writer(path):
    from mcap_ros2.writer import Writer

    return Writer(open(path, "wb"))


POSE_STAMPED = None


def msgdefs():
    """The ros2msg texts for mcap-ros2-support, taken from rosbags' type store."""
    rb = Rosbags()
    out = {}
    for name in ["geometry_msgs/msg/PoseStamped", "tf2_msgs/msg/TFMessage",
                 "sensor_msgs/msg/JointState"]:
        text, _ = rb.ts.generate_msgdef(name, ros_version=2)
        out[name] = text
    return out


def tf_dict(ns, parent, child, xyz, q):
    sec, nsec = stamp(ns)
    return {
        "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": xyz[0], "y": xyz[1], "z": xyz[2]},
            "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
        },
    }


def pose_dict(ns, frame, x, y):
    sec, nsec = stamp(ns)
    return {
        "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame},
        "pose": {"position": {"x": x, "y": y, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
    }


def write_pose_frame(path, seed):
    """The end effector only as TF: world->base_link static, base_link->tool0 at 20 Hz."""
    defs = msgdefs()
    pts, frames = skill(seed)
    base = (0.5, -0.25)
    w = ros2_writer(path)
    tf = w.register_msgdef("tf2_msgs/msg/TFMessage", defs["tf2_msgs/msg/TFMessage"])
    statics = [tf_dict(T0, "world", "base_link", base + (0.0,), (0, 0, 0, 1))]
    statics += [tf_dict(T0, "world", n, f[:2] + (0.0,), quat_z(f[2])) for n, f in frames.items()]
    w.write_message("/tf_static", tf, {"transforms": statics}, log_time=T0, publish_time=T0)
    for i, (x, y) in enumerate(pts):
        ns = T0 + i * DT_NS
        t = tf_dict(ns, "base_link", "tool0", (x - base[0], y - base[1], 0.0), (0, 0, 0, 1))
        w.write_message("/tf", tf, {"transforms": [t]}, log_time=ns, publish_time=ns)
    w.finish()
    return pts, frames


def write_joint_gripper(path, seed):
    defs = msgdefs()
    pts, frames = skill(seed)
    w = ros2_writer(path)
    tf = w.register_msgdef("tf2_msgs/msg/TFMessage", defs["tf2_msgs/msg/TFMessage"])
    pose = w.register_msgdef("geometry_msgs/msg/PoseStamped", defs["geometry_msgs/msg/PoseStamped"])
    js = w.register_msgdef("sensor_msgs/msg/JointState", defs["sensor_msgs/msg/JointState"])
    statics = [tf_dict(T0, "world", n, f[:2] + (0.0,), quat_z(f[2])) for n, f in frames.items()]
    w.write_message("/tf_static", tf, {"transforms": statics}, log_time=T0, publish_time=T0)
    for i, (x, y) in enumerate(pts):
        ns = T0 + i * DT_NS
        w.write_message("/pose", pose, pose_dict(ns, "world", x, y), log_time=ns, publish_time=ns)
        sec, nsec = stamp(ns)
        closed = 0.04 if i >= N // 2 else 0.0
        w.write_message(
            "/gripper/joint_states",
            js,
            {
                "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""},
                "name": ["finger_joint", "wrist"],
                "position": [closed, 1.5],
                "velocity": [],
                "effort": [],
            },
            log_time=ns,
            publish_time=ns,
        )
    w.finish()
    return pts, frames


def main():
    out = Path(sys.argv[1])
    truth = {}
    for scenario in sys.argv[2:]:
        d = out / scenario
        d.mkdir(parents=True, exist_ok=True)
        made = {}
        if scenario == "sqlite":
            for i in range(4):
                made[f"bag_{i}"] = write_bag(d / f"bag_{i}", i)
        elif scenario == "sqlite_file_zstd":
            made["bag"] = write_bag(d / "bag", 0, compression="file")
        elif scenario == "sqlite_message_zstd":
            made["bag"] = write_bag(d / "bag", 0, compression="message")
        elif scenario == "mcap_file_zstd":
            made["bag"] = write_bag(d / "bag", 0, storage="mcap", compression="file")
        elif scenario == "moving":
            made["bag"] = write_bag(d / "bag", 0, storage="mcap", moving=True)
        elif scenario == "map":
            for i in range(4):
                made[f"bag_{i}"] = write_bag(d / f"bag_{i}", i, storage="mcap", world="map")
        elif scenario == "odometry":
            made["bag"] = write_bag(d / "bag", 0, kind="odometry")
        elif scenario == "pose_cov":
            made["bag"] = write_bag(d / "bag", 0, kind="pose_cov", bool_gripper=True)
        elif scenario == "transform":
            made["bag"] = write_bag(d / "bag", 0, storage="mcap", kind="transform")
        elif scenario == "ros1":
            made["demo.bag"] = write_ros1(d / "demo.bag", 0)
        elif scenario == "pose_frame":
            made["demo.mcap"] = write_pose_frame(d / "demo.mcap", 0)
        elif scenario == "joint_gripper":
            made["demo.mcap"] = write_joint_gripper(d / "demo.mcap", 0)
        else:
            raise SystemExit(f"unknown scenario {scenario}")
        for name, (pts, frames) in made.items():
            truth[f"{scenario}/{name}"] = {"first": pts[0], "last": pts[-1], "frames": frames}
    (out / "truth.json").write_text(json.dumps(truth, indent=1))


if __name__ == "__main__":
    main()
