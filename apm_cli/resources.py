"""Files shipped inside the package (``apm_cli/data/``), found with importlib.resources
so that they work the same from a clone, an editable or a regular install.

- ``paper/table2.yaml``, ``paper/table1.yaml``, ``paper/coefficients.yaml``: the
  paper's tables and published coefficients;
- ``ga/<name>.yaml``: the GA profiles, which a case (``ga.profile: fast``) or
  ``--profile fast`` names without a path;
- ``engines/<name>.parquet``: reference-engine thrust tables, which ``data.thrust``
  names without a path (``data.thrust: jt9d-7a``, the JT9D-7A-like climb table
  that ``datasets/jt9d-7a/thrust.parquet`` also holds).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def data_path(*parts: str) -> Path:
    """A file shipped in ``apm_cli/data``. The package is always installed as files
    (setuptools, no zip), so the resource is a real path."""
    return Path(str(files("apm_cli.data").joinpath(*parts)))


def paper_file(name: str) -> Path:
    """``table1.yaml``, ``table2.yaml`` or ``coefficients.yaml`` of the paper."""
    return data_path("paper", name)


def profile_names() -> list[str]:
    """The bundled GA profiles, by name (``fast``, ``paper``, ...)."""
    folder = data_path("ga")
    return sorted(p.stem for p in folder.glob("*.yaml"))


def bundled_profile(name: str | Path) -> Path | None:
    """The bundled GA profile called ``name`` (``fast`` or ``fast.yaml``), or None.

    Only a bare name qualifies: anything with a folder in it is a path.
    """
    name = str(name)
    if "/" in name or "\\" in name:
        return None
    stem = name[:-5] if name.endswith(".yaml") else name
    return data_path("ga", f"{stem}.yaml") if stem in profile_names() else None


def resolve_profile(value: str | Path, base: Path | None = None) -> Path:
    """A GA profile given in a case or on the command line: an existing file
    (relative to ``base`` when given, else to the working directory), else a
    bundled profile by name; unchanged when neither exists (the loader then says
    what is wrong)."""
    p = Path(value)
    candidate = p if p.is_absolute() or base is None else base / p
    if candidate.is_file():
        return candidate.resolve()
    return bundled_profile(value) or candidate


def bundled_table(name: str) -> Path | None:
    """The bundled reference-engine table called ``name`` (``jt9d-7a``), or None."""
    stem = str(name)[:-8] if str(name).endswith(".parquet") else str(name)
    if "/" in stem or "\\" in stem:
        return None
    p = data_path("engines", f"{stem}.parquet")
    return p if p.is_file() else None


def table_names() -> list[str]:
    return sorted(p.stem for p in data_path("engines").glob("*.parquet"))
