"""BADA 3 coefficient files from the APM: the projection and the fixed-width writer.

The forms (BADA 3 user manual, sections 3.6-3.9) and what each is fitted to:
docs/export.md. In short: drag and fuel flows by linear least squares to the APM's
own parts over the envelope (envelope.py), the climb thrust and the idle to apm's
times to every level. The coefficients are rounded to what the files hold before the
errors are measured, so export.json reports the files' own error. The layout is
BADA 3's (pyBADA's demo files, BlueSky's coeff_bada.py): data lines start ``CD``,
numbers sit in 10-character fields, every line ends ``" /"`` (pyBADA drops the last
field of a line without it).
"""

from __future__ import annotations

import re

import numpy as np
from scipy.optimize import least_squares

from .. import atmosphere as isa
from .. import predict
from ..errors import InputError
from ..units import KT_M_S, m_s_to_ft_min
from .envelope import error_pct

WIDTH = 10  # BADA's numeric field


def field(x: float, width: int = WIDTH) -> str:
    """``x`` in ``width`` characters, right-aligned: BADA's ``.58000E+02`` where it is as
    exact as any other notation that fits (a negative number or a two-digit exponent may
    need another to keep 5 significant figures)."""
    x = float(x)
    if x == 0.0:
        return ".00000E+00".rjust(width)
    m, e = f"{abs(x):.4E}".split("E")
    bada = ("-" if x < 0 else "") + "." + m.replace(".", "") + f"E{int(e) + 1:+03d}"
    cands = [bada] + [f"{x:.{p}E}" for p in range(7)] + [f"{x:.{p}f}" for p in range(12)]
    cands = [re.sub(r"E([+-])0(\d)$", r"E\1\2", c) if len(c) > width else c for c in cands]
    return min((c for c in cands if len(c) <= width), key=lambda c: abs(float(c) - x)).rjust(width)


def written(x: float) -> float:
    """The value a file holds for ``x``."""
    return float(field(x))


def _lstsq(a, b, w):
    scale = np.max(np.abs(a), axis=0)
    return np.linalg.lstsq(a * w[:, None] / scale, b * w, rcond=None)[0] / scale


def thrust_n(c: dict, hp_ft):
    h = np.asarray(hp_ft, float)
    return c["Ctc1"] * (1.0 - h / c["Ctc2"] + c["Ctc3"] * h**2)


def cl_level(rows, wing_area_m2):
    """BADA's C_L (lift = weight, no flight-path angle)."""
    return rows["mass_kg"] * isa.G0 / (rows["q_pa"] * wing_area_m2)


def descent_thrust_n(c: dict, hp_ft):
    h = np.asarray(hp_ft, float)
    return np.where(h > c["Hp_des"], c["Ctdes_high"], c["Ctdes_low"]) * thrust_n(c, h)


def fuel_flow_kg_s(c: dict, tas_m_s, thrust):
    return c["Cf1"] * (1.0 + tas_m_s / KT_M_S / c["Cf2"]) * thrust / 60000.0


def idle_fuel_kg_s(c: dict, hp_ft):
    return c["Cf3"] * (1.0 - np.asarray(hp_ft, float) / c["Cf4"]) / 60.0


def path_rate_m_s(c: dict, p: dict, thrust, wing_area_m2: float):
    """BADA's dh/dt [m/s] at a path's nodes (envelope._path: apm's speed, energy share and
    mass) for ``thrust`` [N]: ``(T - D) V / (m g f)``, D at BADA's level-flight C_L."""
    drag = (c["CD0"] + c["CD2"] * cl_level(p, wing_area_m2)**2) * p["q_pa"] * wing_area_m2
    return (thrust - drag) * p["tas_m_s"] / (p["mass_kg"] * isa.G0 * p["factor"])


def time_error_pct(c: dict, p: dict, wing_area_m2: float, descent: bool = False):
    """BADA's time from the path's lowest level to each level above it against apm's [%]
    (a descent: from each level down to the lowest); NaN where BADA does not get there."""
    h = p["altitude_ft"]
    rate = path_rate_m_s(c, p, descent_thrust_n(c, h) if descent else thrust_n(c, h),
                         wing_area_m2) * (-1.0 if descent else 1.0)
    t = predict.integrate(np.where(rate > 0, rate, np.nan), p["weights_ft"], p["segs"],
                          p["levels"], 0.0)
    return 100.0 * (t[1:] / p["time_min"][1:] - 1.0)


