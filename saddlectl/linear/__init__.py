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

from __future__ import annotations

from saddlectl.lazy import lazy_exports

#: public name -> module that defines it
_WHERE = {
    "JacobianSeries": "saddlectl.linear.lab",
    "LabLinearization": "saddlectl.linear.lab",
    "linearization": "saddlectl.linear.lab",
    "modified_lab_dynamics": "saddlectl.linear.lab",
    "LinearGaussianModel": "saddlectl.linear.gaussian",
    "Propagation": "saddlectl.linear.gaussian",
    "free_jacobian": "saddlectl.linear.gaussian",
    "oscillator_jacobian": "saddlectl.linear.gaussian",
    "velocity_noise": "saddlectl.linear.gaussian",
    "white_force_psd": "saddlectl.linear.gaussian",
    "RotatingFrameSampler": "saddlectl.linear.sampled",
    "SampledLabPlant": "saddlectl.linear.sampled",
    "discretize_lab_plant": "saddlectl.linear.sampled",
    "measurement_noise_covariance": "saddlectl.linear.sampled",
    "sampled_lab_plant": "saddlectl.linear.sampled",
}

__all__ = [
    "JacobianSeries",
    "LabLinearization",
    "LinearGaussianModel",
    "Propagation",
    "RotatingFrameSampler",
    "SampledLabPlant",
    "discretize_lab_plant",
    "free_jacobian",
    "linearization",
    "measurement_noise_covariance",
    "modified_lab_dynamics",
    "oscillator_jacobian",
    "sampled_lab_plant",
    "velocity_noise",
    "white_force_psd",
]

__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
