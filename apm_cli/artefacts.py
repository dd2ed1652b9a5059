"""Input tables and stage artefacts: reading, validation, atomic writes, provenance.

Input tables (flight-manual climb and descent tables, engine thrust tables)
come as Parquet or CSV with the unit in every column name. ``read_table``
accepts a few unit-suffixed alternatives (``altitude_m``, ``time_s``, ...),
converts them to the canonical column at the boundary, validates the values
and returns float64 arrays sorted by the table's key. Every error is an
``InputError`` that names the file, the column and the first bad data row
(1-based, the header not counted), and says what would be right.

Artefacts are JSON and Parquet files written atomically (temp file in the
same folder, fsync, ``os.replace``): a failed write leaves an earlier
artefact byte-identical and no temp file behind. No pickle anywhere.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import hashlib
import json
import math
import os
import platform
import re
import secrets
import shutil
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from apm_cli import __version__
from apm_cli.errors import ApmError, InputError
from apm_cli.units import FT_M as M_PER_FT
from apm_cli.units import KT_M_S as M_S_PER_KT
from apm_cli.units import LB_KG as KG_PER_LB
from apm_cli.units import LBF_N as N_PER_LBF
from apm_cli.units import MIN_S as S_PER_MIN
from apm_cli.units import NM_M

KM_PER_NM = NM_M / 1000.0
M_S_PER_FT_MIN = M_PER_FT / S_PER_MIN

PARQUET_METADATA_KEY = b"apm"
TABLE_SUFFIXES = (".parquet", ".csv")


# --- Table schemas ------------------------------------------------------------


@dataclass(frozen=True)
class Quantity:
    """One physical quantity of an input table."""

    stem: str  # the column's name without its unit, e.g. "altitude"
    unit: str | None  # the canonical unit suffix, "ft"; None: dimensionless ("mach")
    # Other accepted unit suffixes, each with its conversion to the canonical unit.
    alternatives: Mapping[str, Callable[[np.ndarray], np.ndarray]] = field(default_factory=dict)
    nonnegative: bool = False  # a negative value is an error

    @property
    def column(self) -> str:
        """Canonical column name, e.g. ``"altitude_ft"``."""
        return self.stem if self.unit is None else f"{self.stem}_{self.unit}"

    @property
    def units(self) -> tuple[str, ...]:
        """Every accepted unit suffix, the canonical one first."""
        return ((self.unit,) if self.unit else ()) + tuple(self.alternatives)


QUANTITIES: dict[str, Quantity] = {
    q.column: q
    for q in (
        Quantity("mach", None, nonnegative=True),
        Quantity("altitude", "ft", {"m": lambda x: x / M_PER_FT}),
        Quantity("thrust", "lbf", {"n": lambda x: x / N_PER_LBF}, nonnegative=True),
        Quantity("time", "min", {"s": lambda x: x / S_PER_MIN}, nonnegative=True),
        Quantity("weight", "kg", {"lb": lambda x: x * KG_PER_LB}, nonnegative=True),
        Quantity("tas", "kt", {"m_s": lambda x: x / M_S_PER_KT}, nonnegative=True),
        # Any sign here; plausibility.py requires the tables' positive convention.
        Quantity("roc", "ft_min", {"m_s": lambda x: x / M_S_PER_FT_MIN}),
        Quantity("rod", "ft_min", {"m_s": lambda x: x / M_S_PER_FT_MIN}),
        Quantity("fuel", "kg", {"lb": lambda x: x * KG_PER_LB}, nonnegative=True),
        Quantity("distance", "nm", {"km": lambda x: x / KM_PER_NM}, nonnegative=True),
    )
}


@dataclass(frozen=True)
class TableSchema:
    """What an input table of one kind (thrust, climb, descent) must hold."""

    kind: str
    required: tuple[str, ...]  # canonical column names
    optional: tuple[str, ...] = ()
    key: tuple[str, ...] = ()  # what identifies a row (once only), in sort order
    # (along, value): within each group of the key columns before ``along``, ``value``
    # increases strictly with ``along``; ``meaning`` says what it is, for the message.
    increasing: tuple[str, str] | None = None
    meaning: str = ""

    @property
    def columns(self) -> tuple[str, ...]:
        """Required then optional canonical columns."""
        return self.required + self.optional


TABLE_SCHEMAS: dict[str, TableSchema] = {
    "thrust": TableSchema("thrust", required=("mach", "altitude_ft", "thrust_lbf"),
                          key=("altitude_ft", "mach")),
    "climb": TableSchema("climb", required=("weight_kg", "altitude_ft", "time_min"),
                         optional=("tas_kt", "roc_ft_min", "fuel_kg", "distance_nm"),
                         key=("weight_kg", "altitude_ft"), increasing=("altitude_ft", "time_min"),
                         meaning="time to climb from the start level"),
    "descent": TableSchema("descent", required=("altitude_ft", "time_min"),
                           optional=("weight_kg", "tas_kt", "rod_ft_min"), key=("altitude_ft",),
                           increasing=("altitude_ft", "time_min"),
                           meaning="time to descend to the end level"),
}


# --- Reading input tables -----------------------------------------------------

_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_NON_FINITE = re.compile(r"[+-]?(nan|inf|infinity)", re.IGNORECASE)
_MISSING = {"", "na", "n/a", "null", "none", "#n/a"}


def read_table(path: str | os.PathLike, kind: str) -> dict[str, np.ndarray]:
    """Read and validate a ``.parquet`` or ``.csv`` table of ``kind`` (a key of
    ``TABLE_SCHEMAS``): one float64 array per canonical column present, in canonical
    units (ft, min, kg, lbf, kt, ft/min, nm), sorted by the schema's key. Any problem is
    an InputError that names the file, the column and the first bad row."""
    if kind not in TABLE_SCHEMAS:
        raise InputError(f"unknown table kind {kind!r}; accepted: {', '.join(TABLE_SCHEMAS)}")
    schema = TABLE_SCHEMAS[kind]
    path = Path(path)
    name = str(path)
    table = _read_arrow_table(path)
    columns = _resolve_columns(name, table.column_names, schema)
    if table.num_rows == 0:
        raise InputError(
            f"{name}: no data rows; a {kind} table needs at least one row under its header"
        )
    values: dict[str, np.ndarray] = {}
    for canonical, (source, convert) in columns.items():
        raw = _to_float64(name, source, table.column(source))
        quantity = QUANTITIES[canonical]
        if quantity.nonnegative:
            negative = np.flatnonzero(raw < 0)
            if negative.size:
                row = int(negative[0])
                raise InputError(
                    f"{name}: column {source!r}, row {row + 1}: negative value {raw[row]:.15g}; "
                    f"{quantity.stem} must be zero or positive"
                )
        values[canonical] = convert(raw) if convert is not None else raw
    labels = None
    if kind == "descent" and "weight_kg" in values:
        # (weight, altitude) first: a repeated row is a duplicate, not another descent
        _check_duplicates(name, replace(schema, key=("weight_kg", "altitude_ft")),
                          values, np.lexsort((values["altitude_ft"], values["weight_kg"])),
                          hint=" (two descents at one weight? give each its own table)")
        labels = descent_labels(values, name)
    order = np.lexsort([values[k] for k in reversed(schema.key)]
                       + ([] if labels is None else [labels]))
    _check_duplicates(name, schema, values, order, labels)
    if schema.increasing is not None:
        _check_increasing(name, schema, values, order, labels)
    return {k: np.ascontiguousarray(v[order], dtype=np.float64) for k, v in values.items()}


def _read_arrow_table(path: Path) -> pa.Table:
    """Read the file into an Arrow table; CSV cells stay text, parsed later. The bytes
    are read once (:func:`input_bytes`), so the table and its recorded sha256 agree."""
    suffix = path.suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise InputError(
            f"{path}: unsupported file type {path.suffix or '(no suffix)'!r}; "
            f"accepted: {', '.join(TABLE_SUFFIXES)}"
        )
    if not path.exists():
        raise InputError(f"{path} not found; check the data path in the config")
    if not path.is_file():
        raise InputError(f"{path} is not a file; give the path of a {suffix} table")
    data = input_bytes(path)
    try:
        if suffix == ".parquet":
            buffer = pa.BufferReader(data)
            names = pq.ParquetFile(buffer).schema_arrow.names
            twice = next((n for i, n in enumerate(names) if n in names[:i]), None)
            if twice is not None:
                raise InputError(f"{path}: column {twice!r} appears more than once; keep one")
            return pq.read_table(pa.BufferReader(data))
        data = _csv_text(path, data)
        # Read every cell as text so that a bad cell is reported by its row
        # rather than silently turning a column into strings or nulls.
        with pa_csv.open_csv(pa.BufferReader(data)) as reader:
            names = reader.schema.names
        return pa_csv.read_csv(
            pa.BufferReader(data),
            convert_options=pa_csv.ConvertOptions(
                column_types={n: pa.string() for n in names}, strings_can_be_null=False
            ),
        )
    except (pa.ArrowException, OSError, ValueError) as exc:
        kind = "Parquet" if suffix == ".parquet" else "CSV"
        raise InputError(f"{path}: not a readable {kind} file ({_arrow_reason(exc)})") from exc


_CSV_EXPECTED = "apm reads UTF-8 CSV with ',' between fields and '.' for decimals"


def _csv_text(path: Path, data: bytes) -> bytes:
    """The CSV's bytes as the reader wants them: a UTF-8 byte-order mark and Excel's
    ``sep=,`` first line dropped; another encoding, separator or decimal comma refused
    with what was found."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")) or data[:200].count(b"\x00") > 2:
        raise InputError(f"{path}: UTF-16 text; {_CSV_EXPECTED} (save it as 'CSV UTF-8')")
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise InputError(f"{path}: line {line}: byte 0x{data[exc.start]:02x} is not UTF-8 "
                         f"(Latin-1 or Windows-1252 text?); {_CSV_EXPECTED} (save it as "
                         "'CSV UTF-8')") from None
    first, _, rest = text.partition("\n")
    sep = re.fullmatch(r"\s*sep=(.)\s*", first)
    if sep:
        if sep.group(1) != ",":
            raise InputError(f"{path}: line 1: sep={sep.group(1)} (fields separated by "
                             f"{sep.group(1)!r}); {_CSV_EXPECTED}")
        text, first = rest, rest.partition("\n")[0]
    if ";" in first and "," not in first:
        raise InputError(f"{path}: line 1: fields separated by ';' (a spreadsheet's export "
                         f"with decimal commas?); {_CSV_EXPECTED}")
    width = first.count(",")
    for i, line in enumerate(text.splitlines()[1:], start=1):
        if line.strip() and line.count(",") > width and re.search(r"\d,\d", line):
            raise InputError(f"{path}: row {i}: {line.count(',') + 1} fields under a header "
                             f"of {width + 1} (decimal commas, e.g. 1,5?); {_CSV_EXPECTED}")
    return text.encode("utf-8")


