"""Adapters that let other tools fly an apm export."""
