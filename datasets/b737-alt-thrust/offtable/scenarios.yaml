# Held-out scenarios of b737-alt-thrust, written by datasets/generate.py: each
# reference is an off-table table (never used in a fit); the ISA-deviation
# climbs follow the generator's stated convention (openap 2.6.2 has no
# standard ISA deviation; checks-isa.yaml).
scenarios:
- name: climb-300kcas_m078
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 300.0, mach: 0.78}
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-300kcas_m078.parquet
- name: climb-260kcas_m070
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 260.0, mach: 0.7}
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-260kcas_m070.parquet
- name: climb-35000kg
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0, mach: 0.74}
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-35000kg.parquet
- name: climb-65000kg
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0, mach: 0.74}
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-65000kg.parquet
- name: descent-42000kg
  phase: descent
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 250.0, mach: 0.74}
  levels_ft: {from: 37000.0, to: 10000.0, step: 1000.0}
  reference: descent-42000kg.parquet
- name: descent-58000kg
  phase: descent
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 250.0, mach: 0.74}
  levels_ft: {from: 37000.0, to: 10000.0, step: 1000.0}
  reference: descent-58000kg.parquet
- name: descent-280kcas_m078
  phase: descent
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0, mach: 0.78}
  levels_ft: {from: 37000.0, to: 10000.0, step: 1000.0}
  reference: descent-280kcas_m078.parquet
- name: climb-isa-plus15
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0, mach: 0.74}
  isa_deviation_k: 15.0
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-isa_plus15.parquet
- name: climb-isa-minus15
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0, mach: 0.74}
  isa_deviation_k: -15.0
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-isa_minus15.parquet
