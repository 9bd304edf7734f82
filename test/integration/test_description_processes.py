"""platform_description between node processes of the colcon install (``make build``): a model
change set on ik_node over its parameter service shows in the statuses of fk_node,
saturation_monitor and platform_visualizer within one second."""

from __future__ import annotations

import time

from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from ros_harness import NodeProcess, Probe, isolated_domain, node_arguments, node_processes

from fsp_ros.core.description import model_digest
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.description import TOPIC
from fsp_ros.tools.ros_context import probe_context

FOLLOWERS = ("fk_node", "saturation_monitor", "platform_visualizer")
#: Start-up of four Python processes on a loaded 2-core machine (s).
STARTUP = 120.0
#: Status period of every node here (s); a status shows a change at most this much after it.
PERIOD = 0.1


def _digests(probe: Probe, name: str, since: float, key: str = status_keys.PLATFORM_DIGEST) -> list[tuple[float, str]]:
    """(arrival time, value of ``key``) of the statuses of ``/name`` that arrived after ``since``."""
    found = []
    for arrival, status in probe.statuses.get(f"/{name}", []):
        values = {item.key: item.value for item in status.values}
        if arrival > since and key in values:
            found.append((arrival, values[key]))
    return found


def _received(probe: Probe, name: str, digest: str) -> bool:
    """Whether the last status of ``/name`` says it received the description ``digest``."""
    received = _digests(probe, name, 0.0, status_keys.DESCRIPTION_DIGEST)
    return bool(received) and received[-1][1] == digest


def test_a_mass_change_set_on_ik_node_reaches_the_follower_processes_within_a_second(platform, tmp_path) -> None:
    old, new = model_digest(platform), model_digest(platform.replace(mass=60.0))
    with isolated_domain() as domain, probe_context(domain) as context:
        probe = Probe(context)
        nodes = [
            NodeProcess(name, domain, tmp_path, node_arguments(
                name, tmp_path, diagnostics_period=PERIOD, **({"method": "newton"} if name == "fk_node" else {})))
            for name in ("ik_node", *FOLLOWERS)
        ]
        try:
            with node_processes(*nodes):
                # every follower has matched ik_node's publisher and got the first description
                assert probe.spin_until(lambda: all(_received(probe, name, old) for name in FOLLOWERS), STARTUP), [
                    node.output() for node in nodes]
                assert all(_digests(probe, name, 0.0)[-1][1] == old for name in FOLLOWERS)
                client = probe.node.create_client(SetParameters, "/ik_node/set_parameters")
                assert client.wait_for_service(timeout_sec=30.0)
                future = client.call_async(SetParameters.Request(
                    parameters=[Parameter("load.mass", value=60.0).to_parameter_msg()]))
                assert probe.spin_until(future.done, 30.0)
                accepted = time.monotonic()
                assert future.result().results[0].successful

                def arrived(name: str) -> float | None:
                    return next((t for t, digest in _digests(probe, name, accepted) if digest == new), None)

                assert probe.spin_until(lambda: all(arrived(name) is not None for name in FOLLOWERS), 10.0)
                delays = {name: arrived(name) - accepted for name in FOLLOWERS}
                assert all(delay < 1.0 for delay in delays.values()), delays
                published = status_keys.PLATFORM_DIGEST_PUBLISHED
                assert probe.spin_until(
                    lambda: any(digest == new for _, digest in _digests(probe, "ik_node", accepted, published)), 10.0)
                for name in FOLLOWERS:
                    assert f"adopted {TOPIC}: model digest {new[:12]}" in nodes[1 + FOLLOWERS.index(name)].output()
        finally:
            probe.close()
