"""Deterministic synthetic fitting problems for tests and the benchmark.

They stand in for the flight-manual tables when those are not at hand; the
shapes and value ranges follow section 4 of the paper.
"""

from __future__ import annotations

import numpy as np

# Paper, section 4.1: a1, b1, a2, b2, a3, b3 of T = f1 + f2 M + f3 M^2, f_i = a_i + b_i h.
PAPER_THRUST_COEF = np.array([0.3931, -0.7426, -0.3928, 0.93, 0.2489, -0.5873])


def thrust_design(mach: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Columns [1, h, M, M h, M^2, M^2 h] (h = altitude_ft * 1e-5), equation (4)."""
    return np.column_stack([np.ones_like(mach), h, mach, mach * h, mach**2, mach**2 * h])


def thrust_like(n_points: int = 842, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Thrust-like problem: (X, y) with y = thrust_lbf * 1e-5 in about 0.06-0.40.

    Points uniform in M 0-0.9, h 0-0.45; y is the paper's model plus a smooth
    lapse term it cannot represent, rounded to 10 lbf like a manual's table.
    """
    rng = np.random.default_rng(seed)
    mach = rng.uniform(0.0, 0.9, n_points)
    h = rng.uniform(0.0, 0.45, n_points)
    X = thrust_design(mach, h)
    y = X @ PAPER_THRUST_COEF + 0.01 * np.sin(3.0 * mach) * np.exp(-4.0 * h) - 0.03 * h**3
    return X, np.round(y * 1e4) / 1e4


def drag_design(cl: np.ndarray, mach: np.ndarray) -> np.ndarray:
    """Columns C_L^i M^j, i = 0..4, j = 0..2 (15 columns, i major)."""
    return np.column_stack([cl**i * mach**j for i in range(5) for j in range(3)])


def drag_like(n_points: int = 600, seed: int = 0, noise: float = 1e-5):
    """Drag-polar-like problem (ill-conditioned, 15 coefficients).

    C_L uniform in 0.2-0.8, M in 0.5-0.8; y a smooth quartic polar with a
    Mach-dependent zero-lift drag and induced-drag factor, ~0.02-0.05, plus
    Gaussian noise of standard deviation ``noise``.
    """
    rng = np.random.default_rng(seed)
    cl = rng.uniform(0.2, 0.8, n_points)
    mach = rng.uniform(0.5, 0.8, n_points)
    cd0 = 0.018 + 0.004 * mach + 0.01 * mach**2
    k = 0.045 + 0.01 * mach
    y = cd0 + k * cl**2 - 0.004 * cl + 0.01 * cl**4 * mach**2
    y = y + noise * rng.standard_normal(n_points)
    return drag_design(cl, mach), y
