"""Built-in study kinds; importing this package registers them."""

from saddlectl.studies.kinds import (  # noqa: F401
    field,
    psd,
    radius_vs_omega,
    stability,
    trajectories,
)
