"""Rebuild several cases in one go, every GA fit on the same executor.

:func:`run_fleet` loads every config first (so a typo in the last one fails
before any fitting), then runs every stage of ``apm run`` (``run.STAGES``, none
skipped) of each case, for each method, into the folders ``make`` uses. With
``executor="dask"`` one Dask client (and, without ``scheduler``, one local
cluster) serves the whole fleet.

Command line (``make fleet`` calls it)::

    python -m apm_cli.fleet CONFIG... [--executor local|dask] [--scheduler ADDR]
                                      [--workers N] [--out DIR] [--quiet]

The library part never imports rich; only :class:`_Display` does, lazily.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from apm_cli import run
from apm_cli.config import METHODS, Case, load_case
from apm_cli.errors import ApmError, InputError
from apm_cli.ga import executors


class FleetError(ApmError):
    """A stage of one case failed; the message names the config, method and stage."""

    def __init__(self, message: str, exit_code: int):
        super().__init__(message)
        self.exit_code = exit_code


def _load(config_paths: Sequence[str | Path]) -> list[Case]:
    if not config_paths:
        raise InputError("fleet: no config files given")
    cases = [load_case(p) for p in config_paths]
    seen: dict[str, Path] = {}
    for case in cases:
        if case.case in seen:
            raise InputError(
                f"fleet: {seen[case.case]} and {case.path} both name case {case.case!r}; "
                f"they would write into the same build folder"
            )
        seen[case.case] = case.path
    return cases


def run_fleet(
    config_paths: Sequence[str | Path],
    out_root: Path = Path("build"),
    executor: str = "local",
    scheduler: str | None = None,
    methods: Sequence[str] = ("improved", "paper"),
    *,
    workers: int | None = None,
    display: bool = True,
) -> list[dict[str, Any]]:
    """Run every stage of every case (YAML files of distinct ``case`` names), for each
    of ``methods`` in order, on one executor (``executor``, ``scheduler`` go into every
    case's GA settings; ``workers`` overrides every profile's, and sizes a local Dask
    cluster). A case goes to ``out_root/<case>/``, its paper variant to ``.../paper/``;
    ``display``: rich progress on stderr. Returns one dict per case and method (``config``,
    ``case``, ``method``, ``out``, ``wall_time_s``, ``stages``: each stage's summary by
    name). A failing stage raises FleetError, whose message starts with the config, method
    and stage, with the original error's exit code."""
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise InputError(f"fleet: methods must be among {', '.join(METHODS)}, got {list(methods)}")
    cases = _load(config_paths)
    changes: dict[str, Any] = {"executor": executor, "scheduler": scheduler}
    if workers is not None:
        changes["workers"] = workers
    plan = []
    for case in cases:
        settings = case.ga_settings().replace(**changes)  # validates executor and scheduler
        for method in methods:
            out = Path(out_root) / case.case
            plan.append((dataclasses.replace(case, method=method),
                         out / "paper" if method == "paper" else out, settings))
    show = _Display(len(plan) * len(run.STAGES)) if display else None
    results = []
    try:
        shared = (executors.session(scheduler=scheduler, workers=workers)
                  if executor == "dask" else contextlib.nullcontext())
        with shared:
            for case, out, settings in plan:
                started = time.perf_counter()
                summaries = {}
                progress = show.ga_progress if show is not None else None
                for spec in run.STAGES:
                    if show is not None:
                        show.start(f"{case.case} ({case.method}) {spec.name}")
                    try:
                        summaries[spec.name] = run.run_stage(spec, case, out, settings, progress)
                    except ApmError as exc:
                        raise FleetError(f"{case.path} ({case.method}) {spec.name}: {exc}",
                                         exc.exit_code) from exc
                    if show is not None:
                        show.advance()
                results.append({"config": str(case.path), "case": case.case,
                                "method": case.method, "out": str(out), "stages": summaries,
                                "wall_time_s": time.perf_counter() - started})
    finally:
        if show is not None:
            show.stop()
    return results


class _Display:
    """rich.progress on stderr: cases x stages, and the GA runs of the current stage."""

    def __init__(self, total_steps: int):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self.bar = Progress(TextColumn("[bold]{task.description:<10}"), BarColumn(),
                            MofNCompleteColumn(), TimeElapsedColumn(),
                            TextColumn("{task.fields[info]}"), console=Console(stderr=True))
        self.steps = self.bar.add_task("stages", total=total_steps, info="")
        self.runs = self.bar.add_task("GA runs", total=None, info="")
        self.done_runs = 0
        self.bar.start()

    def start(self, label: str) -> None:
        self.done_runs = 0
        self.bar.update(self.steps, info=label)
        self.bar.reset(self.runs, total=None, info="")

    def advance(self) -> None:
        self.bar.advance(self.steps)

    def ga_progress(self, run: int, generation: int, best_mse: float, done: bool) -> None:
        """The library's ``progress(run, generation, best_mse, done)`` callback."""
        if done:
            self.done_runs += 1
        self.bar.update(self.runs, completed=self.done_runs,
                        info=f"run {run + 1} gen {generation} best MSE {best_mse:.4g}")

    def stop(self) -> None:
        self.bar.stop()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m apm_cli.fleet``: exit code 0, or the failed stage's (1 or 2)."""
    parser = argparse.ArgumentParser(
        prog="python -m apm_cli.fleet",
        description="Rebuild several cases (every stage, improved and paper) on one executor.",
    )
    parser.add_argument("configs", nargs="+", type=Path, metavar="CONFIG",
                        help="case YAML files")
    parser.add_argument("--executor", choices=("local", "dask"), default=None,
                        help="where GA runs execute [default: local]")
    parser.add_argument("--scheduler", default=None, metavar="ADDR",
                        help="Dask scheduler address, e.g. tcp://host:8786 "
                             "[default: a local cluster]; implies --executor dask")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="GA worker processes / local Dask workers [default: profile/cores]")
    parser.add_argument("--out", type=Path, default=Path("build"), metavar="DIR",
                        help="build root [default: build]")
    parser.add_argument("--methods", default="improved,paper",
                        help="comma-separated methods [default: improved,paper]")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    args = parser.parse_args(argv)
    try:
        executor = args.executor or ("dask" if args.scheduler else "local")
        results = run_fleet(args.configs, args.out, executor, args.scheduler,
                            tuple(m.strip() for m in args.methods.split(",") if m.strip()),
                            workers=args.workers, display=not args.quiet)
    except ApmError as exc:
        for line in str(exc).splitlines() or [type(exc).__name__]:
            print(line, file=sys.stderr)
        return exc.exit_code
    for r in results:
        print(f"{r['case']} ({r['method']}): {len(r['stages'])} stages in "
              f"{r['wall_time_s']:.1f} s -> {r['out']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
