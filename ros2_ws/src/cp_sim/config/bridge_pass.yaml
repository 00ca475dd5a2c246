# bridge_pass parameters, with the values of the seed paper.
#   ros2 run cp_sim bridge_pass --ros-args --params-file \
#       $(ros2 pkg prefix cp_sim)/share/cp_sim/config/bridge_pass.yaml
# (or this file's path in the source tree); override any entry with -p NAME:=VALUE.
# `ros2 run cp_sim bridge_pass --help` lists the same table.
# Generated from cp_sim/bridge_pass/config.py (the one table):
#   python -m cp_sim.bridge_pass.config > config/bridge_pass.yaml
bridge_pass:
  ros__parameters:
    # identity and passes
    bridge_id: "sim_bridge"  # bridge id: /vehicle/position frame_id; any
    speed_mps: 2.0  # vehicle speed, m/s; in [0.01, 100]
    speeds_mps: []  # one pass per speed, m/s (empty: n_passes at speed_mps); in [0.01, 100]
    n_passes: 1  # number of passes at speed_mps (if speeds_mps is empty); in [1, 10000]
    # [lo, hi]: n_passes at speeds drawn uniformly from it (realism_seed), m/s; empty = off; in [0.01, 100]
    speed_range_mps: []
    pass_gap_s: 1.0  # sim time between passes, s (wall: gap / real_time_factor); in [0, 3600]
    approach_m: 10.0  # run-in on the road before the bridge, m; in [0, 1000]
    runout_m: 5.0  # run-out after the bridge, m; in [0, 1000]
    # route (docs/route.md): bridges in order, each with its own span, section, crack and
    # speed, the road between them; bridge_n_elements, bridge_damping_ratio, approach_m
    # (lead-in), runout_m (after the last), geo_anchor, bridge_heading_deg are its defaults
    route_file: ""  # a route's YAML file ('' = the one bridge below); any
    # write the route's bridge registry (YAML) to this path at start ('' = no); any
    registry_out: ""
    # bridge: the paper's Table 1 (FE f1 = 5.659 Hz)
    bridge_length_m: 15.0  # span, m; in (0, 500]
    bridge_n_elements: 20  # Euler-Bernoulli elements; in [2, 2000]
    bridge_youngs_modulus_pa: 35000000000.0  # Young's modulus, Pa; in (0, inf]
    bridge_area_m2: 7.5  # cross-section area, m^2; in (0, inf]
    bridge_inertia_m4: 0.352  # second moment of area, m^4; in (0, inf]
    bridge_density_kg_per_m3: 2500.0  # density, kg/m^3; in (0, inf]
    bridge_damping_ratio: 0.02  # modal damping, fraction of critical; in [0, 1)
    bridge_section_depth_m: 0.75  # section depth (crack model), m; in (0, inf]
    n_modes: 10  # bridge modes kept in the VBI model and published; in [1, 4000]
    # damage (Sinha et al. 2002 crack model); crack_depth 0 = intact
    crack_location: 0.5  # crack location, fraction of span; in (0, 1)
    crack_depth: 0.0  # crack depth, fraction of section depth (0 = intact); in [0, 1)
    # crack depth per pass, fraction of section depth (empty: crack_depth on every pass; else one value per pass); in [0, 1)
    crack_depths: []
    # vehicle: the paper's Table 2 quarter car (1.887 Hz bounce, 11.35 Hz axle hop)
    # half_car: two such axles under one body (bounce + pitch), wheelbase_m apart; the
    # unprefixed axle values are the front axle, rear_* the rear (0 = as the front)
    # quarter_car; sprung_mass (axle IMU only: axle_mass_kg on the tyre); half_car (two axles, rear IMUs too); one of quarter_car, sprung_mass, half_car
    vehicle_model: "quarter_car"
    # body mass Mv, kg (half_car: per axle, the body is 2 x this unless half_car_body_mass_kg); in (0, inf]
    body_mass_kg: 8900.0
    axle_mass_kg: 1100.0  # axle/wheel mass Mw, kg (half_car: front axle); in (0, inf]
    suspension_stiffness_n_per_m: 2000000.0  # kv, N/m (half_car: front); in (0, inf]
    suspension_damping_n_s_per_m: 40000.0  # cv, N s/m (half_car: front); in [0, inf]
    tyre_stiffness_n_per_m: 3500000.0  # kT, N/m (half_car: front); in (0, inf]
    wheelbase_m: 4.0  # half_car: front to rear axle, m; in (0, 50]
    # half_car: pitch inertia J / (M a b) (1 = each end is a quarter car); in (0, 10]
    pitch_dynamic_index: 1.0
    # half_car: the whole body mass M, kg (0 = 2 x body_mass_kg); in [0, inf]
    half_car_body_mass_kg: 0.0
    # half_car: body pitch inertia J about the CG, kg m^2 (0 = pitch_dynamic_index x M a b); in [0, inf]
    pitch_inertia_kg_m2: 0.0
    # half_car: front axle to CG a, m (0 = midway; must be < wheelbase_m); in [0, 50]
    front_axle_to_cg_m: 0.0
    rear_axle_mass_kg: 0.0  # half_car: rear axle mass, kg (0 = axle_mass_kg); in [0, inf]
    # half_car: rear kv, N/m (0 = suspension_stiffness_n_per_m); in [0, inf]
    rear_suspension_stiffness_n_per_m: 0.0
    # half_car: rear cv, N s/m (-1 = suspension_damping_n_s_per_m); in [-1, inf]
    rear_suspension_damping_n_s_per_m: -1.0
    # half_car: rear kT, N/m (0 = tyre_stiffness_n_per_m); in [0, inf]
    rear_tyre_stiffness_n_per_m: 0.0
    # road: ISO 8608 class A with Gd(n0) = 32e-6 m^3 as the paper states
    # (cp_sim.model.road: a class letter means the upper bound of its ISO range)
    # ISO 8608 class (A = 32e-6 m^3, as the paper); one of A, B, C, D, E, F, G, H, smooth
    roughness_class: "A"
    gd_n0_m3: 0.0  # Gd(n0) at n0 = 0.1 cycles/m, m^3; 0 = from roughness_class; in [0, 1]
    road_seed: 0  # road profile seed (same pavement on every pass); in [0, 2147483647]
    # std of the lateral track per pass, m (the road is realised at that offset; 0 = the same track every pass); in [0, 2]
    wheel_path_wander_m: 0.0
    # wheel: the paper's 800 mm rigid disk
    # tyre-road contact: point, patch or disk (rigid disk); one of point, patch, disk
    wheel_model: "disk"
    wheel_diameter_m: 0.8  # rigid-disk diameter, m; in [0.05, 5]
    patch_length_m: 0.2  # contact-patch length (wheel_model patch), m; in (0, 2]
    # measurement noise: the paper's 2 % (std = ratio x rms of each signal)
    noise_ratio: 0.02  # noise std as a fraction of each signal rms; in [0, 1]
    noise_seed: 0  # noise seed of pass 0 (pass k uses noise_seed + k); in [0, 2147483647]
    # sensors as a real vehicle has them (all off by default: the ideal 2 kHz IMUs)
    # per-IMU lists: 1 value for all, 2 for (body, axle) at front and rear alike, or 4 for
    # (body, axle, rear_body, rear_axle)
    # IMU sample rate, Hz (other than 2000: anti-aliased resampling of the simulated 2 kHz signal); per IMU: 1, 2 or 4 values; in [10, 4000]
    imu_rate_hz: [2000.0]
    # offset of the IMU clock (added to its stamps), s; per IMU: 1, 2 or 4 values; in [-10, 10]
    imu_clock_offset_s: [0.0]
    # std of the stamp jitter, s (stamps only: the sample is taken at the true time; stamps may then be out of order); per IMU: 1, 2 or 4 values; in [0, 0.01]
    imu_jitter_s: [0.0]
    # probability that a message is never published; per IMU: 1, 2 or 4 values; in [0, 0.9]
    imu_drop_probability: [0.0]
    # pitch of the sensor mount, deg (non-zero: the whole specific-force vector in sensor axes, x = -sin, z = cos of it); per IMU: 1, 2 or 4 values; in [-45, 45]
    imu_mount_pitch_deg: [0.0]
    position_error_m: 0.0  # std of a per-pass bias added to vehicle/position, m; in [0, 50]
    # publish vehicle/position (false: GNSS fixes only, as a real vehicle); true or false
    publish_position: true
    fix_rate_hz: 0.0  # GNSS fixes on vehicle/fix, Hz (0 = off, else 1-20); in [0, 20]
    fix_noise_m: 2.0  # std of the horizontal GNSS error per fix and axis, m; in [0, 100]
    # [lat, lon] of the bridge entry joint, deg (WGS84); in [-180, 180]
    geo_anchor: [53.3083, -6.2236]
    bridge_heading_deg: 90.0  # direction entry -> exit, deg clockwise from north; in [0, 360)
    # seed of the sensor imperfections, wander, position bias, fix noise and random speeds; in [0, 2147483647]
    realism_seed: 0
    # transport
    real_time_factor: 1.0  # 1 = real time, > 1 faster, 0 = as fast as lossless; in [0, 1000]
    lossless_rate_factor: 4.0  # x real time used when real_time_factor = 0; in [0.01, 1000]
    batch_period_s: 0.005  # publish the due samples every this many s; in [0.001, 0.1]
    wait_for_subscribers_s: 10.0  # how long to wait for subscribers, s; in [0, 86400]
    # subscribers needed on each vehicle topic published (IMUs, position, fix); in [1, 1000]
    min_subscribers: 1
    publish_without_subscribers: false  # publish anyway when the wait times out; true or false
    settle_s: 0.5  # pause after subscribers matched (reader-side discovery), s; in [0, 60]
    ack_timeout_s: 10.0  # max wait for subscribers to acknowledge a pass, s; in [0, 3600]
    # stamps = origin + sim time: zero, wall (start of run), or weather (each pass at its moment of weather_year, unix time: needs weather_enable); one of zero, wall, weather
    stamp_origin: "zero"
    # weather (docs/weather.md, cp_sim.model.weather): each pass at the air temperature of its
    # moment in a simulated year, the bridge E by the bilinear law (knee at 0 C), the reading on
    # vehicle/temperature
    # vary the bridge with the air temperature of each pass and publish vehicle/temperature (sensor_msgs/Temperature); true or false
    weather_enable: false
    weather_seed: 0  # seed of the simulated year (its day-to-day anomalies); in [0, 2147483647]
    start_day_of_year: 0.0  # day of the first pass, days since 1 January 00:00; in [0, 366]
    # passes per simulated day, 07:30 to 17:30 (pass k: day start_day_of_year + k // crossings_per_day); in [1, 1000]
    crossings_per_day: 2
    temperature_rate_hz: 1.0  # vehicle/temperature readings during a pass, Hz; in [0.01, 100]
    # calendar year of stamp_origin weather (day 0 = 1 January 00:00 UTC of it); in [1970, 2200]
    weather_year: 2026
