"""The ``apm`` command line: a thin Typer layer over :mod:`apm_cli.stages`.

Each command parses its options, loads the case, calls one library function,
and prints a summary (rich on the terminal, or JSON with ``--json``). Library
errors become one red line on stderr and exit code 2 (bad input) or 1.
"""

from __future__ import annotations

import dataclasses
import errno
import inspect
import json
import os
import re
import signal
import sys
import traceback
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
import typer.core
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from . import __version__, lineage
from . import artefacts as art
from .config import METHODS, POLAR_CHOICES, load_case
from .console_tables import CompactTable as Table
from .errors import ApmError, InputError, Terminated, mend_streams

# Typer's help shows a "<bool>" type next to every flag (--json, --quiet, --help), which
# reads as if the flag took a value; a flag shows no type here.
_display_type_rich = typer.core.TyperOption.display_type_rich


def _flag_without_type(self, ctx):
    return None if self.is_flag and self.metavar is None else _display_type_rich(self, ctx)


typer.core.TyperOption.display_type_rich = _flag_without_type

app = typer.Typer(
    name="apm",
    help="Aero-propulsive models of transport aircraft from flight-manual data, fitted by "
    "genetic algorithms; climb and descent trajectory prediction.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _console(stderr: bool = False) -> Console:
    """A terminal gets rich's fitted width; a pipe, a log or CI gets a width no table
    reaches, so that no value is cut to ``4.718e…``."""
    console = Console(stderr=stderr)
    return console if console.is_terminal else Console(stderr=stderr, width=_OFF_TERMINAL_WIDTH)


_OFF_TERMINAL_WIDTH = 100  # what a log or CI shows; tables never cut a value (console_tables)
out_console = _console()
err_console = _console(stderr=True)


def _say(text: str, style: str = "yellow", soft_wrap: bool = True) -> None:
    """``text`` (no markup of its own) on stderr in ``style``."""
    err_console.print(f"[{style}]{escape(text)}[/{style}]", highlight=False, soft_wrap=soft_wrap)


DEFAULT_CONFIG = Path("configs/b737-400.yaml")
ConfigOpt = Annotated[Path, typer.Option("--config", "-c", help="Case YAML file.", dir_okay=False)]
OutOpt = Annotated[
    Path | None,
    typer.Option("--out", "-o", help="Output folder \\[default: build/<case>/].", file_okay=False),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the summary as JSON on stdout.")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress display.")]
DebugOpt = Annotated[bool, typer.Option("--debug", help="Show tracebacks.")]
WorkersOpt = Annotated[
    int | None, typer.Option("--workers", min=1, help="GA worker processes \\[default: cores].")
]
SeedOpt = Annotated[int | None, typer.Option("--seed", min=0, help="Override the GA seed.")]
ProfileOpt = Annotated[
    Path | None,
    typer.Option("--profile", dir_okay=False, help="GA profile: a YAML file, or a bundled "
                 "profile by name (fast, paper, paper-small); overrides the case's."),
]


def _choice(name: str, choices, text: str):
    """Choices shown as the metavar and checked by the library, whose one-line InputError
    names the option and what is allowed (a click Choice would print a box)."""
    return typer.Option(name, metavar="<" + "|".join(choices) + ">", help=text)


MethodOpt = Annotated[
    str | None, _choice("--method", METHODS, "The method \\[default: the case's method].")
]
ExecutorOpt = Annotated[
    str | None, _choice("--executor", ("local", "dask"),
                        "Where GA runs execute \\[default: the profile's].")
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Dask scheduler address, e.g. tcp://host:8786 "
        "\\[default: a local cluster]; implies --executor dask.",
    ),
]
AllowDroppedOpt = Annotated[
    bool,
    typer.Option("--allow-dropped",
                 help="Go on when derive-drag drops more than 25% of the climb points."),
]
ForceOpt = Annotated[
    bool,
    typer.Option("--force", help="Use input artefacts whose lineage does not match the case "
                 "(recorded in the outputs' manifest)."),
]
StrictOpt = Annotated[
    bool, typer.Option("--strict", help="A trajectory that cannot be completed is an error "
                       "(exit 1) \\[default: a yellow line]; with --scenario an extrapolation "
                       "is an error too (exit 2, bad input).")
]


def _version(value: bool):
    if value:
        typer.echo(f"apm {__version__}")
        raise typer.Exit()


@app.callback()
def main_callback(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Show the version and exit."
        ),
    ] = False,
):
    """apm: derive an APM from flight-manual tables, then predict climbs and descents."""


