"""OpenAP classes that compute apm's drag, maximum climb and idle thrust, and fuel flow
from an ``apm export --format openap`` folder (docs/export.md)::

    from apm_cli.adapters.openap import classes
    Drag, Thrust, FuelFlow = classes("build/b737-400/openap", ac="b734")
    Drag("b734").clean(mass=55000, tas=280, alt=20000, vs=1500)   # N
    FuelFlow("b734").enroute(mass=55000, tas=280, alt=20000, vs=1500)   # kg/s

OpenAP 2.6 has no path argument: its Drag loads its polar in ``load_drag_model``, and
FuelFlow builds its drag and thrust from the classes on its ``Drag`` / ``Thrust``
attributes. ``ac`` must be a type OpenAP knows (its constructors read the airframe and
engine from its database); what these classes return is apm's. Units are OpenAP's (kt, ft,
ft/min, kg, N, kg/s), converted with apm's exact factors; the state is ISA (``dT`` other
than 0 is refused) and lift is ``m g cos(gamma)``, ``sin(gamma) = vs / V``, as in apm.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import atmosphere as isa
from .. import physics
from ..config import Engines
from ..models import drag as dragm
from ..models import fuel as fuelm
from ..models import physical as phys
from ..models import thrust as thr
from ..units import ft_min_to_m_s, ft_to_m, kt_to_m_s


def load(folder) -> dict:
    """apm's models of an export folder: thrust, polar, idle schedule, fuel, wing area."""
    rec = json.loads((Path(folder) / "apm_openap.json").read_text())
    e = rec["engines"]
    engines = Engines(**{**e, "rating_breaks_ft": tuple(e["rating_breaks_ft"])})
    tc = rec["thrust_correction"]
    thrust = phys.CorrectedThrust(thr.ThrustModel.from_record(rec["thrust"], engines),
                                  tuple(tc["knots_ft"]), tuple(tc["values"]),
                                  tc["mach_slope"], tc["mach_ref"],
                                  tuple(tc.get("mach_values", ())), tc.get("mach_form", "slope"))
    return {"thrust": thrust, "polar": dragm.DragPolar.from_record(rec["polar"]),
            "idle": phys.IdleSchedule(tuple(rec["idle"]["altitude_ft"]),
                                      tuple(rec["idle"]["values"])),
            "fuel": fuelm.FuelModel.from_record(rec["fuel"]),
            "wing_area_m2": rec["wing_area_m2"]}


def state(tas_kt, alt_ft, vs_ft_min=0.0, dT=0.0):
    """TAS [m/s], altitude [m], Mach, dynamic pressure [Pa] and gamma of an OpenAP state."""
    if np.any(np.asarray(dT) != 0):
        raise ValueError("apm's models are ISA: dT must be 0")
    v, h = kt_to_m_s(np.asarray(tas_kt, float)), ft_to_m(np.asarray(alt_ft, float))
    mach = v / isa.speed_of_sound_m_s(h)
    gamma = physics.flight_path_angle_rad(ft_min_to_m_s(np.asarray(vs_ft_min, float)), v)
    return v, h, mach, isa.dynamic_pressure_pa(mach, h), gamma


def classes(folder, ac: str = "b734"):
    """(Drag, Thrust, FuelFlow): OpenAP subclasses on the export ``folder``."""
    from openap import Drag, FuelFlow, Thrust

    m = load(folder)
    s = m["wing_area_m2"]

    class ApmDrag(Drag):
        def load_drag_model(self):
            return {"clean": {"cd0": float(m["polar"].cd0[0]), "k": float(m["polar"].k[0])}}

        def clean(self, mass, tas, alt, vs=0, dT=0):
            _, _, mach, q, gamma = state(tas, alt, vs, dT)
            cl = physics.lift_coefficient(np.asarray(mass, float), gamma, q, s)
            return m["polar"].cd(cl, mach) * q * s

    class ApmThrust(Thrust):
        def climb(self, tas, alt, roc=0, dT=0):
            _, h, mach, _, _ = state(tas, alt, 0.0, dT)
            return m["thrust"].thrust_n(mach, h, 1.0)

        def descent_idle(self, tas, alt, dT=0):
            # the idle fraction multiplies the correction without its Mach terms (predict's)
            _, h, mach, _, _ = state(tas, alt, 0.0, dT)
            return m["idle"](alt) * phys.idle_thrust(m["thrust"]).thrust_n(mach, h, 1.0)

    class ApmFuelFlow(FuelFlow):
        Drag, Thrust = ApmDrag, ApmThrust

        def enroute(self, mass, tas, alt, vs=0, acc=0, dT=0, limit=True):
            """apm's climb fuel flow at the thrust the dynamics need; its idle fuel flow
            where that thrust is at or below apm's idle."""
            v, h, mach, _, gamma = state(tas, alt, vs, dT)
            thrust = (self.drag.clean(mass, tas, alt, vs, dT) + np.asarray(mass, float)
                      * isa.G0 * np.sin(gamma) + np.asarray(mass, float) * acc)
            climb = m["fuel"].climb_kg_s(thrust, mach, h, ft_min_to_m_s(np.asarray(vs, float)))
            if not m["fuel"].has_descent:
                return climb
            idle = self.thrust.descent_idle(tas, alt, dT)
            return np.where(thrust <= idle, m["fuel"].descent_kg_s(h), climb)

    return ApmDrag, ApmThrust, ApmFuelFlow