def _arrow_reason(exc: BaseException) -> str:
    """Arrow's reason without the file content it quotes (``...got 2: <the line>``)."""
    text = " ".join(str(exc).split())
    text = re.sub(r"(got \d+)(: .*)$", r"\1", text)
    return text if len(text) <= 160 else text[:160] + "..."


def _resolve_columns(
    name: str, found: list[str], schema: TableSchema
) -> dict[str, tuple[str, Callable[[np.ndarray], np.ndarray] | None]]:
    """Map each canonical column to the file's column and its unit conversion."""
    normalised: dict[str, str] = {}
    for column in found:
        key = column.strip().lower()
        if key in normalised:
            raise InputError(f"{name}: column {column!r} appears more than once; keep one")
        normalised[key] = column
    stems = {QUANTITIES[c].stem: QUANTITIES[c] for c in schema.columns}
    resolved: dict[str, tuple[str, Callable[[np.ndarray], np.ndarray] | None]] = {}
    for key, column in normalised.items():
        stem, _, unit = key.partition("_")
        quantity = stems.get(stem)
        if quantity is None or quantity.unit is None:
            continue  # an extra column, e.g. a comment; ignored
        if unit == quantity.unit:
            convert = None
        elif unit in quantity.alternatives:
            convert = quantity.alternatives[unit]
        else:
            raise InputError(
                f"{name}: column {column!r}: unknown unit {unit or '(none)'!r} for {stem}; "
                f"accepted: {', '.join(quantity.units)}"
            )
        if quantity.column in resolved:
            other = resolved[quantity.column][0]
            raise InputError(f"{name}: columns {other!r} and {column!r} both give {stem}; keep one")
        resolved[quantity.column] = (column, convert)
    for quantity in (QUANTITIES[c] for c in schema.columns if QUANTITIES[c].unit is None):
        if quantity.column in normalised:
            resolved[quantity.column] = (normalised[quantity.column], None)
    missing = [c for c in schema.required if c not in resolved]
    if missing:
        wanted = []
        for column in missing:
            quantity = QUANTITIES[column]
            alternatives = [f"{quantity.stem}_{u}" for u in quantity.alternatives]
            also = f" (or {', '.join(alternatives)})" if alternatives else ""
            wanted.append(f"{column!r}{also}")
        raise InputError(
            f"{name}: missing required column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(wanted)} for a {schema.kind} table; "
            f"columns found: {_columns_found(found)}"
        )
    # Keep the schema's column order so that errors come in a predictable order.
    return {c: resolved[c] for c in schema.columns if c in resolved}


