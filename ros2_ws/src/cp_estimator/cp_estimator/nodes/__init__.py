"""The live ROS 2 nodes: ``estimator`` (crossing reports and bridge states), ``recorder``
(the contract topics into an MCAP bag), ``resident_heap`` (keeps the node's memory warm)."""
