"""A Turtlebot played by a real DDS participant (CycloneDDS through the `cyclonedds` package).

It speaks ROS 2 over DDS as a Turtlebot's bringup does: it publishes `nav_msgs/msg/Odometry` on
`/odom` and subscribes to `/cmd_vel` (`geometry_msgs/msg/Twist` on Humble, `TwistStamped` on
Jazzy), with ROS 2's DDS type names (`nav_msgs::msg::dds_::Odometry_`, …) and topic names
(`rt/odom`, …). Its odometry is a unicycle's that integrates the last velocity command it received,
starting at (0, 0, 0) as a real robot's odometry does where its bringup starts.

Like every ROS 2 node on rmw_cyclonedds_cpp, it announces its node and which DDS reader and writer
belong to it on the `ros_discovery_info` topic (`rmw_dds_common/msg/ParticipantEntitiesInfo`):
zenoh-bridge-ros2dds routes only the topics of nodes announced there. The message's GIDs are
24 bytes before Iron (`--ros-distro humble`) and 16 bytes since (`jazzy`); since Iron the readers
and writers also carry their type's hash in USER_DATA (`typehash=RIHS01_…;`).

It writes what it does to `--log`, one JSON line each, `t` the Unix time:
- `{"kind": "ready", ...}` first, once its reader and writer exist;
- `{"kind": "cmd", "t", "v": linear.x, "w": angular.z, "linear": [x, y, z], "angular": [x, y, z]}`
  for every command it receives;
- `{"kind": "odom", "t", "x", "y", "theta", "v", "w"}` for every odometry sample it publishes;
- `{"kind": "stopped", ...}` last, when it is told to stop.

DDS is configured by the environment (`CYCLONEDDS_URI`), the domain by `--domain`. It runs until
SIGTERM or SIGINT.
"""

import argparse
import json
import math
import signal
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


# ROS 2 messages as rosidl generates them for DDS: module `<pkg>::msg::dds_`, type name with a
# trailing underscore, final extensibility (plain CDR, as rmw_cyclonedds_cpp writes).
@final
@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@final
@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_ = field(default_factory=Time_)
    frame_id: str = ""


