"""One crossing, from streams to an estimate (no ROS): ``ingest`` (one IMU stream onto the
analysis grid), ``gnss`` (fixes to along-bridge distance), ``segmentation`` (streams cut into
crossings), ``recording`` (a recording at hand all at once through that cut: the fleet
trials), ``vehicles`` (one segmenter per vehicle), ``cp_response`` (paper Eqs 2-6),
``rigid_body_cp`` (each axle's CP under a rigid two-axle body: unequal axles, any pitch inertia),
``pipeline`` (one crossing's CP spectrum and f1), ``two_axle`` (the road cancelled between two
axles on one track), ``calibration`` (the per-axle CP coefficients α = Mw/kT,
β = Mb/kT self-calibrated from road driving, rear CP = front CP delayed), ``drive_calibration``
(that calibration per vehicle and drive, fed with each segment's approach: nominal or calibrated),
``zones`` (the bridge zones of a long drive: the recorder's geofence and replay's zone read),
``analysis`` (segment in, report out: the cut the node, replay and trials share)."""
