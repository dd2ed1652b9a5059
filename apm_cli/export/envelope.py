"""The envelope an export projects over: the APM evaluated at every row of the case's climb
and descent tables, the rows its parts were identified on (the data.training tables fly
other schedules, which a BADA 3 file cannot hold, and are left out).

Each row carries what the projection weighs: the rate of climb per newton of excess thrust
``V / (m g X)`` (Eq. 1), so that a thrust or drag error counts as the rate error it makes,
as in the identification's residual (relative to the rate with the case's
``identification.relative_rate``), and the time per foot ``1 / |dh/dt|``, so that a fuel
flow error counts as the fuel it burns."""

from __future__ import annotations

import numpy as np

from .. import artefacts as art
from .. import atmosphere as isa
from .. import predict, store
from ..errors import InputError
from ..units import ft_min_to_m_s, ft_to_m, m_s_to_ft_min


def _rows(case, columns, phase: str, full_thrust, fuel) -> dict:
    h_m = ft_to_m(columns["altitude_ft"])
    # dh/dt, negative in descent
    rate = (ft_min_to_m_s(columns["roc_pred_ft_min"]) if phase == "climb"
            else -ft_min_to_m_s(columns["rod_pred_ft_min"]))
    factor = columns["climb_factor" if phase == "climb" else "descent_factor"]
    mass = columns["mass_kg" if phase == "climb" else "weight_kg"]
    tas = columns["tas_m_s"]
    return {"altitude_ft": columns["altitude_ft"], "mass_kg": mass, "tas_m_s": tas,
            "mach": columns["mach"], "factor": factor,
            "q_pa": isa.dynamic_pressure_pa(columns["mach"], h_m),
            "thrust_n": columns["thrust_n"], "full_thrust_n": full_thrust,
            "cl": columns["cl"], "cd": columns["cd"], "rate_m_s": rate, "fuel_kg_s": fuel,
            "rate_per_n_ft_min": m_s_to_ft_min(tas / (mass * isa.G0 * factor)),
            "time_per_ft_s": ft_to_m(1.0) / np.abs(rate),
            # the projection's weight on a thrust or drag error [1/N]: the rate error it
            # makes, relative to the rate with the case's identification.relative_rate
            "weight_per_n": m_s_to_ft_min(tas / (mass * isa.G0 * factor))
            / (np.abs(m_s_to_ft_min(rate)) if case.identification.get("relative_rate") else 1.0),
            "weight_kg": columns["weight_kg"]}


def _path(model, h, mass, time_min, breaks=()) -> dict:
    """One climb (or the descent) at apm's quadrature nodes between the rows' levels ``h``
    (ascending): apm's state at the nodes (mass interpolated from the rows'), and apm's
    time from the lowest level to each level [min], what BADA's time is measured against."""
    nodes, wts, segs = predict.quadrature_nodes(h, [*predict.breaks_ft(model), *breaks],
                                                model.step_ft)
    st = predict.flight_state(model.velocity, model.thrust, nodes, np.interp(nodes, h, mass))
    return {"altitude_ft": nodes, "weights_ft": wts, "segs": segs, "levels": h.size,
            "mass_kg": st.mass_kg, "tas_m_s": st.tas_m_s, "factor": st.factor, "q_pa": st.q_pa,
            "time_min": np.abs(time_min - time_min[0])}


def load(case, out) -> dict:
    """{"climb": rows, "descent": rows} of the build ``out`` (its artefacts through the
    store's loaders, lineage-checked); InputError when the build lacks the identified parts
    or the fuel model."""
    if not case.uses("joint_identification"):
        raise InputError(f"{case.path}: apm export projects the identified thrust, polar and "
                         "idle (improved.joint_identification); this case's method has none")
    for name, stage in (("identification.json", "derive-drag"), ("fuel.json", "fit-fuel")):
        if not (out / name).exists():
            raise InputError(f"{out / name}: missing; run `apm {stage} --config {case.path}"
                             f" --out {out}` (or apm run) before apm export")
    climb_table = art.read_table(case.data.climb, "climb")
    cm = predict.ClimbModel.from_stage(case, out)
    c = predict.predict_climb(case, cm, climb_table)["columns"]
    descent_table = art.read_table(case.data.descent, "descent")
    dm = predict.DescentModel.from_stage(case, out, descent_table)
    if dm.fuel is None:
        raise InputError(f"{out / 'fuel.json'}: no descent fuel model (the descent table "
                         "needs a changing weight_kg); apm export needs the idle fuel flow")
    throttle, _ = store.load_idle_throttle(out)
    d = predict.predict_descent(case, dm, descent_table, throttle)["columns"]
    ok_c, ok_d = np.isfinite(c["time_pred_min"]), np.isfinite(d["time_pred_min"])
    c = {k: v[ok_c] for k, v in c.items()}
    d = {k: v[ok_d] for k, v in d.items()}
    # Every climb from its weight's first level; the descent from its lowest level up, with
    # nodes on a 500 ft grid too (where BADA's idle may switch, Hp_des).
    climbs = [_path(cm, c["altitude_ft"][s], c["mass_kg"][s], c["time_pred_min"][s])
              for s in (c["weight_kg"] == w for w in np.unique(c["weight_kg"]))]
    hd = d["altitude_ft"]
    grid = np.arange(np.ceil(hd.min() / 500) * 500, hd.max(), 500.0)
    descent = _path(dm, hd, d["weight_kg"], d["time_pred_min"], grid)
    return {"climb": _rows(case, c, "climb", c["thrust_n"], c["fuel_flow_pred_kg_s"]),
            "descent": _rows(case, d, "descent", d["thrust_n"] / d["throttle"],
                             dm.fuel.descent_kg_s(ft_to_m(d["altitude_ft"]))),
            "paths": {"climb": climbs, "descent": descent},
            "models": {"climb": cm, "descent": dm, "idle": throttle}}


def error_pct(model, reference) -> dict:
    """RMS and largest relative error [%] of ``model`` against ``reference``."""
    e = 100.0 * (np.asarray(model, float) / np.asarray(reference, float) - 1.0)
    return {"rms_pct": float(np.sqrt(np.mean(e**2))), "max_pct": float(np.max(np.abs(e))),
            "n": int(e.size)}
