"""cp_estimator: from a vehicle's body and axle accelerations to the bridge's f1, its CI and alarm.

Layers, each importing only those above it in this list (science first, ROS last):

- ``signal``    band limits, derivatives, spectra, discontinuities (numpy/scipy, no ROS)
- ``registry``  what the product is told: the bridge registry and each bridge's prior f1
- ``crossing``  streams cut into crossings; the CP response and one crossing's estimate
- ``fusion``    evidence of many crossings of a bridge: road learning, modal fit, CI, alarm
- ``bags``      rosbag2 MCAP reading (damage-tolerant), writing and repair
- ``estimator_config``  the one parameter table shared by the node, replay and fleet
- ``nodes``     the live ROS 2 nodes: ``estimator``, ``recorder``
- ``commands``  the offline command lines: ``replay``, ``fleet``

Imported before numpy by every entry point: one BLAS thread per process (cp_msgs_py.blas_threads).
"""
from cp_msgs_py.blas_threads import one_blas_thread_unless_set

one_blas_thread_unless_set()