@final
@dataclass
class Point_(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@final
@dataclass
class Quaternion_(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@final
@dataclass
class Pose_(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point_ = field(default_factory=Point_)
    orientation: Quaternion_ = field(default_factory=Quaternion_)


@final
@dataclass
class PoseWithCovariance_(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose_ = field(default_factory=Pose_)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@final
@dataclass
class Vector3_(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@final
@dataclass
class Twist_(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3_ = field(default_factory=Vector3_)
    angular: Vector3_ = field(default_factory=Vector3_)


@final
@dataclass
class TwistStamped_(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    header: Header_ = field(default_factory=Header_)
    twist: Twist_ = field(default_factory=Twist_)


@final
@dataclass
class TwistWithCovariance_(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist_ = field(default_factory=Twist_)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@final
@dataclass
class Odometry_(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header_ = field(default_factory=Header_)
    child_frame_id: str = ""
    pose: PoseWithCovariance_ = field(default_factory=PoseWithCovariance_)
    twist: TwistWithCovariance_ = field(default_factory=TwistWithCovariance_)


def discovery_types(gid_size: int):
    """`rmw_dds_common/msg/ParticipantEntitiesInfo` with GIDs of `gid_size` bytes."""

    @final
    @dataclass
    class Gid_(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
        data: array[uint8, gid_size] = field(default_factory=lambda: [0] * gid_size)

    @final
    @dataclass
    class NodeEntitiesInfo_(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
        node_namespace: str = ""
        node_name: str = ""
        reader_gid_seq: sequence[Gid_] = field(default_factory=list)
        writer_gid_seq: sequence[Gid_] = field(default_factory=list)

    @final
    @dataclass
    class ParticipantEntitiesInfo_(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
        gid: Gid_ = field(default_factory=Gid_)
        node_entities_info_seq: sequence[NodeEntitiesInfo_] = field(default_factory=list)

    def gid(entity) -> Gid_:
        # A GID is the entity's DDS GUID, zero-padded to the distribution's size.
        raw = list(entity.guid.bytes)
        return Gid_(data=raw + [0] * (gid_size - len(raw)))

    return ParticipantEntitiesInfo_, NodeEntitiesInfo_, gid


# RIHS01 hash of rmw_dds_common/msg/ParticipantEntitiesInfo (Iron and later).
PARTICIPANT_ENTITIES_INFO_HASH = "RIHS01_91a0593bacdcc50ea9bdcf849a938b128412cc1ea821245c663bcd26f83c295e"


def ros_qos(type_hash=None) -> Qos:
    """ROS 2's default topic QoS (rmw_qos_profile_default): reliable, volatile, keep last 10;
    plain CDR (XCDR1), as rmw_cyclonedds_cpp writes; the type hash in USER_DATA when given."""
    policies = [
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(10),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    if type_hash:
        policies.append(Policy.Userdata(data=f"typehash={type_hash};".encode()))
    return Qos(*policies)


def stamp(t: float) -> Time_:
    sec = math.floor(t)
    return Time_(sec=int(sec), nanosec=min(int((t - sec) * 1e9), 999_999_999))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain", type=int, required=True, help="DDS domain id (ROS_DOMAIN_ID)")
    p.add_argument("--odom-topic", default="/odom", help="ROS topic of the odometry")
    p.add_argument("--cmd-topic", default="/cmd_vel", help="ROS topic of the velocity commands")
    p.add_argument("--cmd-type", choices=["twist", "twist-stamped"], default="twist")
    p.add_argument("--rate", type=float, default=20.0, help="odometry rate (Hz)")
    p.add_argument("--ros-distro", default="humble", help="the ROS 2 distribution played (humble, jazzy, …)")
    p.add_argument("--odom-hash", help="RIHS01 hash of the odometry type (Iron and later)")
    p.add_argument("--cmd-hash", help="RIHS01 hash of the command type (Iron and later)")
    p.add_argument("--node", default="turtlebot3_node", help="the node's name (namespace /)")
    p.add_argument("--log", required=True, help="JSON lines of the commands received")
    args = p.parse_args()

    stop = False

    def on_signal(_sig, _frame):
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    before_iron = args.ros_distro[0] < "i"
    hashes = (None, None) if before_iron else (args.odom_hash, args.cmd_hash)
    dp = DomainParticipant(args.domain)
    # ROS 2 topic `/a/b` is DDS topic `rt/a/b`.
    odom_topic = Topic(dp, "rt/" + args.odom_topic.strip("/"), Odometry_, qos=ros_qos())
    cmd_type = Twist_ if args.cmd_type == "twist" else TwistStamped_
    cmd_topic = Topic(dp, "rt/" + args.cmd_topic.strip("/"), cmd_type, qos=ros_qos())
    writer = DataWriter(dp, odom_topic, qos=ros_qos(hashes[0]))
    reader = DataReader(dp, cmd_topic, qos=ros_qos(hashes[1]))

    # The node announcement, as rmw_cyclonedds_cpp publishes it (reliable, transient local,
    # keep last 1: late joiners such as the bridge get it too).
    info_type, node_type, gid = discovery_types(24 if before_iron else 16)
    info_qos = [
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.Durability.TransientLocal,
        Policy.History.KeepLast(1),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    if not before_iron:
        info_qos.append(Policy.Userdata(data=f"typehash={PARTICIPANT_ENTITIES_INFO_HASH};".encode()))
    info_topic = Topic(dp, "ros_discovery_info", info_type, qos=Qos(*info_qos))
    info_writer = DataWriter(dp, info_topic, qos=Qos(*info_qos))
    node = node_type(node_namespace="/", node_name=args.node, reader_gid_seq=[gid(reader)], writer_gid_seq=[gid(writer)])
    info_writer.write(info_type(gid=gid(dp), node_entities_info_seq=[node]))

    log = open(args.log, "w", buffering=1)
    ready = {"kind": "ready", "t": time.time(), "odom": odom_topic.name, "cmd_vel": cmd_topic.name}
    ready.update({"node": args.node, "ros_distro": args.ros_distro, "participant": str(dp.guid)})
    log.write(json.dumps(ready) + "\n")

    x = y = theta = 0.0
    v = w = 0.0
    dt = 1.0 / args.rate
    next_tick = time.monotonic()
    last = time.monotonic()
    published = 0
    while not stop:
        for s in reader.take(N=100):
            if not isinstance(s, cmd_type):
                continue  # an InvalidSample: a writer went away (unregistered or disposed)
            tw = s if isinstance(s, Twist_) else s.twist
            v, w = tw.linear.x, tw.angular.z
            log.write(
                json.dumps(
                    {
                        "kind": "cmd",
                        "t": time.time(),
                        "v": v,
                        "w": w,
                        "linear": [tw.linear.x, tw.linear.y, tw.linear.z],
                        "angular": [tw.angular.x, tw.angular.y, tw.angular.z],
                    }
                )
                + "\n"
            )
        now = time.monotonic()
        h = now - last
        last = now
        # Exact unicycle step for constant (v, w) over h.
        if abs(w) > 1e-9:
            x += v / w * (math.sin(theta + w * h) - math.sin(theta))
            y -= v / w * (math.cos(theta + w * h) - math.cos(theta))
        else:
            x += v * h * math.cos(theta)
            y += v * h * math.sin(theta)
        theta = math.atan2(math.sin(theta + w * h), math.cos(theta + w * h))
        odom = Odometry_(
            header=Header_(stamp=stamp(time.time()), frame_id="odom"),
            child_frame_id="base_footprint",
        )
        odom.pose.pose.position = Point_(x=x, y=y, z=0.0)
        odom.pose.pose.orientation = Quaternion_(z=math.sin(theta / 2), w=math.cos(theta / 2))
        odom.twist.twist.linear.x = v
        odom.twist.twist.angular.z = w
        writer.write(odom)
        published += 1
        log.write(json.dumps({"kind": "odom", "t": time.time(), "x": x, "y": y, "theta": theta, "v": v, "w": w}) + "\n")
        next_tick += dt
        pause = next_tick - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        else:
            next_tick = time.monotonic()
    log.write(json.dumps({"kind": "stopped", "t": time.time(), "odometry_published": published}) + "\n")
    log.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
