# An empty case file: YAML null at the top level.
