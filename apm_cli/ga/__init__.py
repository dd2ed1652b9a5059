"""Genetic algorithm of the paper (section 4.1), an improved variant, and certificates.

Public API: :class:`GASettings`, :func:`load_profile`, :class:`QuadraticObjective`,
:func:`quadratic_form`, :func:`certificate`, :class:`GAResult`, :func:`fit_linear`,
:func:`minimize`.  Never imports typer or rich.
"""

from apm_cli.ga.engine import GAResult, fit_linear, minimize
from apm_cli.ga.objective import QuadraticObjective, certificate, lattice_limit, quadratic_form
from apm_cli.ga.settings import GASettings, load_profile

__all__ = [
    "GAResult",
    "GASettings",
    "QuadraticObjective",
    "certificate",
    "fit_linear",
    "lattice_limit",
    "load_profile",
    "minimize",
    "quadratic_form",
]
