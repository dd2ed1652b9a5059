"""``apm export --format openap``: apm's polar, thrust and fuel models as one file
(apm_openap.json) that apm_cli/adapters/openap.py's OpenAP subclasses fly, and an
OpenAP-format drag polar (dragpolar.yml: C_D0 and k) for OpenAP's own Drag.

OpenAP's fixed forms cannot hold apm's wave drag: its Drag(wave_drag=True) adds
``20 max(M - M_crit, 0)^4`` with M_crit 0.108 below Korn's M_dd, where apm's fitted
``c_wave`` and Lock's offset (0.1/80)^(1/3) apply; export.json gives the difference
over the envelope (``openap_form_error``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import yaml

from .. import artefacts as art
from ..models import physical as phys
from .envelope import error_pct


def openap_form_cd(polar: phys.PhysicalPolar, cl, mach):
    """C_D of OpenAP's clean polar with its wave term, from apm's C_D0, k, sweep and t/c."""
    c = np.cos(polar.sweep_rad)
    m_crit = 0.95 / c - polar.thickness_to_chord / c**2 - 0.1 * np.asarray(cl) / c**3 - 0.108
    return polar.cd0[0] + polar.k[0] * np.asarray(cl)**2 + 20 * np.maximum(mach - m_crit, 0)**4


def write(case, out: Path, env: dict, folder: Path) -> dict:
    polar = env["models"]["climb"].polar
    ident = art.read_json(out / "identification.json", "derive-drag")
    model = {
        "about": "apm's models for apm_cli/adapters/openap.py (apm export --format openap)",
        "aircraft": case.aircraft.name, "wing_area_m2": case.aircraft.wing_area_m2,
        "engines": dataclasses.asdict(case.engines),
        "thrust": art.read_json(out / "thrust.json", "fit-thrust"),
        "thrust_correction": ident["thrust_correction"],
        "idle": {"altitude_ft": ident["idle_altitude_ft"], "values": ident["idle_values"]},
        "polar": polar.record(),
        "fuel": art.read_json(out / "fuel.json", "fit-fuel"),
    }
    art.write_json(folder / "apm_openap.json", model)
    (folder / "dragpolar.yml").write_text(yaml.safe_dump(
        {"clean": {"cd0": float(polar.cd0[0]), "k": float(polar.k[0])}}, sort_keys=False))
    rows = {k: np.concatenate([env["climb"][k], env["descent"][k]]) for k in env["climb"]}
    notes = []
    if polar.cd0[0] != polar.cd0[1] or polar.k[0] != polar.k[1]:
        notes.append("dragpolar.yml holds C_D0 and k at the lowest Mach: apm's vary with Mach "
                     "(identification.polar_mach_degree 1), which OpenAP's polar cannot")
    return {"files": ["apm_openap.json", "dragpolar.yml"], "notes": notes,
            "projection_error": {
                "openap_form_cd": error_pct(openap_form_cd(polar, rows["cl"], rows["mach"]),
                                            rows["cd"])},
            "openap_form": "dragpolar.yml in OpenAP's Drag(wave_drag=True): its wave term is "
                           "not apm's (openap_form_cd); the adapter's ApmDrag is apm's exactly"}
