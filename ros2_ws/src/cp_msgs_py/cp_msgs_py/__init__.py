"""cp_msgs_py: the interface contract of the CP drive-by monitor as code.

Modules: :mod:`topics` (names, types, frames, rates, clock convention), :mod:`qos`,
:mod:`imu`, :mod:`position`, :mod:`navsat`, :mod:`temperature`, :mod:`modes`, :mod:`report`
(builders and parsers for rclpy messages, raw CDR bytes and rosbags messages), :mod:`alarm`
(the operator's command on a bridge alarm), :mod:`stamps`, :mod:`bag`
(rosbags typestore and MCAP schema helpers), :mod:`rx` (the lossless subscriber pattern
for the 2 kHz streams), :mod:`blas_threads` (one BLAS thread per process of the product).
"""
