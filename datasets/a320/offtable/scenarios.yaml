# Held-out scenarios of a320, written by datasets/generate.py: each
# reference is an off-table table (never used in a fit); the ISA-deviation
# climbs follow the generator's stated convention (openap 2.6.2 has no
# standard ISA deviation; checks-isa.yaml).
scenarios:
- name: climb-280kcas_m074
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0, mach: 0.74}
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-280kcas_m074.parquet
- name: climb-260kcas_m070
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 260.0, mach: 0.7}
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-260kcas_m070.parquet
- name: climb-47500kg
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 300.0, mach: 0.78}
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-47500kg.parquet
- name: climb-75000kg
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 300.0, mach: 0.78}
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-75000kg.parquet
- name: descent-52000kg
  phase: descent
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0, mach: 0.78}
  levels_ft: {from: 37000.0, to: 10000.0, step: 1000.0}
  reference: descent-52000kg.parquet
- name: descent-66000kg
  phase: descent
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 280.0, mach: 0.78}
  levels_ft: {from: 37000.0, to: 10000.0, step: 1000.0}
  reference: descent-66000kg.parquet
- name: descent-300kcas_m076
  phase: descent
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 300.0, mach: 0.76}
  levels_ft: {from: 37000.0, to: 10000.0, step: 1000.0}
  reference: descent-300kcas_m076.parquet
- name: climb-isa-plus15
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 300.0, mach: 0.78}
  isa_deviation_k: 15.0
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-isa_plus15.parquet
- name: climb-isa-minus15
  phase: climb
  schedule: {low_cas_kt: 250.0, transition_altitude_ft: 10000.0, cas_kt: 300.0, mach: 0.78}
  isa_deviation_k: -15.0
  levels_ft: {from: 10000.0, to: 36000.0, step: 1000.0}
  reference: climb-isa_minus15.parquet