def _short(text: str | None, limit: int = 24) -> str:
    """A cell quoted in a message: only its beginning."""
    text = "" if text is None else str(text)
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "..."


_COLUMN_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_ ]{0,39}")
_MAX_COLUMNS_SHOWN = 12


def _columns_found(found: list[str]) -> str:
    """The file's column names for a message: only what looks like a column name,
    (a CSV's first line may be anything, e.g. a secret), a few, each short."""
    names = [c for c in found if _COLUMN_NAME.fullmatch(c)]
    shown = ", ".join(names[:_MAX_COLUMNS_SHOWN])
    hidden = len(found) - min(len(names), _MAX_COLUMNS_SHOWN)
    if hidden:
        shown += f"{', ' if shown else ''}{hidden} other field(s) not shown"
    return shown or "(none)"


def _to_float64(name: str, column: str, data: pa.ChunkedArray) -> np.ndarray:
    """Convert one column to float64, rejecting text, missing and non-finite values."""
    kind = data.type
    if pa.types.is_string(kind) or pa.types.is_large_string(kind):
        return _parse_text(name, column, data.to_pylist())
    if pa.types.is_null(kind):
        _raise_missing(name, column, 0)
    if not (pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_decimal(kind)):
        raise InputError(
            f"{name}: column {column!r}, row 1: non-numeric column of type {kind}; "
            "give plain numbers"
        )
    if data.null_count:
        row = next(i for i, v in enumerate(data.is_null().to_pylist()) if v)
        _raise_missing(name, column, row)
    # unsafe: a uint64 beyond 2^53 becomes its nearest float (checked for range later)
    values = data.cast(pa.float64(), safe=False).to_numpy().astype(np.float64, copy=True)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        row = int(bad[0])
        _raise_non_finite(name, column, row, str(values[row]))
    return values


def _parse_text(name: str, column: str, cells: list[str | None]) -> np.ndarray:
    """Parse text cells as decimal numbers; the first bad cell is reported."""
    values = np.empty(len(cells), dtype=np.float64)
    for row, cell in enumerate(cells):
        text = "" if cell is None else cell.strip()
        if _NUMBER.fullmatch(text):
            values[row] = float(text)
        elif _NON_FINITE.fullmatch(text):
            _raise_non_finite(name, column, row, text)
        elif text.lower() in _MISSING:
            _raise_missing(name, column, row)
        else:
            raise InputError(
                f"{name}: column {column!r}, row {row + 1}: non-numeric value "
                f"{_short(cell)}; "
                "give a plain decimal number (e.g. 1234.5)"
            )
    return values


