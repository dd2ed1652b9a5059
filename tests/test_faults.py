"""The faults of issue 24: each reproduced, then refused with one line or handled.

Recovery acting on a hostile manifest, two commands on one output folder, a table
overwritten while a stage reads it, wrong results that used to exit 0, internal errors
and tracebacks, and the "weak" messages that named the wrong cause. The command-level
kinds follow tests/test_bad_input.py: exit 2, exactly one line on stderr naming the
problem, no traceback, the output folder byte-identical afterwards.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import case_dict
from test_bad_input import Kit, scaled, set_, snapshot
from test_pipeline import build
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli import plausibility
from apm_cli.cli import app
from apm_cli.config import load_case
from apm_cli.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def prebuilt(tmp_path_factory) -> Path:
    return build("improved", tmp_path_factory).out


@pytest.fixture
def out(prebuilt, tmp_path) -> Path:
    o = tmp_path / "out"
    shutil.copytree(prebuilt, o)
    return o


def invoke(*args) -> object:
    return CliRunner().invoke(app, [str(a) for a in args])


def one_line(result, code: int = 2) -> str:
    assert result.exit_code == code, (result.exit_code, result.output)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output and "internal error" not in result.output
    return lines[0]


# --- 1. recovery never acts outside --out; manifests are validated ---------------------------


def _commit_folder(out: Path, stage: str, manifest: dict, files: dict[str, bytes]) -> Path:
    committed = out / f"{art.COMMIT_PREFIX}{stage}-0000abcd"
    committed.mkdir()
    for name, data in files.items():
        (committed / name).write_bytes(data)
    (committed / art.MANIFEST_NAME).write_text(json.dumps(manifest))
    return committed


def test_a_manifest_that_removes_a_file_outside_out_touches_nothing(out, tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    before = snapshot(out)
    data = b'{"evil": true}\n'
    sha = art.sha256_file(out / "thrust.json")
    committed = _commit_folder(out, "fit-thrust", {
        "stage": "fit-thrust", "files": {"thrust.json": sha}, "removed": ["../victim.txt"]},
        {"thrust.json": data})
    art.recover(out)
    assert victim.read_text() == "keep me"
    assert not committed.exists()
    assert snapshot(out) == before  # the previous set and its manifest stay


@pytest.mark.parametrize("manifest", [
    {"stage": "fit-thrust"},  # no files: was `internal error: KeyError: 'files'` forever
    {"stage": "../../evil", "files": {"thrust.json": "0" * 64}},
    {"stage": "fit-thrust", "files": {"../thrust.json": "0" * 64}},
    {"stage": "fit-thrust", "files": {"/etc/thrust.json": "0" * 64}},
    {"stage": "fit-thrust", "files": {"thrust.json": "not a sha"}},
    {"stage": "fit-drag", "files": {"thrust.json": "0" * 64}},  # not the folder's stage
    ["a list"],
], ids=["no-files", "stage-traversal", "file-traversal", "absolute", "bad-sha", "other-stage",
        "list"])
def test_an_invalid_commit_folder_is_dropped_and_commands_run_on(out, manifest):
    before = snapshot(out)
    _commit_folder(out, "fit-thrust", manifest, {"thrust.json": b"{}"})
    result = invoke("predict-climb", "--out", out, "-q")
    assert result.exit_code == 0, result.output
    assert not any(p.name.startswith(art.COMMIT_PREFIX) for p in out.iterdir())
    assert not (out.parent / "evil.json").exists()
    after = snapshot(out)
    for name in ("thrust.json", ".apm/fit-thrust.json", "drag.json", ".apm/fit-drag.json"):
        assert after[name] == before[name], name  # the previous set stays


def test_a_manifest_never_follows_a_linked_folder_out(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "victim.txt").write_text("keep me")
    out = tmp_path / "out"
    out.mkdir()
    (out / "sub").symlink_to(outside)
    _commit_folder(out, "fit-thrust", {"stage": "fit-thrust", "files": {"x.json": "0" * 64},
                                       "removed": ["sub/victim.txt"]}, {"x.json": b"{}"})
    art.recover(out)
    assert (outside / "victim.txt").read_text() == "keep me"
    assert (out / "x.json").read_bytes() == b"{}"


def test_an_installed_manifest_that_is_not_valid_counts_as_none(out):
    path = art.manifest_path(out, "fit-velocity")
    path.write_text(json.dumps({"stage": "fit-velocity", "files": {"../x": "0" * 64}}))
    line = one_line(invoke("predict-climb", "--out", out, "-q"))
    assert "velocity_climb.json: not listed in any stage manifest" in line
    assert art.manifests(out).get("fit-velocity") is None
    assert art.manifest_problem(json.loads(path.read_text())) == (
        "files: '../x' is not the name of a file of the output folder")


# --- 2. one writer per output folder --------------------------------------------------------


HOLD = ("import sys, time\nfrom apm_cli import artefacts as art\n"
        "with art.out_lock(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(60)\n")


def test_a_second_command_on_a_held_folder_refuses_with_one_line(out):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        before = snapshot(out)
        line = one_line(invoke("fit-thrust", "--out", out, "-q"))
        assert line == (f"{out}: another apm command is writing into this folder; wait for it "
                        "to finish, or give another --out")
        assert snapshot(out) == before
        with pytest.raises(InputError, match="another apm command"):
            with art.stage_outputs(out, "fit-thrust"):
                pass
    finally:
        holder.kill()
        holder.wait()
    with art.out_lock(out), art.out_lock(out):  # released with its process; re-entrant
        pass


def test_the_lock_leaves_no_file_and_no_empty_folder(tmp_path):
    out = tmp_path / "new" / "out"
    with art.out_lock(out):
        assert out.is_dir()
    assert not out.exists()
    result = invoke("derive-drag", "--out", tmp_path / "o2", "-q")
    assert "run `apm fit-thrust` first" in one_line(result)
    assert not (tmp_path / "o2").exists()


def test_a_dangling_symlink_as_out(tmp_path):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "gone")
    line = one_line(invoke("fit-thrust", "--out", link, "-q"))
    assert line == (f"--out {link}: a symbolic link to {tmp_path / 'gone'}, which does not "
                    "exist; create that folder or give another --out")


def test_dot_apm_on_another_filesystem_is_refused_before_anything_moves(tmp_path, monkeypatch):
    out = tmp_path / "out"
    (out / art.MANIFEST_DIR).mkdir(parents=True)
    real_stat = Path.stat

    def stat(self, *a, **k):
        st = real_stat(self, *a, **k)
        if self.name == art.MANIFEST_DIR:
            return os.stat_result((*st[:2], st.st_dev + 1, *st[3:]))
        return st

    monkeypatch.setattr(Path, "stat", stat)
    with pytest.raises(InputError, match=r"\.apm: on another filesystem than"):
        with art.stage_outputs(out, "fit-thrust"):
            art.write_json(out / "x.json", {})
    assert sorted(p.name for p in out.iterdir()) == [art.MANIFEST_DIR]


# --- 3. input hashes are of the bytes that were read -----------------------------------------


def test_a_table_overwritten_while_a_stage_runs_is_hashed_as_read(tmp_path, monkeypatch):
    from apm_cli import lineage, stages

    table = tmp_path / "climb.parquet"
    shutil.copy(case_dict()["data"]["climb"], table)
    first = art.sha256_file(table)
    raw = case_dict()
    raw["data"]["climb"] = str(table)
    case = load_case(Kit(tmp_path, tmp_path).text(yaml.safe_dump(raw)))
    seen = {}

    @lineage.stage("fit-altitude")
    def fake_stage(case, out):
        seen["before"] = art.read_table(case.data.climb, "climb")["time_min"].copy()
        cols = pq.read_table(table).to_pydict()
        cols["time_min"] = [t * 1.01 for t in cols["time_min"]]
        pq.write_table(pa.table(cols), table)  # someone saves the table mid-fit
        seen["after"] = art.read_table(case.data.climb, "climb")["time_min"]
        prov = art.provenance(case.path, [case.data.climb], time.time())
        art.write_json(Path(out) / "x.json", {"provenance": prov})
        return {}

    out = tmp_path / "out"
    fake_stage(case, out)
    assert art.sha256_file(table) != first
    np.testing.assert_array_equal(seen["before"], seen["after"])  # one version, the first
    prov = art.read_json(out / "x.json")["provenance"]
    assert prov["inputs"][0]["sha256"] == first
    assert prov["config"]["sha256"] == case.sha256
    assert art.read_manifest(out, "fit-altitude")["lineage"]["table.climb"] == first[:16]
    assert stages  # the real stages go through the same decorator


# --- 5. and 6.: command-level kinds ---------------------------------------------------------


def _yaml_replace(pattern: str, repl: str):
    def make(k: Kit) -> Path:
        text = yaml.safe_dump(case_dict(), sort_keys=False)
        new, n = re.subn(pattern, repl, text, count=1, flags=re.M)
        assert n == 1
        return k.text(new)
    return make


def _truth(k: Kit, change) -> Path:
    folder = k.tmp / "truth"
    shutil.copytree(ROOT / "datasets" / "b737-400" / "truth", folder)
    change(folder)
    return k.case(set_("data.truth", str(folder)))


def _drop_cd(folder: Path) -> None:
    t = pq.read_table(folder / "drag_polar.parquet")
    pq.write_table(t.drop(["cd"]), folder / "drag_polar.parquet")


def _training(*extra):
    def make(k: Kit) -> Path:
        raw = case_dict()
        raw["data"]["training"] = [*raw["data"]["training"], *extra]
        for e in raw["data"]["training"]:
            e["table"] = str(e["table"]).format(tmp=k.tmp, **raw["data"])
        return k.case(lambda r: r["data"].__setitem__("training", raw["data"]["training"]))
    return make


def _symlinked(k: Kit) -> Path:
    first = case_dict()["data"]["training"][0]["table"]
    (k.tmp / "link.parquet").symlink_to(first)
    return _training({"phase": "descent", "table": "{tmp}/link.parquet"})(k)


def _dotdot(k: Kit) -> Path:
    first = Path(case_dict()["data"]["training"][0]["table"])
    via = first.parent / ".." / first.parent.name / first.name
    return _training({"phase": "descent", "table": str(via)})(k)


def _byte_copy(k: Kit) -> Path:
    shutil.copy(case_dict()["data"]["training"][0]["table"], k.tmp / "copy.parquet")
    return _training({"phase": "descent", "table": "{tmp}/copy.parquet"})(k)


def _fifo(k: Kit) -> Path:
    path = k.tmp / "fifo.yaml"
    os.mkfifo(path)
    return path


def _folder_for(name: str):
    def make(k: Kit) -> list:
        (k.out / name).unlink()
        (k.out / name).mkdir()
        return []
    return make


def _damaged_json(name: str, drop: str):
    def make(k: Kit) -> list:
        k.edit_json(name, lambda r: {x: v for x, v in r.items() if x != drop})
        return ["--force"]
    return make


KINDS = [
    # 5: wrong results that used to exit 0
    ("rod-wrong-sign", "fit-altitude", lambda k: k.table("descent", scaled("rod_ft_min", -1)),
     ["column 'rod_ft_min': negative rates", "give the rate of descent as a positive number"]),
    ("roc-wrong-sign", "fit-altitude", lambda k: k.table("climb", scaled("roc_ft_min", -1)),
     ["column 'roc_ft_min': negative rates", "rate of climb as a positive number"]),
    ("training-via-symlink", "derive-drag", _symlinked,
     ["data.training[5].table:", "is the same file as data.training[0].table",
      "list each table once"]),
    ("training-via-dotdot", "derive-drag", _dotdot,
     ["data.training[5].table:", "the same file as data.training[0].table"]),
    ("training-repeats-primary", "derive-drag",
     _training({"phase": "descent", "table": "{descent}"}),
     ["data.training[5].table:", "is already data.descent"]),
    ("training-byte-copy", "derive-drag", _byte_copy,
     ["data.training[5].table:", "a byte-identical copy of data.training[0].table"]),
    # 6: huge numbers and values that pass "> 0"
    ("yaml-400-digit-int", "fit-thrust",
     _yaml_replace(r"^(  mtow_kg: ).*$", r"\g<1>" + "9" * 400),
     ["an integer of 400 characters", "no value here needs more than 30"]),
    ("yaml-5000-digit-int", "fit-thrust",
     _yaml_replace(r"^(  mtow_kg: ).*$", r"\g<1>" + "9" * 5000),
     ["an integer of 5000 characters"]),
    ("wing-area-1e300", "fit-thrust", lambda k: k.case(set_("aircraft.wing_area_m2", 1e300)),
     ["aircraft.wing_area_m2: 1e+300 m^2 gives a wing loading"]),
    ("wing-area-1e-300", "fit-thrust", lambda k: k.case(set_("aircraft.wing_area_m2", 1e-300)),
     ["aircraft.wing_area_m2:", "outside a transport's 150 .. 1000"]),
    ("wing-area-ft2", "fit-thrust", lambda k: k.case(set_("aircraft.wing_area_m2", 980.0)),
     ["is it in ft^2? 980 ft^2 = 91.045 m^2"]),
    ("takeoff-thrust-1e300", "fit-thrust",
     lambda k: k.case(set_("engines.takeoff_thrust_lbf", 1e300)),
     ["engines.takeoff_thrust_lbf:", "thrust-to-weight 0.12 .. 0.6"]),
    ("takeoff-thrust-1", "fit-thrust", lambda k: k.case(set_("engines.takeoff_thrust_lbf", 1)),
     ["engines.takeoff_thrust_lbf: 2 x 1 lbf"]),
    ("takeoff-thrust-kn", "fit-thrust",
     lambda k: k.case(set_("engines.takeoff_thrust_lbf", 97.9)),
     ["is it in kN? 97.9 kN = 22008.8 lbf"]),
    ("reference-thrust-kn", "fit-thrust",
     lambda k: k.case(set_("engines.reference_engine.takeoff_thrust_lbf", 205.3)),
     ["engines.reference_engine.takeoff_thrust_lbf:", "is it in kN? 205.3 kN = 46153.3 lbf"]),
    ("one-engine-on-a-trijet", "fit-thrust", lambda k: k.case(lambda r: (
        set_("aircraft.mtow_kg", 2 * 68000)(r), set_("aircraft.mzfw_kg", 2 * 53000)(r),
        set_("aircraft.wing_area_m2", 2 * 91.04)(r), set_("engines.count", 1)(r))),
     ["engines.takeoff_thrust_lbf: 1 x", "outside a transport's take-off thrust-to-weight "
      "0.12 .. 0.6", "is engines.count right (3 would fit)?"]),
    ("bounds-1e300", "fit-thrust",
     lambda k: k.case(set_("models.thrust.bounds", [-1e300, 1e300])),
     ["models.thrust.bounds: [-1e+300, 1e+300] is beyond +-1000", "normalised units"]),
    ("rating-breaks-twice", "fit-thrust",
     lambda k: k.case(set_("engines.rating_breaks_ft", [30000, 30000])),
     ["engines.rating_breaks_ft: 30000 ft is listed twice"]),
    ("mtow-in-lb", "fit-thrust", lambda k: k.case(lambda r: (
        set_("aircraft.mtow_kg", 150000)(r), set_("aircraft.mzfw_kg", 117000)(r))),
     ["aircraft.wing_area_m2:", "or is aircraft.mtow_kg in lb?"]),
    ("descent-weight-in-t", "fit-thrust", lambda k: k.case(set_("descent.weight_kg", 50)),
     ["descent.weight_kg: 50 kg is outside", "is it in t? 50 t = 50000 kg"]),
    ("thrust-all-zero", "fit-thrust", lambda k: k.table("thrust", scaled("thrust_lbf", 0.0)),
     ["column 'thrust_lbf': the largest thrust is 0 lbf", "give lbf per engine"]),
    ("thrust-in-kn", "fit-thrust", lambda k: k.table("thrust", scaled("thrust_lbf", 0.0044482)),
     ["the largest thrust is", "(or a column thrust_n)"]),
    ("thrust-uint64-max", "fit-thrust", lambda k: k.table(
        "thrust", lambda c: {**c, "thrust_lbf": pa.array([2**64 - 1] * len(c["thrust_lbf"]),
                                                        pa.uint64())}),
     ["column 'thrust_lbf'", "1.84467e+19 lbf is more than 1.5 x"]),
    ("truth-without-cd", "derive-drag", lambda k: _truth(k, _drop_cd),
     ["drag_polar.parquet: missing column(s) cd of a truth drag_polar table"]),
    ("truth-is-a-file", "derive-drag",
     lambda k: k.case(set_("data.truth", str(k.text("x", "truth.parquet")))),
     ["truth.parquet: data.truth in", "is a file; give the folder"]),
    ("artefact-thrust-json-a-folder", "derive-drag", _folder_for("thrust.json"),
     ["thrust.json: is not a file", "rerun `apm fit-thrust`"]),
    ("artefact-fuel-json-damaged", "predict-climb", _damaged_json("fuel.json", "climb"),
     ["fuel.json: not a fit-fuel artefact this version can read (missing key 'climb')"]),
    ("artefact-identification-damaged", "predict-descent",
     _damaged_json("identification.json", "idle_values"),
     ["identification.json: not a derive-drag artefact this version can read",
      "'idle_values'"]),
    # weak: messages that named the wrong cause
    ("climb-time-in-seconds", "fit-altitude",
     lambda k: k.table("climb", scaled("time_min", 60.0)),
     ["altitude change per minute is 0.0167 x", "are the times in seconds? name the column "
      "time_s"]),
    ("climb-time-in-hours", "fit-altitude",
     lambda k: k.table("climb", scaled("time_min", 1 / 60)), ["are the times in hours?"]),
    ("climb-schedule-wrong", "fit-altitude",
     lambda k: k.case(lambda r: (set_("schedules.climb.cas_kt", 220)(r),
                                 set_("schedules.climb.mach", 0.6)(r))),
     ["tas_kt differs from the climb schedule's TAS", "is schedules.climb in",
      "the schedule the table was flown on?"]),
    ("climb-table-as-descent", "fit-altitude", lambda k: k.case(
        set_("data.descent", case_dict()["data"]["climb"])),
     ["climb.parquet: 11 descents in one table", "or a climb table?",
      "data.descent is one descent: split the file"]),
    ("weight-lb-holding-kg", "fit-altitude", lambda k: k.table("climb", lambda c: {
        **{n: v for n, v in c.items() if n != "weight_kg"}, "weight_lb": c["weight_kg"]}),
     ["the numbers are kg: name the column weight_kg, not weight_lb"]),
    ("weight-kg-holding-lb", "fit-altitude",
     lambda k: k.table("climb", scaled("weight_kg", 1 / 0.45359237)),
     ["the numbers are lb: name the column weight_lb"]),
    ("altitude-beyond-atmosphere", "fit-thrust", lambda k: k.table(
        "thrust", lambda c: {**c, "altitude_ft": [a + 40000 for a in c["altitude_ft"]]}),
     ["thrust.parquet: column 'altitude_ft':", "outside the atmosphere model's"]),
    ("thrust-single-mach", "fit-thrust", lambda k: k.table(
        "thrust", lambda c: {n: [v for v, m in zip(c[n], c["mach"], strict=True) if m == 0.4]
                             for n in c}),
     ["thrust.parquet: column 'mach': 1 Mach number(s) (0.4)", "needs at least 3"]),
    ("climb-weights-1e-7-apart", "fit-altitude", lambda k: k.table("climb", lambda c: {
        **c, "weight_kg": [w + (1e-7 if i % 2 else 0.0) for i, w in enumerate(c["weight_kg"])]}),
     ["column 'weight_kg': initial weights", "differ by less than 1 kg"]),
    ("config-a-fifo", "fit-thrust", lambda k: ["--config", _fifo(k)],
     ["fifo.yaml: not a regular file (a device or a pipe)"]),
    ("config-dev-zero", "fit-thrust", lambda k: ["--config", "/dev/zero"],
     ["/dev/zero: not a regular file"]),
    ("case-name-too-long", "fit-thrust", lambda k: k.case(set_("case", "a" * 300)),
     ["case: must be at most 64 characters"]),
]


@pytest.mark.parametrize(("kind", "stage", "make", "words"), KINDS, ids=[k[0] for k in KINDS])
def test_fault_exits_2_with_one_line_and_changes_nothing(out, tmp_path, kind, stage, make,
                                                         words):
    kit = Kit(tmp_path, out)
    made = make(kit)
    args = ([] if made is None else
            [str(a) for a in (made if isinstance(made, list) else ["--config", made])])
    if "--config" not in args:
        args += ["--config", str(kit.case())]
    before = snapshot(out)
    message = one_line(invoke(stage, *args, "--out", out, "-q"))
    assert len(message) < 600, message
    for word in words:
        assert word.format(tmp=tmp_path) in message, (word, message)
    assert snapshot(out) == before


def test_the_bundled_cases_pass_every_limit():
    for name in ("b737-400.yaml", "a320.yaml", "b737-alt-thrust.yaml"):
        case = load_case(ROOT / "configs" / name)
        assert plausibility.check_case(case) == []
        assert plausibility.check_tables(case, ["thrust", "climb", "descent", "training"]) == []


def test_one_engine_on_a_twin_is_a_warning_naming_the_count(tmp_path):
    """A take-off thrust-to-weight of 0.147 (the B737 with engines.count 1) is no
    transport's, but a maximum-climb figure given as take-off thrust reads the same: a
    warning with both causes, not a refusal (the identification's thrust correction
    would absorb it silently)."""
    raw = case_dict()
    raw["engines"]["count"] = 1
    case = load_case(Kit(tmp_path, tmp_path).case(lambda r: r.update(raw)))
    [warning] = plausibility.check_case(case)
    assert warning.startswith("engines.takeoff_thrust_lbf: 1 x 22000 lbf is 0.147 x the weight")
    assert "is engines.count right (2 would fit)?" in warning and "max_climb" in warning


def test_a_schedule_a_few_percent_off_is_a_warning(tmp_path):
    raw = case_dict()
    raw["schedules"]["climb"]["cas_kt"] = 295  # the table was flown at 280
    case = load_case(Kit(tmp_path, tmp_path).case(lambda r: r.update(raw)))
    warnings = plausibility.check_tables(case, ["climb"])
    assert len(warnings) == 1, warnings
    assert "tas_kt differs from the climb schedule's TAS at its altitudes by" in warnings[0]
    assert "is schedules.climb in" in warnings[0]


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no SIGHUP here")
def test_sighup_cleans_up_like_sigterm(out, tmp_path):
    profile = tmp_path / "slow.yaml"
    profile.write_text("population: 400\ngenerations: 4000\nruns: 4\nstall_generations: 0\n")
    before = snapshot(out)
    apm = Path(sys.executable).with_name("apm")
    proc = subprocess.Popen([str(apm), "fit-thrust", "--config",
                             str(Kit(tmp_path, out).case()), "--out", str(out), "-q",
                             "--profile", str(profile), "--workers", "1"],
                            stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "terminated: this stage wrote nothing" in err
    assert not any(p.name.startswith(art.STAGING_PREFIX) for p in out.iterdir())
    assert snapshot(out) == before


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no SIGHUP here")
def test_a_hangup_of_the_whole_process_group_leaves_no_resource_tracker_noise(out, tmp_path):
    """A closed terminal sends SIGHUP to every process of its group: the GA pool's helper
    processes (forkserver, resource tracker) must outlive it so the owner cleans up; they
    used to die first and print 'resource_tracker: process died unexpectedly' and
    KeyError tracebacks."""
    profile = tmp_path / "slow.yaml"
    profile.write_text("population: 400\ngenerations: 4000\nruns: 4\nstall_generations: 0\n")
    apm = Path(sys.executable).with_name("apm")
    proc = subprocess.Popen([str(apm), "fit-thrust", "--config",
                             str(Kit(tmp_path, out).case()), "--out", str(out), "-q",
                             "--profile", str(profile), "--workers", "2"],
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    deadline = time.monotonic() + 60  # until the GA pool runs (its helpers started)
    while time.monotonic() < deadline and proc.poll() is None and not (
            children.exists() and children.read_text().split()):
        time.sleep(0.2)
    time.sleep(2.0)
    os.killpg(proc.pid, signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    time.sleep(1.0)  # the helpers' own shutdown messages would come after the owner's
    assert proc.returncode == 143, err
    assert "resource_tracker" not in err and "Traceback" not in err, err


# --- CSV dialects and Parquet oddities -------------------------------------------------------

THRUST_CSV = ("mach,altitude_ft,thrust_lbf\n0.2,0,40000\n0.4,0,38000\n0.2,10000,30000\n"
              "0.4,10000,29000.5\n")


def _csv(tmp_path, data: bytes, name="t.csv") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


@pytest.mark.parametrize(("data", "words"), [
    (THRUST_CSV.replace(",", ";").encode(),
     ["line 1: fields separated by ';'", "apm reads UTF-8 CSV with ',' between fields and '.' "
      "for decimals"]),
    (THRUST_CSV.replace("29000.5", "29000,5").encode(),
     ["row 4: 4 fields under a header of 3 (decimal commas, e.g. 1,5?)"]),
    (("sep=;\n" + THRUST_CSV.replace(",", ";")).encode(), ["line 1: sep=; (fields separated by"]),
    (THRUST_CSV.encode("utf-16"), ["UTF-16 text", "save it as 'CSV UTF-8'"]),
    (THRUST_CSV.encode("utf-16-le"), ["UTF-16 text"]),
    ((THRUST_CSV + "0.6,0,35000 # Mach \xe9\n").encode("latin-1"),
     ["line 6: byte 0xe9 is not UTF-8 (Latin-1 or Windows-1252 text?)"]),
], ids=["semicolons", "decimal-comma", "sep-semicolon", "utf-16", "utf-16-no-bom", "latin-1"])
def test_a_csv_dialect_is_named_with_what_is_expected(tmp_path, data, words):
    path = _csv(tmp_path, data)
    with pytest.raises(InputError) as info:
        art.read_table(path, "thrust")
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    for word in words:
        assert word in message, (word, message)


@pytest.mark.parametrize("data", [
    ("sep=,\n" + THRUST_CSV).encode(), ("\ufeff" + THRUST_CSV).encode("utf-8"),
    ("\ufeffsep=,\r\n" + THRUST_CSV.replace("\n", "\r\n")).encode("utf-8"),
], ids=["excel-sep-line", "utf-8-bom", "bom-sep-crlf"])
def test_excel_sep_line_and_utf8_bom_are_accepted(tmp_path, data):
    expected = art.read_table(_csv(tmp_path, THRUST_CSV.encode(), "plain.csv"), "thrust")
    got = art.read_table(_csv(tmp_path, data), "thrust")
    assert got.keys() == expected.keys()
    for k in expected:
        np.testing.assert_array_equal(got[k], expected[k])


def test_duplicate_parquet_column_names_are_named(tmp_path):
    path = tmp_path / "t.parquet"
    t = pa.Table.from_arrays([pa.array([0.2]), pa.array([0.0]), pa.array([1.0]),
                              pa.array([2.0])], names=["mach", "altitude_ft", "thrust_lbf",
                                                       "thrust_lbf"])
    pq.write_table(t, path)
    with pytest.raises(InputError, match=re.escape(
            f"{path}: column 'thrust_lbf' appears more than once; keep one")):
        art.read_table(path, "thrust")


def test_a_uint64_column_reads_as_its_nearest_float(tmp_path):
    path = tmp_path / "t.parquet"
    pq.write_table(pa.table({"mach": pa.array([0, 1], pa.uint64()),
                             "altitude_ft": [0.0, 0.0],
                             "thrust_lbf": pa.array([2**64 - 1, 5], pa.uint64())}), path)
    assert sorted(art.read_table(path, "thrust")["thrust_lbf"].tolist()) == [5.0, 2.0**64]


def test_paper_method_with_time_0_names_the_file(prebuilt, tmp_path):
    kit = Kit(tmp_path, prebuilt)
    case = kit.table("climb", lambda c: {**c, "time_min": [
        0.0 if i == 0 else t for i, t in enumerate(c["time_min"])]})
    out = tmp_path / "paper"
    line = one_line(invoke("fit-altitude", "--config", case, "--out", out, "--method", "paper",
                           "-q"))
    assert line.startswith(f"{tmp_path / 'climb.parquet'}: column 'time_min', at 10000 ft: "
                           "time 0; the paper's altitude model (Eq. 14) has ln t")
    assert not out.exists()


# --- scenario files: names and start masses --------------------------------------------------

SCENARIO = {"name": "s1", "phase": "climb",
            "schedule": {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 280,
                         "mach": 0.74},
            "start": {"altitude_ft": 10000, "weights_kg": [50000]},
            "levels_ft": {"from": 10000, "to": 30000, "step": 1000}}


@pytest.mark.parametrize(("change", "words"), [
    ({"name": "a" * 300}, ["scenario #1: name: must be a file-name-safe word", "at most 64"]),
    ({"name": "s1\nsecond line"}, ["scenario #1: name: must be a file-name-safe word"]),
    ({"start": {"weights_kg": [200000]}},
     ["scenario s1: start.weights_kg: 200000 kg is outside what a Boeing"]),
    ({"start": {"weights_kg": [1e-9]}}, ["scenario s1: start.weights_kg: 1e-09 kg is outside"]),
    ({"start": {"weights_kg": [50000, 50000]}},
     ["scenario s1: start.weights_kg: 50000 kg is listed twice"]),
], ids=["300-char-name", "newline-in-name", "200-t", "1e-9-kg", "twice"])
def test_a_bad_scenario_name_or_start_mass_is_one_line(tmp_path, change, words):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump({"scenarios": [{**SCENARIO, **change}]}, sort_keys=False))
    line = one_line(invoke("predict-climb", "--config", ROOT / "configs" / "b737-400.yaml",
                           "--out", tmp_path / "out", "--scenario", f, "-q"))
    assert line.startswith(f"{f}: "), line
    for word in words:
        assert word in line, (word, line)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("where", ["scenario", "profile"])
def test_a_huge_integer_in_a_scenario_file_or_profile_is_one_line(tmp_path, where):
    config = ROOT / "configs" / "b737-400.yaml"
    if where == "scenario":
        f = tmp_path / "s.yaml"
        f.write_text(yaml.safe_dump({"scenarios": [SCENARIO]}, sort_keys=False).replace(
            "to: 30000", "to: " + "9" * 5000))
        args = ["predict-climb", "--scenario", f]
    else:
        f = tmp_path / "p.yaml"
        f.write_text("population: " + "9" * 400 + "\n")
        args = ["fit-thrust", "--profile", f]
    line = one_line(invoke(*args, "--config", config, "--out", tmp_path / "out", "-q"))
    assert line.startswith(f"{f}: line "), line
    assert "characters; no value here needs more than 30" in line


def test_a_damaged_scenario_summary_is_named_not_dropped(tmp_path):
    from apm_cli.report import offtable
    from apm_cli.report._io import Run

    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "summary.json").write_text('{"scenarios": [')
    found, notes = offtable.summaries([Run(tmp_path, "improved", "")])
    assert found == []  # left out, and said: the report prints the notes
    [note] = notes
    assert note.startswith("improved: scenario results left out: ") and "summary.json" in note


def test_a_bad_executor_names_the_option(tmp_path):
    line = one_line(invoke("fit-thrust", "--config", ROOT / "configs" / "b737-400.yaml",
                           "--out", tmp_path / "out", "--executor", "ray", "-q"))
    assert line == "--executor: must be one of local, dask, got 'ray'"


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
def test_stdout_full_after_the_stage_committed_says_so(out):
    apm = Path(sys.executable).with_name("apm")
    with open("/dev/full", "w") as full:
        proc = subprocess.run([str(apm), "predict-climb", "--out", str(out), "--json"],
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    [line] = proc.stderr.strip().splitlines()
    assert line == (f"cannot write the command's output (No space left on device); the files "
                    f"in {out} are complete (each stage writes all or nothing)")
    assert art.read_parquet(out / "climb_prediction.parquet")[0]["time_pred_min"].size == 297


def test_a_stage_shows_and_records_the_table_warnings(tmp_path):
    from apm_cli import lineage

    raw = case_dict()
    raw["schedules"]["climb"]["cas_kt"] = 295
    case = load_case(Kit(tmp_path, tmp_path).case(lambda r: r.update(raw)))

    @lineage.stage("fit-altitude")
    def fake_stage(case, out):
        art.write_json(Path(out) / "x.json", {})
        return {"warnings": ["its own"]}

    summary = fake_stage(case, tmp_path / "out")
    assert len(summary["warnings"]) == 2 and summary["warnings"][1] == "its own"
    assert "tas_kt differs from the climb schedule's TAS" in summary["warnings"][0]
    assert art.read_manifest(tmp_path / "out", "fit-altitude")["warnings"] == \
        summary["warnings"][:1]


@pytest.mark.slow
def test_two_runs_on_one_folder_then_a_plain_run_finishes(tmp_path):
    """Issue 24's race: a second `apm run --seed 7` while the first runs refuses at once,
    and a plain `apm run` afterwards only skips."""
    apm = Path(sys.executable).with_name("apm")
    out = tmp_path / "out"
    config = ROOT / "configs" / "b737-400.yaml"
    first = subprocess.Popen([str(apm), "run", "--config", str(config), "--out", str(out),
                              "--method", "improved", "-q"], stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (out / "thrust.json").exists() and time.time() < deadline:
        time.sleep(0.2)
    second = invoke("run", "--config", config, "--out", out, "--method", "improved", "--seed",
                    "7", "-q")
    _, err = first.communicate(timeout=900)
    assert first.returncode == 0, err
    assert one_line(second) == (f"{out}: another apm command is writing into this folder; "
                                "wait for it to finish, or give another --out")
    again = invoke("run", "--config", config, "--out", out, "--method", "improved", "--json")
    assert again.exit_code == 0, again.output
    stages = json.loads(again.stdout)["stages"]
    assert stages and all(s["status"] == "skipped" for s in stages), stages


def test_a_non_ascii_path_under_the_c_locale_prints_as_its_bytes(tmp_path):
    folder = tmp_path / "caf\u00e9"
    folder.mkdir()
    env = {**os.environ, "LC_ALL": "C", "PYTHONCOERCECLOCALE": "0", "PYTHONUTF8": "0"}
    apm = Path(sys.executable).with_name("apm")
    proc = subprocess.run([str(apm), "fit-thrust", "--config", str(folder / "case.yaml"),
                           "--out", str(tmp_path / "out"), "-q"], env=env, capture_output=True,
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"{folder}/case.yaml: config file not found".encode()