def _fit_times(errors, x0):
    """least squares of the relative time errors [%] ``errors(x)`` (NaN: BADA does not get
    there, counted as a 1000 % miss) from ``x0``."""
    def f(x):
        e = errors(x)
        return np.where(np.isfinite(e), e, 1e3)
    sol = least_squares(f, x0, x_scale="jac", xtol=1e-12, ftol=1e-12)
    return sol.x, float(np.sum(f(sol.x)**2))


def project(env: dict, wing_area_m2: float) -> tuple[dict, dict]:
    """BADA 3 coefficients of the APM (rounded as written) and the projection error of each
    part over the envelope: {name: value}, {part: {rms_pct, max_pct, n, ...}}.

    What a user of the files sees is the time (and fuel) to climb or descend, so the thrust
    and the idle minimise BADA's relative time error to every level of the case's climbs and
    descent (BADA's point mass on apm's speeds, energy share and masses, apm's quadrature),
    not a rate error: a rate error counts by the time it lasts and errors of both signs along
    a climb are traded against each other where they add up."""
    cl, de = env["climb"], env["descent"]
    h, hd = cl["altitude_ft"], de["altitude_ft"]
    climbs, descent = env["paths"]["climb"], env["paths"]["descent"]
    # The polar over both phases, against BADA's level-flight C_L (the drag the APM has),
    # weighted like the identification's rate residual: BADA's polar is the one nearest
    # apm's in the norm apm's was identified in. (Fitted to the times with the thrust
    # instead, C_D0 and Ctc1 trade against each other: C_D 14 % off apm's for 0.2 % of time.)
    both = {k: np.concatenate([cl[k], de[k]]) for k in cl}
    cl_b = cl_level(both, wing_area_m2)
    wd = both["weight_per_n"] * both["q_pa"] * wing_area_m2
    cd0, cd2 = _lstsq(np.stack([np.ones_like(cl_b), cl_b**2], -1), both["cd"], wd)
    c = {"CD0": written(cd0), "CD2": written(cd2)}
    # Climb thrust: from the linear fit to apm's thrust (rate-weighted), to the climb times.
    u = 1e-4 * h  # [10,000 ft]: a well-scaled polynomial
    b0 = _lstsq(np.stack([np.ones_like(u), u, u**2], -1), cl["thrust_n"], cl["weight_per_n"])

    def thrust_coeffs(b):
        return {"Ctc1": b[0], "Ctc2": -1e4 * b[0] / b[1], "Ctc3": 1e-8 * b[2] / b[0]}

    b, _ = _fit_times(lambda b: np.concatenate(
        [time_error_pct({**c, **thrust_coeffs(b)}, p, wing_area_m2) for p in climbs]), b0)
    c.update({k: written(v) for k, v in thrust_coeffs(b).items()})
    # Idle: two fractions of BADA's climb thrust switching at Hp_des (on a 500 ft grid, the
    # path's nodes avoid it), fitted to the descent times from every level.
    k0 = float(_lstsq(thrust_n(c, hd)[:, None], de["thrust_n"], de["weight_per_n"])[0])
    best, nodes = None, descent["altitude_ft"]
    for hp in np.arange(np.floor(hd.min() / 500) * 500, hd.max() + 500, 500.0):
        k, cost = _fit_times(lambda k, hp=hp: time_error_pct(
            {**c, "Ctdes_low": k[0], "Ctdes_high": k[1], "Hp_des": hp}, descent,
            wing_area_m2, descent=True), np.array([k0, k0]))
        if not (nodes > hp).any() or not (nodes <= hp).any():  # one side flown: one fraction
            k[:] = k[0] if (nodes <= hp).any() else k[1]
        if best is None or cost < best[0]:
            best = (cost, hp, k)
    c.update(Ctdes_low=written(best[2][0]), Ctdes_high=written(best[2][1]),
             Hp_des=written(best[1]))
    # Fuel: BADA's flow at BADA's thrust, weighted by time.
    tc = thrust_n(c, h)
    a, b = _lstsq(np.stack([tc, tc * cl["tas_m_s"] / KT_M_S], -1) / 60000.0, cl["fuel_kg_s"],
                  np.sqrt(cl["time_per_ft_s"]))
    c.update(Cf1=written(a), Cf2=written(a / b))
    f3, f4 = _lstsq(np.stack([np.ones_like(hd), hd], -1) / 60.0, de["fuel_kg_s"],
                    np.sqrt(de["time_per_ft_s"]))
    c.update(Cf3=written(f3), Cf4=written(-f3 / f4))
    cd_b = c["CD0"] + c["CD2"] * cl_b**2
    errors = {
        "thrust": error_pct(thrust_n(c, h), cl["thrust_n"]),
        "cd": error_pct(cd_b, both["cd"]),
        "idle_thrust": error_pct(descent_thrust_n(c, hd), de["thrust_n"]),
        "fuel_flow": error_pct(fuel_flow_kg_s(c, cl["tas_m_s"], tc), cl["fuel_kg_s"]),
        "idle_fuel_flow": error_pct(idle_fuel_kg_s(c, hd), de["fuel_kg_s"]),
    }
    # What the parts make together: the rate of climb / descent of BADA's point-mass model
    # at the APM's states (BADA's C_L), against the APM's.
    n = cl["rate_per_n_ft_min"].size
    drag = cd_b * both["q_pa"] * wing_area_m2
    excess = np.concatenate([tc, descent_thrust_n(c, hd)]) - drag
    rate = excess * both["rate_per_n_ft_min"]
    apm = m_s_to_ft_min(both["rate_m_s"])
    errors["climb_rate"] = error_pct(rate[:n], apm[:n])
    errors["descent_rate"] = error_pct(rate[n:], apm[n:])
    # ... and the times they make (every level above each climb's first; the descent from
    # every level down to its lowest), the quantity the thrust and idle minimise.
    et = np.concatenate([time_error_pct(c, p, wing_area_m2) for p in climbs])
    errors["climb_time"] = _abs_stats(et)
    errors["descent_time"] = _abs_stats(time_error_pct(c, descent, wing_area_m2, True))
    return c, errors