class _Run:
    """Shared plumbing of every command: errors, output folder, progress, summary."""

    def __init__(self, config: Path, out: Path | None, as_json: bool, quiet: bool, debug: bool,
                 method: str | None = None, force: bool = False):
        self.config, self.as_json, self.quiet, self.debug = config, as_json, quiet, debug
        self.method = method
        self._out = out
        self.case = None
        self.progress = None
        self._force = lineage.forcing(force)

    def __enter__(self):
        try:
            if self.config == DEFAULT_CONFIG and not self.config.is_file():  # outside the repo
                raise InputError("no --config given, and the repository's default "
                                 f"{DEFAULT_CONFIG} is not here: give --config CASE.yaml "
                                 "(apm init NAME writes one)")
            self.case = load_case(self.config)
            for note in self.case.notes:  # a removed flag, ignored: say so, go on
                _say(f"warning: {note}")
            if self.method is not None:
                if self.method not in METHODS:
                    raise InputError(
                        f"--method: must be one of {', '.join(METHODS)}, got {self.method!r}"
                    )
                self.case = dataclasses.replace(self.case, method=self.method)
            _check_writable(self.out)
            self._lock = art.out_lock(self.out)  # one writing command per folder
            self._lock.__enter__()
        except ApmError as exc:
            self._fail(exc)
        self._force.__enter__()
        return self

    @property
    def out(self) -> Path:
        return self._out or Path("build") / self.case.case

    def settings(self, workers=None, seed=None, profile=None, executor=None, scheduler=None):
        """The GA profile with the command's overrides; a Dask client for the command's
        fits when the executor is dask (closed when the command ends)."""
        from .ga import executors

        s = self._profile(workers, seed, profile, executor, scheduler)
        self._session = executors.session(s)
        self._session.__enter__()
        return s

    def _profile(self, workers, seed, profile, executor, scheduler):
        if scheduler is not None and executor is None:
            executor = "dask"
        try:
            return self.case.ga_settings(profile, workers=workers, seed=seed, executor=executor,
                                         scheduler=scheduler)
        except InputError as exc:  # name the option, not the function that checked it
            raise InputError(re.sub(r"^GASettings\.replace: ", "--", str(exc),
                                    flags=re.M)) from None

    def ga_progress(self, label: str):
        """A rich progress bar of GA runs on stderr, fed by the library's callback."""
        if self.quiet or not err_console.is_terminal:
            return None
        bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                       TextColumn("{task.completed:.0f} runs done"),  # no total known: not 0/?
                       TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                       console=err_console, transient=True)
        self._bar = bar
        task = bar.add_task(label, total=None, info="")
        bar.start()
        state = {"runs": 0}

        def report(run, generation, best_mse, done, total_runs=None):
            if done:
                state["runs"] += 1
            bar.update(task, completed=state["runs"],
                       info=f"run {run + 1} gen {generation} best MSE {best_mse:.4g}")

        return report

    def __exit__(self, exc_type, exc, tb):
        self._force.__exit__(None, None, None)
        if getattr(self, "_lock", None) is not None:
            self._lock.__exit__(None, None, None)
        forced = lineage.forced_uses()  # cleared either way; shown when they were used
        for message in forced if exc is None else []:
            _say(f"--force: used anyway: {message}")
        bar = getattr(self, "_bar", None)
        if bar is not None:
            bar.stop()
        session = getattr(self, "_session", None)
        if session is not None:
            session.__exit__(None, None, None)
        if exc is None or isinstance(exc, typer.Exit | SystemExit):
            return False
        if isinstance(exc, ApmError):
            self._fail(exc)
        if isinstance(exc, KeyboardInterrupt):  # SIGINT, or SIGTERM (see main)
            terminated = isinstance(exc, Terminated)
            _say(f"{'terminated' if terminated else 'interrupted'}: this stage wrote "
                 "nothing; earlier outputs are unchanged", "red")
            raise typer.Exit(143 if terminated else 130)
        if isinstance(exc, OSError) and exc.errno in (errno.EPIPE, errno.ENOSPC, errno.EIO):
            # the library wraps its own file errors: this is stdout, closed or full
            _say(f"cannot write the command's output ({exc.strerror or str(exc)}); the files "
                 f"in {self.out} are complete (each stage writes all or nothing)", "red")
            raise typer.Exit(1)
        if self.debug:
            traceback.print_exception(exc)
        _say(f"internal error: {type(exc).__name__}: {exc}", "red")
        raise typer.Exit(1)

    def _fail(self, exc: ApmError):
        if self.debug:
            traceback.print_exception(exc)
        for line in str(exc).splitlines() or [type(exc).__name__]:
            _say(line, "red")
        raise typer.Exit(exc.exit_code)

    def show(self, summary: dict):
        if self.as_json:
            typer.echo(json.dumps(summary, indent=2, default=float))
        else:
            _print_summary(summary)
        # Warnings (a coefficient on its bound, ...) go to stderr in yellow; exit 0.
        for w in summary.get("warnings", []):
            _say(f"warning: {w}")


