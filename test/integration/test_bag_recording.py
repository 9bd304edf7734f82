"""The MCAP recorder over DDS (written with ``mcap``, serialized by rclpy), read back with another
library (rosbags: its own MCAP reader, its own CDR decoder, the types taken from the file's schemas)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from rclpy.qos import qos_profile_sensor_data
from ros_harness import REPOSITORY, harness, overrides, stamp, target_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from fsp_ros.core.description import Description
from fsp_ros.nodes.description import QOS, TOPIC
from fsp_ros.nodes.messages import joint_state_message
from fsp_ros.nodes.platform_visualizer import PlatformVisualizer
from fsp_ros.tools.bag import BagRecorder
from fsp_ros.tools.marker_figure import marker_arrays

POSES = 7
FEEDBACK = 5


def _read(path):
    """Topics -> (type, count, decoded messages) of the bag, decoded with the file's own schemas; and
    topics -> the durability of each offered QoS profile recorded."""
    store = get_typestore(Stores.EMPTY)
    result, durabilities = {}, {}
    with Reader(path) as reader:
        for connection in reader.connections:
            store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        for connection in reader.connections:
            messages = [store.deserialize_cdr(raw, connection.msgtype)
                        for _, _, raw in reader.messages(connections=[connection])]
            result[connection.topic] = (connection.msgtype, connection.msgcount, messages)
            durabilities[connection.topic] = [qos.durability.name for qos in connection.ext.offered_qos_profiles]
    return result, durabilities


def test_every_topic_reads_back_with_its_type_count_and_content(platform, tmp_path) -> None:
    path = tmp_path / "run.mcap"
    with harness() as rig:
        latched = rig.publisher(String, TOPIC, QOS)
        latched.publish(String(data=Description.of(platform).text))  # before the recorder exists
        poses = rig.publisher(PoseStamped, "estimated_pose")
        feedback = rig.publisher(JointState, "leg_length_feedback", qos_profile_sensor_data)
        visualizer = rig.add(PlatformVisualizer(context=rig.context, parameter_overrides=overrides(marker_rate=20.0)))
        recorder = BagRecorder(rig.probe, path)
        wanted = {f"/{TOPIC}", "/estimated_pose", "/leg_length_feedback", "/platform_markers"}
        assert rig.spin_until(lambda: wanted <= set(recorder.topics))
        assert rig.spin_until(lambda: recorder.topics[f"/{TOPIC}"].messages == 1)  # transient local: delivered late
        recorded = {topic: recorder.topics[topic] for topic in ("/estimated_pose", "/leg_length_feedback")}
        assert rig.spin_until(lambda: all(topic.subscription.get_publisher_count() > 0 for topic in recorded.values()))
        sent = [target_message(np.array([0.001 * i, -0.002, 0.27, 0.01 * i, 0.0, 0.0]), 10.0 + i) for i in range(POSES)]
        for index, message in enumerate(sent):
            poses.publish(message)
            if index < FEEDBACK:
                feedback.publish(joint_state_message(stamp(10.0 + index), np.full(6, 0.287 + 1e-6 * index)))
            assert rig.spin_until(lambda index=index: recorded["/estimated_pose"].messages > index)
        assert rig.spin_until(lambda: recorded["/leg_length_feedback"].messages == FEEDBACK
                              and visualizer.published >= 3 and recorder.topics["/platform_markers"].messages >= 3)
        counts = recorder.close()
    bag, durabilities = _read(path)
    assert durabilities[f"/{TOPIC}"] == ["TRANSIENT_LOCAL"] and durabilities["/estimated_pose"] == ["VOLATILE"]
    assert set(bag) == set(counts) and wanted <= set(bag)
    assert {topic: count for topic, (_, count, _) in bag.items()} == counts
    assert bag["/estimated_pose"][:2] == ("geometry_msgs/msg/PoseStamped", POSES)
    assert bag["/leg_length_feedback"][:2] == ("sensor_msgs/msg/JointState", FEEDBACK)
    assert bag[f"/{TOPIC}"][:2] == ("std_msgs/msg/String", 1)
    assert bag["/platform_markers"][0] == "visualization_msgs/msg/MarkerArray"
    # content: every pose as sent, in order; the description is the model; markers have their points
    for message, decoded in zip(sent, bag["/estimated_pose"][2], strict=True):
        assert decoded.header.frame_id == "fsp_base"
        assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (message.header.stamp.sec,
                                                                            message.header.stamp.nanosec)
        position, orientation = decoded.pose.position, decoded.pose.orientation
        assert [position.x, position.y, position.z] == [message.pose.position.x, message.pose.position.y,
                                                        message.pose.position.z]
        assert orientation.w == message.pose.orientation.w
    assert list(bag["/leg_length_feedback"][2][-1].position) == [0.287 + 1e-6 * (FEEDBACK - 1)] * 6
    assert Description.parse(bag[f"/{TOPIC}"][2][0].data).platform.to_parameters() == platform.to_parameters()
    legs = next(m for m in bag["/platform_markers"][2][-1].markers if m.ns == "legs")
    assert len(legs.points) == 12 and legs.points[0].x == platform.base_hinges[0, 0]
    # what rosbag2 and Foxglove look for: the ros2 profile, ros2msg schemas named as the types, CDR
    with path.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    assert {schema.encoding for schema in summary.schemas.values()} == {"ros2msg"}
    assert {schema.name for schema in summary.schemas.values()} == {msgtype for msgtype, _, _ in bag.values()}
    assert {channel.message_encoding for channel in summary.channels.values()} == {"cdr"}
    # the picture of the last array, through the command line
    result = subprocess.run([sys.executable, "-m", "fsp_ros", "markers", str(path), "--out", str(tmp_path / "m.png")],
                            capture_output=True, text=True, timeout=120, cwd=REPOSITORY)
    assert result.returncode == 0, result.stderr
    assert f"({counts['/platform_markers']} arrays in {path}" in result.stdout
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    times = [seconds for seconds, _ in marker_arrays(path)]
    assert len(times) == counts["/platform_markers"] and times[0] == 0.0 and times == sorted(times)