def _abs_stats(e) -> dict:
    """error_pct's statistics of errors in % (NaN: a level BADA does not reach, counted)."""
    e = np.asarray(e, float)
    ok = e[np.isfinite(e)]
    if not ok.size:
        raise InputError("BADA 3's forms do not fit this APM's envelope: with the projected "
                         "coefficients BADA's aircraft reaches none of the table's levels")
    return {"rms_pct": float(np.sqrt(np.mean(ok**2))), "max_pct": float(np.max(np.abs(ok))),
            "n": int(e.size), "unreached": int(e.size - ok.size)}


# --- the files ------------------------------------------------------------------------------

def _line(text: str, width: int = 71) -> str:
    """A line padded so that it ends in " /" at the file's width."""
    return text.ljust(width - 2) + " /"


def _fields(values, lead: str = "CD  ") -> str:
    return lead + "".join("   " + field(v) for v in values)


def _header(name: str, title: str, width: int, date: str) -> list[str]:
    return [("CCCCCCCCCCCCCCCCCCCCCCCCCCCCCC " + name + " ").ljust(width - 1, "C") + "/",
            _line("CC", width), _line(f"CC               {title}", width), _line("CC", width),
            _line("CC      written by apm export (apm_cli/export/bada3.py)", width),
            _line(f"CC      File_name: {name}", width), _line("CC", width),
            _line(f"CC      Creation_date: {date}", width), _line("CC", width),
            _line(f"CC      Modification_date: {date}", width), _line("CC", width),
            _line("CC", width)]


def stem(code: str) -> str:
    return code.ljust(6, "_")


