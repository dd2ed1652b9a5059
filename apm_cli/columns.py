"""Optional table columns that the case's method uses: a warning when one is missing.

The stages fall back quietly when a column is absent (a constant mass instead of
the fuel burnt), and the fallback can cost an order of magnitude in accuracy. Each stage
that falls back says so once, in its summary and in its artefact (``warnings``).
"""

from __future__ import annotations

# (improvement flag, table kind, column, what the stage does without it). The rate
# columns are no fallback: improved's joint identification needs them (identify.case_tables).
OPTIONAL_USES = (
    ("fuel_burn", "climb", "fuel_kg",
     "the mass stays at the initial weight along the climb"),
    ("fuel_burn", "descent", "weight_kg",
     "the mass stays constant along the descent"),
)


def missing_column_warnings(case, kind: str, table, path) -> list[str]:
    """One line per optional column of ``table`` that ``case``'s method would use
    but the table lacks, saying what is done instead and how to silence it."""
    out = []
    for flag, table_kind, column, fallback in OPTIONAL_USES:
        if table_kind == kind and case.uses(flag) and column not in table:
            out.append(f"{path}: no {column} column, which improved.{flag} uses: {fallback}; "
                       f"add the column, or set improved.{flag}: false in {case.path}")
    return out
