"""Studies: the registry of study kinds, the runner, executors and checkpoint, map tasks and
``export-mpc``."""