def opf(code: str, c: dict, p: dict, date: str) -> str:
    """The Operations Performance File. ``p``: the case's and the placeholder fields."""
    s = stem(code)
    lines = _header(s + ".OPF", "AIRCRAFT PERFORMANCE OPERATIONAL FILE", 71, date)
    # pyBADA reads the engine name from the 14th line it scans (the one after the actype
    # data line): "... with <engines> engines".
    lines += [
        _line("CC====== Actype ======================================================"),
        _line(f"CD   {s}         {p['engine_count']} engines    {'Jet':<9}{'':17}{p['wtc']}"),
        _line(f"CC  {p['name'][:24]} with {p['engines'][:20]} engines"),
        _line("CC"),
        _line("CC====== Mass (t) ===================================================="),
        _line("CC    reference      minimum      maximum     max payload  mass grad"),
        _line(_fields([p["m_ref_t"], p["m_min_t"], p["m_max_t"], p["m_pyld_t"], 0.0], "CD  ")),
        _line("CC====== Flight envelope ============================================="),
        _line("CC     VMO(KCAS)       MMO        Max.Alt       Hmax       temp grad"),
        _line(_fields([p["vmo_kt"], p["mmo"], p["hmo_ft"], p["hmo_ft"], 0.0])),
        _line("CC====== Aerodynamics ================================================"),
        _line("CC Wing Area and Buffet coefficients (SIM)"),
        _line("CCndrst Surf(m2)     Clbo(M=0)       k          CM16"),
        _line("CD 5" + "".join("   " + field(v) for v in (p["wing_area_m2"], 0.0, 0.0, 0.0))),
        _line("CC   Configuration characteristics"),
        _line("CC n Phase  Name    Vstall(KCAS)    CD0          CD2        unused"),
    ]
    for i, (phase, name) in enumerate((("CR", "Clean"), ("IC", "Clean"), ("TO", "Clean"),
                                        ("AP", "Appr"), ("LD", "Land"))):
        cd = (c["CD0"], c["CD2"]) if phase in ("CR", "IC", "TO") else (0.0, 0.0)
        lines.append(_line(f"CD {i + 1} {phase}   {name:<6} "
                           + "".join("   " + field(v) for v in (p["vstall_kt"][phase], *cd, 0.0))))
    lines += [
        _line("CC   Spoiler"), _line("CD 1      RET"),
        _line("CD 2      EXT" + " " * 23 + "   " + field(0.0) + "   " + field(0.0)),
        _line("CC   Gear"), _line("CD 1      UP"),
        _line("CD 2      DOWN" + " " * 19 + field(0.0) + "   " + field(0.0) + "   "
              + field(0.0)),
        _line("CC   Brakes"), _line("CD 1      OFF"),
        _line("CD 2      ON" + " " * 24 + "   " + field(0.0) + "   " + field(0.0)),
        _line("CC====== Engine Thrust ==============================================="),
        _line("CC         Max climb thrust coefficients (SIM)"),
        _line(_fields([c["Ctc1"], c["Ctc2"], c["Ctc3"], c["Ctc4"], c["Ctc5"]])),
        _line("CC     Desc(low)    Desc(high)   Desc level   Desc(app)     Desc(ld)"),
        _line(_fields([c["Ctdes_low"], c["Ctdes_high"], c["Hp_des"], c["Ctdes_low"],
                       c["Ctdes_low"]])),
        _line("CC     Desc CAS     Desc Mach     unused       unused       unused"),
        _line(_fields([p["vdes_ref_kt"], p["mdes_ref"], 0.0, 0.0, 0.0])),
        _line("CC====== Fuel Consumption ============================================"),
        _line("CC   Thrust Specific Fuel Consumption Coefficients"),
        _line(_fields([c["Cf1"], c["Cf2"]])),
        _line("CC   Descent Fuel Flow Coefficients"),
        _line(_fields([c["Cf3"], c["Cf4"]])),
        _line("CC   Cruise Corr.    unused       unused       unused       unused"),
        _line(_fields([1.0, 0.0, 0.0, 0.0, 0.0])),
        _line("CC====== Ground ======================================================"),
        _line("CC        TOL          LDL        span         length       unused"),
        _line(_fields([0.0, 0.0, 0.0, 0.0, 0.0])),
        _line("CC===================================================================="),
        _line("FI"),
    ]
    return "\n".join(lines) + "\n"


def apf(code: str, sched: dict, date: str) -> str:
    """The Airline Procedures File: the case's climb and descent schedules (CAS in kt and
    Mach x 100, integers) for the low, average and high mass; cruise is a placeholder."""
    w = 99
    s = stem(code)
    lines = _header(s + ".APF", "AIRLINES PROCEDURES FILE", w, date)
    lines += [_line("CC", w), _line("CC=" + "=" * 94, w),
              _line("CC  COM CO    Company name ------climb-------  --cruise--  -----descent"
                    "------  --approach- model-", w),
              _line("CD  *** **    apm export", w)]
    v = sched
    for tag in ("LO", "AV", "HI"):
        text = (f"CD    100              {tag}  {v['cl1']:3d} {v['cl2']:3d} {v['mcl']:2d}"
                + " " * 10 + f"{v['cr1']:3d} {v['cr2']:3d} {v['mcr']:2d}  {v['mdes']:2d} "
                f"{v['des2']:3d} {v['des1']:3d}" + " " * 11 + "0   0   0  " + s)
        lines.append(_line(text, w))
    lines += [_line("CC=" + "=" * 94, w), "CC" + "/" * 45 + "THE END" + "/" * 45]
    return "\n".join(lines) + "\n"


def synonym(code: str, name: str, date: str) -> str:
    lines = _header("SYNONYM.NEW", "BADA SYNONYM FILE", 71, date)
    lines += [_line("CC====== Aircraft List ==============================================="),
              _line("CC   A/C    MANUFACTURER        NAME OR MODEL             FILE   ICAO"),
              _line(f"CD - {code:<4}   {'apm':<18} {name[:25]:<25} {stem(code)}  N"),
              _line("CC===================================================================="),
              _line("FI")]
    return "\n".join(lines) + "\n"


