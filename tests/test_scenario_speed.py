"""The engine's speed-ups change no number that matters: the vectorised quadrature gives
the loop's nodes bit for bit (so the paper method's numbers), steady_rate and Horner's rule
the old bits, the fuel design's reused buffer the old design, and the Newton mass loop
(predict._mass_loop, its gamma iterated along with the mass) the fixed point of plain
passes to within its tolerance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from apm_cli import physics, predict
from apm_cli import scenarios as sc
from apm_cli.models import fuel as fuelm
from apm_cli.schedule import SpeedSchedule

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_FILE = ROOT / "datasets" / "b737-400" / "offtable" / "scenarios.yaml"

# --- the replaced path, as it was (commit 1148714) ---------------------------------------


def old_horner(poly, cl):
    if callable(poly):
        return poly(cl)
    out = poly[..., 4]
    for i in (3, 2, 1, 0):
        out = out * cl + poly[..., i]
    return out


def old_steady_rate(thrust_n, mass_kg, tas_m_s, factor, q_pa, wing_area_m2, cd_of_cl,
                    iterations=4):
    gamma = np.zeros(np.broadcast(thrust_n, mass_kg, tas_m_s).shape)
    for _ in range(iterations):
        cl = physics.lift_coefficient(mass_kg, gamma, q_pa, wing_area_m2)
        cd = cd_of_cl(cl)
        roc = physics.rate_of_climb_m_s(thrust_n, cd * q_pa * wing_area_m2, tas_m_s, mass_kg,
                                        factor)
        gamma = physics.flight_path_angle_rad(roc, tas_m_s)
    return roc, cl, cd


def old_climb_fuel_design(thrust_n, mach, altitude_m, roc_m_s, engine_count,
                          takeoff_thrust_n):
    h = np.asarray(altitude_m, dtype=float)
    delta = fuelm.isa.pressure_pa(h) / fuelm.isa.P0
    root_theta = np.sqrt(fuelm.isa.temperature_k(h) / fuelm.isa.T0)
    fc = np.asarray(thrust_n, dtype=float) / (engine_count * delta * takeoff_thrust_n)
    m = np.asarray(mach, dtype=float)
    hn = h * fuelm.NORMALISATION["altitude_m"]
    rn = np.asarray(roc_m_s, dtype=float) * fuelm.NORMALISATION["roc_m_s"]
    k = delta * root_theta
    return np.stack(np.broadcast_arrays(k * fc, k * fc * m, k * fc * hn, k * fc**2, k * rn),
                    axis=-1)


def old_quadrature_nodes(h_out_ft, breaks_ft, step_ft):
    """predict.quadrature_nodes as a loop over the pieces (commit 75bf171)."""
    h_out = np.asarray(h_out_ft, dtype=float)
    nodes, weights, segs = [], [], []
    for i in range(h_out.size - 1):
        a, b = h_out[i], h_out[i + 1]
        cuts = [a] + sorted(x for x in set(breaks_ft) if a < x < b) + [b]
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            n = max(1, int(np.ceil((hi - lo) / step_ft - 1e-9)))
            edges = np.linspace(lo, hi, n + 1)
            mid = 0.5 * (edges[:-1] + edges[1:])
            half = 0.5 * (edges[1:] - edges[:-1])
            nodes.append((mid[:, None] + half[:, None] * predict._GAUSS_X).ravel())
            weights.append((half[:, None] * predict._GAUSS_W).ravel())
            segs.append(np.full(n * predict._GAUSS_X.size, i))
    return np.concatenate(nodes), np.concatenate(weights), np.concatenate(segs)


def fixed_point_loop(step, start, wts, mass, from_top, passes, change):
    """The old mass loop: plain fixed-point passes, each with the rate's gamma iterated
    from level flight (eight iterations: converged, where the old four left 2e-10)."""

    def evaluate(m):
        cos_g = np.ones(m.shape)
        for _ in range(8):
            x, cos_g = step(m, cos_g)
        return [None if v is None else np.array(v) for v in x]

    out = evaluate(mass)
    for _ in range(predict.MASS_PASSES):
        new = start[:, None] - predict.fuel_at_nodes(wts, out[1], out[4], from_top=from_top)
        new = np.where(np.isfinite(new), new, mass)
        step_kg = np.max(np.abs(new - mass), axis=-1, initial=0.0)
        mass[:] = new
        out = evaluate(mass)
        if step_kg.max() < predict.MASS_TOLERANCE_KG:
            break
    return out


# --- the comparison ----------------------------------------------------------------------


def test_vectorised_quadrature_gives_the_loops_nodes():
    rng = np.random.default_rng(11)
    for _ in range(50):
        h = np.unique(np.round(rng.uniform(0, 41000, rng.integers(2, 30)), -2))
        if h.size < 2:
            continue
        breaks = list(rng.uniform(h[0] - 500, h[-1] + 500, 4)) + [float(h[h.size // 2])]
        step = float(rng.choice([37.0, 50.0, 500.0, 1000.0]))
        for new, old in zip(predict.quadrature_nodes(h, breaks, step),
                            old_quadrature_nodes(h, breaks, step), strict=True):
            np.testing.assert_array_equal(new, old)


@pytest.mark.parametrize("phase", ["climb", "descent"])
def test_newton_mass_loop_reaches_the_fixed_point_of_the_old_passes(improved, phase,
                                                                     monkeypatch):
    """The bundled off-table scenarios and synthetic ones at ISA -20 / +20 K: times within
    1e-9 min, fuel and masses within 1e-5 kg, distance within 1e-7 NM of the plain
    fixed-point passes. (At +25 K, beyond the warm training table, the heaviest weight
    stops near its ceiling at 35,000 ft; the loop, its gamma moving with the mass,
    converges there too, in 7 passes, where the one before stopped at its limit.)"""
    models = sc.ApmModels.from_build(improved.case, improved.out, phase)
    assert models.fuel is not None and models.fuel_mass
    items = []
    for s in sc.load_scenarios(SCENARIO_FILE):
        if s.phase == phase:
            h_asc = np.sort(np.asarray(s.levels_ft, dtype=float))
            items.append((s, sc._reference(s, h_asc) if s.reference is not None else None))
    weights = tuple(np.linspace(*models.climb_weights_kg, 5))
    levels = (tuple(float(h) for h in range(10000, 36001, 1000)) if phase == "climb" else
              tuple(float(h) for h in range(35000, 9999, -1000)))
    for dt_k in (-20.0, 20.0):
        cas = 290.0 if phase == "climb" else 270.0
        items.append((sc.Scenario(f"synthetic-{phase}-{dt_k:g}K", phase,
                                  SpeedSchedule(250.0, 10000.0, cas, 0.76), dt_k, levels,
                                  weights, None, Path("test")), None))
    new = [sc.predict_scenario(models, s, start) for s, start in items]
    monkeypatch.setattr(predict, "_mass_loop", fixed_point_loop)
    old = [sc.predict_scenario(models, s, start) for s, start in items]
    for (s, _), a, o in zip(items, new, old, strict=True):
        assert a["stops"] == o["stops"]
        for key, tol in (("time_pred_min", 1e-9), ("fuel_pred_kg", 1e-5), ("mass_kg", 1e-5),
                         ("distance_pred_nm", 1e-7)):
            np.testing.assert_allclose(a["columns"][key], o["columns"][key], rtol=0, atol=tol,
                                       err_msg=f"{s.name} {key}")
        assert a["flight"].mass_passes.max() < predict.MASS_PASSES
        assert a["flight"].mass_change_kg.max() < predict.MASS_TOLERANCE_KG


def test_steady_rate_and_horner_give_the_old_bits():
    """Random states, with a (P, K) throttle broadcast against (K,) masses as
    throttle fitting uses them."""
    rng = np.random.default_rng(7)
    k = 300
    mass = rng.uniform(40e3, 70e3, k)
    tas, factor = rng.uniform(120, 250, k), rng.uniform(0.8, 1.2, k)
    q = rng.uniform(5e3, 15e3, k)
    poly = rng.normal(0.0, 0.05, (k, 5))
    poly[:, 0] = np.abs(poly[:, 0]) + 0.02
    for thrust in (rng.uniform(40e3, 160e3, k), rng.uniform(0, 1, (4, k)) * 1e5):
        new = physics.steady_rate_m_s(thrust, mass, tas, factor, q, 91.0,
                                      lambda c: predict._horner(poly, c))
        old = old_steady_rate(thrust, mass, tas, factor, q, 91.0, lambda c: old_horner(poly, c))
        for a, o in zip(new, old, strict=True):
            assert a.shape == o.shape
            np.testing.assert_array_equal(a, o)


def test_climb_terms_give_the_old_design_at_every_call():
    """The reused buffer: the same design as the old stacking at each new rate and
    shape, and the fuel flow unchanged."""
    rng = np.random.default_rng(3)
    k = 200
    thrust, mach = rng.uniform(3e4, 2e5, k), rng.uniform(0.3, 0.8, k)
    h_m = rng.uniform(0, 11e3, k)
    terms = fuelm.ClimbTerms(thrust, mach, h_m, 2, 1e5)
    for shape in ((k,), (3, k), (3, k), (5, k)):
        roc = rng.uniform(-2, 20, shape)
        np.testing.assert_array_equal(terms.design(roc),
                                      old_climb_fuel_design(thrust, mach, h_m, roc, 2, 1e5))
    model = fuelm.FuelModel(rng.normal(0, 1, 5), None, 2, 1e5)
    roc = rng.uniform(-2, 20, (3, k))
    expect = 2 * (old_climb_fuel_design(thrust, mach, h_m, roc, 2, 1e5) @ model.climb_coef)
    np.testing.assert_array_equal(model.climb_kg_s(thrust, mach, h_m, roc), expect)
    np.testing.assert_array_equal(model.climb_kg_s(thrust, mach, h_m, roc, terms), expect)


def test_a_reference_shared_by_scenarios_is_read_once(improved, tmp_path, monkeypatch):
    """Each reference table once per scenario file, however many scenarios name it;
    the models once per phase."""
    climb = tmp_path / "reference.parquet"  # the training table, under another name
    climb.write_bytes((ROOT / "datasets" / "b737-400" / "climb.parquet").read_bytes())
    items = [{"name": f"shared-{i}", "phase": "climb", "isa_deviation_k": dt_k,
              "schedule": {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 280,
                           "mach": 0.74},
              "levels_ft": {"from": 10000, "to": 36000, "step": 1000},
              "reference": str(climb)} for i, dt_k in enumerate((-10.0, 0.0, 10.0))]
    f = tmp_path / "shared.yaml"
    f.write_text(yaml.safe_dump({"scenarios": items}, sort_keys=False))
    reads, loads = [], []
    read_table, from_build = sc.art.read_table, sc.ApmModels.from_build

    def counted_read(path, *args, **kwargs):
        reads.append(Path(path))
        return read_table(path, *args, **kwargs)

    def counted_load(cls, *args, **kwargs):
        loads.append(args)
        return from_build(*args, **kwargs)

    monkeypatch.setattr(sc.art, "read_table", counted_read)
    monkeypatch.setattr(sc.ApmModels, "from_build", classmethod(counted_load))
    summary = sc.run(improved.case, improved.out, f, "climb", write=False)
    assert [e["scenario"] for e in summary["scenarios"]] == [i["name"] for i in items]
    assert all(e["stats"]["n"] > 0 for e in summary["scenarios"])
    assert len(loads) == 1
    assert reads.count(climb.resolve()) == 1
