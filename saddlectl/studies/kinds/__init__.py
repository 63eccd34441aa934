"""Built-in study kinds; importing this package registers them."""

from saddlectl.studies.kinds import field, stability  # noqa: F401
