"""Setups: the pydantic schema, the pint units and YAML loading with ``--set`` overrides."""