def _check_writable(out: Path) -> None:
    """Refuse an output folder we cannot write before any work is done."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file; give a folder")
    existing = next((p for p in (out, *out.parents) if p.exists()), Path("."))
    if not existing.is_dir():
        raise InputError(f"--out {out}: {existing} is a file, not a folder; give a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"--out {out}: {existing} is not writable; choose a writable --out folder")


def _short(x: float) -> str:
    """A range end in at most 7 characters: 10,000 or 0.02126 (not 1e+04)."""
    return f"{x:,.0f}" if abs(x) >= 1000 else f"{x:.4g}"


def _fmt(x, spec=".6g"):
    if x is None:
        return "-"
    if isinstance(x, float | int):
        return format(x, spec)
    return str(x)


_QUANTITY = {  # summary key -> (label, unit of the error)
    "time": ("time", "min"),
    "rate_vs_reference": ("rate vs table", "ft/min"),
    "rate_vs_altitude_model": ("rate vs altitude model", "ft/min"),
    "fuel": ("fuel", "kg"),
    "distance": ("distance", "NM"),
}
_NEGATIVE_GAP_NOTE = (
    "GA gap < 0: the GA's MSE is below the certificate's. The certificate (scipy's "
    "bounded least squares, lsq_linear bvls) is not exact on this nearly collinear, "
    "bound-constrained fit; the GA found a slightly better point, so the true gap is <= 0."
)


def _title(summary: dict, extra: str = "") -> str:
    method = f" ({summary['method']})" if "method" in summary else ""
    return f"apm {summary['stage']}{method}{extra}"


def _print_summary(summary: dict):
    if "fits" in summary:
        _print_fits(summary)
    elif "errors" in summary:
        _print_errors(summary)
    elif summary.get("stage") == "derive-drag":
        _print_drag_points(summary)
    else:
        for k, v in summary.items():
            out_console.print(f"[bold]{k}[/bold]: {v}")


def _print_fits(summary: dict):
    t = Table(title=_title(summary))
    for col in ("model", "MSE", "unit", "max |err|", "N", "interval", "solver", "GA gap"):
        t.add_column(col, justify="right" if col not in ("model", "unit", "solver") else "left")
    negative_gap = False
    solvers = {}  # a solver described at length: under the table (80 columns)
    for name, f in summary["fits"].items():
        iv = f.get("interval")
        gap = f.get("gap")
        negative_gap |= gap is not None and gap < 0
        solver = str(f.get("solver", ""))
        if len(solver) > 16:
            solvers[name], solver = solver, "(below)"
        t.add_row(name, _fmt(f["mse"], ".4g"), f.get("unit", ""),
                  _fmt(f["max_abs_error"], ".4g"), str(f["n"]),
                  f"{_short(iv[0])}..{_short(iv[1])}" if iv else "-", solver, _fmt(gap, ".2e"))
    out_console.print(t)
    for name, solver in solvers.items():
        out_console.print(f"solver of {name}: {solver}", highlight=False)
    if negative_gap:
        out_console.print(_NEGATIVE_GAP_NOTE)
    if "selected" in summary:
        out_console.print(f"prediction stages use: [bold]{summary['selected']}[/bold]")
    for note in summary.get("notes", []):
        _say(note)


def _print_errors(summary: dict):
    t = Table(title=_title(summary, f", polar {summary.get('polar', '')}"))
    for col in ("quantity", "band", "N", "MSE", "mean error", "unit", "MAPE %", "min %",
                "max %"):
        t.add_column(col, justify="left" if col in ("quantity", "band", "unit") else "right")
    for q, (label, unit) in _QUANTITY.items():
        for band in ("all", "below_crossover", "above_crossover"):
            b = summary["errors"].get(q, {}).get(band)
            if b:
                t.add_row(label, band.replace("_", " "), str(b["n"]), _fmt(b["mse"], ".4g"),
                          _fmt(b["mean_error"], ".4g"), unit, _fmt(b["mape_pct"], ".3f"),
                          _fmt(b["min_pct"], "+.3f"), _fmt(b["max_pct"], "+.3f"))
    out_console.print(t)
    out_console.print("MSE in unit^2; mean error = mean(predicted - table) in unit; "
                      "percent errors relative to the table.")
    c = summary["convergence"]
    out_console.print(f"step {c['step_ft']:g} ft; halving it changes no time by more than "
                      f"{c['max_change_halving_min']:.2e} min")
    if "throttle" in summary:
        _print_throttle(summary["throttle"])
    for f in summary.get("failures", []) + summary.get("notes", []):
        _say(f)


def _print_throttle(throttle: dict):
    coefficients = throttle.get("coefficients") or {}
    t = Table(title="throttle beta_t(h)")
    t.add_column("coefficient")
    t.add_column("value", justify="right")
    for name, value in coefficients.items():
        t.add_row(name, _fmt(value, ".6g"))
    out_console.print(f"throttle: {throttle.get('expression', 'fixed')}", highlight=False)
    if coefficients:
        out_console.print(t)


def _print_drag_points(summary: dict):
    t = Table(title=_title(summary))
    t.add_column("quantity")
    t.add_column("value", justify="right")
    t.add_row("drag points", str(summary["points"]))
    t.add_row("dropped", str(len(summary["dropped"])))
    for key, label in (("cl_range", "C_L"), ("cd_range", "C_D"), ("mach_range", "Mach")):
        lo, hi = summary[key]
        t.add_row(label, f"{lo:.5g}..{hi:.5g}")
    truth = summary.get("truth") or {}
    labels = {"cd_rms_error": "C_D vs truth: RMS error",
              "cd_mean_error": "C_D vs truth: mean error",
              "thrust_error_rms_pct": "thrust vs truth: RMS error %",
              "cd_from_thrust_error_rms": "C_D error from the thrust error: RMS"}
    for key, value in truth.items():
        t.add_row(labels.get(key, key), _fmt(value, ".4g"))
    out_console.print(t)


# The options every case command takes (name: (annotation, default)), then the GA's.
_COMMON = {"config": (ConfigOpt, DEFAULT_CONFIG), "out": (OutOpt, None),
           "method": (MethodOpt, None), "json_": (JsonOpt, False), "quiet": (QuietOpt, False),
           "debug": (DebugOpt, False), "force": (ForceOpt, False)}
_GA = {"workers": (WorkersOpt, None), "seed": (SeedOpt, None), "profile": (ProfileOpt, None),
       "executor": (ExecutorOpt, None), "scheduler": (SchedulerOpt, None)}


def _command(name: str, ga: bool = False, progress: bool = True, own: tuple[str, ...] = (),
             **replaced):
    """Register ``apm <name>`` from ``fn(r, [settings,] **its options)``: the common
    options (``replaced`` where a command has its own, ``own`` handed to ``fn`` instead of
    :class:`_Run`) and, with ``ga``, the GA's and the settings they give."""
    common = {**_COMMON, **replaced}

    def register(fn):
        kw_only = inspect.Parameter.KEYWORD_ONLY
        options = {**common, **(_GA if ga else {})}
        mine = [p.replace(kind=kw_only) for p in
                list(inspect.signature(fn, eval_str=True).parameters.values())[1 + ga:]
                if p.name not in options]
        params = [inspect.Parameter(n, kw_only, annotation=t, default=v)
                  for n, (t, v) in options.items()]

        def command(**kw):
            c = {k: kw.pop(k) for k in common}
            g = {k: kw.pop(k) for k in _GA} if ga else {}
            kw.update({k: c.pop(k) for k in own})
            with _Run(c["config"], c["out"], c["json_"], c["quiet"] or not progress, c["debug"],
                      c.get("method"), c.get("force", False)) as r:
                fn(*(r, r.settings(**g)) if ga else (r,), **kw)

        command.__signature__ = inspect.Signature(params + mine)
        command.__doc__, command.__name__ = fn.__doc__, f"{fn.__name__}_cmd"
        app.command(name)(command)
        return fn

    return register


