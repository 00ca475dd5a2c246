# The demo's bus round (docs/route.md has every key): three slab bridges of different spans
# (span / depth = 20: FE f1 8.48, 5.66 and 3.39 Hz intact) on one straight road, short roads
# between them; one speed per pass (6-10 m/s, the demo's speed_range_mps), so a pass is ~20 s
# of driving and each approach (2.5 s) is road the truck's self-calibration learns from. The
# 25 m bridge gets a 20 % crack at 0.4 L from pass 8 (the demo sets from_pass to its --intact).
# Straight: on a bend the GNSS zone's constant-speed fit along the bridge axis reads the speed
# 1-6 % low (docs/bridge_network.md, limits).
anchor: {lat: 53.3083, lon: -6.2236, heading_deg: 90.0}   # the route's start, WGS84
lead_in_m: 30.0
road: {roughness_class: A, seed: 0}
bridges:
  - id: canal_10m
    span_m: 10.0
    section: {depth_m: 0.5}
    road_after_m: 35.0
  - id: river_15m
    span_m: 15.0
    section: {depth_m: 0.75}        # the paper's Table 1 bridge
    road_after_m: 35.0
  - id: rail_25m
    span_m: 25.0
    section: {depth_m: 1.25}
    damping_ratio: 0.015
    crack: {location: 0.4, depth: 0.2, from_pass: 8}
    road_after_m: 25.0
