"""``ros2 run cp_sim bridge_pass``: ``config`` (its one parameter table), ``sim`` (the model
run for a pass, ROS-free), ``route`` (a route file's loader, geometry and bridge registry),
``route_sim`` (a route's passes, ROS-free), ``node`` (the publishing node), ``listener`` (a
bench subscriber), ``trial_bags`` (a fleet trial's passes written as a bag, for replay and
fleet)."""
