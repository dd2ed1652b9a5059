"""``apm validate``: the APM of a build held against a recorded flight (docs/validate.md).

:mod:`.flight` reads and checks the flight file and finds its phases;
:mod:`.compare` predicts each phase along the recorded speed profile and writes
the outputs; :mod:`.peers` runs other fuel-flow estimators along the recorded
path; :mod:`.command` is the CLI command (imported by apm_cli/cli.py).
"""
