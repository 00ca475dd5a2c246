"""cp_sim: a vehicle-bridge interaction simulator standing in for an instrumented vehicle.

- ``model``        the physics, pure numpy/numba: FE beam, damage, road, wheel, vehicles, VBI
- ``bridge_pass``  the ROS 2 node that drives the model and publishes the contract topics
- ``study``        the paper's parametric study and the product's fleet trials (no ROS)
- ``modes_cli``    ``ros2 run cp_sim modes``: the FE bridge's natural frequencies as JSON

Imported before numpy by every entry point: one BLAS thread per process (cp_msgs_py.blas_threads).
"""
from cp_msgs_py.blas_threads import one_blas_thread_unless_set

one_blas_thread_unless_set()
