"""Reading one pipeline's artefacts for the report, and atomic text/PNG writes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import artefacts as art
from .. import lineage

# The stage that writes each artefact, for the "run `apm ...` first" remedy.
PRODUCED_BY = {
    "thrust.json": "fit-thrust",
    "thrust_residuals.parquet": "fit-thrust",
    "thrust_history.parquet": "fit-thrust",
    "altitude_climb.json": "fit-altitude",
    "altitude_descent.json": "fit-altitude",
    "altitude_climb_residuals.parquet": "fit-altitude",
    "altitude_descent_residuals.parquet": "fit-altitude",
    "altitude_history.parquet": "fit-altitude",
    "velocity_climb.json": "fit-velocity",
    "velocity_descent.json": "fit-velocity",
    "velocity_climb_residuals.parquet": "fit-velocity",
    "velocity_descent_residuals.parquet": "fit-velocity",
    "velocity_history.parquet": "fit-velocity",
    "drag_points.parquet": "derive-drag",
    "identification.json": "derive-drag",
    "drag.json": "fit-drag",
    "drag_fit.parquet": "fit-drag",
    "drag_history.parquet": "fit-drag",
    "fuel.json": "fit-fuel",
    "fuel_residuals.parquet": "fit-fuel",
    "fuel_history.parquet": "fit-fuel",
    "climb_prediction.parquet": "predict-climb",
    "climb_errors.json": "predict-climb",
    "descent_prediction.parquet": "predict-descent",
    "descent_errors.json": "predict-descent",
    "throttle_history.parquet": "predict-descent",
}

HISTORY_FILES = ("thrust_history.parquet", "altitude_history.parquet",
                 "velocity_history.parquet", "drag_history.parquet",
                 "throttle_history.parquet", "fuel_history.parquet")


class Run:
    """The artefacts of one pipeline (``method``) in the folder ``out``, read on demand.
    ``stage_args``: the remedy's extra arguments (``"--method paper --out build/x/paper"``);
    ``label``: the report's column, ``improved``, ``paper`` or ``paper-ga`` (the paper
    method fitted by the paper's GA) [default: ``method``]."""

    TITLES = {"improved": "improved method",
              "paper": "paper method (case's GA profile)",
              "paper-ga": "paper method, paper's GA"}

    def __init__(self, out: Path, method: str, stage_args: str = "", label: str | None = None,
                 case=None):
        self.out = Path(out)
        self.method = method
        self.stage_args = stage_args
        self.label = label or method
        self.case = case  # with ``method``: the artefacts' lineage is checked against it
        self._cache: dict[str, object] = {}

    @property
    def title(self) -> str:
        return self.TITLES.get(self.label, self.label)

    def _check(self, name: str) -> None:
        lineage.check(self.case, self.out / name, self._produced_by(name))

    def _produced_by(self, name: str) -> str:
        stage = PRODUCED_BY.get(name, "")
        return f"{stage} {self.stage_args}".strip()

    def json(self, name: str) -> dict:
        if name not in self._cache:
            self._check(name)
            self._cache[name] = art.read_json(self.out / name, self._produced_by(name))
        return self._cache[name]

    def parquet(self, name: str) -> dict[str, np.ndarray]:
        if name not in self._cache:
            self._check(name)
            self._cache[name] = art.read_parquet(self.out / name, self._produced_by(name))[0]
        return self._cache[name]

    def optional_parquet(self, name: str) -> dict[str, np.ndarray] | None:
        """A Parquet artefact that not every configuration writes (GA histories)."""
        return self.parquet(name) if (self.out / name).exists() else None

    @property
    def selected_polar(self) -> str:
        return self.json("drag.json")["selected"]


def write_text(path: Path, text: str) -> Path:
    return art.write_bytes(path, text.encode("utf-8"))


def remove_stale(folder: Path, keep: set[str], pattern: str = "*.png") -> None:
    """Remove files of an earlier report that this one no longer produces."""
    if not folder.is_dir():
        return
    for p in folder.glob(pattern):
        if p.name not in keep:
            try:
                os.unlink(p)
            except FileNotFoundError:
                pass