def _raise_missing(name: str, column: str, row: int) -> None:
    raise InputError(
        f"{name}: column {column!r}, row {row + 1}: missing value (empty cell or null); "
        "every row needs a finite number"
    )


def _raise_non_finite(name: str, column: str, row: int, text: str) -> None:
    raise InputError(
        f"{name}: column {column!r}, row {row + 1}: value {text} is not finite; "
        "every row needs a finite number (no NaN or inf)"
    )


def _check_duplicates(
    name: str, schema: TableSchema, values: dict[str, np.ndarray], order: np.ndarray,
    labels: np.ndarray | None = None, hint: str = "",
) -> None:
    """Reject two rows with the same key (within one descent: ``labels``); report the
    first repeat in file order."""
    if order.size < 2:
        return
    keys = np.column_stack([values[k][order] for k in schema.key]
                           + ([] if labels is None else [labels[order]]))
    same = np.all(keys[1:] == keys[:-1], axis=1)
    if not same.any():
        return
    # lexsort is stable, so within equal keys the rows keep their file order
    # and order[i + 1] is a later row than order[i].
    later = order[1:][same]
    earlier = order[:-1][same]
    first = int(np.argmin(later))
    row, previous = int(later[first]), int(earlier[first])
    key_text = ", ".join(f"{k} {values[k][row]:.15g}" for k in schema.key)
    raise InputError(
        f"{name}: column {schema.key[-1]!r}, row {row + 1}: duplicate of row {previous + 1} "
        f"({key_text}); each ({', '.join(schema.key)}) may appear only once{hint}"
    )


def descent_labels(values: Mapping[str, np.ndarray], name: str = "") -> np.ndarray:
    """Which descent each row of a descent table is in (0, 1, ..., lightest first; all
    0 for a table of one descent).

    A table holds several descents when an altitude repeats; its ``weight_kg`` tells
    them apart: each descent's weight on every row, or its mass along it (falling as it
    descends) in a range no other descent's reaches. In weight order a descent's
    altitudes rise, so a descent ends where the altitude falls back."""
    h = values["altitude_ft"]
    w = values.get("weight_kg")
    if w is None or np.unique(h).size == h.size:
        return np.zeros(h.size, dtype=np.int64)
    order = np.lexsort((h, w))
    new = np.r_[True, h[order][1:] <= h[order][:-1]]
    labels = np.empty(h.size, dtype=np.int64)
    labels[order] = np.cumsum(new) - 1
    levels, counts = np.unique(h, return_counts=True)
    if labels.max() + 1 != counts.max():
        i = int(np.argmax(counts))
        raise InputError(
            f"{name}: column 'weight_kg': altitude {levels[i]:.15g} ft is in {counts[i]} "
            f"rows, but by weight the rows make {labels.max() + 1} descents; in a table of "
            "several descents each descent's weight_kg sets it apart: its weight on every "
            "row, or its mass along it in a range no other descent's reaches (or give each "
            "descent its own table)")
    return labels


def descents(table: Mapping[str, np.ndarray]) -> list[dict[str, np.ndarray]]:
    """A descent table read by :func:`read_table` as its descents, lightest first, each
    sorted by altitude (one for a table of one descent)."""
    labels = descent_labels(table)
    return [{k: v[labels == i] for k, v in table.items()} for i in range(labels.max() + 1)]


def read_parts(path: str | os.PathLike, kind: str) -> list[dict[str, np.ndarray]]:
    """:func:`read_table`; a descent table as its :func:`descents`."""
    table = read_table(path, kind)
    return descents(table) if kind == "descent" else [table]


def _check_increasing(
    name: str, schema: TableSchema, values: dict[str, np.ndarray], order: np.ndarray,
    labels: np.ndarray | None = None,
) -> None:
    """Require ``value`` to increase strictly with ``along`` within each group (and
    each descent: ``labels``)."""
    along, value = schema.increasing
    groups = schema.key[: schema.key.index(along)]
    if order.size < 2:
        return
    same_group = np.ones(order.size - 1, dtype=bool)
    for g in groups:
        same_group &= values[g][order][1:] == values[g][order][:-1]
    if labels is not None:
        same_group &= labels[order][1:] == labels[order][:-1]
    v = values[value][order]
    bad = np.flatnonzero(same_group & (v[1:] <= v[:-1]))
    if not bad.size:
        return
    i = int(bad[0])
    row, previous = int(order[i + 1]), int(order[i])
    where = "".join(f" at {g} {values[g][row]:.15g}" for g in groups)
    if labels is not None and labels.max() > 0:
        where += (f" in the descent from {values['weight_kg'][labels == labels[row]].max():.15g}"
                  " kg")
    raise InputError(
        f"{name}: column {value!r}, row {row + 1}: {value} {values[value][row]:.15g} at "
        f"{along} {values[along][row]:.15g} is not greater than {values[value][previous]:.15g} at "
        f"{along} {values[along][previous]:.15g} (row {previous + 1}){where}; "
        f"the {schema.meaning} must increase strictly with altitude"
    )