def _fit_command(name: str, stage: str, doc: str) -> None:
    """Register ``apm <name>``: a GA fit stage that calls ``stages.<stage>``."""

    def fit(r: _Run, settings):
        from . import stages

        r.show(getattr(stages, stage)(r.case, r.out, settings, r.ga_progress(name)))

    fit.__doc__, fit.__name__ = doc, stage
    _command(name, ga=True)(fit)


_fit_command("fit-thrust", "fit_thrust",
             "Fit the thrust model T(M, h), quadratic in Mach with coefficients linear in "
             "altitude (Eq. 4), to the reference engine's thrust table, and scale it to the "
             "case's engines.")
_fit_command("fit-altitude", "fit_altitude",
             "Fit altitude against time to the climb and descent tables: h(W, t) and h(t) "
             "(Eqs. 14, 17; paper), or t(h, W) in two pieces that meet at the crossover "
             "altitude (improved).")
_fit_command("fit-velocity", "fit_velocity",
             "Fit true airspeed as a straight line in altitude on each side of the crossover "
             "(Eqs. 16, 19; paper), or take it exactly from the speed schedule (improved).")


@_command("derive-drag", progress=False)
def derive_drag(r: _Run, allow_dropped: AllowDroppedOpt = False):
    """Derive C_L and C_D at every climb point from the energy and lift equations (Eqs. 1-3);
    with improved, run its joint identification of thrust, polar and idle."""
    from . import stages

    summary = stages.derive_drag(r.case, r.out, allow_dropped)
    for d in summary["dropped"]:
        err_console.print(f"[yellow]dropped {d['weight_kg']:.0f} kg, {d['altitude_ft']:.0f} "
                          f"ft: {d['reason']}[/yellow]", highlight=False)
    if summary["dropped"]:
        n, total = len(summary["dropped"]), summary["points_total"]
        err_console.print(f"[yellow]derive-drag: dropped {n} of {total} points "
                          f"({100 * n / total:.1f}%)[/yellow]", highlight=False)
    r.show(summary)


