"""Case-file validation: every problem reported, each naming the file and the key path."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import pytest
import yaml
from conftest import absolute_data

from apm_cli.config import ConfigError, ModelSpec, load_case
from apm_cli.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
REAL_CASE = CONFIGS / "b737-400.yaml"
FIXTURES = Path(__file__).resolve().parent / "data" / "config"


def base_config() -> dict:
    """The real case as a dict, its relative paths made absolute (they are relative to
    configs/, and the test writes the file somewhere else)."""
    raw = yaml.safe_load(REAL_CASE.read_text())
    absolute_data(raw["data"], CONFIGS)
    raw["ga"]["profile"] = str((CONFIGS / raw["ga"]["profile"]).resolve())
    return raw


@pytest.fixture(scope="module")
def base() -> dict:
    return base_config()


def write(tmp_path: Path, raw, name: str = "x.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def problems_of(tmp_path: Path, raw, name: str = "x.yaml") -> list[str]:
    path = write(tmp_path, raw, name)
    with pytest.raises(ConfigError) as info:
        load_case(path)
    assert str(info.value) == "\n".join(info.value.problems)
    return info.value.problems


DELETE = object()


def mutated(base: dict, *changes) -> dict:
    """``changes``: (dotted key path, value) pairs; value ``DELETE`` removes the key."""
    raw = copy.deepcopy(base)
    for key, value in changes:
        *parents, last = key.split(".")
        d = raw
        for p in parents:
            d = d.setdefault(p, {})
        if value is DELETE:
            del d[last]
        else:
            d[last] = value
    return raw


# --- the real case ----------------------------------------------------------------------


def test_the_real_case_loads():
    case = load_case(REAL_CASE)
    assert case.case == "b737-400"
    assert case.method == "improved"
    assert case.aircraft.wing_area_m2 == 91.04
    assert case.aircraft.mtow_kg == 68038.0
    assert case.engines.count == 2
    assert case.engines.reference_name == "JT9D-7A"
    assert case.climb_schedule.cas_kt == 280.0 and case.climb_schedule.mach == 0.74
    assert case.descent_schedule.cas_kt == 250.0
    assert case.data.thrust == (ROOT / "datasets/jt9d-7a/thrust.parquet").resolve()
    assert case.data.thrust.is_file() and case.data.truth.exists()
    assert case.ga.profile == (CONFIGS / "ga/fast.yaml").resolve()
    assert case.ga.seed == 2026
    raw = yaml.safe_load(REAL_CASE.read_text())
    assert case.model("thrust").coefficient_bounds == {
        k: tuple(float(x) for x in v)
        for k, v in raw["models"]["thrust"]["coefficient_bounds"].items()
    }
    assert case.table2_factors == raw.get("report", {}).get("table2_factors", {})
    import hashlib
    assert case.sha256 == hashlib.sha256(REAL_CASE.read_bytes()).hexdigest()
    assert case.table2_factors == {'T': 4.0, 'dhdt_descent': 2.0}


def test_the_copied_case_loads_and_applies_defaults(tmp_path, base):
    raw = mutated(base, ("drag", DELETE), ("descent", DELETE), ("predict", DELETE),
                  ("models", DELETE), ("report", DELETE), ("method", DELETE))
    case = load_case(write(tmp_path, raw))
    assert case.method == "improved"
    assert case.drag_model == "physical" and case.uses("joint_identification")
    assert case.improvements.exact_schedule and not case.notes
    assert case.throttle == "fitted" and case.throttle_fixed == 0.1
    assert case.step_ft == 50.0
    assert case.models == {} and case.table2_factors == {}
    assert case.model("thrust") == ModelSpec()


def test_model_spec_bounds_for():
    spec = ModelSpec(bounds=(-2.0, 2.0), coefficient_bounds={"b": (0.0, 5.0)})
    assert spec.bounds_for(["a", "b"]) == ([-2.0, 0.0], [2.0, 5.0])


def test_ga_settings_take_the_case_seed():
    case = load_case(REAL_CASE)
    assert case.ga_settings().seed == 2026
    assert case.ga_settings(seed=7).seed == 7


def test_default_ga_profile_when_none_is_given(tmp_path, base):
    case = load_case(write(tmp_path, mutated(base, ("ga", DELETE))))
    assert case.ga.profile == (CONFIGS / "ga/fast.yaml").resolve()
    assert case.ga.seed is None


# --- one problem each -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        # unknown keys, top level and nested
        ([("colour", "red")], "colour: unknown key; allowed here: aircraft, case, data"),
        ([("aircraft.colour", "red")], "aircraft.colour: unknown key; allowed here: mtow_kg"),
        ([("engines.reference_point.speed", 1)],
         "engines.reference_point.speed: unknown key; allowed here: altitude_ft, mach"),
        ([("schedules.climb.alt", 1)], "schedules.climb.alt: unknown key; allowed here: cas_kt"),
        ([("models.thrust.bound", [-1, 1])], "models.thrust.bound: unknown key; allowed here: "
                                            "bounds, coefficient_bounds, degrees, on_bound"),
        ([("models.altitude_climb.degrees", [2, 1])], "models.altitude_climb.degrees: "
                                                      "unknown key; allowed here: bounds, "
                                                      "coefficient_bounds, on_bound"),
        ([("models.thrust_model", {})], "models.thrust_model: unknown key; allowed here: altitude"),
        ([("report.table2_factors.Q", 2)], "report.table2_factors.Q: unknown key; allowed here: "),
        # wrong types
        ([("aircraft.wing_area_m2", "big")],
         "aircraft.wing_area_m2: must be float, got 'big' (str)"),
        ([("aircraft.wing_area_m2", True)],
         "aircraft.wing_area_m2: must be float, got True (bool)"),
        ([("engines.count", 2.5)], "engines.count: must be int, got 2.5 (float)"),
        ([("engines.count", True)], "engines.count: must be int, got True (bool)"),
        ([("aircraft.name", 737)], "aircraft.name: must be str, got 737 (int)"),
        ([("case", None)], "case: must be str; it is empty (~): fill it in"),
        ([("ga.seed", "2026")], "ga.seed: must be int, got '2026' (str)"),
        ([("data.thrust", 3)], "data.thrust: must be str, got 3 (int)"),
        ([("aircraft", [1, 2])], "aircraft: must be a mapping, got list"),
        ([("schedules.climb", "fast")], "schedules.climb: must be a mapping, got str"),
        ([("models.thrust.coefficient_bounds", "a1")],
         "models.thrust.coefficient_bounds: must be a mapping, got str"),
        ([("models.thrust.bounds", [-1])],
         "models.thrust.bounds: must be a list [low, high] of two numbers, got [-1]"),
        ([("models.thrust.coefficient_bounds.a1", ["a", 1])],
         "models.thrust.coefficient_bounds.a1: must be a list [low, high] of two numbers, "
         "got ['a', 1]"),
        ([("models.thrust.degrees", [2, 1.5])],
         "models.thrust.degrees: must be [mach_degree, altitude_degree], integers 1..6, "
         "got [2, 1.5]"),
        # missing required keys
        ([("aircraft.wing_area_m2", DELETE)], "aircraft.wing_area_m2: missing required key"),
        ([("case", DELETE)], "case: missing required key"),
        ([("engines.reference_engine.takeoff_thrust_lbf", DELETE)],
         "engines.reference_engine.takeoff_thrust_lbf: missing required key"),
        ([("schedules.descent.mach", DELETE)], "schedules.descent.mach: missing required key"),
        ([("schedules.descent", DELETE)], "schedules.descent: missing required key"),
        ([("data.climb", DELETE)], "data.climb: missing required key"),
        ([("engines.scaling", "interpolated"), ("engines.reference_point_thrust_lbf", DELETE)],
         "engines.reference_point_thrust_lbf: required when engines.scaling is 'interpolated'"),
        # out-of-range values and bad choices
        ([("aircraft.sweep_deg", 75)], "aircraft.sweep_deg: must be between 0 and 60, got 75"),
        ([("aircraft.thickness_to_chord", 0.5)],
         "aircraft.thickness_to_chord: must be between 0.01 and 0.3, got 0.5"),
        ([("engines.count", 0)], "engines.count: must be between 1 and 8, got 0"),
        ([("engines.takeoff_thrust_lbf", 0)], "engines.takeoff_thrust_lbf: must be > 0, got 0"),
        ([("schedules.climb.mach", 1.2)],
         "schedules.climb.mach: must be between 0.1 and 0.95, got 1.2"),
        ([("schedules.climb.cas_kt", 500)],
         "schedules.climb.cas_kt: must be between 80 and 450, got 500"),
        ([("schedules.descent.transition_altitude_ft", -10)],
         "schedules.descent.transition_altitude_ft: must be between 0 and 20000, got -10"),
        ([("method", "fancy")], "method: must be one of paper, improved, got 'fancy'"),
        ([("engines.scaling", "linear")],
         "engines.scaling: must be one of takeoff, max_climb, reference_point, interpolated, "
         "got 'linear'"),
        ([("drag.model", "cdp")],
         "drag.model: must be one of ccdrdp, scdp, ccdp, physical, got 'cdp'"),
        ([("descent.throttle_fixed", 1.5)],
         "descent.throttle_fixed: must be between 0.0 and 1.0, got 1.5"),
        ([("predict.step_ft", 0.5)], "predict.step_ft: must be between 1.0 and 1000.0, got 0.5"),
        ([("ga.seed", -1)], "ga.seed: must be >= 0, got -1"),
        ([("case", "a/b")], "case: must be a plain name (letters, digits, '.', '_', '-', "
                            "starting with a letter or digit): it names the build folder "
                            "build/<case>/, got 'a/b'"),
        ([("models.drag.on_bound", "ignore")],
         "models.drag.on_bound: must be warn (a coefficient on its bound is a warning, never a "
         "failure), got 'ignore'"),
        ([("models.thrust.bounds", [1, -1])], "models.thrust.bounds: low must be < high, "
                                              "got [1, -1]"),
        ([("report.table2_factors.T", -1)], "report.table2_factors.T: must be > 0, got -1"),
        ([("models.thrust.degrees", [2, 7])],
         "models.thrust.degrees: must be [mach_degree, altitude_degree], integers 1..6, "
         "got [2, 7]"),
        ([("aircraft.mzfw_kg", 70000)],
         "aircraft.mzfw_kg: must be < aircraft.mtow_kg (68038), got 70000"),
    ],
)
def test_each_problem_is_one_message_naming_file_and_key(tmp_path, base, changes, message):
    problems = problems_of(tmp_path, mutated(base, *changes))
    assert len(problems) == 1, problems
    assert problems[0].startswith(f"{tmp_path / 'x.yaml'}: {message}"), problems[0]


def test_out_of_range_message_as_in_the_docstring(tmp_path, base):
    problems = problems_of(tmp_path, mutated(base, ("aircraft.wing_area_m2", -3.5)))
    assert problems == [f"{tmp_path / 'x.yaml'}: aircraft.wing_area_m2: must be > 0, got -3.5"]


def test_out_of_range_message_echoes_the_value_as_written(tmp_path, base):
    problems = problems_of(tmp_path, mutated(base, ("aircraft.wing_area_m2", -3)))
    assert problems == [f"{tmp_path / 'x.yaml'}: aircraft.wing_area_m2: must be > 0, got -3"]


def test_an_int_is_accepted_for_a_float(tmp_path, base):
    case = load_case(write(tmp_path, mutated(base, ("aircraft.wing_area_m2", 91))))
    assert case.aircraft.wing_area_m2 == 91.0 and isinstance(case.aircraft.wing_area_m2, float)


def test_coefficient_bounds_are_read(tmp_path, base):
    raw = mutated(base, ("models.thrust.coefficient_bounds", {"a1": [-0.5, 0.5], "b2": [-3, 3]}),
                  ("models.thrust.bounds", [-4, 4]), ("models.thrust.degrees", [3, 2]))
    spec = load_case(write(tmp_path, raw)).model("thrust")
    assert spec.coefficient_bounds == {"a1": (-0.5, 0.5), "b2": (-3.0, 3.0)}
    assert spec.bounds == (-4.0, 4.0) and spec.degrees == (3, 2)


@pytest.mark.parametrize("value", [[[-1, 1]], 5])
def test_coefficient_bounds_that_are_not_a_mapping_are_a_config_error(tmp_path, base, value):
    problems = problems_of(tmp_path, mutated(base, ("models.thrust.coefficient_bounds", value)))
    assert problems == [f"{tmp_path / 'x.yaml'}: models.thrust.coefficient_bounds: must be a "
                        f"mapping, got {type(value).__name__}"]


def test_infinite_value_is_out_of_range(tmp_path, base):
    problems = problems_of(tmp_path, mutated(base, ("aircraft.wing_area_m2", float("inf"))))
    assert problems == [
        f"{tmp_path / 'x.yaml'}: aircraft.wing_area_m2: must be a finite number, got inf"]


def test_nan_is_out_of_range(tmp_path, base):
    problems = problems_of(tmp_path, mutated(base, ("aircraft.sweep_deg", float("nan"))))
    assert problems == [f"{tmp_path / 'x.yaml'}: aircraft.sweep_deg: must be between 0 and 60, "
                        "got nan"]


# --- several problems at once -----------------------------------------------------------


def test_every_problem_is_reported_one_message_each(tmp_path, base):
    raw = mutated(
        base,
        ("colour", "red"),
        ("aircraft.wing_area_m2", -3.5),
        ("engines.count", "two"),
        ("schedules.climb.mach", DELETE),
        ("models.thrust.bounds", [1, 0]),
        ("data.climb", str(tmp_path / "nope.parquet")),
    )
    problems = problems_of(tmp_path, raw)
    src = tmp_path / "x.yaml"
    expected = [
        f"{src}: colour: unknown key",
        f"{src}: aircraft.wing_area_m2: must be > 0, got -3.5",
        f"{src}: engines.count: must be int, got 'two' (str)",
        f"{src}: data.climb: file not found: {tmp_path / 'nope.parquet'}",
        f"{src}: schedules.climb.mach: missing required key",
        f"{src}: models.thrust.bounds: low must be < high, got [1, 0]",
    ]
    assert len(problems) == len(expected), problems
    for want in expected:
        assert sum(p.startswith(want) for p in problems) == 1, (want, problems)


def test_missing_section_is_one_problem(tmp_path, base):
    problems = problems_of(tmp_path, mutated(base, ("data", DELETE)))
    assert problems == [f"{tmp_path / 'x.yaml'}: data: missing required key"]


def test_missing_section_is_reported(tmp_path, base):
    problems = problems_of(tmp_path, mutated(base, ("data", DELETE)))
    assert f"{tmp_path / 'x.yaml'}: data: missing required key" in problems


def test_empty_section_reports_its_required_keys(tmp_path, base):
    problems = problems_of(tmp_path, mutated(base, ("schedules", {"climb": {}, "descent": {}})))
    src = tmp_path / "x.yaml"
    for sched in ("climb", "descent"):
        for key in ("cas_kt", "low_cas_kt", "mach", "transition_altitude_ft"):
            assert f"{src}: schedules.{sched}.{key}: missing required key" in problems
    assert len(problems) == 8


# --- data paths -------------------------------------------------------------------------


def test_relative_data_paths_resolve_against_the_config_folder(tmp_path, base, monkeypatch):
    data = tmp_path / "inputs"
    data.mkdir()
    for key in ("thrust", "climb", "descent"):
        shutil.copy(base["data"][key], data / f"{key}.parquet")
    shutil.copytree(base["data"]["truth"], data / "truth")
    shutil.copy(base["ga"]["profile"], data / "profile.yaml")
    raw = mutated(
        base,
        ("data", {"thrust": "../inputs/thrust.parquet", "climb": "../inputs/climb.parquet",
                  "descent": "../inputs/descent.parquet", "truth": "../inputs/truth"}),
        ("ga.profile", "../inputs/profile.yaml"),
    )
    (tmp_path / "cases").mkdir()
    write(tmp_path / "cases", raw)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the working directory must not matter
    case = load_case(Path("..") / "cases" / "x.yaml")
    assert case.data.thrust == (data / "thrust.parquet").resolve()
    assert case.data.climb == (data / "climb.parquet").resolve()
    assert case.data.descent == (data / "descent.parquet").resolve()
    assert case.data.truth == (data / "truth").resolve()
    assert case.ga.profile == (data / "profile.yaml").resolve()


def test_absolute_data_paths_are_kept(tmp_path, base):
    case = load_case(write(tmp_path, base))
    assert case.data.climb == Path(base["data"]["climb"])
    assert case.data.truth == Path(base["data"]["truth"])


def test_truth_is_optional(tmp_path, base):
    case = load_case(write(tmp_path, mutated(base, ("data.truth", DELETE))))
    assert case.data.truth is None


@pytest.mark.parametrize("key", ["thrust", "climb", "descent", "truth"])
def test_missing_data_file(tmp_path, base, key):
    problems = problems_of(tmp_path, mutated(base, (f"data.{key}", "missing.parquet")))
    bundled = "; or name a bundled reference-engine table: jt9d-7a" if key == "thrust" else ""
    assert problems == [
        f"{tmp_path / 'x.yaml'}: data.{key}: file not found: {tmp_path / 'missing.parquet'}"
        + bundled
    ]


def test_missing_ga_profile(tmp_path, base):
    problems = problems_of(tmp_path, mutated(base, ("ga.profile", "ga/none.yaml")))
    assert problems == [
        f"{tmp_path / 'x.yaml'}: ga.profile: file not found: {tmp_path / 'ga' / 'none.yaml'}; "
        "or name a bundled profile: fast, paper, paper-quick, paper-small"
    ]


@pytest.mark.parametrize("name", ["fast", "fast.yaml"])
def test_ga_profile_by_name_is_the_bundled_one(tmp_path, base, name):
    from apm_cli.resources import data_path

    path = tmp_path / "x.yaml"
    path.write_text(yaml.safe_dump(mutated(base, ("ga.profile", name))))
    case = load_case(path)
    assert case.ga.profile == data_path("ga", "fast.yaml")
    assert case.ga_settings().population == 200


def test_optional_table1_fields(tmp_path, base):
    """Optional without the joint identification; with it, the wave drag's sweep and t/c
    take the documented typical values, recorded as assumed (derive-drag says so)."""
    raw = mutated(base)
    for key in ("sweep_deg", "thickness_to_chord", "mzfw_kg"):
        del raw["aircraft"][key]
    path = tmp_path / "x.yaml"
    path.write_text(yaml.safe_dump(raw))
    a = load_case(path).aircraft
    assert (a.sweep_deg, a.thickness_to_chord) == (25.0, 0.11)
    assert a.assumed == ("sweep_deg", "thickness_to_chord")
    raw["method"] = "paper"  # its polar has no wave term
    path.write_text(yaml.safe_dump(raw))
    a = load_case(path).aircraft
    assert (a.sweep_deg, a.thickness_to_chord, a.mzfw_kg) == (None, None, None)


# --- files that are not a case at all ---------------------------------------------------


def test_config_file_not_found(tmp_path):
    with pytest.raises(InputError, match=r"nope\.yaml: config file not found"):
        load_case(tmp_path / "nope.yaml")


def test_a_folder_is_not_a_config_file(tmp_path):
    with pytest.raises(InputError, match="config file not found"):
        load_case(tmp_path)


def test_invalid_yaml():
    path = FIXTURES / "invalid.yaml"
    with pytest.raises(InputError, match=r"invalid\.yaml: not valid YAML: ") as info:
        load_case(path)
    assert not isinstance(info.value, ConfigError)
    assert str(info.value).startswith(f"{path}: not valid YAML")
    assert "line 3" in str(info.value)  # the parser's position reaches the user


def _scalar_case(tmp_path):
    path = tmp_path / "scalar.yaml"
    path.write_text("just a string\n")
    return path


@pytest.mark.parametrize(("make", "kind"), [(lambda _: FIXTURES / "list.yaml", "list"),
                                            (_scalar_case, "str")])
def test_non_mapping_top_level(tmp_path, make, kind):
    path = make(tmp_path)
    with pytest.raises(ConfigError) as info:
        load_case(path)
    assert info.value.problems == [f"{path}: (top level): must be a mapping, got {kind}"]


def test_non_mapping_top_level_is_one_problem():
    path = FIXTURES / "list.yaml"
    with pytest.raises(ConfigError) as info:
        load_case(path)
    assert info.value.problems == [f"{path}: (top level): must be a mapping, got list"]


def test_empty_file_lists_the_required_top_level_keys():
    path = FIXTURES / "empty.yaml"
    with pytest.raises(ConfigError) as info:
        load_case(path)
    for key in ("aircraft", "case", "data", "engines", "schedules"):
        assert f"{path}: {key}: missing required key" in info.value.problems
    assert len(info.value.problems) == 5


def test_config_error_is_an_input_error_with_exit_code_2():
    err = ConfigError(["a: b: c", "a: d: e"])
    assert isinstance(err, InputError) and err.exit_code == 2
    assert err.problems == ["a: b: c", "a: d: e"] and str(err) == "a: b: c\na: d: e"


def test_a_removed_improved_flag_loads_with_a_one_line_warning(tmp_path, base):
    """An old case file's improved.table_rates (inert since the joint identification,
    removed in issue 22) is ignored with a note that the CLI prints, never a crash."""
    raw = mutated(base, ("improved", {"table_rates": False, "fuel_burn": True}))
    case = load_case(write(tmp_path, raw))
    assert len(case.notes) == 1 and "\n" not in case.notes[0]
    assert "improved.table_rates: removed" in case.notes[0]
    assert case.uses("joint_identification") and case.uses("fuel_burn")
