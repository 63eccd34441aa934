"""Built-in study kinds; importing this package registers them."""

from saddlectl.studies.kinds import (  # noqa: F401
    expansion,
    field,
    force_sensitivity,
    ground_state,
    lens_vs_paraxial,
    lqg,
    lqg_compare,
    noise_tolerance,
    psd,
    quantum_expansion,
    radius_vs_omega,
    recovery,
    stability,
    stability_map,
    step_convergence,
    trajectories,
)
