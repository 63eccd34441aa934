"""Checks on the plant: designs, protocols and calibrations run on the simulator, with statistics.

Everything that runs the nonlinear stochastic simulator (:mod:`saddlectl.simulator`) to check
what a layer below predicted lives here (the layers below never import the simulator):

* :mod:`~saddlectl.verification.ensembles`: ensemble statistics with their sigma (means over
  particles, binomial fractions, rotating-frame states at the sample instants, per-mode
  occupations per particle);
* :mod:`~saddlectl.verification.designs`: sampled LQG designs on the plant
  (:func:`~saddlectl.verification.designs.simulate_designs`,
  :func:`~saddlectl.verification.designs.check_design_occupations`,
  :func:`~saddlectl.verification.designs.check_occupation_point`), each design type in its
  controller (:func:`~saddlectl.verification.designs.loop_controller`);
* :mod:`~saddlectl.verification.lti_lqg`: the rotating-frame LTI LQG loop on the plant (Fig. 9);
* :mod:`~saddlectl.verification.lockin`: the lock-in estimate of a force tone and its exact noise;
* :mod:`~saddlectl.verification.force_tone`: the force-tone check of the force sensitivity;
* :mod:`~saddlectl.verification.ensemble_runs`: the ensembles of the paper's figures (radius and
  survival against Omega, PSDs, step convergence) as one function per point.
* :mod:`~saddlectl.verification.monte_carlo`: the one Monte Carlo point (survival, centring, lab
  variances with their sigma) and the check of a periodic stationary state;
* :mod:`~saddlectl.verification.noise_check`: the levels and predictions of the noise-tolerance check.

Import from the modules (this face loads none of them).
"""