_fit_command("fit-drag", "fit_drag",
             "Fit drag polars C_D(C_L, M) to the derived points: the paper's CCDRDP, quartic "
             "in C_L (Eq. 13), and the parabolic baselines SCDP (Eq. 5) and CCDP (Eq. 8); "
             "improved selects its identified physical polar.")
_fit_command("fit-fuel", "fit_fuel",
             "Fit the fuel-flow model to the climb table's fuel (and the descent's weights).")


PolarOpt = Annotated[
    str | None, _choice("--polar", POLAR_CHOICES,
                        "The drag polar \\[default: the case's drag.model].")
]


ScenarioOpt = Annotated[
    Path | None,
    typer.Option("--scenario", dir_okay=False,
                 help="Scenario YAML: predict its scenarios of this phase into "
                 "<out>/scenarios/ instead of the table."),
]


def _warn_extrapolations(summary: dict):
    """Every model evaluated outside its fitted range, one yellow line each (recorded in
    the artefact too)."""
    from .limits import describe

    for x in summary.get("extrapolations", []):
        _say(f"extrapolated: {describe(x)}")


def _run_scenarios(r: _Run, scenario: Path, phase: str, strict: bool, polar: str | None):
    """The scenarios of one phase: yellow warnings for every extrapolation, then a table."""
    from . import scenarios

    summary = scenarios.run(r.case, r.out, scenario, phase, strict, polar)
    for line in summary["warnings"] + summary["failures"]:
        _say(line)
    if r.as_json:
        r.show(summary)
        return
    t = Table(title=f"apm {summary['stage']} --scenario ({summary['method']}): time from the "
              "start level, start level excluded")
    for col in ("scenario", "dT K", "kg", "to ft", "min", "fuel kg", "NM", "MAPE %",
                "max %"):
        t.add_column(col, justify="left" if col == "scenario" else "right", no_wrap=True)
    for e in summary["scenarios"]:  # one row per weight: where it got, and its error
        st = e["stats"] or {}
        for i, w in enumerate(e["last_level"]):
            t.add_row(e["scenario"] if i == 0 else "", f"{e['isa_deviation_k']:+g}",
                      f"{w['weight_kg']:,.0f}", f"{w['altitude_ft']:,.0f}",
                      f"{w['time_pred_min']:.2f}", _fmt(w.get("fuel_pred_kg"), ",.0f"),
                      f"{w['distance_pred_nm']:.1f}", _fmt(st.get("mape_pct") if i == 0
                                                          else None, ".3f"),
                      _fmt(st.get("max_pct") if i == 0 else None, "+.3f"))
    out_console.print(t)
    out_console.print(f"wrote {r.out / 'scenarios'}/ (<name>.parquet and <name>.csv)",
                      highlight=False)


