# Written by datasets/generate.py: the extra training climbs and the truth's
# convention at an ISA deviation (openap has none).
training_climbs:
  270kcas_m072:
    file: climb-270kcas_m072.parquet
    schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 270.0,
      mach: 0.72}
    isa_deviation_k: 0.0
    weights_kg: [55000.0, 67500.0]
    max_time_change_halving_min: 7.72e-10
  isa_plus20:
    file: climb-isa_plus20.parquet
    schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 300.0,
      mach: 0.78}
    isa_deviation_k: 20.0
    weights_kg: [52500.0, 60000.0, 70000.0]
    max_time_change_halving_min: 1.26e-08
temperature_truth: {corner_k: 7.0, lapse_per_k: 0.0075, max_reduction: 0.4, form: 'T_max(dT)
    = T_max,ISA(M, Hp) (1 - clip(lapse (dT - corner), 0, 0.4)); idle (descent) thrust
    unchanged; fuel flow openap''s FuelFlow.at_thrust of that thrust'}
