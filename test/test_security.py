"""
The SROS2 policy (config/sros2_policy.xml) is current and names every topic and service.

Not tested with the DDS-Security plugins: the Fast DDS of the PyPI wheels is built without
them (docs/hardware.md). What is tested: the committed file is what the generator writes, and
each node's profile is exactly what the node creates, read from the running graph (the nodes
spun in-process under use_sim_time, so the /clock subscriptions exist too).
"""

from pathlib import Path
import xml.etree.ElementTree as ElementTree

from crane_adaptive.nodes.controller import ControllerNode
from crane_adaptive.nodes.plant import PlantNode
from crane_adaptive.nodes.recorder import RecorderNode
from crane_adaptive.nodes.reference import ReferenceNode
from crane_adaptive.nodes.security import main, POLICY_PATH, policy_xml, profiles
from crane_adaptive.nodes.visualizer import VisualizerNode
from node_helpers import NodeRig
from rclpy.node import Node
from rclpy.parameter import Parameter

ROOT = Path(__file__).resolve().parents[1]
SIM_TIME = [Parameter('use_sim_time', value=True)]
NAMESPACE = '/policy_check'
GRAPH_SETTLED = 20.0  # s: a guard against a hang only (the graph shows them in about a second)


def resolved(name: str, node: str) -> str:
    """Return a policy name as the graph shows it (namespace /)."""
    if name.startswith('~/'):
        return f'/{node}/{name[2:]}'
    return name if name.startswith('/') else f'/{name}'


def test_the_committed_policy_file_is_the_generated_one():
    assert (ROOT / POLICY_PATH).read_text(encoding='utf-8') == policy_xml(), \
        'config/sros2_policy.xml is stale: python -m crane_adaptive.nodes.security --write ' \
        'config/sros2_policy.xml'
    assert main(['--check', str(ROOT / POLICY_PATH)]) == 0


def test_the_policy_is_sros2_format_with_one_enclave_per_node():
    root = ElementTree.fromstring(policy_xml())
    assert root.tag == 'policy' and root.get('version') == '0.2.0'
    enclaves = root.findall('./enclaves/enclave')
    assert [enclave.get('path') for enclave in enclaves] == [
        '/crane_adaptive/controller', '/crane_adaptive/plant', '/crane_adaptive/reference',
        '/crane_adaptive/visualizer', '/crane_adaptive/recorder']
    for enclave in enclaves:
        (profile,) = enclave.findall('./profiles/profile')
        assert profile.get('ns') == '/' and enclave.get('path').endswith(profile.get('node'))
        publish = [item.text for item in profile.findall("./topics[@publish='ALLOW']/topic")]
        assert 'rosout' not in publish and '/rosout' in publish  # the log, absolute


def test_the_policy_names_every_topic_and_service_of_the_running_nodes(ros_context, tmp_path):
    # In a namespace of their own, so that no node of an earlier test (a 'controller' still in
    # the graph) shares their names; the policy's names are those of the root namespace.
    own = {'context': ros_context, 'namespace': NAMESPACE}
    with NodeRig(ros_context, executor='single') as rig:
        built = {
            'controller': rig.add(ControllerNode(parameter_overrides=SIM_TIME, **own)),
            # in lockstep: its subscription of the recorder's progress exists only there
            'plant': rig.add(PlantNode(parameter_overrides=SIM_TIME + [
                Parameter('lockstep', value=True), Parameter('autostart', value=False)], **own)),
            'reference': rig.add(ReferenceNode(parameter_overrides=SIM_TIME, **own)),
            'visualizer': rig.add(VisualizerNode(parameter_overrides=SIM_TIME, **own)),
            'recorder': rig.add(RecorderNode(parameter_overrides=[
                Parameter('output', value=str(tmp_path / 'run.mcap')), *SIM_TIME], **own)),
        }
        observer = rig.add(Node('policy_observer', context=ros_context))
        expected = {profile.node: profile for profile in profiles()}
        assert set(expected) == set(built)

        def graph(node: str) -> dict:
            def names(query) -> set:
                return {name[len(NAMESPACE):] if name.startswith(NAMESPACE + '/') else name
                        for name, _ in query(node, NAMESPACE)}
            return {'publish': names(observer.get_publisher_names_and_types_by_node),
                    'subscribe': names(observer.get_subscriber_names_and_types_by_node),
                    'reply': names(observer.get_service_names_and_types_by_node),
                    'request': names(observer.get_client_names_and_types_by_node)}

        def wanted(node: str) -> dict:
            profile = expected[node]
            return {access: {resolved(name, node) for name in getattr(profile, access)}
                    for access in ('publish', 'subscribe', 'reply', 'request')}

        def all_seen() -> bool:
            return all(graph(node) == wanted(node) for node in built)

        try:
            rig.spin_until(all_seen, timeout=GRAPH_SETTLED, what='the graph to show every node')
        except AssertionError:
            differences = {node: {access: {'in the graph only': sorted(seen - want),
                                           'in the policy only': sorted(want - seen)}
                                  for access, seen in graph(node).items()
                                  for want in (wanted(node)[access],) if seen != want}
                           for node in built}
            nodes = sorted(observer.get_node_names_and_namespaces())
            raise AssertionError(f'the policy and the graph differ: {differences}; nodes in '
                                 f'the graph: {nodes}')