def _check_polar(polar: str | None) -> str | None:
    """One of the polars fit-drag can write; which a drag.json holds: store.load_polar."""
    if polar is not None and polar not in POLAR_CHOICES:
        raise InputError(f"--polar: must be one of {', '.join(POLAR_CHOICES)}, got {polar!r}")
    return polar


@_command("predict-climb", progress=False)
def predict_climb(r: _Run, strict: StrictOpt = False, polar: PolarOpt = None,
                  scenario: ScenarioOpt = None):
    """Predict time to climb for every weight of the climb table (or a scenario file's)."""
    from . import stages

    polar = _check_polar(polar)
    if scenario is not None:
        _run_scenarios(r, scenario, "climb", strict, polar)
        return
    summary = stages.predict_climb(r.case, r.out, strict, polar)
    _warn_extrapolations(summary)
    r.show(summary)


@_command("predict-descent", ga=True)
def predict_descent(r: _Run, settings, strict: StrictOpt = False, polar: PolarOpt = None,
                    scenario: ScenarioOpt = None):
    """Predict time to descend with the throttle schedule beta_t(h): improved's identified
    idle, or (paper) fitted by the GA; or a scenario file's descents, with the throttle of
    the table's predict-descent."""
    from . import stages

    polar = _check_polar(polar)
    if scenario is not None:
        _run_scenarios(r, scenario, "descent", strict, polar)
        return
    summary = stages.predict_descent(r.case, r.out, settings, strict,
                                     r.ga_progress("throttle"), polar)
    _warn_extrapolations(summary)
    r.show(summary)


@_command("report", progress=False)
def report_build(
    r: _Run,
    check_table2: Annotated[
        bool,
        typer.Option("--check-table2", help="Exit 1 if any row's MSE exceeds the paper's by "
                     "more than --factor. `--check-table2 FILE` also names the paper table."),
    ] = False,
    table2: Annotated[
        Path | None,
        typer.Option("--table2", dir_okay=False, help="Paper Table 2 YAML \\[default: the "
                     "bundled apm_cli/data/paper/table2.yaml]."),
    ] = None,
    factor: Annotated[
        float, typer.Option("--factor", min=0.0, help="Allowed ratio ours/paper.")
    ] = 1.0,
    check_truth: Annotated[
        bool,
        typer.Option("--check-truth", help="Exit 1 if a part of the APM (C_D, thrust, idle) "
                     "is farther from the truth than the case's report.truth_limits."),
    ] = False,
):
    """Build Table 2 (every MSE next to the paper's), the time errors, figures and
    report.html. --method selects the method whose tables are printed and checked
    \\[default: every table printed, the case's method checked]."""
    from . import report
    from .report import table2 as t2

    result = report.build(r.case, r.out, table2)
    checked = r.method or r.case.method
    rows_key = t2.METHOD_SETS[checked][0]
    if rows_key not in result["table2"] and "paper" in result["table2"].get("failed", {}):
        raise InputError(f"{r.out / 'paper'}: the paper method's build failed: "
                         f"{result['table2']['failed']['paper']}")
    if rows_key not in result["table2"]:
        raise InputError(f"{r.out / 'paper'}: no paper-method build to report; run "
                         f"apm run --config {r.case.path} --method paper")
    if r.as_json:
        typer.echo(json.dumps(result["table2"], indent=2))
    else:
        report.print_table2(out_console, result["table2"], r.method, factor)
        out_console.print(f"report: {result['html']}")
    if check_truth:
        _check_truth(dataclasses.replace(r.case, method=checked), result["truth"])
    if check_table2:
        per_row = r.case.table2_factors
        failing = report.check_table2(result["table2"][rows_key], factor, per_row)
        for row in failing:
            err_console.print(
                f"[red]{t2.LABELS[row['name']]} ({checked}): MSE {row['mse']:.4g} "
                f"{row['unit']} is {row['ratio']:.3g} x the paper's {row['paper_mse']:.4g} "
                f"(allowed {row['allowed']:g} x)[/red]", highlight=False)
        if failing:
            raise typer.Exit(1)
        extra = "".join(f", {t2.LABELS[k]} within {v:g} x (see {r.case.path})"
                        for k, v in sorted(per_row.items()))
        err_console.print(f"[green]Table 2 check ({checked} method): every row within "
                          f"{factor:g} x the paper's MSE{extra}[/green]", highlight=False)


