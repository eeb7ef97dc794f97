"""The stage graph of a campaign run, in thesis order (3.1 -> 3.2 -> 3.3 -> params -> 4 -> report).

Each entry names the stage function itself; ``needs`` lists the optional packages it imports;
``cost`` is the stage's seconds in a cold run of the default campaign with two workers on the
2-core reference machine (a parallel run starts the longest chains first; once a folder has a
manifest, its last run's seconds are used instead).
"""

from __future__ import annotations

from aliv3_ident.export import export_stage
from aliv3_ident.identify.holdout import identify_holdout
from aliv3_ident.identify.hover import identify_hover
from aliv3_ident.identify.inertia import identify_inertia
from aliv3_ident.identify.motors import identify_motors
from aliv3_ident.identify.noise import identify_noise
from aliv3_ident.identify.propellers import identify_propellers
from aliv3_ident.identify.sensors import identify_datasheet
from aliv3_ident.model.params import params_stage
from aliv3_ident.pipeline import simulator
from aliv3_ident.pipeline.runner import StageDef
from aliv3_ident.report.html import report_stage

IDENTIFY = ("inertia", "motors", "propellers", "hover", "sensors", "noise")

STAGES = [
    StageDef("inertia", identify_inertia, cost=0.1, kinds=("inertia_oscillations", "inertia_trace"),
             help="3.1.2 moments of inertia"),
    StageDef("motors", identify_motors, cost=1.1,
             kinds=("pwm_rpm", "time_rpm", "battery_vs_supply", "pwm_rpm_per_volt", "bec", "endurance", "thrust_stand"),
             help="3.2.3-3.2.7 PWM-RPM, Time-RPM, RPM/V lines, BEC, endurance"),
    StageDef("propellers", identify_propellers, cost=0.2,
             kinds=("pwm_rpm_per_volt", "thrust_stand", "propeller_catalogue"), after=("motors",),
             help="3.2.8 C_T, C_P, K_T, K_Q, R_e"),
    StageDef("hover", identify_hover, cost=0.1, kinds=("pwm_rpm_per_volt", "endurance", "thrust_stand"),
             after=("motors", "propellers"), help="hover PWM per motor, thrust/weight, hover current"),
    StageDef("holdout", identify_holdout, cost=0.2,
             kinds=("pwm_rpm", "time_rpm", "battery_vs_supply", "bec", "endurance", "pwm_rpm_per_volt", "thrust_stand"),
             after=("motors", "propellers", "hover"),
             help="feasibility (thrust/weight, hover margin) and held-out prediction errors of the actuators"),
    StageDef("sensors", identify_datasheet, cost=0.05, help="3.3.1 sensor resolutions and theoretical noise powers"),
    StageDef("noise", identify_noise, cost=1.2, kinds=("imu_noise", "compass_noise", "baro_noise"),
             after=("sensors",), help="3.3.2 noise powers, Welch PSD, Allan deviation"),
    StageDef("params", params_stage, cost=0.05, after=IDENTIFY, role="params",
             help="assemble and validate params.yaml"),
    StageDef("export", export_stage, cost=0.1, after=("params",), role="model", defaults=(("format", "all"),),
             help="parameter files for MATLAB, RotorPy, Gazebo, URDF"),
    StageDef("linearize", simulator.linearize, cost=0.2, after=("params",), role="model",
             help="A, B, C, D at hover; controllability/observability"),
    StageDef("control", simulator.control, cost=0.35, after=("params",), role="model",
             help="4.1/4.3.1 LQR 12- and 6-state, continuous and discrete"),
    StageDef("scenarios", simulator.scenarios, cost=1.7, after=("params",), role="model", simulates=True,
             help="standard ideal-sensor scenarios (Figures 4.1-4.12)"),
    StageDef("realistic", simulator.realistic, cost=0.65, after=("params",), role="model", simulates=True,
             help="4.3.2 closed loop with EKF and noisy sensors"),
    StageDef("montecarlo", simulator.montecarlo, cost=2.5, kinds=("endurance",), after=("params", "motors", "holdout"),
             role="model", simulates=True,
             defaults=(("n", 200), ("seed", 0)), help="robustness over the identified uncertainty"),
    StageDef("tilt", simulator.tilt, cost=0.7, after=("params",), role="model", simulates=True, help="tilt-rotor model, servos, GPS: trims, ranks 12/12, tilt scenarios (thesis future work); "
                  "skipped without vehicle.tilt"),
    StageDef("motor_test", simulator.motor_test, cost=0.05, kinds=("motor_test",), after=("params",), role="model",
             help="motor test (each motor alone, gyro) against the allocation and inertia: positions, spins, order"),
    StageDef("plausibility", simulator.plausibility, cost=0.02, kinds=("endurance", "pwm_rpm"), after=("params",), role="model",
             help="physical plausibility: inertia triangle and bound, battery cells, dead zone, motors-on noise"),
    StageDef("validate", simulator.validate, cost=0.02,
             after=("holdout", "linearize", "control", "realistic", "montecarlo", "motor_test", "plausibility"),
             role="model",
             help="PASS/FAIL verdict against the criteria"),
    StageDef("report", report_stage, cost=0.13,
             after=IDENTIFY + ("holdout", "params", "export", "linearize", "control", "scenarios", "realistic",
                               "montecarlo", "tilt", "motor_test", "plausibility", "validate"), role="model",
             help="self-contained report.html"),
]

MODEL_STAGES = [s.name for s in STAGES if s.role == "model"]