# The global parameters (BADA 3 user manual, section 5; the values every BADA 3 release
# gives): name, flight, engines, phases, value.
GPF = [
    ("acc_long_max", "civ", "jet,turbo,piston", "to,ic,cl,cr,des,hold,app,lnd", 2.0),
    ("acc_norm_max", "civ", "jet,turbo,piston", "to,ic,cl,cr,des,hold,app,lnd", 5.0),
    ("ang_bank_nom", "civ", "jet,turbo,piston", "to,lnd", 15.0),
    ("ang_bank_nom", "civ", "jet,turbo,piston", "ic,cl,cr,des,hold,app", 30.0),
    ("ang_bank_nom", "mil", "jet,turbo,piston", "to,ic,cl,cr,des,hold,app,lnd", 50.0),
    ("ang_bank_max", "civ", "jet,turbo,piston", "to,lnd", 25.0),
    ("ang_bank_max", "civ", "jet,turbo,piston", "hold", 35.0),
    ("ang_bank_max", "civ", "jet,turbo,piston", "ic,cl,cr,des,app", 45.0),
    ("ang_bank_max", "mil", "jet,turbo,piston", "to,ic,cl,cr,des,hold,app,lnd", 70.0),
    ("C_des_exp", "civ,mil", "jet,turbo,piston", "des", 1.6),
    ("C_th_to", "mil,civ", "jet,turbo,piston", "to", 1.2),
    ("C_th_cr", "mil,civ", "jet,turbo,piston", "cr", 0.95),
    ("H_max_to", "mil,civ", "jet,turbo,piston", "to", 400.0),
    ("H_max_ic", "mil,civ", "jet,turbo,piston", "ic", 2000.0),
    ("H_max_app", "mil,civ", "jet,turbo,piston", "app", 8000.0),
    ("H_max_ld", "mil,civ", "jet,turbo,piston", "lnd", 3000.0),
    ("C_v_min", "mil,civ", "jet,turbo,piston", "cr,ic,cl,des,hold,app,lnd", 1.3),
    ("C_v_min_to", "mil,civ", "jet,turbo,piston", "to", 1.2),
    *[(f"V_cl_{i}", "mil,civ", "jet", "cl", v) for i, v in enumerate((5, 10, 30, 60, 80), 1)],
    *[(f"V_cl_{i}", "mil,civ", "turbo,piston", "cl", v) for i, v in ((6, 20), (7, 30), (8, 35))],
    *[(f"V_des_{i}", "mil,civ", "jet,turbo", "des", v)
      for i, v in enumerate((5, 10, 20, 50), 1)],
    *[(f"V_des_{i}", "mil,civ", "piston", "des", v) for i, v in ((5, 5), (6, 10), (7, 20))],
    *[(f"V_hold_{i}", "mil,civ", "jet,turbo,piston", "hold", v)
      for i, v in enumerate((230, 240, 265, 0.83), 1)],
    ("V_backtrack", "mil,civ", "jet,turbo,piston", "gnd", 35.0),
    ("V_taxi", "mil,civ", "jet,turbo,piston", "gnd", 15.0),
    ("V_apron", "mil,civ", "jet,turbo,piston", "gnd", 10.0),
    ("V_gate", "mil,civ", "jet,turbo,piston", "gnd", 5.0),
    ("C_red_piston", "mil,civ", "piston", "ic,cl", 0.0),
    ("C_red_turbo", "mil,civ", "turbo", "ic,cl", 0.25),
    ("C_red_jet", "mil,civ", "jet", "ic,cl", 0.15),
]


def gpf(date: str) -> str:
    w = 85
    lines = _header("BADA.GPF", "GLOBAL PARAMETERS FILE", w, date)
    lines += [_line("CC Parameter       Flight  Engine           Phase" + " " * 24 + "Value", w)]
    for name, flight, eng, phase, value in GPF:
        lines.append(_line(f"CD {name:<15} {flight:<7} {eng:<16} {phase:<28} {field(value)}",
                           w))
    lines += [_line("FI", w)]
    return "\n".join(lines) + "\n"


def release_summary(files: list[str], date: str) -> str:
    return ("BADA Release Summary File\n"
            f"Summary Date:  {date}\n\n   BADA Release:  3.0 (apm export, not a EUROCONTROL "
            "release)\n\n\n" + "=" * 26 + "\nFile Name       ReleaseID \n" + "=" * 26 + "\n"
            + "".join(f"{f:<16}apm export\n" for f in files))


CODE_RULE = re.compile(r"^[A-Z0-9]{1,4}$")
