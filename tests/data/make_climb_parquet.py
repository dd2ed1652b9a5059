"""Regenerate climb_ok.parquet from climb_ok.csv (run from anywhere).

Weights and altitudes are stored as int64 so that reading the file also
exercises the integer-to-float64 path. Written with pyarrow directly, not
with apm's own writer, so the fixture does not depend on the code it tests.
"""

from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

HERE = Path(__file__).parent

table = pa_csv.read_csv(HERE / "climb_ok.csv")
table = table.set_column(0, "weight_kg", table.column("weight_kg").cast(pa.int64()))
table = table.set_column(1, "altitude_ft", table.column("altitude_ft").cast(pa.int64()))
pq.write_table(table, HERE / "climb_ok.parquet")
