"""Many crossings of one bridge into one f1 with a CI, baseline and alarm (no ROS):
``road_learning`` (the road learned from the crossings), ``multi_crossing`` (road-reference
subtraction), ``modal_fit`` (mode-1 fit driven by the tyre force), ``fleet_fusion`` (the fused
state), ``monitor`` (crossing in, crossing report and bridge state out), ``bridge_settings`` (every
fused setting of a bridge derived from its registry entry: bands, grids, windows), ``alarm`` (the
alarm's life cycle), ``thermal_baseline`` (f1 against the air temperature, learned per bridge:
the alarm's temperature-normalised change)."""
