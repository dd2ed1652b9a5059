"""Training climbs at ISA deviations and at other speed schedules (issue 25): the rows of a
warm-day table follow the ISA-deviation physics, and the identification recovers a known
model from them; the entry key is validated."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_training_tables import (CD0, C_WAVE, KNOTS, S_TRUE, SETTINGS, THETA, K,
                                  synthetic_climb, synthetic_descent)

from apm_cli import artefacts as art
from apm_cli import atmosphere as isa
from apm_cli import identify as idf
from apm_cli import isa_deviation as dev
from apm_cli.models import physical as phys
from apm_cli.models.thrust_temperature import thrust_temperature_factor
from apm_cli.schedule import SpeedSchedule
from apm_cli.units import ft_to_m, m_s_to_ft_min, m_s_to_kt

FAST = SpeedSchedule(250.0, 10000.0, 310.0, 0.79)


def warm_climb(case, thrust_model, dt, law, weights_kg, schedule=None) -> dict:
    """The bundled climb's states at ``weights_kg`` flown by the known model at ISA + dt
    with the temperature law ``law`` (corner K, lapse 1/K), straight from the physics of
    apm_cli/isa_deviation.py: the table's rate is the pressure-altitude rate."""
    schedule = schedule or case.climb_schedule
    t = dict(art.read_table(case.data.climb, "climb"))
    keep = np.isin(t["weight_kg"], weights_kg)
    t = {k: v[keep] for k, v in t.items()}
    h_ft = t["altitude_ft"]
    h_m = ft_to_m(h_ft)
    mass = t["weight_kg"] - t["fuel_kg"]
    mach = dev.schedule_mach(schedule, h_m)
    tas = mach * dev.speed_of_sound_m_s(h_m, dt)
    x = dev.energy_share_factor(tas, dev.schedule_dtas_dhp(schedule, h_m, dt, mach), h_m, dt)
    q = isa.dynamic_pressure_pa(mach, h_m)
    a = case.aircraft
    thrust = (phys.thrust_correction(h_ft, mach, S_TRUE, KNOTS)
              * thrust_model.thrust_n(mach, h_m, 1.0) * thrust_temperature_factor(dt, *law))
    rate = np.zeros_like(h_ft)
    for _ in range(100):
        cl = mass * isa.G0 * np.cos(np.arcsin(rate / tas)) / (q * a.wing_area_m2)
        cd = phys.parabolic_polar_cd(cl, mach, CD0, CD0, K, K, C_WAVE, (0.0, 1.0),
                                     np.radians(a.sweep_deg), a.thickness_to_chord)
        rate = (thrust - q * a.wing_area_m2 * cd) * tas / (mass * isa.G0 * x)
    t["roc_ft_min"] = m_s_to_ft_min(rate * dev.temperature_ratio(h_m, dt))
    t["tas_kt"] = m_s_to_kt(tas)
    return t


def test_a_warm_day_climb_on_the_known_law_recovers_the_known_model(case, reference):
    """ISA+20 climbs at three weights with the case's law: the known model fits exactly
    (the rows' TAS, X and rate conversion are the warm day's), and is recovered."""
    law = (case.engines.temperature_corner_k, case.engines.temperature_lapse_per_k)
    weights = np.unique(art.read_table(case.data.climb, "climb")["weight_kg"])[[1, 5, 9]]
    warm = warm_climb(case, reference, 20.0, law, weights)
    extra = [idf.TableSource("climb", warm, case.climb_schedule, "warm", "data.training[0]",
                             20.0),
             idf.TableSource("descent", synthetic_descent(case, reference,
                                                          case.descent_schedule, 56000.0),
                             case.descent_schedule, "heavy", "data.training[1]")]
    settings = idf.Settings(**{**SETTINGS.__dict__, "temperature": law})
    p = idf.case_problem(case, reference, settings, synthetic_climb(case, reference),
                         synthetic_descent(case, reference, case.descent_schedule, 50000.0),
                         extra)
    assert p.data_rms_ft_min(THETA) < 1e-8
    np.testing.assert_allclose(idf.fit(p).theta, THETA, rtol=1e-6)
    # the same table taken as ISA: the thrust and kinematics are wrong, and it shows
    as_isa = [dataclasses.replace(extra[0], isa_deviation_k=0.0), extra[1]]
    wrong = idf.fit(idf.case_problem(case, reference, settings, synthetic_climb(
        case, reference), synthetic_descent(case, reference, case.descent_schedule, 50000.0),
        as_isa))
    assert idf.table_records(wrong)[2]["rms_ft_min"] > 20.0
    assert idf.table_records(wrong)[2]["isa_deviation_k"] == 0.0
