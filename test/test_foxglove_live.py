"""
The visualizer's live Foxglove server, read by a client written here (``websockets``).

The client speaks the Foxglove WebSocket protocol itself (the subprotocol of foxglove-sdk
0.30, foxglove.sdk.v1; the server refuses the older foxglove.websocket.v1 with HTTP 400):
serverInfo and advertise as JSON text, subscribe, then binary message data frames (opcode 1,
subscription id u32, log time u64 ns, payload), without the SDK's own client code.
"""

import json
import math
import socket
import struct
import time

from crane_adaptive import topics
from crane_adaptive.nodes.visualizer import VisualizerNode
from node_helpers import joint_state, Listener, NodeRig, overrides
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray
from websockets.sync.client import connect

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _receive(client, timeout: float):
    try:
        return client.recv(timeout=timeout)
    except TimeoutError:
        return None


def test_a_foxglove_client_gets_the_scene_and_joint_states_live(ros_context):
    port = _free_port()
    with NodeRig(ros_context) as rig:
        visualizer = rig.add(VisualizerNode(context=ros_context, parameter_overrides=overrides(
            {'foxglove_port': port, 'rate': 50.0})))
        listener = rig.add(Listener(ros_context))
        states = listener.create_publisher(JointState, topics.JOINT_STATES, 10)
        rig.wait_connected()
        with connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                     open_timeout=10) as client:
            assert client.subprotocol == SUBPROTOCOL
            channels, server_info = {}, None
            deadline = time.monotonic() + 10.0
            while server_info is None or {topics.SCENE, topics.JOINT_STATES} - set(channels):
                assert time.monotonic() < deadline, f'no serverInfo/advertise: {channels}'
                text = _receive(client, 0.5)
                if not isinstance(text, str):
                    continue
                message = json.loads(text)
                if message['op'] == 'serverInfo':
                    server_info = message
                elif message['op'] == 'advertise':
                    channels.update({channel['topic']: channel
                                     for channel in message['channels']})
            assert server_info['name'] == 'crane_adaptive'
            assert channels[topics.SCENE]['schemaName'] == 'foxglove.SceneUpdate'
            for topic, type_name in ((topics.JOINT_STATES, 'sensor_msgs/msg/JointState'), (
                    topics.MARKERS, 'visualization_msgs/msg/MarkerArray')):
                assert channels[topic]['encoding'] == 'cdr'
                assert channels[topic]['schemaName'] == type_name
                assert channels[topic]['schemaEncoding'] == 'ros2msg'
            subscriptions = {1: topics.SCENE, 2: topics.JOINT_STATES, 3: topics.MARKERS}
            client.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': key, 'channelId': channels[topic]['id']}
                for key, topic in subscriptions.items()]}))
            received = {key: [] for key in subscriptions}
            step = 0
            deadline = time.monotonic() + 20.0
            while min(len(messages) for messages in received.values()) < 5:
                assert time.monotonic() < deadline, {k: len(v) for k, v in received.items()}
                states.publish(joint_state(step, [0.1 * step, 0.2]))
                step += 1
                rig.spin_for(0.03)
                while (data := _receive(client, 0.0)) is not None:
                    if isinstance(data, bytes) and data[0] == MESSAGE_DATA:
                        key, log_time = struct.unpack_from('<IQ', data, 1)
                        received[key].append((log_time, data[13:]))
    assert visualizer.published >= 5
    for key, messages in received.items():
        times = [log_time for log_time, _ in messages]
        assert all(later > earlier for earlier, later in zip(times, times[1:])), key
        assert abs(times[-1] / 1e9 - time.time()) < 60.0  # the node clock: wall time here
    joint_states = [deserialize_message(payload, JointState) for _, payload in received[2]]
    assert all(list(message.name) == list(topics.JOINT_NAMES) for message in joint_states)
    trolley = [message.position[0] for message in joint_states]
    assert trolley == sorted(trolley) and trolley[-1] > 0.0
    for _, payload in received[3]:
        shapes = {marker.ns: marker for marker in deserialize_message(
            payload, MarkerArray).markers}
        assert shapes['payload'].pose.position.x == pytest.approx(
            shapes['trolley'].pose.position.x + math.sin(0.2), abs=1e-9)
    # SceneUpdate as protobuf: the entities' ids are there as strings
    assert all(b'payload' in payload and b'trolley' in payload for _, payload in received[1])


def test_without_a_port_there_is_no_server(ros_context):
    with NodeRig(ros_context) as rig:
        visualizer = rig.add(VisualizerNode(context=ros_context))
        assert visualizer.live is None
