"""``apm init NAME``: a commented case YAML and CSV table templates for a new aircraft.

The case file is the recommended setup (the improved method with its joint
identification, the bundled JT9D-7A reference-engine table by name), each number
to fill left empty (``~``): until it is filled, ``apm run`` names each empty key.
The climb and descent tables are CSV headers with the canonical columns (unit in
the name); ``apm run`` accepts the case once the numbers and the rows are filled.
"""

from __future__ import annotations

from pathlib import Path

from . import artefacts as art
from .config import CASE_NAME
from .errors import InputError

TABLE_FILES = {"climb": "climb.csv", "descent": "descent.csv"}

# Optional columns worth filling: the improved method uses them when present.
_TEMPLATE_OPTIONAL = {"thrust": (), "climb": ("tas_kt", "roc_ft_min", "fuel_kg"),
                      "descent": ("weight_kg", "tas_kt", "rod_ft_min")}

CASE_TEMPLATE = """\
# {name}: a case for `apm run --config {name}.yaml`, set up as recommended (the
# improved method with its joint identification; docs/data.md). Fill every `~` and the
# two tables next to this file, then run. Units are in the key names; lengths in ft,
# speeds in kt, masses in kg, thrust in lbf.
case: {name}
method: improved            # paper (as published) | improved

aircraft:
  name: {name}
  wing_area_m2: ~           # reference wing area
  mtow_kg: ~                # maximum take-off weight
  # sweep_deg: 25           # quarter-chord sweep and mean t/c: where the wave drag starts;
  # thickness_to_chord: 0.11  # left out, these typical values are used (and said)
  # mzfw_kg: ~              # optional: a plausibility check of the tables' weights

engines:
  name: ~                   # the case's engines
  count: ~                  # number of engines
  # The reference engine's thrust is scaled to these engines by a sea-level ratio. Give
  # the take-off thrust, or, for an engine with no take-off rating (BADA-type data: only
  # maximum climb), the sea-level maximum climb thrust and scaling: max_climb.
  takeoff_thrust_lbf: ~     # sea-level static take-off thrust, per engine
  # max_climb_thrust_lbf: ~ # sea-level maximum climb thrust, per engine (BADA C_Tc1 / count)
  scaling: takeoff          # takeoff | max_climb | reference_point | interpolated (the last
                            # two also need reference_point_thrust_lbf and
                            # reference_point: {{mach, altitude_ft}})
  rating_breaks_ft: []      # altitudes where the climb rating steps (improved only)
  reference_engine:         # the engine of data.thrust's table (fit-thrust fits it)
    name: JT9D-7A
    takeoff_thrust_lbf: 46150

data:                       # relative to this file; CSV or Parquet
  # The bundled JT9D-7A-like climb-thrust table, by name. Replace it with a file (mach,
  # altitude_ft, thrust_lbf per engine) when you have one closer to these engines: this
  # engine's own climb table, or one of the same kind (a turboprop, a small turbofan).
  thrust: jt9d-7a
  climb: climb.csv          # one row per (weight, altitude): time from the start level
  descent: descent.csv      # one row per altitude: time to the end level
  # More idle descents of the manual (other speeds, other masses; same columns as
  # descent.csv) make the identified idle thrust and polar much better determined: list
  # each, with the schedule it was flown on when it is not schedules.descent.
  # training:
  #   - {{phase: descent, table: descent-light.csv}}
  #   - {{phase: descent, table: descent-fast.csv,
  #      schedule: {{low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 290, mach: 0.78}}}}
  # truth: folder           # optional: the model behind generated tables (report rows)

schedules:                  # CAS below the transition altitude, CAS then Mach above it
  climb: {{low_cas_kt: ~, transition_altitude_ft: ~, cas_kt: ~, mach: ~}}
  descent: {{low_cas_kt: ~, transition_altitude_ft: ~, cas_kt: ~, mach: ~}}

ga:
  profile: fast             # a bundled GA profile (fast, paper, paper-small) or a YAML file;
                            # fast reaches every fit's least-squares optimum (GA gap ~0), a
                            # lighter one may stop far above it (derive-drag then says so)
  seed: 0

drag:
  # model: physical         # the polar of the predictions [default: physical, the
                            # identification's, else ccdrdp (Eq. 13)] | scdp | ccdp

# improved: the thrust correction, a physical polar and the idle thrust fitted together
# to the tables' rates (docs/identification.md): needs roc_ft_min in climb.csv,
# rod_ft_min and weight_kg in descent.csv. Its switches (docs/method.md), e.g.:
# improved:
#   fuel_burn: true         # the mass falls along the climb by the table's fuel_kg
"""


def template_columns(kind: str) -> tuple[str, ...]:
    """The CSV header of a table template: required columns, then the useful optional."""
    schema = art.TABLE_SCHEMAS[kind]
    return schema.required + _TEMPLATE_OPTIONAL[kind]


def init_case(name: str, folder: Path, overwrite: bool = False) -> list[Path]:
    """Write ``folder/<name>.yaml`` and the two CSV templates; return their paths.

    Raises
    ------
    InputError
        If ``name`` is not a plain name, or a file exists and ``overwrite`` is off.
    """
    if not CASE_NAME.fullmatch(name):  # the rule the case file's `case:` is checked with
        raise InputError(f"apm init: NAME must be a plain name like my-b737 (letters, digits, "
                         f"'.', '_', '-'; starting with a letter or digit), got {name!r}")
    folder = Path(folder)
    files = {folder / f"{name}.yaml": CASE_TEMPLATE.format(name=name)}
    for kind, filename in TABLE_FILES.items():
        files[folder / filename] = ",".join(template_columns(kind)) + "\n"
    existing = [p for p in files if p.exists()]
    if existing and not overwrite:
        raise InputError(f"apm init: {existing[0]} exists; use another NAME or folder, or "
                         "--force to overwrite")
    folder.mkdir(parents=True, exist_ok=True)
    for path, text in files.items():
        art.write_bytes(path, text.encode())
    return list(files)
