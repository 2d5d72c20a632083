"""Reads a convoy bag with the two independent readers and prints what each decoded, as JSON.

    python bag_read.py BAG_DIR

Output: {"rosbags": {topic: {"type": ..., "count": n, "values": [[...], ...]}}, "mcap": {...}}
Each value row holds the log time in ns and the message's numbers (see `row`). rosbags opens
the rosbag2 directory (metadata.yaml) and decodes CDR with the schema text stored in the bag;
mcap with mcap-ros2-support reads each .mcap file and decodes with the ros2msg schema.
"""
import json
import sys
from pathlib import Path


def row(type_name, msg):
    t = type_name.replace("/msg/", "/")
    if t == "nav_msgs/Odometry":
        p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        return [stamp, p.x, p.y, q.z, q.w, tw.linear.x, tw.angular.z, msg.header.frame_id, msg.child_frame_id]
    if t == "geometry_msgs/Twist":
        return [msg.linear.x, msg.linear.y, msg.angular.z]
    if t == "geometry_msgs/TwistStamped":
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        return [stamp, msg.twist.linear.x, msg.twist.angular.z]
    if t == "rosgraph_msgs/Clock":
        return [msg.clock.sec * 1_000_000_000 + msg.clock.nanosec]
    if t == "tf2_msgs/TFMessage":
        return [[tf.header.stamp.sec * 1_000_000_000 + tf.header.stamp.nanosec, tf.header.frame_id, tf.child_frame_id,
                 tf.transform.translation.x, tf.transform.translation.y, tf.transform.rotation.z,
                 tf.transform.rotation.w] for tf in msg.transforms]
    if t == "diagnostic_msgs/DiagnosticArray":
        return [[s.name, int(s.level[0]) if isinstance(s.level, (bytes, bytearray)) else int(s.level), s.message]
                for s in msg.status]
    raise SystemExit(f"unexpected type {type_name}")


def with_rosbags(bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = {}
    # The bag's own schema text defines the types (default store only as fallback).
    with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        for conn, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            entry = out.setdefault(conn.topic, {"type": conn.msgtype, "count": 0, "values": []})
            entry["count"] += 1
            entry["values"].append([log_time] + row(conn.msgtype, msg))
    return out


def with_mcap(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {}
    files = sorted(bag.glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    for path in files:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            header = reader.get_header()
            assert header.profile == "ros2", header.profile
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
                assert "offered_qos_profiles" in channel.metadata
                entry = out.setdefault(channel.topic, {"type": schema.name, "count": 0, "values": []})
                entry["count"] += 1
                entry["values"].append([message.log_time] + row(schema.name, decoded))
    for entry in out.values():
        entry["values"].sort(key=lambda v: v[0])
    return out


def main():
    bag = Path(sys.argv[1])
    json.dump({"rosbags": with_rosbags(bag), "mcap": with_mcap(bag)}, sys.stdout)


if __name__ == "__main__":
    main()
