"""The paper's published coefficients (apm_cli/data/paper/coefficients.yaml) as models.

They evaluate exactly like fitted ones, so the report and the tests can put
the published APM next to ours on the same data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .models import altitude as alt
from .models import drag as dragm
from .models import thrust as thr
from .models import velocity as vel
from .resources import paper_file
from .units import ft_to_m
from .yamlfile import load_yaml

DEFAULT_PATH = paper_file("coefficients.yaml")  # shipped in the package


@dataclass
class PublishedAPM:
    thrust: thr.ThrustModel  # ONE reference (JT9D-7A) engine, unscaled
    polar: dragm.DragPolar
    altitude_climb: alt.PaperClimbAltitude
    altitude_descent: alt.PaperDescentAltitude
    velocity_climb: vel.LinearVelocity
    velocity_descent: vel.LinearVelocity


def _coef(section: dict, names: list[str]) -> np.ndarray:
    return np.array([float(section["coefficients"][n]) for n in names])


def _velocity(section: dict, crossover_ft: float) -> vel.LinearVelocity:
    names = tuple(section["pieces"][0]["coefficients"])
    scale = section["normalisation"]["altitude_m"]
    pieces = [{"h_range_m": [p["h_range"][0] / scale, p["h_range"][1] / scale],
               "coef": [float(p["coefficients"][n]) for n in names]} for p in section["pieces"]]
    return vel.LinearVelocity(pieces, float(ft_to_m(crossover_ft)), names)


def load_published(path: str | Path = DEFAULT_PATH) -> PublishedAPM:
    """The published APM of the paper (Eqs. 4, 13, 14, 16, 17, 19)."""
    path = Path(path)
    d = load_yaml(path, "published coefficients file")
    t = d["thrust"]
    thrust = thr.ThrustModel(_coef(t, thr.NAMES), dict(t["normalisation"]), (0.0, 0.9),
                             (0.0, 45000.0), "takeoff", 1.0, 1.0, 35000.0, 1)
    dd = d["drag"]
    m_lo, m_hi = dd.get("mach_range", [0.5, 0.74])
    polar = dragm.DragPolar("ccdrdp", _coef(dd, dragm.CCDRDP_NAMES), (0.0, 2.0),
                            (float(m_lo), float(m_hi)))
    ac, ad = d["altitude_climb"], d["altitude_descent"]
    vc = ac["valid"]
    altitude_climb = alt.PaperClimbAltitude(_coef(ac, alt.CLIMB_NAMES),
                                            tuple(vc["weight_kg"]), tuple(vc["time_min"]),
                                            tuple(vc["altitude_ft"]))
    vd = ad["valid"]
    altitude_descent = alt.PaperDescentAltitude(_coef(ad, alt.DESCENT_NAMES),
                                                tuple(vd["time_min"]), tuple(vd["altitude_ft"]))
    return PublishedAPM(
        thrust=thrust,
        polar=polar,
        altitude_climb=altitude_climb,
        altitude_descent=altitude_descent,
        velocity_climb=_velocity(d["velocity_climb"], d["velocity_climb"]["valid"]["crossover_ft"]),
        velocity_descent=_velocity(d["velocity_descent"],
                                   d["velocity_descent"]["valid"]["crossover_ft"]),
    )
