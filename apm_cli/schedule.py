"""Speed schedules: CAS below a transition altitude, then CAS, then Mach."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import atmosphere as isa
from .units import ft_to_m, kt_to_m_s


@dataclass(frozen=True)
class SpeedSchedule:
    """A climb or descent schedule ``low_cas_kt`` / ``cas_kt`` / ``mach``.

    ========================  =====  ==============================================
    ``low_cas_kt``            kt     CAS below ``transition_altitude_ft``
    ``transition_altitude_ft`` ft    where the low-altitude speed limit ends
    ``cas_kt``                kt     CAS from the transition to the crossover
    ``mach``                  -      Mach number above the crossover
    ========================  =====  ==============================================
    """

    low_cas_kt: float
    transition_altitude_ft: float
    cas_kt: float
    mach: float

    @cached_property  # read at every evaluation of the schedule (frozen: computed once)
    def crossover_altitude_m(self) -> float:
        """Altitude [m] where ``cas_kt`` and ``mach`` give the same TAS."""
        return float(isa.crossover_altitude_m(kt_to_m_s(self.cas_kt), self.mach))

    def cas_m_s(self, h_m) -> np.ndarray:
        """Scheduled CAS [m/s] below the crossover (NaN-free: also defined above)."""
        h = np.asarray(h_m, dtype=float)
        low = h < ft_to_m(self.transition_altitude_ft)
        return np.where(low, kt_to_m_s(self.low_cas_kt), kt_to_m_s(self.cas_kt))

    def on_mach(self, h_m) -> np.ndarray:
        """True where the schedule flies the Mach number (at or above the crossover)."""
        return np.asarray(h_m, dtype=float) >= self.crossover_altitude_m

    def tas_m_s(self, h_m) -> np.ndarray:
        """Scheduled true airspeed [m/s] at altitude [m]."""
        h = np.asarray(h_m, dtype=float)
        return np.where(
            self.on_mach(h), isa.mach_to_tas(self.mach, h), isa.cas_to_tas(self.cas_m_s(h), h)
        )

    def mach_number(self, h_m) -> np.ndarray:
        """Scheduled Mach number at altitude [m]."""
        h = np.asarray(h_m, dtype=float)
        return np.where(self.on_mach(h), self.mach, isa.cas_to_mach(self.cas_m_s(h), h))

    def dtas_dh(self, h_m) -> np.ndarray:
        """dV/dh [1/s] along the schedule (exact, from the ISA)."""
        h = np.asarray(h_m, dtype=float)
        return np.where(
            self.on_mach(h),
            isa.dtas_dh_constant_mach(self.mach, h),
            isa.dtas_dh_constant_cas(self.cas_m_s(h), h),
        )
