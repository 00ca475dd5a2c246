"""Receiving the 2 kHz streams without loss: the subscriber pattern the contract recommends.

Measured on the 2-core dev machine (bench/bench_transport.py, one 1 m/s crossing, 2 x
60001 Imu + 6001 position messages):

=====================================================  ===========  ===================
subscriber                                             CPU at 1x    highest lossless x
=====================================================  ===========  ===================
SingleThreadedExecutor, deserialised Imu (textbook)    ~50 % core   1 (35 % lost at 2x)
EventsExecutor + ``raw=True`` + CDR field extractor    ~14 % core   8
=====================================================  ===========  ===================

A KEEP_LAST reader that falls more than its history behind loses samples silently, so a
node that also computes (the estimator) should use :func:`make_executor` and
:func:`subscribe_imu` / :func:`subscribe_position`: the callback then gets plain numbers.
"""
from __future__ import annotations

from cp_msgs_py import imu, position, qos, topics


def make_executor(context=None):
    """rclpy's EventsExecutor (Jazzy, experimental; ~4x less CPU per message), else the
    SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except ImportError:  # pragma: no cover - rclpy without the events executor
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)


def subscribe_imu(node, topic, on_sample, callback_group=None):
    """Subscribe to an IMU topic (TopicSpec or name) with the contract QoS, raw CDR.

    ``on_sample(stamp_ns: int, acc_z_mps2: float)`` - z as sent, i.e. incl. gravity.
    """
    spec = topic if isinstance(topic, topics.TopicSpec) else topics.BY_NAME[topic]
    extract = imu.imu_stamp_z_cdr

    def cb(raw):
        on_sample(*extract(raw))
    return node.create_subscription(topics.message_class(spec.type_name), spec.name, cb,
                                    qos.profile_for(spec), callback_group=callback_group,
                                    raw=True)


def subscribe_position(node, on_sample, callback_group=None):
    """Subscribe to /vehicle/position, raw CDR; ``on_sample(PositionSample)``."""
    parse = position.parse_position_cdr

    def cb(raw):
        on_sample(parse(raw))
    return node.create_subscription(topics.message_class(topics.POSITION_TYPE),
                                    topics.POSITION_TOPIC, cb, qos.profile_for(topics.POSITION),
                                    callback_group=callback_group, raw=True)
