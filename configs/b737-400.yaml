# Boeing 737-400: the paper's aircraft (Table 1), with the bundled tables that
# OpenAP generated (datasets/README.md). Every aircraft-specific number of the
# pipeline lives in this file; a new aircraft is a new file like it.
case: b737-400
method: improved            # paper | improved (see README "Methods")

aircraft:
  name: Boeing 737-400
  wing_area_m2: 91.04
  sweep_deg: 25.0
  thickness_to_chord: 0.1289
  mtow_kg: 68038
  mzfw_kg: 53070

engines:
  name: CFM56-3B-2
  count: 2
  takeoff_thrust_lbf: 22000          # sea-level static take-off, per engine
  reference_point_thrust_lbf: 5040   # at the reference point, per engine
  reference_point: {mach: 0.8, altitude_ft: 35000}
  scaling: takeoff                   # takeoff | reference_point | interpolated
  rating_breaks_ft: [30000]          # the climb rating's segments change above 30,000 ft
                                     # (both engines' tables step there: datasets/README.md)
  reference_engine:                  # the engine whose table fit-thrust fits
    name: JT9D-7A
    takeoff_thrust_lbf: 46150        # FAA type certificate E20EA, dry

data:                                # relative to this file
  thrust: ../datasets/jt9d-7a/thrust.parquet
  climb: ../datasets/b737-400/climb.parquet
  descent: ../datasets/b737-400/descent.parquet
  truth: ../datasets/b737-400/truth
  training:                          # more idle descents from the manual, used only by
                                     # method improved's joint identification (docs/identification.md);
                                     # schedule defaults to schedules.descent
    - {phase: descent, table: ../datasets/b737-400/descent-45000kg.parquet}
    - {phase: descent, table: ../datasets/b737-400/descent-290kcas_m070.parquet,
       schedule: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 290, mach: 0.70}}
    - {phase: descent, table: ../datasets/b737-400/descent-290kcas_m070-45000kg.parquet,
       schedule: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 290, mach: 0.70}}
    - {phase: climb, table: ../datasets/b737-400/climb-310kcas_m079.parquet,
       schedule: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 310, mach: 0.79}}
    - {phase: climb, table: ../datasets/b737-400/climb-isa_plus20.parquet, isa_deviation_k: 20}

schedules:
  climb: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 280, mach: 0.74}
  descent: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 250, mach: 0.74}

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
                                     # method paper always uses the paper's [-1, 1] (its
                                     # published f9, b11, c11 sit on them), these wider ones
                                     # are improved's `wide_bounds` (bench/ablation.md)
  thrust:
    coefficient_bounds:
      b2: [-2, 2]                    # this JT9D table's optimum: b2 = 1.57 below 30,000 ft
  fuel:                              # fit-fuel: kg/s per engine (apm_cli/models/fuel.py);
    bounds: [-10, 10]                # the fitted ones are within +-3 on the bundled tables

report:
  # Allowed ratio ours / paper per Table 2 row in `apm report --check-table2` (1.0
  # unless set; the check applies to this case's method). T: the bundled JT9D-like
  # table comes from OpenAP's thrust model, whose Mach dependence at low altitude no
  # quadratic in M follows: Eq. (4)'s certified least-squares optimum on it is
  # 668,469 lbf^2 (5.45 x the paper's 122,675 on its own table), and 471,757 lbf^2
  # (3.85 x) with one Eq. (4) per rating band (improved). Out of reach with the
  # paper's thrust form on these data (docs/results.md, "Table 2"); the factor still fails
  # any regression beyond it.
  # dh/dt (descent): the joint identification's physical parts (issue 13: C_D 0.4 % RMS from
  # the truth, thrust 0.2 %) leave 8.0 (ft/min)^2 of descent-rate MSE, 1.6 x the paper's
  # 5.014; no weighting of the descents lowers it (it is the idle thrust's and the
  # reference engine's shapes, not the fit), and a term to chase it would not be physical.
  # Times: 2.5e-5 min^2 (1e-4 x the paper).
  table2_factors: {T: 4.0, dhdt_descent: 2.0}
  # `apm report --check-truth`: issue 13's targets for the APM's parts against the truth
  # (C_D 3 % RMS / 5 % max along climb and descent, climb thrust 5 % RMS, idle fraction
  # within 0.02 = 2.0 points); improved (its joint identification) meets them on the
  # bundled tables, checked in `make test` (bench/identification.md, docs/identification.md).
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
