"""The linearised plant: the lab linearisation in theta, the linear-Gaussian model, the sampled plants.

* :mod:`~saddlectl.linear.lab`: the lab-frame Jacobian ``J(theta, p) = J0 + p dJ(theta)`` at the
  on-axis equilibrium as a Fourier series in the saddle angle (:func:`linearization`,
  :class:`JacobianSeries`), with a lab-fixed ellipticity and a power scale;
* :mod:`~saddlectl.linear.gaussian`: :class:`LinearGaussianModel` (J(theta), the force noise Q of
  the setup, the propagation of means and covariances on the exact theta(t) of a drive) and the
  small blocks it is made of (free and oscillator Jacobians, velocity noise);
* :mod:`~saddlectl.linear.sampled`: the one sampled lab-frame plant (:class:`SampledLabPlant`, zero-order
  hold and Van Loan), for a constant rate (:func:`discretize_lab_plant`) or a drive Omega(t)
  (:func:`sampled_lab_plant`).

Stability, control, protocols, quantum and calibration take their plant from here; this package
imports no simulator. Names are imported on first use (building them needs CasADi).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from saddlectl.linear.gaussian import LinearGaussianModel, Propagation, white_force_psd
    from saddlectl.linear.lab import JacobianSeries, LabLinearization, linearization
    from saddlectl.linear.sampled import (
        RotatingFrameSampler,
        SampledLabPlant,
        discretize_lab_plant,
        measurement_noise_covariance,
        sampled_lab_plant,
    )

__all__ = [
    "JacobianSeries",
    "LabLinearization",
    "LinearGaussianModel",
    "Propagation",
    "RotatingFrameSampler",
    "SampledLabPlant",
    "discretize_lab_plant",
    "linearization",
    "measurement_noise_covariance",
    "sampled_lab_plant",
    "white_force_psd",
]

if not TYPE_CHECKING:
    from saddlectl.lazy import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, globals())
