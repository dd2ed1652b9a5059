"""Other fuel-flow estimators along the recorded path (optional ``[peers]`` extra).

openap 2.6's ``FuelFlow.enroute`` (total kg/s from the drag model and the
dynamic equation) at every recorded sample: mass, TAS, altitude, vertical rate,
acceleration and ISA deviation as recorded, so it is given the flight's own
path and only its fuel model is compared. acropole (Python >= 3.12, AGPL) is
named in docs/validate.md and not used.
"""

from __future__ import annotations

import importlib.metadata

import numpy as np

from .. import isa_deviation as dev
from ..units import ft_to_m, m_s_to_kt
from . import flight as fl

OPENAP_VERSION = "2.6.2"
OPENAP_TYPE = "A320"  # openap's type code; the only recorded flight bundled is an A320


def openap_fuel(flight: fl.Flight, sel: slice, t_levels_s, mass_kg, isa_deviation_k: float):
    """Fuel burnt [kg] from the first level at each level, or a string: why not."""
    try:
        version = importlib.metadata.version("openap")
        from openap import FuelFlow
    except (importlib.metadata.PackageNotFoundError, ImportError):
        return "openap not installed (pip install '.[peers]')"
    if version != OPENAP_VERSION:
        return f"openap {version} installed; the comparison is pinned to {OPENAP_VERSION}"
    t = flight.t[sel]
    h_ft = flight.h[sel]
    tas = flight.mach()[sel] * dev.speed_of_sound_m_s(ft_to_m(h_ft), isa_deviation_k)
    half = fl.RATE_WINDOW_S / 2
    acc = (np.interp(t + half, t, tas) - np.interp(t - half, t, tas)) / (
        np.minimum(t + half, t[-1]) - np.maximum(t - half, t[0]))
    ff = FuelFlow(OPENAP_TYPE).enroute(
        mass=np.asarray(mass_kg[sel], dtype=float), tas=m_s_to_kt(tas), alt=h_ft,
        vs=flight.rate_ft_min()[sel], acc=acc, dT=isa_deviation_k)
    ff = np.asarray(ff, dtype=float)
    burnt = np.concatenate([[0.0], np.cumsum(0.5 * (ff[1:] + ff[:-1]) * np.diff(t))])
    at = np.interp(t_levels_s, t, burnt)
    return at - at[0]
