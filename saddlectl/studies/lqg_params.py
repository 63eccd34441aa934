"""The parameter model the LQG loop studies share (``lqg``, ``lqg_delay``).

Not a study kind: both kinds derive their parameters from :class:`LqgLoopParams` (the rotation,
the loop rate, the simulated ensemble and its plant) and state only what differs; the checks
against the setup are :func:`check_loop`.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from saddlectl.studies.param_checks import (
    OmegaRatio,
    Plant,
    check_latency_against_omega,
    check_rate_against_omega,
)

__all__ = ["LqgLoopParams", "check_loop"]


class LqgLoopParams(BaseModel):
    """What an LQG loop checked on the simulator needs, whatever the study does with it.

    Attributes
    ----------
    omega_ratio : float
        Omega / Omega_c (closed form) of the rotation the loop is designed for.
    sample_rate_hz : float
        Loop (controller and detector) rate [Hz].
    duration_s : float
        Simulated time [s].
    n_particles : int
        Particles of the simulated ensemble.
    plant : {"full", "linear"}
        Simulator plant.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratio: OmegaRatio = Field(default=1.5, description="Omega / Omega_c")
    sample_rate_hz: float = Field(default=50e6, gt=0, description="loop rate [Hz]")
    duration_s: float = Field(default=0.5e-3, gt=0, description="simulated time [s]")
    n_particles: int = Field(default=200, ge=1)
    plant: Plant = "full"

    def omega_rad_s(self, model) -> float:
        """The rotation rate Omega = omega_ratio Omega_c of ``model`` [rad/s]."""
        return self.omega_ratio * model.omega_c_closed_form()


def check_loop(params: LqgLoopParams, setup_data: dict, *, longest_delay_samples: int) -> None:
    """The loop's sample rate and its longest latency [samples] against the setup's Omega_c.

    Raises
    ------
    ConfigError
        Naming ``params.sample_rate_hz`` or ``params.delay_samples``
        (:func:`~saddlectl.studies.param_checks.check_rate_against_omega`,
        :func:`~saddlectl.studies.param_checks.check_latency_against_omega`).
    """
    check_rate_against_omega("params.sample_rate_hz", params.sample_rate_hz, "omega_ratio",
                             params.omega_ratio, setup_data)
    check_latency_against_omega("params.delay_samples", longest_delay_samples,
                                params.sample_rate_hz, "omega_ratio", params.omega_ratio, setup_data)
