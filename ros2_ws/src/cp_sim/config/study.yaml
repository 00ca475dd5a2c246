# Parametric study of the seed paper (ros2 run cp_sim study --out DIR --config study.yaml).
# Keys are the StudyConfig fields (cp_sim/study/config.py); command-line flags override them.
# These are the defaults: the paper's grid.
study:
  speeds_mps: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]     # m/s, each in [0.1, 40]
  depths: [0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40]  # crack depth / section depth, [0, 0.9]
  locations: [0.5, 0.75]                           # crack location / span, [0.05, 0.95]
  seeds: [0, 1, 2]                                 # road realisations per case
  jobs: 0                                          # worker processes, 0 = all cores
  noise_ratio: 0.02                                # noise std / signal rms (paper: 2 %)
  gd_n0_m3: 3.2e-5                                 # ISO 8608 class A as the paper states it (32e-6 m^3)
  wheel_model: disk                                # point | patch | disk
  wheel_diameter_m: 0.8                            # paper: 800 mm rigid disk
  damping_ratio: 0.02                              # bridge Rayleigh damping (paper: 2 %)
  reference_speed_mps: 0.5                         # survey pass of the road-reference method
  success_tolerance: 0.02                          # success: valid and within 2 % of FE f1
  figures: true
