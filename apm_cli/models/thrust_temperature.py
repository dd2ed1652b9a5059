"""Maximum climb thrust at an ISA deviation: flat rated, then a linear lapse.

The reference engine's table (and so Eq. 4) is ISA only. A turbofan's climb
rating is flat rated: the engine control holds the ISA thrust up to a corner
temperature and limits it (turbine temperature) above, where thrust falls
about linearly with the temperature. This is BADA 3's form (EUROCONTROL, User
Manual for the Base of Aircraft Data revision 3.9, EEC Technical/Scientific
Report 11/03/08-08, 2011, section 3.7.1, maximum climb thrust):

    T_max(dT) = T_max,ISA * (1 - C_Tc5 * dT_eff),  dT_eff = dT - C_Tc4,
    0 <= C_Tc5 * dT_eff <= 0.4,  C_Tc5 >= 0

so a colder day gives no more than the ISA thrust (flat rating) and a warmer
one loses C_Tc5 per kelvin above the corner. The case sets ``C_Tc4`` and
``C_Tc5`` under ``engines.temperature``; the defaults (corner ISA+10 K,
0.6 %/K) are of the order of BADA 3's jet coefficients, an assumption that no
bundled table can check (they are all ISA). The descent's throttle setting
multiplies the same rating, so idle thrust follows it too (BADA's descent
thrust is a fraction of the maximum climb thrust).
"""

from __future__ import annotations

import numpy as np

DEFAULT_CORNER_K = 10.0  # C_Tc4: ISA deviation [K] up to which the rating is flat
DEFAULT_LAPSE_PER_K = 0.006  # C_Tc5: fraction of the ISA thrust lost per K above it
MAX_REDUCTION = 0.4  # BADA 3's bound on C_Tc5 * dT_eff
# The law's prior spread where a warm-day table lets the identification fit it (corner K,
# lapse 1/K): about the spread of BADA 3's jet coefficients around the defaults. One warm
# temperature determines one thrust ratio, T(dT)/T(ISA); the prior splits it into the two.
PRIOR_SIGMA = (5.0, 0.003)


def thrust_temperature_factor(isa_deviation_k, corner_k=DEFAULT_CORNER_K,
                              lapse_per_k=DEFAULT_LAPSE_PER_K):
    """T_max(dT) / T_max,ISA = 1 - clip(C_Tc5 (dT - C_Tc4), 0, 0.4) (BADA 3, 3.7.1)."""
    reduction = lapse_per_k * (np.asarray(isa_deviation_k, dtype=float) - corner_k)
    return 1.0 - np.clip(reduction, 0.0, MAX_REDUCTION)
