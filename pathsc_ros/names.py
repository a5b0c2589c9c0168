"""Topic names and namespaces every node and tool agrees on (light: no rclpy; the frames
are in :mod:`pathsc_ros.frames`).

Every topic is relative, so a system started in namespace ``fleet_a`` lives entirely under
``/fleet_a`` and two systems share a domain without hearing each other:

* the channel, decoder and planner run in the system namespace (``/`` or ``/fleet_a``) and
  use ``ugv/...`` and ``uav_<k>/...``;
* UAV k runs in ``<system>/uav_<k>`` and uses ``packet``, ``delta`` and ``image``, which
  resolve to the same ``<system>/uav_<k>/...`` names.

``/diagnostics`` stays absolute, as ROS's diagnostic tools expect; each status is named by
the node's fully qualified name, so the fleets stay apart there too. Bags hold topics relative
to the system namespace (``/ugv/path``), so a bag recorded from one fleet replays into another.
"""

from __future__ import annotations

UGV_RX_PACKET = "ugv/rx_packet"
UGV_RECEIVED_MAP = "ugv/received_map"
# The received map as an image (image_transport style): not a nav map; the grid is
# ugv/traversability
UGV_MAP_IMAGE = "ugv/map/image"
UGV_TRAVERSABILITY = "ugv/traversability"
UGV_PATH = "ugv/path"
UGV_PLAN_STATS = "ugv/plan_stats"
DIAGNOSTICS = "/diagnostics"  # absolute by ROS convention (diagnostic_aggregator)
# The TF tree (pathsc_ros.frames), in the system namespace: /tf and /tf_static for the root
# namespace, /fleet_a/tf for fleet_a, as namespaced robots keep their trees apart in ROS 2.
TF, TF_STATIC = "tf", "tf_static"

UAV_PACKET, UAV_DELTA, UAV_IMAGE = "packet", "delta", "image"  # in the UAV's own namespace


def uav_topic(uav_id: int, name: str) -> str:
    """UAV k's topic ``name`` relative to the system namespace (``uav_3/packet``)."""
    return f"uav_{uav_id}/{name}"


def system_namespace(namespace: str) -> str:
    """The absolute form of a system namespace: ``""`` -> ``/``, ``fleet_a`` -> ``/fleet_a``."""
    return "/" + namespace.strip("/")


def uav_namespace(namespace: str, uav_id: int) -> str:
    """The namespace UAV k's node runs in: ``<system>/uav_<k>``."""
    return resolve(namespace, f"uav_{uav_id}")


def resolve(namespace: str, topic: str) -> str:
    """A relative ``topic`` under the system ``namespace`` (an absolute one stays)."""
    if topic.startswith("/"):
        return topic
    root = system_namespace(namespace)
    return f"{root.rstrip('/')}/{topic}"


def system_topic(namespace: str, topic: str) -> str:
    """The full name, in the system ``namespace``, of a topic as a bag stores it (relative to
    the system: ``/ugv/path`` is ``/fleet_a/ugv/path`` in fleet_a); /diagnostics is global."""
    return topic if topic == DIAGNOSTICS else resolve(namespace, topic.lstrip("/"))
