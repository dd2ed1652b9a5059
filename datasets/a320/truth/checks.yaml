# Written by datasets/generate.py: convergence and model-step measurements.
convergence:
  climb_step_ft: [100.0, 50.0]
  accel_step_tas_m_s: [0.5, 0.25]
  climb_max_abs_diff: {time_min: 3.77e-09, roc_ft_min: 8.1e-09, fuel_kg: 1.97e-07,
    distance_nm: 2.88e-08}
  descent_max_abs_diff: {time_min: 7.28e-11, rod_ft_min: 9.32e-12, weight_kg: 7.42e-10}
  dvdh_analytic_vs_central_difference_max_rel: 2.56e-10
  drag_polar_direct_vs_openap_max_abs: 1.25e-16
crossover_ft: {climb_300kcas_m078: 29314.1, descent_m078_280kcas: 32464.36}
roc_step_at_crossover:
  roc_cas_branch_ft_min: [529.0, 1235.9]
  roc_mach_minus_cas_ft_min: [221.2, 524.4]
  roc_mach_over_cas_percent: [41.813, 42.429]
  climb_factor_cas: 1.29031
  climb_factor_mach: 0.91897
thrust_step_at_30000ft:
  thrust_seg3_over_seg2_percent: [4.273, 5.084]
  roc_seg3_minus_seg2_ft_min: [188.8, 230.3]
  roc_seg3_over_seg2_percent: [13.045, 25.351]
level_acceleration_10000ft:
  time_min: [0.5516, 0.9462]
  fuel_kg: [48.93, 83.92]
  distance_nm: [2.929, 5.024]
descent_level_deceleration_10000ft:
  time_min: [0.6751, 0.6751]
  fuel_kg: [9.86, 9.86]
  distance_nm: [3.436, 3.436]
