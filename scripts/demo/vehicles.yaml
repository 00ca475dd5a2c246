# What the operator wrote down for the demo's truck (`vehicles.file`, docs/vehicles.md): the
# empty truck's numbers from its data sheet. Today it is loaded (the simulator drives a body of
# 15.5 t, not 11 t) and its tyres run at a higher pressure (kT +15 %): wrong by a realistic
# amount, which the self-calibration on the road between the bridges corrects.
truck1:
  wheelbase_m: 4.0
  body: {mass_kg: 11000, pitch_inertia_kg_m2: 36000, cg_behind_front_axle_m: 2.4}
  axles:
    - {axle_mass_kg: 700,  suspension_stiffness_n_per_m: 1.2e6, suspension_damping_n_s_per_m: 2.5e4, tyre_stiffness_n_per_m: 1.6e6}
    - {axle_mass_kg: 1400, suspension_stiffness_n_per_m: 3.0e6, suspension_damping_n_s_per_m: 5.0e4, tyre_stiffness_n_per_m: 3.9e6}
