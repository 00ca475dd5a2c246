"""rosbag2 MCAP bags without rosbag2: ``mcap_scan`` (a damage-tolerant scanner), ``columns``
(IMU rows as numpy columns), ``reader`` (open_bag, used by replay and fleet), ``writer``
(compressed chunks with CRC), ``repair`` (rebuild what a killed recorder left), ``zone_scan``
(the bridge zones of a long bag from one position/fix per chunk: replay reads only those)."""
