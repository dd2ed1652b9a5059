"""Unit conversions at the boundaries, named ``<from>_to_<to>``; exact factors."""

FT_M = 0.3048  # exact, international foot
KT_M_S = 1852.0 / 3600.0  # exact, international knot
LBF_N = 4.4482216152605  # exact, pound-force
LB_KG = 0.45359237  # exact, avoirdupois pound
NM_M = 1852.0
MIN_S = 60.0


def ft_to_m(x):
    return x * FT_M


def m_to_ft(x):
    return x / FT_M


def kt_to_m_s(x):
    return x * KT_M_S


def m_s_to_kt(x):
    return x / KT_M_S


def lbf_to_n(x):
    return x * LBF_N


def n_to_lbf(x):
    return x / LBF_N


def ft_min_to_m_s(x):
    return x * FT_M / MIN_S


def m_s_to_ft_min(x):
    return x * MIN_S / FT_M


def min_to_s(x):
    return x * MIN_S


def s_to_min(x):
    return x / MIN_S
