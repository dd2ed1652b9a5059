"""The committed reference datasets: regeneration, shapes, physics and the paper YAMLs."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from apm_cli import atmosphere as isa

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
B734 = DATASETS / "b737-400"
PARQUETS = [
    "jt9d-7a/thrust.parquet",
    "b737-400/climb.parquet",
    "b737-400/descent.parquet",
    "b737-400/truth/drag_polar.parquet",
    "b737-400/truth/thrust.parquet",
    "b737-400/truth/climb_weight.parquet",
    "b737-400/truth/descent_truth.parquet",
    *(f"b737-400/{d}-{tag}.parquet" for tag in ("45000kg", "290kcas_m070",
                                               "290kcas_m070-45000kg")
      for d in ("descent", "truth/descent_truth")),
    *(f"b737-alt-thrust/{rel}.parquet" for rel in (
        "climb", "descent", "truth/thrust", "truth/climb_weight", "truth/descent_truth",
        "truth/drag_polar")),
    # the manual-like training climbs (issue 25): another schedule, and ISA+20
    *(f"{c}/{d}-{tag}.parquet" for c in ("b737-400", "b737-alt-thrust")
      for tag in ("310kcas_m079", "isa_plus20") for d in ("climb", "truth/climb_weight")),
]
GENERATED_YAML = ["b737-400/truth/aircraft.yaml", "b737-400/truth/checks.yaml",
                  "b737-alt-thrust/truth/aircraft.yaml", "b737-alt-thrust/truth/checks.yaml",
                  "b737-400/truth/training_climbs.yaml",
                  "b737-alt-thrust/truth/training_climbs.yaml"]
WEIGHTS_KG = np.arange(37500.0, 62500.0 + 1.0, 2500.0)
CLIMB_LEVELS_FT = np.arange(10000.0, 36000.0 + 1.0, 1000.0)
DESCENT_LEVELS_FT = np.arange(10000.0, 37000.0 + 1.0, 1000.0)
G0 = 9.80665


def read(rel: str) -> dict[str, np.ndarray]:
    table = pq.read_table(DATASETS / rel)
    return {name: table.column(name).to_numpy() for name in table.column_names}


def columns(rel: str) -> list[str]:
    return pq.read_schema(DATASETS / rel).names


def load_yaml(rel: str):
    with open(DATASETS / rel) as fh:
        return yaml.safe_load(fh)


# ------------------------------------------------------------------ regeneration
def _generator():
    spec = importlib.util.spec_from_file_location("datasets_generate", DATASETS / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    return gen


# The altitude-only case's thrust law (C1..C3) is a LAPACK least-squares fit to OpenAP,
# whose last bits depend on the CPU's BLAS kernels: its tables, made on an Intel Xeon,
# come back here (AMD EPYC, 2026-12-20) within 2.1e-15 relative. Everything else is
# compared bit for bit; any real change of the generator moves far more than this.
CPU_RTOL = {"b737-alt-thrust": 1e-12}


def _same_parquet(new: Path, old: Path, rtol: float = 0.0) -> None:
    a, b = pq.read_table(new), pq.read_table(old)
    assert a.schema.equals(b.schema), str(old)
    for name in b.column_names:
        x, y = a.column(name).to_numpy(), b.column(name).to_numpy()
        if rtol and np.issubdtype(np.asarray(y).dtype, np.floating):
            np.testing.assert_allclose(x, y, rtol=rtol, atol=0.0, err_msg=f"{old}:{name}")
        else:
            np.testing.assert_array_equal(x, y, err_msg=f"{old}:{name}")


def _rtol(rel) -> float:
    return CPU_RTOL.get(Path(rel).parts[0], 0.0)


def _same_values(a, b, rtol: float, where: str) -> None:
    """Equal structure; numbers within ``rtol``, or both below 1e-9 (a check's own
    round-off, e.g. a 1e-12 ft/min residual, is noise on any CPU)."""
    if isinstance(b, dict):
        assert isinstance(a, dict) and a.keys() == b.keys(), where
        for k in b:
            _same_values(a[k], b[k], rtol, f"{where}.{k}")
    elif isinstance(b, list):
        assert isinstance(a, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same_values(x, y, rtol, f"{where}[{i}]")
    elif isinstance(b, float) and not isinstance(b, bool):
        assert isinstance(a, (int, float)), where
        big = max(abs(a), abs(b))
        assert abs(a - b) <= rtol * big or big < 1e-9, f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _same_yaml(new: Path, old: Path, rtol: float = 0.0) -> None:
    if not rtol:
        assert new.read_text() == old.read_text(), str(old)
        return
    _same_values(yaml.safe_load(new.read_text()), yaml.safe_load(old.read_text()), rtol,
                 str(old))


@pytest.mark.datasets
def test_generator_reproduces_committed_files(tmp_path):
    pytest.importorskip("openap")
    _generator().main(tmp_path, verbose=False, cases=["b737-400", "b737-alt-thrust"],
                      offtable=False)
    for rel in PARQUETS:
        _same_parquet(tmp_path / rel, DATASETS / rel, _rtol(rel))
    for rel in GENERATED_YAML:
        _same_yaml(tmp_path / rel, DATASETS / rel, _rtol(rel))


@pytest.mark.datasets
def test_generator_reproduces_one_offtable_table_and_the_scenario_file(tmp_path):
    """One held-out table (B737-400 at 35,000 kg: one weight, the cheapest) and the
    scenario file, bit for bit; every table comes from the same code path."""
    pytest.importorskip("openap")
    gen = _generator()
    sp = gen.CASES["b737-400"]
    phase, name, spec = next(j for j in gen._offtable_jobs(sp) if j[1] == "climb-35000kg")
    gen._offtable(gen.OpenAP(sp), spec, tmp_path, name, lambda *a: None)
    folder = DATASETS / "b737-400" / "offtable"
    _same_parquet(tmp_path / f"{name}.parquet", folder / f"{name}.parquet")
    for case in gen.OFFTABLE:
        written = gen.write_offtable_scenarios(gen.CASES[case], tmp_path)
        assert written.read_text() == (DATASETS / case / "offtable" / "scenarios.yaml"
                                       ).read_text(), case


@pytest.mark.datasets
@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("APM_REGENERATE_OFFTABLE"),
                    reason="about 2-4 min: set APM_REGENERATE_OFFTABLE=1")
def test_generator_reproduces_committed_offtable_files(tmp_path):
    """Every held-out table of the B737-400 (7 integrations, each twice), bit for bit."""
    pytest.importorskip("openap")
    gen = _generator()
    gen.generate_offtable(gen.CASES["b737-400"], tmp_path, lambda *a: None)
    folder = DATASETS / "b737-400" / "offtable"
    committed = sorted(folder.iterdir())
    assert {p.name for p in committed} == {p.name for p in (tmp_path / "b737-400" /
                                                            "offtable").iterdir()}
    for old in committed:
        new = tmp_path / "b737-400" / "offtable" / old.name
        if old.suffix == ".parquet":
            _same_parquet(new, old)
        else:
            assert new.read_text() == old.read_text(), old.name


@pytest.mark.datasets
@pytest.mark.slow
def test_generator_reproduces_the_held_out_isa_climbs(tmp_path):
    """The held-out ISA +-15 K climbs of the B737-400 (flown with the stated temperature
    convention), bit for bit."""
    pytest.importorskip("openap")
    gen = _generator()
    gen.generate_offtable_isa(gen.CASES["b737-400"], tmp_path, lambda *a: None)
    for name in ("climb-isa_plus15.parquet", "climb-isa_minus15.parquet", "checks-isa.yaml"):
        new, old = tmp_path / "b737-400" / "offtable" / name, B734 / "offtable" / name
        if name.endswith(".parquet"):
            _same_parquet(new, old)
        else:
            assert new.read_text() == old.read_text()


def test_isa_deviation_tables_follow_the_stated_convention():
    """ISA+20 on the case's schedule: the same Mach as the ISA climb, TAS higher by
    sqrt(T/T_ISA), the truth thrust the ISA thrust at that (M, Hp) times the stated flat
    rating; ISA-15 below the corner: the ISA thrust."""
    rec = load_yaml("b737-400/truth/training_climbs.yaml")
    law = rec["temperature_truth"]
    assert (law["corner_k"], law["lapse_per_k"]) != (10.0, 0.006)  # not the case's prior
    warm, cold = read("b737-400/climb-isa_plus20.parquet"), read("b737-400/climb.parquet")
    w = 50000.0
    a, b = (warm["weight_kg"] == w), (cold["weight_kg"] == w)
    h_m = warm["altitude_ft"][a] * 0.3048
    ratio = np.sqrt((isa.temperature_k(h_m) + 20.0) / isa.temperature_k(h_m))
    np.testing.assert_allclose(warm["tas_kt"][a] / cold["tas_kt"][b], ratio, rtol=1e-4)
    # the thrust against the ISA climb's truth at the same (M, Hp)
    truth = read("b737-400/truth/climb_weight-isa_plus20.parquet")
    isa_truth = read("b737-400/truth/climb_weight.parquet")
    sel, s2 = truth["weight_kg"] == w, isa_truth["weight_kg"] == w
    np.testing.assert_allclose(truth["mach"][sel], isa_truth["mach"][s2], rtol=1e-12)
    np.testing.assert_allclose(truth["thrust_n"][sel] / isa_truth["thrust_n"][s2],
                               1.0 - law["lapse_per_k"] * (20.0 - law["corner_k"]), rtol=1e-12)


@pytest.mark.parametrize("case", ["b737-400", "a320", "b737-alt-thrust"])
def test_offtable_scenarios_point_at_held_out_tables(case):
    """Every reference of the scenario file exists in the table format, and no case file
    reads anything under offtable/ (held out of every fit)."""
    from apm_cli import artefacts as art
    from apm_cli.config import load_case
    from apm_cli.scenarios import load_scenarios

    folder = DATASETS / case / "offtable"
    scen = load_scenarios(folder / "scenarios.yaml")
    refs = [s for s in scen if s.reference is not None]
    assert len([s for s in refs if s.phase == "climb"]) >= 4
    assert len([s for s in refs if s.phase == "descent"]) >= 3
    for s in refs:
        table = art.read_table(s.reference, s.phase)
        assert s.reference.parent == folder.resolve()
        assert set(s.levels_ft) <= set(table["altitude_ft"]), s.name
    c = load_case(DATASETS.parent / "configs" / f"{case}.yaml")
    for p in (c.data.thrust, c.data.climb, c.data.descent):
        assert "offtable" not in p.parts


# ------------------------------------------------------------------- all parquet
@pytest.mark.parametrize("rel", PARQUETS)
def test_parquet_float64_and_finite(rel):
    schema = pq.read_schema(DATASETS / rel)
    assert all(str(f.type) == "double" for f in schema), rel
    assert schema.metadata is None or b"pandas" not in schema.metadata
    for name, values in read(rel).items():
        assert np.all(np.isfinite(values)), f"{rel}:{name}"


# ------------------------------------------------------------------------- climb
def climb_grid():
    c = read("b737-400/climb.parquet")
    shape = (len(WEIGHTS_KG), len(CLIMB_LEVELS_FT))
    return {k: v.reshape(shape) for k, v in c.items()}


def test_climb_shape_and_order():
    assert columns("b737-400/climb.parquet") == [
        "weight_kg", "altitude_ft", "time_min", "tas_kt", "roc_ft_min", "fuel_kg", "distance_nm",
    ]
    c = climb_grid()
    assert c["time_min"].size == 297
    np.testing.assert_array_equal(c["weight_kg"], np.repeat(WEIGHTS_KG[:, None], 27, axis=1))
    np.testing.assert_array_equal(c["altitude_ft"], np.tile(CLIMB_LEVELS_FT, (11, 1)))


def test_climb_monotone_in_altitude_and_weight():
    c = climb_grid()
    for key in ("time_min", "fuel_kg", "distance_nm"):
        assert np.all(c[key] > 0), key
        assert np.all(np.diff(c[key], axis=1) > 0), f"{key} vs altitude"
        assert np.all(np.diff(c[key], axis=0) > 0), f"{key} vs weight"
    assert np.all(np.diff(c["roc_ft_min"], axis=0) < 0), "rate of climb vs weight"
    assert np.all((c["roc_ft_min"] > 100) & (c["roc_ft_min"] < 6000))


def test_climb_time_to_36000ft():
    c = climb_grid()
    t36 = c["time_min"][:, -1]
    np.testing.assert_allclose(t36[[0, -1]], [11.6389, 30.1530], atol=1e-4)
    # 10,000 ft reached after the level acceleration
    assert c["time_min"][0, 0] == pytest.approx(2.2194, abs=1e-4)


def test_climb_tas_follows_schedule():
    c = climb_grid()
    hx_ft = isa.m_to_ft(isa.crossover_altitude_m(isa.kt_to_m_s(280.0), 0.74))
    assert abs(hx_ft - 29855.0) < 1.0
    h_m = isa.ft_to_m(CLIMB_LEVELS_FT)
    expect = np.where(
        CLIMB_LEVELS_FT < hx_ft,
        isa.cas_to_tas(isa.kt_to_m_s(280.0), h_m),
        isa.mach_to_tas(0.74, h_m),
    )
    for row in c["tas_kt"]:
        np.testing.assert_allclose(row, isa.m_s_to_kt(expect), atol=0.06)


def test_climb_roc_jumps_at_crossover_and_30000ft():
    """The rate of climb is smooth except between 29,000 and 31,000 ft."""
    c = climb_grid()
    roc = c["roc_ft_min"]
    i29, i30, i31 = (list(CLIMB_LEVELS_FT).index(h) for h in (29000.0, 30000.0, 31000.0))
    assert np.all(roc[:, i30] > roc[:, i29])  # CAS -> Mach branch at 29,855 ft
    assert np.all(roc[:, i31] > roc[:, i30])  # openap thrust segment 2 -> 3 above 30,000 ft
    assert np.all(np.diff(roc[:, :i29 + 1], axis=1) < 0)
    assert np.all(np.diff(roc[:, i31:], axis=1) < 0)


# ----------------------------------------------------------------------- descent
def test_descent_table():
    assert columns("b737-400/descent.parquet") == [
        "altitude_ft", "time_min", "weight_kg", "tas_kt", "rod_ft_min",
    ]
    d = read("b737-400/descent.parquet")
    np.testing.assert_array_equal(d["altitude_ft"], DESCENT_LEVELS_FT)
    assert np.all(np.diff(d["time_min"]) > 0)
    assert 3.0 < d["time_min"][0] < d["time_min"][-1] < 40.0
    assert np.all((d["rod_ft_min"] > 500) & (d["rod_ft_min"] < 4000))
    assert d["weight_kg"][-1] == 50000.0
    assert np.all(np.diff(d["weight_kg"]) > 0)  # idle fuel burn on the way down
    assert d["weight_kg"][0] > 49000.0


def test_descent_tas_follows_schedule():
    d = read("b737-400/descent.parquet")
    hx_ft = isa.m_to_ft(isa.crossover_altitude_m(isa.kt_to_m_s(250.0), 0.74))
    assert abs(hx_ft - 34923.0) < 1.0
    h_m = isa.ft_to_m(d["altitude_ft"])
    expect = np.where(
        d["altitude_ft"] < hx_ft,
        isa.cas_to_tas(isa.kt_to_m_s(250.0), h_m),
        isa.mach_to_tas(0.74, h_m),
    )
    np.testing.assert_allclose(d["tas_kt"], isa.m_s_to_kt(expect), atol=0.06)


# ------------------------------------------------------------------------ thrust
def test_jt9d_thrust_table():
    assert columns("jt9d-7a/thrust.parquet") == ["mach", "altitude_ft", "thrust_lbf"]
    t = read("jt9d-7a/thrust.parquet")
    assert t["mach"].size == 851
    assert t["mach"].min() == 0.0 and t["mach"].max() == pytest.approx(0.9)
    assert t["altitude_ft"].min() == 0.0 and t["altitude_ft"].max() == 45000.0
    assert 5000.0 < t["thrust_lbf"].min() < t["thrust_lbf"].max() < 46150.0
    for m in np.unique(t["mach"][t["mach"] <= 0.45]):
        sel = t["mach"] == m
        assert np.all(np.diff(t["thrust_lbf"][sel]) < 0), m


def test_truth_thrust_table():
    assert columns("b737-400/truth/thrust.parquet") == [
        "mach", "altitude_ft", "thrust_climb_n", "thrust_idle_n",
    ]
    t = read("b737-400/truth/thrust.parquet")
    assert t["mach"].size == 19 * 46
    assert np.all(t["thrust_climb_n"] > t["thrust_idle_n"])
    assert np.all(t["thrust_idle_n"] > 0)
    # per engine: below the CFM56-3B-2's 98.3 kN take-off thrust
    assert t["thrust_climb_n"].max() < 98300.0


# ------------------------------------------------------------------------- truth
def test_drag_polar_truth():
    p = read("b737-400/truth/drag_polar.parquet")
    assert columns("b737-400/truth/drag_polar.parquet") == ["mach", "cl", "cd"]
    n_mach, n_cl = 56, 96
    assert p["cd"].size == n_mach * n_cl
    cd = p["cd"].reshape(n_mach, n_cl)
    mach = p["mach"].reshape(n_mach, n_cl)[:, 0]
    np.testing.assert_allclose(mach, np.arange(n_mach) * 0.01 + 0.3)
    np.testing.assert_allclose(p["cl"][:n_cl], np.arange(n_cl) * 0.01 + 0.05)
    assert np.all(np.diff(cd, axis=1) > 0)  # with C_L
    assert np.all(np.diff(cd, axis=0) >= -1e-15)  # wave drag grows with Mach
    # low Mach: the plain parabolic polar of openap's B734
    np.testing.assert_allclose(cd[0], 0.020 + 0.044 * p["cl"][:n_cl] ** 2, rtol=1e-12)


def test_aircraft_yaml():
    a = load_yaml("b737-400/truth/aircraft.yaml")
    assert a["wing_area_m2"] == 91.04
    assert a["engine"] == "CFM56-3B-2"
    assert a["n_engines"] == 2
    assert a["openap_version"] == "2.6.2"
    assert a["mass_limits_kg"]["MTOW"] == 68000.0


def _path_quantities(truth, alt_ft, tas_kt, roc_ft_min):
    h_m = isa.ft_to_m(alt_ft)
    v = isa.kt_to_m_s(tas_kt)
    q_s = 0.5 * isa.density_kg_m3(h_m) * v**2 * 91.04
    sin_g = isa.ft_to_m(roc_ft_min) / 60.0 / v
    cl = truth["mass_kg"] * G0 * np.sqrt(1.0 - sin_g**2) / q_s
    return h_m, v, q_s, cl


def test_climb_truth_consistent_with_table():
    c = read("b737-400/climb.parquet")
    t = read("b737-400/truth/climb_weight.parquet")
    assert columns("b737-400/truth/climb_weight.parquet") == [
        "weight_kg", "altitude_ft", "mass_kg", "cl", "cd", "thrust_n", "drag_n", "mach",
    ]
    np.testing.assert_array_equal(t["weight_kg"], c["weight_kg"])
    np.testing.assert_array_equal(t["altitude_ft"], c["altitude_ft"])
    np.testing.assert_allclose(t["mass_kg"], c["weight_kg"] - c["fuel_kg"], rtol=1e-12)
    h_m, v, q_s, cl = _path_quantities(t, c["altitude_ft"], c["tas_kt"], c["roc_ft_min"])
    np.testing.assert_allclose(t["cl"], cl, rtol=5e-4)
    np.testing.assert_allclose(t["cd"], t["drag_n"] / q_s, rtol=5e-4)
    # energy equation with the schedule's exact dV/dh
    hx_m = isa.crossover_altitude_m(isa.kt_to_m_s(280.0), 0.74)
    dvdh = np.where(
        h_m < hx_m,
        isa.dtas_dh_constant_cas(isa.kt_to_m_s(280.0), h_m),
        isa.dtas_dh_constant_mach(0.74, h_m),
    )
    x = isa.energy_share_factor(v, dvdh)
    roc = (t["thrust_n"] - t["drag_n"]) * v / (t["mass_kg"] * G0 * x)
    np.testing.assert_allclose(isa.m_to_ft(roc) * 60.0, c["roc_ft_min"], rtol=1e-4)
    np.testing.assert_allclose(t["mach"], isa.tas_to_mach(v, h_m), rtol=1e-12)


def test_descent_truth_consistent_with_table():
    d = read("b737-400/descent.parquet")
    t = read("b737-400/truth/descent_truth.parquet")
    assert columns("b737-400/truth/descent_truth.parquet") == [
        "altitude_ft", "mass_kg", "cl", "cd", "thrust_n", "drag_n", "mach",
    ]
    np.testing.assert_array_equal(t["mass_kg"], d["weight_kg"])
    h_m, v, q_s, cl = _path_quantities(t, d["altitude_ft"], d["tas_kt"], -d["rod_ft_min"])
    np.testing.assert_allclose(t["cl"], cl, rtol=5e-4)
    hx_m = isa.crossover_altitude_m(isa.kt_to_m_s(250.0), 0.74)
    dvdh = np.where(
        h_m < hx_m,
        isa.dtas_dh_constant_cas(isa.kt_to_m_s(250.0), h_m),
        isa.dtas_dh_constant_mach(0.74, h_m),
    )
    x = isa.energy_share_factor(v, dvdh)
    rod = -(t["thrust_n"] - t["drag_n"]) * v / (t["mass_kg"] * G0 * x)
    np.testing.assert_allclose(isa.m_to_ft(rod) * 60.0, d["rod_ft_min"], rtol=1e-4)
    assert np.all(t["thrust_n"] < t["drag_n"])


# ------------------------------------------------------------------- paper yaml
def test_table1():
    t1 = load_yaml("paper/table1.yaml")
    assert t1["aircraft"]["wing_area_m2"] == 91.04
    assert t1["aircraft"]["sweep_quarter_chord_deg"] == 25.0
    assert t1["aircraft"]["thickness_to_chord"] == 0.1289
    assert t1["aircraft"]["mtow_kg"] == 68038.0
    assert t1["aircraft"]["mzfw_kg"] == 53070.0
    assert t1["engines"] == {"count": 2, "name": "CFM56-3-B1"}


def test_table2():
    t2 = load_yaml("paper/table2.yaml")
    rows = {r["name"]: r for r in t2["rows"]}
    assert list(rows) == [
        "T", "C_D", "h_climb", "V_climb", "h_descent", "V_descent",
        "time_to_climb", "time_to_descent", "dhdt_climb", "dhdt_descent",
    ]
    for r in t2["rows"]:
        assert set(r) == {"name", "mse", "unit", "n", "interval", "interval_unit"}
        assert r["interval"][0] < r["interval"][1]
        assert isinstance(r["n"], int) and r["mse"] > 0
    assert rows["T"]["mse"] == 122674.958 and rows["T"]["n"] == 842
    assert rows["C_D"]["mse"] == 2.133e-8
    assert rows["dhdt_descent"]["interval"] == [1849.912, 2183.129]
    assert rows["V_climb"]["interval"] == [166.055, 224.343]
    e = t2["errors"]
    assert e["time_to_climb"]["mape_percent"] == 0.41
    assert e["time_to_descent"]["percent_error_range_below_crossover"] == [-0.89, 0.815]
    assert e["cavcar_time_to_climb"]["scdp_percent_range"] == [3.44, -5.51]


def test_coefficients():
    c = load_yaml("paper/coefficients.yaml")
    assert list(c) == [
        "thrust", "drag", "altitude_climb", "velocity_climb", "altitude_descent",
        "velocity_descent",
    ]
    th = c["thrust"]
    assert th["equation"] == 4 and th["coefficients"]["a1"] == 0.3931
    assert th["normalisation"] == {"thrust_lbf": 1e-5, "altitude_ft": 1e-5}
    dr = c["drag"]["coefficients"]
    assert len(dr) == 15 and dr["a4"] == -0.0848 and dr["c8"] == 0.4110
    assert c["drag"]["mach_range"] == [0.50, 0.74]
    assert c["altitude_climb"]["coefficients"]["f9"] == -1.0
    assert c["altitude_climb"]["valid"]["weight_kg"] == [37500.0, 62500.0]
    for key, first, ranges in (
        ("velocity_climb", "a10", [[0.3048, 0.8839], [0.9144, 1.0973]]),
        ("velocity_descent", "a12", [[0.3048, 1.0058], [1.0668, 1.1278]]),
    ):
        v = c[key]
        assert v["normalisation"] == {"altitude_m": 1e-4, "tas_m_s": 1e-3}
        assert [p["h_range"] for p in v["pieces"]] == ranges
        assert first in v["pieces"][0]["coefficients"]
    assert c["altitude_descent"]["coefficients"] == {
        "a11": 0.2093, "b11": 1.0, "c11": 1.0, "d11": 0.0903,
    }
    for model in c.values():
        assert "valid" in model


def test_paper_models_reproduce_errata_anchors():
    """Eq. 4 at sea-level static and Eq. 16 at 10,000 ft, as checked in ERRATA.md."""
    co = load_yaml("paper/coefficients.yaml")
    k = co["thrust"]["coefficients"]
    assert 1e5 * k["a1"] == pytest.approx(39310.0)
    h = 0.35
    m = 0.8
    t = k["a1"] + k["b1"] * h + (k["a2"] + k["b2"] * h) * m + (k["a3"] + k["b3"] * h) * m**2
    assert 1e5 * t == pytest.approx(10709.0, abs=1.0)
    piece = co["velocity_climb"]["pieces"][0]["coefficients"]
    v = (piece["a10"] + piece["b10"] * isa.ft_to_m(10000.0) * 1e-4) * 1e3
    assert v == pytest.approx(isa.cas_to_tas(isa.kt_to_m_s(280.0), isa.ft_to_m(10000.0)), abs=1.6)


def test_extra_training_descents_are_idle_descents_on_their_own_schedule():
    """The manual's other idle descents (issue 13): each from its own top-of-descent mass,
    on its own schedule (truth/aircraft.yaml), the same levels as descent.parquet."""
    from apm_cli.schedule import SpeedSchedule

    extra = load_yaml("b737-400/truth/aircraft.yaml")["descent_schedule"]["training_descents"]
    assert set(extra) == {"45000kg", "290kcas_m070", "290kcas_m070-45000kg"}
    for tag, e in extra.items():
        d = read(f"b737-400/{e['file']}")
        t = read(f"b737-400/truth/descent_truth-{tag}.parquet")
        np.testing.assert_array_equal(d["altitude_ft"], DESCENT_LEVELS_FT)
        assert d["weight_kg"][-1] == e["mass_at_top_kg"] and np.all(np.diff(d["weight_kg"]) > 0)
        assert d["time_min"][0] > 0 and np.all(np.diff(d["time_min"]) > 0)
        sched = SpeedSchedule(e["low_cas_kt"], 10000.0, e["cas_kt"], e["mach"])
        # within openap's atmosphere's small differences from ours (as the climb above)
        np.testing.assert_allclose(d["tas_kt"], sched.tas_m_s(d["altitude_ft"] * 0.3048)
                                   / (1852 / 3600), atol=0.06)
        np.testing.assert_allclose(t["mass_kg"], d["weight_kg"], rtol=1e-12)
        # idle: thrust well below drag all the way down
        assert np.all(t["thrust_n"] < 0.5 * t["drag_n"])


def test_climb_thrust_truth_does_not_depend_on_the_rate_of_climb():
    """A maximum-climb rating depends on the state only: the truth's thrust along the climb
    at every weight equals the state-only truth grid's (the generator's thrust at the fixed
    reference rate of climb) where the grid's Mach and altitude are hit exactly."""
    a = load_yaml("b737-400/truth/aircraft.yaml")
    assert a["climb_thrust"]["law"] == "openap"
    assert a["climb_thrust"]["reference_roc_ft_min"] == a["thrust_grid_roc_ft_min"]
    c = read("b737-400/truth/climb_weight.parquet")
    # the same (M, h) at every weight: the same thrust, whatever the weight's rate of climb
    for h in (15000.0, 25000.0, 33000.0):
        sel = c["altitude_ft"] == h
        np.testing.assert_allclose(c["mach"][sel], c["mach"][sel][0], rtol=1e-12)
        np.testing.assert_allclose(c["thrust_n"][sel], c["thrust_n"][sel][0], rtol=1e-12)
