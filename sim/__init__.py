"""ALIV3 simulator (thesis 2.3-2.6 and Chapter 4). Its only input is a params.yaml file.

Modules
-------
params      ``load_params(path) -> Vehicle`` (frozen dataclass, SI; ``Vehicle.replace`` for copies)
model       nonlinear dynamics ``dynamics(x, omega, vehicle)``, motor chain ``motor_command``,
            ``hover_trim``
sensors     gyroscope, accelerometer, compass, barometer; seeded independent streams
linearize   complex-step / analytic Jacobians, ranks with singular values, Kalman decomposition
control     LQR (12-state on the controllable subspace, 6-state), ``lqrd`` (Van Loan), ``dlqr_zoh``,
            ``step_metrics``, ``LQRController``
estimation  attitude EKF (Algorithm 4.1), high-pass velocity filter, height Kalman filter
simulate    ``simulate`` / ``simulate_batch``: RK4 plant, ZOH controller, N vehicles at once
scenarios   named scenarios of Chapter 4 (``SCENARIOS``, ``run_scenario``)
protocols   ``Sensor``, ``Estimator``, ``Controller`` interfaces of the closed loop (+ templates)
controllers the realistic loop's controllers and designs: ``design_realistic``, ``design_lqi``,
            ``StateFeedbackLQR``, ``IntegralLQR``, ``RowSplitController``, ``make_controller``
closedloop  the realistic loop's library: ``ClosedLoop`` (sensors -> estimator -> controller),
            ``RealisticEstimator``, sensor channels, ``run_loops``, settings
metrics     ``noisy_step_metrics``, ``hover_metrics``, ``ic_metrics``, ``diverged``, ``spread_stats``
figures     the stages' figures (matplotlib ``Figure`` objects, no pyplot)
util        ``jsonable``, ``check``, ``new_figure``, ``get_path``
thesis      numbers as printed in the thesis, for the checks

Stage functions (called by the runner; they take data, never a path):

chapter4    ``linearize_stage(vehicle)``, ``control_stage(vehicle)``, ``scenarios_stage(vehicle, seed,
            names)``, ``simulate_scenario(vehicle, name, duration, seed)``
realistic   ``realistic_stage(vehicle, settings)`` (thesis 4.3.2)
montecarlo  ``montecarlo_stage(vehicle, tree, n, workers, dask, seed, settings)``
verdict     ``validate_stage(results, criteria)``
"""
from sim.params import ParamsError, Vehicle, load_params

__all__ = ["Vehicle", "ParamsError", "load_params"]
