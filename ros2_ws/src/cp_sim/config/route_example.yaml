# An example route for bridge_pass (docs/route.md has every key):
#   ros2 run cp_sim bridge_pass --ros-args -p route_file:=$(ros2 pkg prefix cp_sim)/share/cp_sim/config/route_example.yaml \
#       -p n_passes:=6 -p fix_rate_hz:=10.0 -p registry_out:=bridges.yaml
# Three slab bridges with span / depth = 20 (Table 1's 15 m x 0.75 m slab, 10 m wide, scaled):
# FE f1 = 8.49, 5.66 and 3.40 Hz intact; the 25 m one has a 20 % crack at 0.4 L from pass 3
# (0-based pass index: passes 0-2 intact). Like a bus round: 650 m, ~1.5 min at 7-9 m/s.
anchor: {lat: 53.3083, lon: -6.2236, heading_deg: 90.0}   # the route's start, WGS84
lead_in_m: 20.0                  # road before the first bridge
road: {roughness_class: A, seed: 0}
bridges:
  - id: canal_10m
    span_m: 10.0
    section: {depth_m: 0.5}      # A = 10 m x 0.5 m, I = 10 x 0.5^3 / 12
    damping_ratio: 0.02
    speed_mps: 8.0
    road_after_m: 250.0
  - id: river_15m
    span_m: 15.0
    section: {depth_m: 0.75}     # the paper's Table 1 bridge
    speed_range_mps: [6.0, 9.0]  # drawn per pass (realism_seed)
    road_after_m: 300.0
    heading_deg: 60.0            # the road turns before it (a heading holds until changed)
  - id: rail_25m
    span_m: 25.0
    section: {depth_m: 1.25}
    damping_ratio: 0.015
    heading_deg: 90.0            # and turns back
    crack: {location: 0.4, depth: 0.2, from_pass: 3}
    speed_mps: 7.0
    road_after_m: 30.0