# --- Hashes and provenance ----------------------------------------------------


# Inside :func:`input_snapshot` (one stage run) every input file is read once: the
# table a stage fits, the sha256 in its lineage and the one in its provenance are
# of the same bytes, even when the file is overwritten while the stage runs.
_SNAPSHOT: contextvars.ContextVar[dict | None] = contextvars.ContextVar(
    "apm_input_snapshot", default=None)


@contextlib.contextmanager
def input_snapshot(known: Mapping[str | os.PathLike, str] | None = None) -> Iterator[None]:
    """Read each input file once in the block; ``known``: sha256 of files already read
    (the case file, hashed by its loader)."""
    snap = {_snapshot_key(p): (sha, None) for p, sha in (known or {}).items()}
    token = _SNAPSHOT.set(snap)
    try:
        yield
    finally:
        _SNAPSHOT.reset(token)


def _snapshot_key(path) -> str:
    return os.path.realpath(path)


def input_bytes(path: str | os.PathLike) -> bytes:
    """The bytes of an input file: read now, or those read earlier in the open
    :func:`input_snapshot` (whose sha256 :func:`sha256_file` then gives)."""
    snap = _SNAPSHOT.get()
    key = _snapshot_key(path)
    if snap is not None and snap.get(key, (None, None))[1] is not None:
        return snap[key][1]
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise InputError(f"{path} not found; check the data path in the config") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if snap is not None:
        snap[key] = (hashlib.sha256(data).hexdigest(), data)
    return data


def input_sha256(path: str | os.PathLike) -> str:
    """sha256 of an input file, read into the open :func:`input_snapshot` if any."""
    data = input_bytes(path)
    snap = _SNAPSHOT.get()
    return snap[_snapshot_key(path)][0] if snap is not None else hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes (of those read, for a file of the open
    :func:`input_snapshot`)."""
    snap = _SNAPSHOT.get()
    if snap is not None and _snapshot_key(path) in snap:
        return snap[_snapshot_key(path)][0]
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                digest.update(chunk)
    except FileNotFoundError:
        raise InputError(f"{path} not found; cannot record its sha256") from None
    return digest.hexdigest()


def provenance(config_path: str | os.PathLike | None, input_paths: list, started: float,
               extra: dict | None = None) -> dict:
    """What produced an artefact: version, time, the case config and every file the stage
    read (``input_paths``) with their sha256, the platform, then ``extra`` (a key that
    clashes with a standard entry is a ValueError). ``started``: when the stage started,
    by ``time.perf_counter()`` (preferred) or ``time.time()``."""
    # An epoch timestamp is ~1.7e9 s; a perf_counter value would need decades
    # of uptime to get there, so the two cannot be confused.
    now = time.time() if started > 1e9 else time.perf_counter()
    record: dict[str, Any] = {
        "apm_version": __version__,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
        "wall_time_s": round(now - started, 6),
        "config": None
        if config_path is None
        else {"path": str(config_path), "sha256": sha256_file(config_path)},
        "inputs": [{"path": str(p), "sha256": sha256_file(p)} for p in input_paths],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pyarrow": pa.__version__,
        "platform": platform.platform(),
    }
    for key, value in (extra or {}).items():
        if key in record:
            raise ValueError(f"provenance: extra key {key!r} clashes with a standard entry")
        record[key] = value
    return record


# --- Writing and reading artefacts --------------------------------------------


def _jsonable(obj: Any, where: str) -> Any:
    """Plain-Python copy of ``obj`` for JSON; numpy values converted, NaN/inf refused."""
    if isinstance(obj, Mapping):
        out = {}
        for key, value in obj.items():
            if not isinstance(key, str):
                raise TypeError(f"{where}: key {key!r} is {type(key).__name__}, not str")
            out[key] = _jsonable(value, f"{where}.{key}")
        return out
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist(), where)
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if obj is None or isinstance(obj, (bool, np.bool_)):
        return None if obj is None else bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        if not math.isfinite(value):
            raise ValueError(f"{where}: {value} cannot be written as JSON; give a finite number")
        return value
    if isinstance(obj, (str, np.str_)):
        return str(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{where}: {type(obj).__name__} cannot be written as JSON")


def _fsync_dir(folder: Path) -> None:
    """Make a rename durable; not every platform can open a directory."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_error(path: Path, exc: OSError) -> ApmError:
    """A failed write, named by its file; a folder we may not write is bad input."""
    why = exc.strerror or str(exc)
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return InputError(f"cannot write {path}: {why}; choose a writable --out folder")
    return ApmError(f"cannot write {path}: {why}")


def _atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], None]) -> Path:
    """Write through ``write(fh)`` into a temp file next to ``path``, then rename. On any
    failure the temp file is removed and ``path`` stays as it was; OS errors become an
    ApmError naming the file (InputError: a folder not writable). Inside a
    :func:`stage_outputs` block, a file of the stage's folder goes to its staging folder."""
    shown = Path(path)
    path = _staged_path(shown)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    created = False
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # os.open with 0o666 honours the umask, unlike mkstemp's 0o600.
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        created = True
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if created:  # never let the clean-up's own error hide the real one
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _write_error(shown, exc) from exc
        raise
    _fsync_dir(path.parent)
    return path


