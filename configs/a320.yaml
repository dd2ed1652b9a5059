# Airbus A320-214 (2 x CFM56-5B4), with the bundled tables that OpenAP 2.6.2 generated
# (datasets/README.md, "A320"). A second case next to configs/b737-400.yaml: nothing
# about the aircraft lives in code.
case: a320
method: improved            # paper | improved (see README "Methods")

aircraft:
  name: Airbus A320-214
  # OpenAP's A320 (openap.prop.aircraft("A320")): wing area 124 m2, sweep 25 deg, no
  # t/c (its drag model then assumes 0.12), MTOW 78,000 kg. The tables were generated
  # with exactly these, so C_L and C_D here match datasets/a320/truth/. Airbus's
  # published reference area is 122.6 m2; using it would rescale C_L and C_D by 1.011
  # (predictions unchanged) and break the comparison with the truth polar.
  wing_area_m2: 124.0
  sweep_deg: 25.0
  thickness_to_chord: 0.12
  mtow_kg: 78000            # OpenAP / Airbus, the 78 t weight variant
  mzfw_kg: 62500            # Airbus A320 aircraft characteristics (OpenAP lists none)

engines:
  name: CFM56-5B4
  count: 2
  # OpenAP's engine table: max_thrust 117,900 N = 26,505 lbf (the EASA type-certificate
  # take-off rating of the CFM56-5B4, 117.9 kN / 26,500 lbf).
  takeoff_thrust_lbf: 26500          # sea-level static take-off, per engine
  # Derived from OpenAP (the truth behind the tables): Thrust("A320").climb at M0.8 /
  # 35,000 ft is 5,172 lbf per engine (segment 3, independent of the rate of climb).
  # OpenAP's engine table (Svoboda's database) gives 22,241 N = 5,000 lbf cruise
  # thrust at M0.8 / 35,000 ft, which OpenAP anchors at 36,089 ft.
  reference_point_thrust_lbf: 5170   # at the reference point, per engine
  reference_point: {mach: 0.8, altitude_ft: 35000}
  scaling: takeoff                   # takeoff | reference_point | interpolated
  rating_breaks_ft: [30000]          # OpenAP's climb rating changes above 30,000 ft
  reference_engine:                  # the engine whose table fit-thrust fits
    name: JT9D-7A
    takeoff_thrust_lbf: 46150        # FAA type certificate E20EA, dry

data:                                # relative to this file
  thrust: ../datasets/jt9d-7a/thrust.parquet
  climb: ../datasets/a320/climb.parquet
  descent: ../datasets/a320/descent.parquet
  truth: ../datasets/a320/truth
  training:                          # more idle descents, for improved's joint identification
    - {phase: descent, table: ../datasets/a320/descent-56000kg.parquet}
    - {phase: descent, table: ../datasets/a320/descent-260kcas_m074.parquet,
       schedule: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 260, mach: 0.74}}
    - {phase: descent, table: ../datasets/a320/descent-260kcas_m074-56000kg.parquet,
       schedule: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 260, mach: 0.74}}
    - {phase: climb, table: ../datasets/a320/climb-270kcas_m072.parquet,
       schedule: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 270, mach: 0.72}}
    - {phase: climb, table: ../datasets/a320/climb-isa_plus20.parquet, isa_deviation_k: 20}

schedules:                           # as generated (datasets/a320/truth/aircraft.yaml)
  climb: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 300, mach: 0.78}
  descent: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 280, mach: 0.78}

ga:
  profile: ga/fast.yaml              # relative to this file
  seed: 2026

drag:
  model: physical                    # physical (the joint identification's; the paper
                                     # method: ccdrdp) | ccdrdp (Eq. 13) | scdp (Eq. 5) | ccdp (Eq. 8)

descent:
  throttle: fitted                   # fitted (GA, beta_t linear in h) | fixed
  throttle_fixed: 0.1                # beta_t when throttle: fixed

predict:
  step_ft: 50.0

models:                              # coefficient bounds in normalised units [-1, 1] unless set;
                                     # method paper always uses [-1, 1]: these are improved's
                                     # `wide_bounds` (see configs/b737-400.yaml)
  thrust:                            # the same JT9D table as configs/b737-400.yaml
    coefficient_bounds:
      b2: [-2, 2]                    # this JT9D table's optimum: b2 = 1.57 below 30,000 ft
  fuel:                              # fit-fuel: kg/s per engine (apm_cli/models/fuel.py);
    bounds: [-10, 10]                # the fitted ones are within +-3 on the bundled tables

report:
  # T: the same JT9D-like table as configs/b737-400.yaml, so the same bound: 471,757
  # lbf^2 with one Eq. (4) per rating band (3.85 x the paper's 122,675; 668,469 with
  # one Eq. 4). Out of reach with the paper's thrust form on these data.
  # Not allowed for: dh/dt (descent) is 13.3 (ft/min)^2, 2.65 x the paper's, with the
  # joint identification's physical parts (README, docs/identification.md).
  table2_factors: {T: 4.0}
  # `apm report --check-truth`: issue 13's targets for the APM's parts against the truth
  # (C_D 3 % RMS / 5 % max along climb and descent, climb thrust 5 % RMS, idle fraction
  # within 0.02 = 2.0 points); improved (its joint identification) meets them on the
  # bundled tables (bench/identification.md; the B737-400 case is checked in `make test`).
  truth_limits:
    cd_climb: {rms_pct: 3.0, max_pct: 5.0}
    cd_descent: {rms_pct: 3.0, max_pct: 5.0}
    thrust_climb: {rms_pct: 5.0}
    idle_fraction: {max_pct: 2.0}


identification:                      # the joint identification's form (docs/identification.md)
  polar_mach_degree: 0               # C_D0, k constant: compressibility is the wave term
  idle_altitude_term: true           # idle / max climb linear in altitude (they lapse apart)
  idle_prior:                        # idle thrust / maximum climb thrust at the same (M, h)
    fraction: 0.07
    sigma: 0.01
    source: >-
      ICAO Annex 16 Vol. II LTO cycle, idle = 7 % of rated thrust, taken as a fraction of
      maximum climb thrust; the bundled tables' generator (OpenAP) uses the same 7 % of its
      take-off thrust, so on these data the prior is not independent of the truth
