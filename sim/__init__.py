"""ALIV3 simulator (thesis 2.3-2.6 and Chapter 4). Reads only a params.yaml file.

Modules
-------
params      ``load_params(path) -> Vehicle`` (frozen dataclass, SI; ``Vehicle.replace`` for copies)
model       nonlinear dynamics ``dynamics(x, omega, vehicle)``, motor chain ``motor_command``,
            ``hover_trim``
sensors     gyroscope, accelerometer, compass, barometer; seeded independent streams
linearize   complex-step / analytic Jacobians, ranks with singular values, Kalman decomposition
control     LQR (12-state on the controllable subspace, 6-state), ``lqrd`` (Van Loan), ``dlqr_zoh``,
            ``step_metrics``, ``LQRController``
simulate    ``simulate`` / ``simulate_batch``: RK4 plant, ZOH controller, N vehicles at once
scenarios   named scenarios of Chapter 4 (``SCENARIOS``, ``run_scenario``)
stages      functions for the runner: ``linearize_stage``, ``control_stage``, ``scenarios_stage``,
            ``simulate_scenario``
"""
from sim.params import ParamsError, Vehicle, load_params

__all__ = ["Vehicle", "ParamsError", "load_params"]