def _check_truth(case, rows: list[dict]) -> None:
    """``apm report --check-truth``: every limit of ``report.truth_limits`` met."""
    from . import truth

    if not rows:
        raise InputError(f"{case.path}: --check-truth needs the truth behind the tables "
                         "(data.truth with climb_weight.parquet and descent_truth.parquet)")
    if not case.truth_limits:
        raise InputError(f"{case.path}: --check-truth needs report.truth_limits, e.g. "
                         "{cd_climb: {rms_pct: 3, max_pct: 5}}")
    failing = truth.check(rows, case.truth_limits, case.method)
    for line in failing:
        err_console.print(f"[red]truth check: {line}[/red]", highlight=False)
    if failing:
        raise typer.Exit(1)
    err_console.print(f"[green]truth check: every part within report.truth_limits of "
                      f"{case.path}[/green]", highlight=False)


class RunMethod(StrEnum):
    both = "both"
    improved = "improved"
    paper = "paper"


RunMethodOpt = Annotated[
    RunMethod,
    typer.Option("--method", help="Which methods to build: improved (into OUT), paper (into "
                 "OUT/paper) or both."),
]
RunForceOpt = Annotated[bool, typer.Option("--force", help="Rerun every stage.")]
StrictRunOpt = Annotated[bool, typer.Option(
    "--strict", help="Exit 1 if the paper method (the baseline) fails \\[default: a yellow "
    "line, its report column marked failed, exit 0].")]


@_command("run", ga=True, own=("method", "force"), method=(RunMethodOpt, RunMethod.both),
          force=(RunForceOpt, False))
def run_all(r: _Run, settings, method: RunMethod, force: bool,
        allow_dropped: AllowDroppedOpt = False, strict: StrictRunOpt = False):
    """Every stage and the report, skipping the stages that are up to date (their lineage
    manifests match the case, their inputs and the GA settings); then the accuracy of each
    method and the report's path."""
    from . import run, summary

    methods = run.RUN_METHODS if method is RunMethod.both else (method.value,)

    def on_stage(row):
        if not r.as_json:
            err_console.print(f"{row['stage']:16s} {row['method']:9s} {row['status']:8s} "
                              f"{row['reason']}", highlight=False, markup=False,
                              style="yellow" if row["status"] == "failed" else None)
        for w in row["warnings"]:
            _say(f"warning: {w}")

    result = run.run_case(r.case, r.out, settings, methods, force, on_stage,
                          r.ga_progress("GA"), allow_dropped=allow_dropped, strict=strict)
    for line in [summary.failure_line(m, why) for m, why in result["failures"].items()] \
            + summary.identification_warnings(r.out):
        _say(f"warning: {line}")
    if r.as_json:
        typer.echo(json.dumps(result, indent=2, default=str))
    elif result["report"] is not None:
        for line in summary.accuracy_lines(r.out, methods, result["report"]["truth"],
                                           result["failures"]):
            out_console.print(line, highlight=False, markup=False, soft_wrap=True)
        out_console.print(f"report: {result['report']['html']}")
    else:
        out_console.print(f"no report: it needs the improved method's build in {r.out}")


