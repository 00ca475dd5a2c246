"""Studies without ROS transport: ``run`` (``ros2 run cp_sim study``, the paper's speeds x
damage), ``config``, ``scenarios``, ``figures``; ``fleet_trials`` and ``fleet_figures`` (the
product's code path over many simulated crossings); ``self_calibration`` (crossing.calibration
on the simulator's truth: recovered vs true coefficients, CP vs truth and vs nominal)."""
