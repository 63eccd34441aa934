"""Every public name of the package faces, imported as a user would: ``mypy`` checks this file in CI.

A face that exports a name its modules do not define, or whose typed imports a type checker cannot
resolve, fails the check (``.ci/run``; configuration in ``tests/typing/mypy.ini``).
``tests/test_public_api.py`` checks that this file imports exactly the names of every ``__all__``
(a name exported by two faces is imported from the second as ``<face>_<name>``).
"""

from saddlectl import (
    ConfigError,
    Results,
    SaddlectlError,
    SolverError,
    TrapModel,
    __version__,
    init_project,
    load_model,
    open_results,
    simulate,
)
from saddlectl.calibration import (
    DEFAULT_FREE_KEYS,
    MIN_SEGMENTS,
    CalibrationFit,
    Estimate,
    GainMatrix,
    averaged_periodogram,
    fit_records,
    lab_peak_frequencies_hz,
    position_psd_m2_per_hz,
)
from saddlectl.control import (
    CheckStatus,
    DesignCheck,
    GainDesign,
    KalmanFilter,
    LqgDesign,
    MpcController,
    MpcSettings,
    PeriodicCareSolution,
    PeriodicDareSolution,
    PeriodicLqgController,
    RotatingLqgController,
    SampledLqgDesign,
    ScheduledLqgController,
    as_gain_design,
    best_lti_lqg,
    check_design,
    closed_loop_covariance,
    closed_loop_energy,
    design_finite_horizon_lqg,
    design_lti_lqg,
    design_periodic_lqg,
    design_sampled_lti_lqg,
    periodic_care,
    periodic_dare,
    stationary_kalman,
)
from saddlectl.io import (
    FixedPointGains,
    QFormat,
    design_from_dataset,
    design_to_dataset,
    dumps_lossless,
    export_gains,
    loads_lossless,
    parse_q_format,
    provenance,
    quantize_design,
    read_dataset,
    read_gains,
    read_waveform,
    read_waveform_metadata,
    to_json,
    write_dataset,
    write_waveform,
)
from saddlectl.linalg import (
    PeriodicSchur,
    balancing_scales,
    gaussian_samples,
    invariant_subspace,
    magnus6_exponent,
    magnus6_nodes,
    magnus6_step,
    periodic_eigvals,
    periodic_hessenberg,
    reorder_periodic_schur,
    transition_product,
)
from saddlectl.linear import (
    JacobianSeries,
    LabLinearization,
    LinearGaussianModel,
    Propagation,
    RotatingFrameSampler,
    SampledLabPlant,
    discretize_lab_plant,
    linearization,
    measurement_noise_covariance,
    sampled_lab_plant,
    white_force_psd,
)
from saddlectl.protocols import (
    CoherencePropagation,
    ExpansionObjective,
    OptimizationResult,
    ProblemSetup,
    Protocol,
    expansion_metrics,
    initial_covariance,
    optimal_ramp,
    optimal_switching,
    predicted_metrics,
    propagate_coherence,
    protocol_coherence,
)
from saddlectl.quantum import (
    MODE_NAMES,
    ConditionalOccupations,
    ForceSensitivity,
    GaussianFigures,
    GaussianState,
    NormalModes,
    conditional_occupations,
    figures_of_merit,
    force_sensitivity,
    ground_state,
    minimum_force_noise,
    mode_heating_rates,
    normal_modes,
    normal_modes_of,
    occupation_weight,
    recoil_comparison,
    sample_wigner,
    standard_quantum_limit_N2_per_hz,
    thermal_state,
)
from saddlectl.simulator import (
    ColdDamping,
    Controller,
    OmegaSchedule,
    radial_distance,
    simulate_record,
    to_rotating_frame,
)
from saddlectl.simulator import simulate as simulator_simulate
from saddlectl.stability import (
    FloquetBatchResult,
    FloquetResult,
    FloquetStatus,
    NoiseLevels,
    NoiseResponse,
    PeriodicLinearModel,
    coloured_response,
    floquet,
    floquet_batch,
    lab_floquet,
    lab_frame_system,
    lti_multipliers,
    ms_stability_limit,
    setup_noise_response,
    technical_noise_response,
    transition_factors,
    white_response,
)

PUBLIC_ROOT = (
    ConfigError, Results, SaddlectlError, SolverError, TrapModel, __version__, init_project, load_model,
    open_results, simulate,
)
PUBLIC_CONTROL = (
    CheckStatus, DesignCheck, GainDesign, KalmanFilter, LqgDesign, MpcController, MpcSettings,
    PeriodicCareSolution, PeriodicDareSolution, PeriodicLqgController, RotatingLqgController,
    SampledLqgDesign, ScheduledLqgController, as_gain_design, best_lti_lqg, check_design,
    closed_loop_covariance, closed_loop_energy, design_finite_horizon_lqg, design_lti_lqg,
    design_periodic_lqg, design_sampled_lti_lqg, periodic_care, periodic_dare, stationary_kalman,
)
PUBLIC_IO = (
    FixedPointGains, QFormat, design_from_dataset, design_to_dataset, dumps_lossless, export_gains,
    loads_lossless, parse_q_format, provenance, quantize_design, read_dataset, read_gains, read_waveform,
    read_waveform_metadata, to_json, write_dataset, write_waveform,
)
PUBLIC_LINALG = (
    PeriodicSchur, balancing_scales, gaussian_samples, invariant_subspace, magnus6_exponent, magnus6_nodes,
    magnus6_step,
    periodic_eigvals, periodic_hessenberg, reorder_periodic_schur, transition_product,
)
PUBLIC_LINEAR = (
    JacobianSeries, LabLinearization, LinearGaussianModel, Propagation, RotatingFrameSampler,
    SampledLabPlant, discretize_lab_plant, linearization, measurement_noise_covariance,
    sampled_lab_plant, white_force_psd,
)
PUBLIC_CALIBRATION = (
    DEFAULT_FREE_KEYS, MIN_SEGMENTS, CalibrationFit, Estimate, GainMatrix, averaged_periodogram,
    fit_records, lab_peak_frequencies_hz, position_psd_m2_per_hz,
)
PUBLIC_PROTOCOLS = (
    CoherencePropagation, ExpansionObjective, OptimizationResult, ProblemSetup,
    Protocol, expansion_metrics, initial_covariance, optimal_ramp, optimal_switching, predicted_metrics,
    propagate_coherence,
    protocol_coherence,
)
PUBLIC_QUANTUM = (
    MODE_NAMES, ConditionalOccupations, ForceSensitivity, GaussianFigures, GaussianState, NormalModes,
    conditional_occupations, figures_of_merit, force_sensitivity, ground_state, minimum_force_noise,
    mode_heating_rates, normal_modes, normal_modes_of, occupation_weight, recoil_comparison,
    sample_wigner, standard_quantum_limit_N2_per_hz, thermal_state,
)
PUBLIC_SIMULATOR = (
    ColdDamping, Controller, OmegaSchedule, radial_distance, simulate_record, simulator_simulate,
    to_rotating_frame,
)
PUBLIC_STABILITY = (
    FloquetBatchResult, FloquetResult, FloquetStatus, NoiseLevels, NoiseResponse, PeriodicLinearModel,
    coloured_response, floquet, floquet_batch, lab_floquet, lab_frame_system, lti_multipliers,
    ms_stability_limit, setup_noise_response, technical_noise_response, transition_factors,
    white_response,
)