def write_json(path: str | os.PathLike, obj: dict) -> Path:
    """Write ``obj`` as JSON (indent 2, key order kept), atomically. numpy values become
    numbers and lists; NaN or inf (ValueError) or an unsupported type (TypeError) is
    refused, naming the key path, before anything touches the disk."""
    text = json.dumps(_jsonable(obj, "$"), indent=2, allow_nan=False) + "\n"
    return write_bytes(path, text.encode("utf-8"))


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, rename)."""
    return _atomic_write(path, lambda fh: fh.write(data))


def write_parquet(path: str | os.PathLike, columns: dict[str, np.ndarray],
                  metadata: dict | None = None) -> Path:
    """Write 1-D arrays of equal length as a Parquet file, atomically; ``metadata``
    (provenance, units, ...) as JSON under the schema key ``b"apm"`` (as ``write_json``)."""
    lengths = {k: np.shape(v) for k, v in columns.items()}
    if any(len(s) != 1 for s in lengths.values()) or len({s for s in lengths.values()}) > 1:
        raise ValueError(f"write_parquet {path}: columns must be 1-D of equal length: {lengths}")
    table = pa.table({k: pa.array(np.asarray(v)) for k, v in columns.items()})
    meta = json.dumps(_jsonable(metadata or {}, "metadata"), allow_nan=False)
    table = table.replace_schema_metadata({PARQUET_METADATA_KEY: meta.encode("utf-8")})
    return _atomic_write(path, lambda fh: pq.write_table(table, fh))


def _missing_artefact(path: Path, produced_by: str | None) -> InputError:
    remedy = f": run `apm {produced_by}` first" if produced_by else ""
    return InputError(f"{path} not found{remedy}")


def _rerun(produced_by: str | None) -> str:
    return f"; rerun `apm {produced_by}`" if produced_by else ""


def read_json(path: str | os.PathLike, produced_by: str | None = None) -> dict:
    """Read a JSON artefact (an object at the top level); ``produced_by``, the stage that
    writes it (``"fit-thrust"``), is named when the file is missing or damaged."""
    path = Path(path)
    try:  # a file the running stage wrote itself is read from its staging folder
        text = (staged_copy(path) or path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise _missing_artefact(path, produced_by) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({exc}){_rerun(produced_by)}") from exc

    def refuse(token: str) -> None:
        raise ValueError(f"non-finite number {token}")

    try:
        obj = json.loads(text, parse_constant=refuse)
    except ValueError as exc:
        raise InputError(f"{path}: not valid JSON ({exc}){_rerun(produced_by)}") from exc
    if not isinstance(obj, dict):
        raise InputError(
            f"{path}: expected a JSON object, found {type(obj).__name__}{_rerun(produced_by)}"
        )
    return obj


def read_parquet(
    path: str | os.PathLike, produced_by: str | None = None
) -> tuple[dict[str, np.ndarray], dict]:
    """Read a Parquet artefact: its columns as numpy arrays and its ``apm`` metadata
    (``{}`` without)."""
    path = Path(path)
    source = staged_copy(path) or path  # the running stage's own file, if it wrote one
    if not source.exists():
        raise _missing_artefact(path, produced_by)
    try:
        table = pq.read_table(source)
    except (pa.ArrowException, OSError) as exc:
        raise InputError(
            f"{path}: not a readable Parquet file ({exc}){_rerun(produced_by)}"
        ) from exc
    raw = (table.schema.metadata or {}).get(PARQUET_METADATA_KEY)
    try:
        metadata = json.loads(raw.decode("utf-8")) if raw else {}
    except ValueError as exc:
        raise InputError(f"{path}: damaged apm metadata ({exc}){_rerun(produced_by)}") from exc
    # np.array copies, so the arrays are writable whatever the chunking.
    columns = {
        name: np.array(table.column(name).to_numpy(zero_copy_only=False))
        for name in table.column_names
    }
    return columns, metadata


# --- All-or-nothing stage outputs ---------------------------------------------
#
# A stage writes several files that belong together (thrust.json, its residuals,
# its history). Inside ``stage_outputs(out, stage)`` every artefact written to
# ``out`` goes to a staging folder ``out/.apm-staging-<stage>-<pid>-<hex>/``.
# On success the stage's manifest (every file's sha256, plus what the caller
# records) is written into it and the folder is renamed to
# ``.apm-commit-<stage>-<hex>``: that rename is the commit point. The files are
# then renamed into ``out`` and the manifest to ``out/.apm/<stage>.json``, last.
# A stage that fails or is killed before the commit leaves the previous set
# untouched (its staging folder is removed on the way out, or by the next run
# when the process was killed); one killed after it is rolled forward by the
# next reader or writer (``recover``). Readers compare each file with its
# manifest, so a mixed set is never used.

MANIFEST_DIR = ".apm"
STAGING_PREFIX = ".apm-staging-"
COMMIT_PREFIX = ".apm-commit-"
MANIFEST_NAME = "MANIFEST.json"
_STALE_TMP = re.compile(r"\..+\.[0-9a-f]{8}\.tmp")
_STALE_TMP_AGE_S = 600.0  # an atomic write's temp file lives for milliseconds


@dataclass
class StageOutputs:
    """The open output set of one stage run (see :func:`stage_outputs`)."""

    out: Path
    stage: str
    staging: Path
    record: dict = field(default_factory=dict)  # written into the manifest

    def owns(self, path: Path) -> bool:
        return path.parent.resolve() == self.out.resolve()


_OPEN: contextvars.ContextVar[tuple[StageOutputs, ...]] = contextvars.ContextVar(
    "apm_stage_outputs", default=())


def _staged_path(path: Path) -> Path:
    for tx in reversed(_OPEN.get()):
        if tx.owns(path):
            return tx.staging / path.name
    return path


def staged_copy(path: str | os.PathLike) -> Path | None:
    """The not yet committed version of ``path`` written by the open stage, if any."""
    staged = _staged_path(Path(path))
    return staged if staged != Path(path) and staged.exists() else None


def manifest_path(out: str | os.PathLike, stage: str) -> Path:
    return Path(out) / MANIFEST_DIR / f"{stage}.json"


def open_stage_outputs() -> tuple[StageOutputs, ...]:
    """The stage output sets open in this context, innermost last."""
    return _OPEN.get()


@contextlib.contextmanager
def stage_outputs(out: str | os.PathLike, stage: str,
                  record: dict | None = None) -> Iterator[StageOutputs]:
    """Make every artefact that ``stage`` writes into ``out`` appear together or not at all.

    ``record`` (and whatever is added to ``tx.record`` in the block) goes into
    the manifest ``out/.apm/<stage>.json`` with the files' sha256. A block that
    writes nothing changes nothing.
    """
    out = Path(out)
    with out_lock(out), _stage_outputs(out, stage, record) as tx:
        yield tx


@contextlib.contextmanager
def _stage_outputs(out: Path, stage: str, record: dict | None) -> Iterator[StageOutputs]:
    try:
        out.mkdir(parents=True, exist_ok=True)
        recover(out)
        staging = out / f"{STAGING_PREFIX}{stage}-{os.getpid()}-{secrets.token_hex(4)}"
        staging.mkdir()
        # the commit renames the manifest into .apm: both must be on one filesystem
        meta = out / MANIFEST_DIR
        if meta.exists() and meta.stat().st_dev != staging.stat().st_dev:
            staging.rmdir()
            raise InputError(f"{meta}: on another filesystem than {out} (a link?); apm "
                             f"commits by renaming into it: make {meta} a plain folder")
    except OSError as exc:
        raise _write_error(out, exc) from exc
    tx = StageOutputs(out, stage, staging, dict(record or {}))
    token = _OPEN.set((*_OPEN.get(), tx))
    try:
        yield tx
        _OPEN.reset(token)
        token = None
        _commit(tx)
    finally:
        if token is not None:
            _OPEN.reset(token)
        shutil.rmtree(staging, ignore_errors=True)


def _commit(tx: StageOutputs) -> None:
    files = sorted(p.name for p in tx.staging.iterdir() if not _STALE_TMP.fullmatch(p.name))
    if not files:
        return
    previous = read_manifest(tx.out, tx.stage)
    manifest = {
        "stage": tx.stage,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
        "files": {name: sha256_file(tx.staging / name) for name in files},
        # files of the previous set that this run did not write: removed with the commit
        "removed": sorted(set((previous or {}).get("files", {})) - set(files)),
        **tx.record,
    }
    text = json.dumps(_jsonable(manifest, "manifest"), indent=2, allow_nan=False) + "\n"
    try:
        (tx.out / MANIFEST_DIR).mkdir(exist_ok=True)
        with open(tx.staging / MANIFEST_NAME, "wb") as fh:
            fh.write(text.encode("utf-8"))
            fh.flush()
            os.fsync(fh.fileno())
        _fsync_dir(tx.staging)
        committed = tx.out / f"{COMMIT_PREFIX}{tx.stage}-{secrets.token_hex(4)}"
        os.rename(tx.staging, committed)  # the commit point
        _fsync_dir(tx.out)
    except OSError as exc:
        raise _write_error(tx.out, exc) from exc
    _roll_forward(committed)


# a file of out: plain names joined by "/" (never ".", "..", "/x", ".apm..." or a backslash)
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._ -]{0,199}")
_STAGE_NAME = re.compile(r"[a-z][a-z0-9-]{0,39}")
_SHA256 = re.compile(r"[0-9a-f]{64}")


def manifest_problem(obj: Any, stage: str | None = None) -> str | None:
    """What makes ``obj`` not a stage manifest this version wrote, or None. A manifest
    is input like any other: every name in it must be a plain file name of its output
    folder (no folder part, no ``..``), so acting on it never touches another path."""
    if not isinstance(obj, dict):
        return f"expected a JSON object, found {type(obj).__name__}"
    name = obj.get("stage")
    if not isinstance(name, str) or not _STAGE_NAME.fullmatch(name):
        return f"stage: must be a stage name, got {str(name)[:40]!r}"
    if stage is not None and name != stage:
        return f"stage: {name!r} where {stage!r} is expected"
    for key, shas in (("files", True), ("read", True), ("removed", False)):
        value = obj.get(key, {} if shas else [])
        if key == "files" and value == {}:
            return "files: missing or empty (the files of the set and their sha256)"
        if not isinstance(value, dict if shas else list):
            return f"{key}: must be {'an object' if shas else 'a list'}, got {type(value).__name__}"
        for n in value:
            if not (isinstance(n, str) and all(_PLAIN_NAME.fullmatch(c) for c in n.split("/"))):
                return f"{key}: {str(n)[:40]!r} is not the name of a file of the output folder"
            if shas and not (isinstance(value[n], str) and _SHA256.fullmatch(value[n])):
                return f"{key}.{n}: must be a sha256 (64 hex digits)"
    return None


def _roll_forward(committed: Path) -> None:
    """Move a committed set into place; safe to repeat, and to run concurrently. A set
    whose manifest is missing, damaged or not valid (:func:`manifest_problem`) is
    dropped unread: the previous set stays, and nothing outside the set is touched."""
    out = committed.parent
    stage = committed.name[len(COMMIT_PREFIX):].rpartition("-")[0]
    try:
        manifest = json.loads((committed / MANIFEST_NAME).read_text(encoding="utf-8"))
    except FileNotFoundError:  # already moved into place by someone else
        with contextlib.suppress(OSError):
            committed.rmdir()
        return
    except (OSError, ValueError):  # damaged beyond use: the previous set stays
        shutil.rmtree(committed, ignore_errors=True)
        return
    if manifest_problem(manifest, stage) is not None:
        shutil.rmtree(committed, ignore_errors=True)
        return
    inside = out.resolve()
    for name in manifest["files"]:  # a folder of out may be a link: never follow it out
        if (out / name).parent.resolve() == (inside / name).parent:
            with contextlib.suppress(FileNotFoundError):
                os.replace(committed / name, out / name)
    for name in manifest.get("removed", []):
        if (out / name).parent.resolve() == (inside / name).parent:
            with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                os.unlink(out / name)
    with contextlib.suppress(FileNotFoundError):
        os.replace(committed / MANIFEST_NAME, manifest_path(out, stage))
    _fsync_dir(out)
    shutil.rmtree(committed, ignore_errors=True)


# --- One writer per output folder ---------------------------------------------
#
# A command that writes into ``out`` holds an exclusive flock on the folder itself
# (no lock file to leave behind; the OS releases it when the process dies, however it
# dies). A second command refuses at once with one line instead of interleaving its
# stages with the first one's. Re-entrant within a process (a command, then each of
# its stages).

_HELD: dict[tuple[int, int], list] = {}  # (st_dev, st_ino) -> [fd, depth]


@contextlib.contextmanager
def out_lock(out: str | os.PathLike) -> Iterator[None]:
    """Hold the output folder ``out`` (created if needed) for this process; refuse with
    an ``InputError`` when another process holds it."""
    out = Path(out)
    try:
        import fcntl
    except ImportError:  # no flock (Windows): no lock
        yield
        return
    if out.is_symlink() and not out.exists():
        raise InputError(f"--out {out}: a symbolic link to {os.readlink(out)}, which does not "
                         "exist; create that folder or give another --out")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as exc:
        raise _write_error(out, exc) from exc
    st = os.fstat(fd)
    key = (st.st_dev, st.st_ino)
    if key in _HELD:
        os.close(fd)
        _HELD[key][1] += 1
    else:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise InputError(f"{out}: another apm command is writing into this folder; "
                                 "wait for it to finish, or give another --out") from None
            raise _write_error(out, exc) from exc
        _HELD[key] = [fd, 1]
    try:
        yield
    finally:
        held = _HELD[key]
        held[1] -= 1
        if held[1] == 0:
            del _HELD[key]
            os.close(held[0])  # releases the flock
            if created:  # a command that wrote nothing leaves no folder behind
                with contextlib.suppress(OSError):
                    out.rmdir()


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, killed but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a killed process stays a zombie until its parent reaps it
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rpartition(")")[2].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def recover(out: str | os.PathLike) -> None:
    """Finish what a killed stage left in ``out``: roll committed sets forward,
    remove the staging folders of dead processes and stale temp files."""
    out = Path(out)
    try:
        entries = list(out.iterdir())
    except OSError:
        return
    for p in sorted(entries):
        name = p.name
        if name.startswith(COMMIT_PREFIX):
            _roll_forward(p)
        elif name.startswith(STAGING_PREFIX):
            pid = name[len(STAGING_PREFIX):].rsplit("-", 2)[-2]
            if pid.isdigit() and not pid_alive(int(pid)):
                shutil.rmtree(p, ignore_errors=True)
        elif _STALE_TMP.fullmatch(name):
            with contextlib.suppress(OSError):
                if time.time() - p.stat().st_mtime > _STALE_TMP_AGE_S:
                    p.unlink()


def read_manifest(out: str | os.PathLike, stage: str) -> dict | None:
    """The manifest of ``stage``'s last complete output set in ``out``, or None (also
    when it is damaged or not valid: the files it lists then count as unlisted, and
    rerunning the stage replaces it)."""
    path = manifest_path(out, stage)
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return obj if manifest_problem(obj, stage) is None else None


def manifests(out: str | os.PathLike) -> dict[str, dict]:
    """Every valid stage manifest of ``out``, by stage name."""
    folder = Path(out) / MANIFEST_DIR
    if not folder.is_dir():
        return {}
    found = {p.stem: read_manifest(out, p.stem) for p in sorted(folder.glob("*.json"))}
    return {k: v for k, v in found.items() if v is not None}


def method_out(out: Path, method: str) -> Path:
    """Where a method's artefacts go: improved in ``out``, paper in ``out/paper``."""
    return Path(out) if method == "improved" else Path(out) / "paper"
