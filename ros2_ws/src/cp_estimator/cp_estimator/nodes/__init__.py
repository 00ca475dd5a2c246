"""The live ROS 2 nodes: ``estimator`` (crossing reports and bridge states), ``recorder``
(the contract topics into an MCAP bag; ``geofence``: its IMU only inside the bridge zones), ``resident_heap`` (keeps the node's memory warm)."""
