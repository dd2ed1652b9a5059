"""apm: aero-propulsive models of transport aircraft from flight-manual data."""

__version__ = "0.1.0"
