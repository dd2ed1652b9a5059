# Written by datasets/generate.py: the extra training climbs and the truth's
# convention at an ISA deviation (openap has none).
training_climbs:
  310kcas_m079:
    file: climb-310kcas_m079.parquet
    schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 310.0,
      mach: 0.79}
    isa_deviation_k: 0.0
    weights_kg: [42500.0, 57500.0]
    max_time_change_halving_min: 3.39e-09
  isa_plus20:
    file: climb-isa_plus20.parquet
    schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0,
      mach: 0.74}
    isa_deviation_k: 20.0
    weights_kg: [40000.0, 50000.0, 60000.0]
    max_time_change_halving_min: 3.23e-08
temperature_truth: {corner_k: 7.0, lapse_per_k: 0.0075, max_reduction: 0.4, form: 'T_max(dT)
    = T_max,ISA(M, Hp) (1 - clip(lapse (dT - corner), 0, 0.4)); idle (descent) thrust
    unchanged; fuel flow openap''s FuelFlow.at_thrust of that thrust'}