@app.command("init")
def init_cmd(
    name: Annotated[str, typer.Argument(help="The case name, e.g. my-b737.")],
    folder: Annotated[
        Path | None,
        typer.Option("--dir", file_okay=False, help="Where to write \\[default: ./NAME/]."),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing files.")] = False,
    debug: DebugOpt = False,
):
    """Write a commented case YAML and CSV table templates for a new aircraft."""
    from . import scaffold

    try:
        paths = scaffold.init_case(name, folder or Path(name), force)
    except ApmError as exc:
        _say(str(exc), "red")
        raise typer.Exit(exc.exit_code) from None
    for path in paths:
        out_console.print(f"wrote {path}", highlight=False)
    out_console.print(f"fill the ~ in {paths[0]} and the tables, then: "
                      f"apm run --config {paths[0]}", highlight=False)


def normalise_argv(argv: list[str]) -> list[str]:
    """Accept ``--check-table2 FILE`` as ``--check-table2 --table2 FILE``."""
    out = []
    i = 0
    while i < len(argv):
        out.append(argv[i])
        if argv[i] == "--check-table2" and i + 1 < len(argv) and not argv[i + 1].startswith("-"):
            out += ["--table2", argv[i + 1]]
            i += 1
        i += 1
    return out


def _terminate(signum, frame):
    raise Terminated(f"signal {signum}")


def main() -> None:
    """Console-script entry point. SIGTERM unwinds like Ctrl-C (so that staging
    folders and worker processes are cleaned up), then exits 143."""
    signal.signal(signal.SIGTERM, _terminate)
    mend_streams()  # non-ASCII paths under LC_ALL=C
    if hasattr(signal, "SIGHUP"):  # a closed terminal: clean up as for SIGTERM
        signal.signal(signal.SIGHUP, _terminate)
    app(args=normalise_argv(sys.argv[1:]), prog_name="apm")


@app.command("export")
def export_cmd(
    config: Annotated[Path, typer.Option("--config", "-c", help="Case YAML file.")]
    = DEFAULT_CONFIG,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Build folder \\[default: "
                                             "build/<case>/].")] = None,
    fmt: Annotated[str, typer.Option("--format", metavar="<bada3|openap>", help="What to write.")]
    = "bada3",
    to: Annotated[Path | None, typer.Option("--to", help="Folder to write.")] = None,
    code: Annotated[str | None, typer.Option("--code", help="BADA aircraft code (4 letters or "
                                             "digits) \\[default: from the case's name].")] = None,
    debug: DebugOpt = False,
):
    """Write the APM as BADA 3 files (pyBADA, BlueSky) or OpenAP model files (docs/export.md),
    with the projection error per part in TO/export.json."""
    from . import export

    try:
        if to is None:
            raise InputError("--to: the folder to write is required")
        case = load_case(config)
        rec = export.export(case, out or Path("build") / case.case, fmt, to, code)
    except ApmError as exc:
        if debug:
            traceback.print_exc()
        _say(str(exc), "red")
        raise typer.Exit(exc.exit_code) from None
    for line in export.summary(rec, to):
        out_console.print(escape(line), highlight=False)
    for note in rec["notes"]:
        _say(note, soft_wrap=False)


def _signed(x, spec="+.2f"):
    return "-" if x is None else format(x, spec)


@app.command("validate")
def validate_cmd(
    flight: Annotated[Path, typer.Option("--flight", dir_okay=False,
                                         help="Recorded flight (CSV or Parquet, "
                                         "docs/validate.md).")],
    config: ConfigOpt = DEFAULT_CONFIG,
    out: OutOpt = None,
    method: MethodOpt = None,
    start_mass_kg: Annotated[
        float | None,
        typer.Option("--start-mass-kg", help="Mass at the first sample, for a file without "
                     "mass_kg (the fuel flow, if any, gives the mass along it)."),
    ] = None,
    json_: JsonOpt = False,
    debug: DebugOpt = False,
):
    """Predict the recorded flight's climbs and descents with the build's APM along the
    flight's own speed profile; write <out>/validate/<flight stem>/."""
    from .validate.compare import run

    with _Run(config, out, json_, True, debug, method) as r:
        summary = run(r.case, r.out, flight, start_mass_kg)
        if json_:
            typer.echo(json.dumps(summary, indent=2))
        else:
            t = Table(title=f"apm validate ({summary['method']}): {flight.name}, "
                      f"{summary['atmosphere']}")
            for col in ("phase", "levels ft", "N", "time MAPE %", "time min..max %",
                        "fuel MAPE %", "end time %", "end fuel %"):
                t.add_column(col, justify="left" if col == "phase" else "right", no_wrap=True)
            for e in summary["phases"]:
                tm, fu, last = e["time"] or {}, e["fuel"] or {}, e["levels"][-1]
                t.add_row(e["phase"], f"{e['levels_ft'][0]:,.0f}-{e['levels_ft'][1]:,.0f}",
                          str(tm.get("n", 0)), _signed(tm.get("mape_pct"), ".2f"),
                          f"{_signed(tm.get('min_pct'))}..{_signed(tm.get('max_pct'))}",
                          _signed(fu.get("mape_pct"), ".2f"), _signed(last["time_error_pct"]),
                          _signed(last["fuel_error_pct"]))
            out_console.print(t)
            toc = summary["top_of_climb"]
            out_console.print(f"top of climb ({toc['altitude_ft']:,.0f} ft): time "
                              f"{_signed(toc['time_error_pct'])} %, "
                              f"fuel {_signed(toc['fuel_error_pct'])} %"
                              f" (fuel: {summary['fuel_reference']})", highlight=False)
            for s in summary["skipped"]:
                out_console.print(f"skipped {s}", highlight=False)
            out_console.print(f"wrote {summary['folder']}/", highlight=False)
        for w in summary["warnings"]:
            err_console.print(f"[yellow]warning: {escape(w)}[/yellow]", highlight=False,
                              soft_wrap=True)
