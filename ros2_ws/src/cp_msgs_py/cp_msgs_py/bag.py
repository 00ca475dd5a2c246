"""Bag helpers for the recorder and replay: typestore, message definitions, QoS, CDR.

* :func:`typestore` - the rosbags typestore for Jazzy (cached).
* :func:`msgdef` - the ``ros2msg`` definition text of a type (the MCAP schema data
  rosbag2 writes: the type's .msg followed by its dependencies) and
  :func:`mcap_schema` - (name, encoding, data) for ``mcap.writer.Writer.register_schema``.
* :func:`type_hash` - the RIHS01 type description hash rosbag2 (Jazzy) stores.
* :func:`offered_qos` - a contract topic's QoS as rosbags ``Qos`` for
  ``rosbags.rosbag2.Writer.add_connection(offered_qos_profiles=...)``, so a bag
  replayed by ``ros2 bag play`` offers the same QoS as the live publisher.
* :func:`deserialize` / :func:`serialize` - CDR <-> rosbags message objects; the
  parsers in imu/position/modes/report accept those objects (or the raw bytes) as
  they accept rclpy messages.

No rclpy needed: replay can run on rosbags alone.
"""
from __future__ import annotations

from functools import lru_cache

from cp_msgs_py import topics

MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'


@lru_cache(maxsize=1)
def typestore():
    """rosbags typestore for ROS 2 Jazzy."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def msgdef(type_name: str) -> str:
    """Concatenated ``ros2msg`` definition text of a type (MCAP schema data)."""
    text, _ = typestore().generate_msgdef(type_name, ros_version=2)
    return text


def mcap_schema(type_name: str) -> tuple[str, str, bytes]:
    """(schema name, encoding, data) for an MCAP writer's ``register_schema``."""
    return type_name, SCHEMA_ENCODING, msgdef(type_name).encode('utf-8')


def type_hash(type_name: str) -> str:
    """RIHS01 hash of a type, e.g. ``RIHS01_7d9a...`` for sensor_msgs/msg/Imu."""
    return typestore().hash_rihs01(type_name)


def offered_qos(topic) -> list:
    """rosbags Qos list for a contract topic (TopicSpec or name)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    from cp_msgs_py import qos as qos_mod
    p = qos_mod.spec_for(topic)
    zero = QosTime(0, 0)
    return [Qos(history=QosHistory[p['history'].upper()], depth=p['depth'],
                reliability=QosReliability[p['reliability'].upper()],
                durability=QosDurability[p['durability'].upper()],
                deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
                liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False)]


def deserialize(raw, type_name: str):
    """rosbags message object from CDR bytes."""
    return typestore().deserialize_cdr(bytes(raw), type_name)


def serialize(msg, type_name: str | None = None) -> bytes:
    """CDR bytes of a rosbags message object."""
    return bytes(typestore().serialize_cdr(msg, type_name or msg.__msgtype__))


def contract_types() -> dict:
    """{topic: type_name} of every contract topic."""
    return dict(topics.TOPIC_TYPES)
