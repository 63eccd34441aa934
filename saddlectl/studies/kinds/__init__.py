"""Built-in study kinds; importing this package registers them."""

from saddlectl.studies.kinds import field, radius_vs_omega, stability  # noqa: F401
