# Parameters of `ros2 run cp_estimator recorder` (cp_estimator/nodes/recorder.py).
#   ros2 run cp_estimator recorder --ros-args --params-file \
#     $(ros2 pkg prefix cp_estimator)/share/cp_estimator/config/recorder.yaml
recorder:
  ros__parameters:
    # directory the bag directory is created in (relative to the working directory)
    output_dir: bags
    # bag directory name; '' = cp_<UTC timestamp>, e.g. cp_20261213T094740Z.
    # An existing bag is never overwritten: the recorder exits with an error instead.
    bag_name: ''
    # topics to record; leave unset for every contract topic (cp_msgs_py.topics.CONTRACT).
    # Topics outside the contract are subscribed once discovered, with their publishers' QoS.
    # topics: ['/vehicle/body/imu', '/vehicle/axle/imu', '/vehicle/position']
    # s between MCAP chunk closes + file flushes: a SIGKILL loses about this much
    flush_period_s: 0.5
    # MCAP chunk compression: zstd (default), lz4 or none. Storage-level, as rosbag2's MCAP
    # plugin does it: rosbags, the mcap library, Foxglove and replay read the chunks as they
    # are; metadata.yaml compression_format/compression_mode stay ''.
    compression: zstd
    # fsync after each flush (survives power loss too; costs disk latency)
    fsync: false
    # s between graph polls for non-contract topics and publishers' offered QoS
    discovery_period_s: 0.5
    # messages taken per subscription per executor wake-up
    max_batch: 1000
    # s to sleep between executor rounds, so each round takes a batch of messages
    # (measured: 0.21 core at 0, 0.07 core at 0.005 for 4.2k msg/s)
    batch_wait_s: 0.005
    # Geofenced recording (docs/user_guide.md, hours of driving): with geofence true the IMU
    # topics are recorded only inside the bridge zones of bridges.file (a registry with
    # entry/exit [lat, lon]; refused without one), judged from each vehicle's vehicle/fix or
    # vehicle/position; the low-rate topics always. zone_margin_m before the entry and after
    # the exit; the last geofence_buffer_s of IMU before a zone starts is flushed into it.
    geofence: false
    bridges.file: ''
    zone_margin_m: 50.0
    geofence_buffer_s: 5.0
