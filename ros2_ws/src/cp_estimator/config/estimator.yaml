# Parameters of `ros2 run cp_estimator estimator` and of `ros2 run cp_estimator replay`
# (--params-file); every value here is the default. Names mirror the configuration
# dataclasses (cp_estimator/estimator_config.py): vehicle = QuarterCar (paper Table 2),
# derivative = DerivativeConfig, spectrum = SpectrumConfig, pipeline = PipelineConfig,
# segmentation = SegmenterConfig, fusion = FusionConfig, alarm = AlarmConfig (the alarm's
# life cycle), temperature = TemperatureConfig, calibration = DriveCalibrationConfig
# (self-calibration of two-axle vehicles), thermal = ThermalConfig (f1 against the air
# temperature, the normalised alarm). Units are in the names.
#   ros2 run cp_estimator estimator --ros-args --params-file \
#       $(ros2 pkg prefix cp_estimator)/share/cp_estimator/config/estimator.yaml
# Regenerate after changing a default: python -m cp_estimator.estimator_config > config/estimator.yaml
estimator:
  ros__parameters:
    vehicle:
      body_mass_kg: 8900.0
      axle_mass_kg: 1100.0
      suspension_stiffness_n_per_m: 2000000.0
      suspension_damping_n_s_per_m: 40000.0
      tyre_stiffness_n_per_m: 3500000.0
      wheelbase_m: 4.0
    derivative:
      cutoff_hz: 30.0
      method: butter
      filter_order: 4
      pad_cycles: 3.0
      end_fit_s: 0.02
      end_fit_degree: 3
      detrend: linear
      savgol_polyorder: 4
    spectrum:
      window: hann
      zero_pad_factor: 8
      band_low_hz: 1.0
      band_high_hz: 20.0
      plot_max_hz: 20.0
      min_prominence_ratio: 2.0
      min_peak_to_median: 8.0
      min_separation_bins: 2.0
      background_excludes_hz: 0.0
    pipeline:
      formula: eq5
      remove_discontinuities: true
      discontinuity_cutoff_hz: 300.0
      discontinuity_threshold_factor: 10.0
      discontinuity_window_s: 0.2
      min_samples: 256
      max_dt_jitter_ratio: 0.05
    segmentation:
      sample_rate_hz: 0.0
      margin_s: 5.0
      max_crossing_s: 120.0
      max_missing_fraction: 0.01
      max_gap_s: 0.005
      max_gap_periods: 2.5
      gravity_window_s: 1.0
      clock_reset_s: 0.5
      position_timeout_s: 5.0
      backwards_tolerance_m: 0.05
      exit_wait_s: 2.0
      max_imu_lag_s: 5.0
    fusion:
      band_low_hz: 0.0
      band_high_hz: 0.0
      grid_step_hz: 0.0
      store_fs_hz: 200.0
      baseline_crossings: 20
      window_crossings: 20
      min_used: 4
      n_bootstrap: 200
      ci_level: 0.95
      systematic_pct: 0.2
      comb_floor: 0.3
      z_alarm: 2.0
      min_change_pct: 2.0
      alarm_direction: decrease
      min_prominence: 1.5
      min_peak_to_median: 8.0
      seed: 12345
      method: modal_fit
      modal_grid_step_hz: 0.0
      min_explained: 0.05
      max_ci_halfwidth_pct: 2.5
      min_single_valid: 2
      tau_error_term: true
      cp_error_bound: 0.3
      cp_error_terms: false
    alarm:
      recovery_crossings: 3
      recovery_fraction: 0.5
      recovery_z: 1.0
    temperature:
      file: ''
      max_age_s: 600.0
    calibration:
      enabled: true
      new_drive_gap_s: 600.0
      min_road_s: 10.0
      max_relative_sigma: 0.05
      min_sensitivity: 0.003
      min_blocks: 8
      cp_formula: eq5
    thermal:
      enable: true
      min_crossings: 20
      slope_above_pct_per_c: -0.15
      slope_above_sigma_pct_per_c: 0.15
      slope_below_pct_per_c: -1.0
      slope_below_sigma_pct_per_c: 0.5
      coverage_margin_c: 2.0
    clock:
      streams:
      - ''
      offsets_s:
      - 0.0
    gnss:
      registry_file: ''
    bridges:
      ids:
      - sim_bridge
      lengths_m:
      - 15.0
      file: ''
    baseline_crossings: 3
    vehicles.file: ''
    idle_timeout_s: 5.0
    report_jsonl: ''
    state_file: ''
    vehicles:
    - ''
    discover_vehicles: true
    heap_reserve_mb: 64
