"""GA settings: a frozen dataclass validated from a YAML profile (configs/ga/*.yaml)."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apm_cli.errors import ConfigError, InputError
from apm_cli.yamlfile import load_yaml

VARIANTS = ("paper", "improved")
SOLVERS = ("ga", "lsq")
CROSSOVERS = ("two-point", "uniform")
EXECUTORS = ("local", "dask")


@dataclass(frozen=True)
class GASettings:
    """Settings of one GA fit (best of ``runs`` independent runs); what each field means,
    and its default: docs/data.md, "GA profiles"."""

    variant: str = "improved"
    solver: str = "ga"
    population: int = 200
    generations: int = 2000
    runs: int = 2
    bits: int = 20
    tournament_size: int = 2
    crossover_rate: float = 0.85
    mutation_rate: float | None = None
    elites: int = 1
    seed: int = 0
    workers: int | None = None
    crossover: str = "two-point"
    refresh: int = 5
    learn_fraction: float = 0.3
    window_sigmas: float = 4.0
    learn_rate: float = 0.6
    min_scale: float = 1e-13
    stall_generations: int = 0
    executor: str = "local"
    scheduler: str | None = None

    @classmethod
    def from_mapping(cls, mapping: Any, where: str) -> GASettings:
        """Validate ``mapping`` (e.g. a parsed YAML profile) into settings.

        Every problem is collected and raised at once as a
        :class:`~apm_cli.errors.ConfigError`, one message per problem, each
        ``"<where>: <key>: <problem>, got <value>"``.
        """
        if not isinstance(mapping, dict):
            raise ConfigError(
                [f"{where}: must be a mapping of GA settings, got {type(mapping).__name__}"]
            )
        valid = [f.name for f in dataclasses.fields(cls)]
        problems: list[str] = []
        values: dict[str, Any] = {}
        for key, value in mapping.items():
            if key not in valid:
                problems.append(
                    f"{where}: {key}: unknown key (valid: {', '.join(valid)}), got {value!r}"
                )
                continue
            problem = _check(str(key), value)
            if problem is None:
                values[key] = float(value) if key in _FLOATS and value is not None else value
            else:
                problems.append(f"{where}: {key}: {problem}, got {value!r}")
        if not problems:
            merged = dataclasses.replace(cls(), **values)
            for key, problem in _cross_checks(merged):
                problems.append(f"{where}: {key}: {problem}, got {getattr(merged, key)!r}")
        if problems:
            raise ConfigError(problems)
        return dataclasses.replace(cls(), **values)

    def replace(self, **changes: Any) -> GASettings:
        """A copy with ``changes`` applied, validated like a profile."""
        merged = self.to_dict()
        merged.update(changes)
        return GASettings.from_mapping(merged, where="GASettings.replace")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form, recorded in every artefact."""
        return dataclasses.asdict(self)

    @property
    def solver_name(self) -> str:
        """``"lsq"``, ``"ga-paper"`` or ``"ga-improved"``."""
        return "lsq" if self.solver == "lsq" else f"ga-{self.variant}"


def worker_count(workers: int | None) -> int:
    """The processes ``workers`` asks for: ``None`` is one per core."""
    return workers if workers is not None else (os.cpu_count() or 1)


def load_profile(path: str | Path) -> GASettings:
    """Read a GA profile (YAML mapping of :class:`GASettings` fields)."""
    from ..resources import profile_names, resolve_profile

    path = resolve_profile(path)
    if not path.is_file():
        raise InputError(
            f"{path}: GA profile not found; give a file or a bundled profile's name: "
            f"{', '.join(profile_names())}"
        )
    mapping = load_yaml(path, "GA profile")
    return GASettings.from_mapping({} if mapping is None else mapping, where=str(path))


_FLOATS = {
    "crossover_rate", "mutation_rate", "learn_fraction", "window_sigmas", "learn_rate", "min_scale",
}


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    return (_is_int(value) or isinstance(value, float)) and math.isfinite(value)


def _check(key: str, value: Any) -> str | None:
    """The problem with one value, or None."""
    choices = {
        "variant": VARIANTS, "solver": SOLVERS, "crossover": CROSSOVERS, "executor": EXECUTORS,
    }
    if key in choices:
        if not isinstance(value, str):
            return "must be a string"
        if value not in choices[key]:
            return f"must be one of {', '.join(choices[key])}"
        return None
    if key == "scheduler":
        if value is None:
            return None
        if not isinstance(value, str) or not value.strip():
            return "must be a Dask scheduler address such as 'tcp://host:8786', or null"
        if any(c.isspace() for c in value):
            return "must be a Dask scheduler address (no spaces), such as 'tcp://host:8786'"
        return None
    minimum = {
        "population": 2,
        "generations": 1,
        "runs": 1,
        "bits": 2,
        "tournament_size": 1,
        "elites": 0,
        "seed": 0,
        "workers": 1,
        "refresh": 1,
        "stall_generations": 0,
    }
    if key in minimum:
        if value is None and key == "workers":
            return None
        if not _is_int(value):
            return "must be an integer"
        if value < minimum[key]:
            return f"must be >= {minimum[key]}"
        if key == "bits" and value > 30:
            return "must be <= 30 (genes are packed in uint32 words)"
        return None
    if value is None and key == "mutation_rate":
        return None
    if not _is_real(value):
        return "must be a finite number"
    if key in ("crossover_rate", "mutation_rate") and not 0.0 <= value <= 1.0:
        return "must be in [0, 1]"
    if key == "learn_fraction" and not 0.0 < value <= 1.0:
        return "must be in (0, 1]"
    if key == "window_sigmas" and not value > 0.0:
        return "must be > 0"
    if key == "learn_rate" and not 0.0 <= value <= 1.0:
        return "must be in [0, 1]"
    if key == "min_scale" and not 0.0 <= value < 1.0:
        return "must be in [0, 1)"
    return None


def _cross_checks(s: GASettings) -> list[tuple[str, str]]:
    problems = []
    if s.elites >= s.population:
        problems.append(("elites", f"must be < population ({s.population})"))
    if s.tournament_size > s.population:
        problems.append(("tournament_size", f"must be <= population ({s.population})"))
    if s.scheduler is not None and s.executor != "dask":
        problems.append(("scheduler", f"needs executor dask (executor is {s.executor!r})"))
    return problems
