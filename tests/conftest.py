"""Shared test fixtures: the session-cached pipeline builds and case-file helpers.

The builds run every stage of the bundled B737-400 case once per method per
session (the GA with the case's fast profile), improved into ``<tmp>/b737-400``
and paper into ``<tmp>/b737-400/paper``: the layout ``make all`` writes, so
the report and its Table 2 check run on them as they do on ``build/``.

Tiers: ``make test`` runs ``pytest -m "not slow"``; ``make test-slow`` installs
the optional extras and runs ``pytest -m slow``. A test that needs an optional
extra (marked ``datasets``, ``dask`` or ``numba``) is slow by definition here, so that the
fast tier behaves the same whether or not the extras happen to be installed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from apm_cli import run
from apm_cli.config import Case, load_case

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
CONFIG = CONFIGS / "b737-400.yaml"
TABLE2 = ROOT / "datasets" / "paper" / "table2.yaml"
METHODS = ("improved", "paper")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if any(item.get_closest_marker(m) for m in ("datasets", "dask", "numba")):
            item.add_marker(pytest.mark.slow)


# --- the session-cached builds ---------------------------------------------------------


@dataclass
class Build:
    """One method's artefacts and the summaries its stages returned."""

    case: Case
    out: Path
    summary: dict[str, dict]


_BUILDS: dict[str, Build] = {}


def case_for(method: str) -> Case:
    return dataclasses.replace(load_case(CONFIG), method=method)


def build_root(tmp_path_factory) -> Path:
    """The improved build's folder; the paper build is its ``paper/`` subfolder."""
    root = tmp_path_factory.getbasetemp() / "builds" / "b737-400"
    root.mkdir(parents=True, exist_ok=True)
    return root


def build(method: str, tmp_path_factory) -> Build:
    """Run every stage of ``method`` once per session; later calls reuse it."""
    if method not in _BUILDS:
        case = case_for(method)
        out = build_root(tmp_path_factory)
        if method != "improved":
            out = out / method
            out.mkdir(exist_ok=True)
        _BUILDS[method] = Build(case, out, run_stages(case, out))
    return _BUILDS[method]


def run_stages(case: Case, out: Path) -> dict[str, dict]:
    """Every stage of ``case`` into ``out`` through the library; {stage: summary}."""
    return run.run_stages(case, out)


def table2() -> dict[str, dict]:
    """The paper's Table 2 rows by name."""
    return {r["name"]: r for r in yaml.safe_load(TABLE2.read_text())["rows"]}


@pytest.fixture(scope="session", params=METHODS)
def any_build(request, tmp_path_factory) -> Build:
    return build(request.param, tmp_path_factory)


@pytest.fixture(scope="session")
def both(tmp_path_factory) -> dict[str, Build]:
    return {m: build(m, tmp_path_factory) for m in METHODS}


@pytest.fixture(scope="session")
def improved(tmp_path_factory) -> Build:
    """The improved method's build."""
    return build("improved", tmp_path_factory)


@pytest.fixture(scope="session")
def paper_method(tmp_path_factory) -> Build:
    return build("paper", tmp_path_factory)


@pytest.fixture(scope="module")
def case() -> Case:
    """The bundled B737-400 case (modules may define their own ``case``)."""
    return load_case(CONFIG)


@pytest.fixture(scope="module")
def reference(case):
    """The case's scaled reference engine, fitted by plain least squares."""
    from apm_cli import identify

    return identify.reference_thrust_model(case)


# --- case files --------------------------------------------------------------------------

# A GA light enough for a few seconds per pipeline, for tests about the orchestration (run
# ledgers, hashes, the report), not about how well the GA converges.
LIGHT_PROFILE = {
    "variant": "improved", "solver": "ga", "population": 40, "generations": 200, "runs": 1,
    "bits": 20, "tournament_size": 2, "crossover": "two-point", "crossover_rate": 0.85,
    "mutation_rate": 0.02, "elites": 1, "seed": 0, "workers": 1, "stall_generations": 30,
}


def light_profile(folder: Path) -> Path:
    """``folder/light.yaml``: :data:`LIGHT_PROFILE` as a GA profile file."""
    path = folder / "light.yaml"
    path.write_text(yaml.safe_dump(LIGHT_PROFILE))
    return path



def absolute_data(data: dict, base: Path = CONFIGS) -> dict:
    """A case's ``data:`` section with every path (``data.training`` tables included) made
    absolute against ``base``, in place; returns it."""
    for key, value in data.items():
        if key == "training":
            for entry in value:
                entry["table"] = str((base / entry["table"]).resolve())
        else:
            data[key] = str((base / value).resolve())
    return data


def case_dict(name: str = "b737-400.yaml") -> dict:
    """A bundled case with its relative paths (relative to configs/) made absolute, so
    that a copy written anywhere reads the same data and GA profile."""
    raw = yaml.safe_load((CONFIGS / name).read_text())
    absolute_data(raw["data"])
    raw["ga"]["profile"] = str((CONFIGS / raw["ga"]["profile"]).resolve())
    return raw


def write_case(folder: Path, raw: dict, name: str = "case.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path
