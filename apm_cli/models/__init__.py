"""The APM's models: design matrices, evaluation, derivatives, serialisation."""
