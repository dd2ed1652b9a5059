"""Convert traffic's public A320 flight-data-recorder sample into apm's flight format.

The source is ``traffic/data/samples/performance/fuelflow_a320.json.gz`` of the
``traffic`` package, version 2.13 (MIT licence; datasets/README.md, "Recorded
flights"): a pandas ``to_json`` table (one mapping per column, row label ->
value) at 1 Hz. It is read with the standard library alone, so neither pandas nor
traffic is needed::

    pip download --no-deps traffic==2.13 -d /tmp/traffic      # or: pip install .[flights]
    python datasets/a320/flights/convert.py --source /tmp/traffic/traffic-2.13-py3-none-any.whl

``--source`` takes the wheel, the extracted ``.json.gz``, or nothing (the
installed ``traffic`` package). The output, ``fuelflow_a320.parquet`` next to this
script, has the columns of docs/validate.md: ``time_s`` (from the first sample),
``altitude_ft`` (the recorder's pressure altitude), ``cas_kt``, ``groundspeed_kt``,
``mass_kg`` and ``fuel_flow_kg_h`` (both engines). Deterministic: the same
source gives the same bytes (no timestamps, no pandas metadata).
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

MEMBER = "traffic/data/samples/performance/fuelflow_a320.json.gz"
HERE = Path(__file__).resolve().parent
# source column -> (output column, factor)
COLUMNS = {"altitude": ("altitude_ft", 1.0), "CAS": ("cas_kt", 1.0),
           "groundspeed": ("groundspeed_kt", 1.0), "weight": ("mass_kg", 1.0),
           "fuelflow": ("fuel_flow_kg_h", 1.0)}


def read_source(source: Path | None) -> dict:
    if source is None:
        from importlib.resources import files  # the [flights] extra: traffic==2.13

        raw = (files("traffic") / MEMBER.removeprefix("traffic/")).read_bytes()
    elif source.suffix == ".whl":
        with zipfile.ZipFile(source) as whl:
            raw = whl.read(MEMBER)
    else:
        raw = source.read_bytes()
    return json.loads(gzip.decompress(raw))


def convert(data: dict) -> dict[str, np.ndarray]:
    rows = sorted(data["timestamp"], key=int)
    ts = np.array([data["timestamp"][r] for r in rows], dtype=np.float64)
    cols = {"time_s": (ts - ts[0]) / 1000.0}  # epoch milliseconds -> s from the first
    for src, (name, factor) in COLUMNS.items():
        cols[name] = np.array([data[src][r] for r in rows], dtype=np.float64) * factor
    return cols


def write(path: Path, cols: dict) -> None:
    table = pa.table({k: pa.array(v, pa.float64()) for k, v in cols.items()})
    tmp = path.with_suffix(".tmp")
    pq.write_table(table, tmp, compression="zstd", store_schema=False)
    os.replace(tmp, path)


def main(argv=None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--source", type=Path, help="traffic-2.13 wheel or fuelflow_a320.json.gz")
    p.add_argument("--out", type=Path, default=HERE / "fuelflow_a320.parquet")
    args = p.parse_args(argv)
    cols = convert(read_source(args.source))
    write(args.out, cols)
    print(f"wrote {args.out}: {cols['time_s'].size} rows")
    return args.out


if __name__ == "__main__":
    main()
