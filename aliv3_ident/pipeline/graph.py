"""The stage graph of a campaign run, in thesis order (3.1 -> 3.2 -> 3.3 -> params -> 4 -> report)."""

from __future__ import annotations

from aliv3_ident.pipeline.runner import StageDef

IDENTIFY = ("inertia", "motors", "propellers", "hover", "sensors", "noise")

STAGES = [
    StageDef("inertia", "aliv3_ident.identify.inertia:identify_inertia",
             kinds=("inertia_oscillations", "inertia_trace"), help="3.1.2 moments of inertia"),
    StageDef("motors", "aliv3_ident.identify.motors:identify_motors",
             kinds=("pwm_rpm", "time_rpm", "battery_vs_supply", "pwm_rpm_per_volt", "bec", "endurance", "thrust_stand"),
             optional=True, help="3.2.3-3.2.7 PWM-RPM, Time-RPM, RPM/V lines, BEC, endurance"),
    StageDef("propellers", "aliv3_ident.identify.propellers:identify_propellers",
             kinds=("pwm_rpm_per_volt", "thrust_stand", "propeller_catalogue"), after=("motors",),
             optional=True, help="3.2.8 C_T, C_P, K_T, K_Q, R_e"),
    StageDef("hover", "aliv3_ident.identify.motors:identify_hover", kinds=("pwm_rpm_per_volt", "endurance", "thrust_stand"),
             after=("motors", "propellers"), optional=True, help="hover PWM per motor, thrust/weight, hover current"),
    StageDef("sensors", "aliv3_ident.identify.sensors:identify_datasheet", optional=True,
             help="3.3.1 sensor resolutions and theoretical noise powers"),
    StageDef("noise", "aliv3_ident.identify.sensors:identify_noise", kinds=("imu_noise", "compass_noise", "baro_noise"),
             after=("sensors",), optional=True, help="3.3.2 noise powers, Welch PSD, Allan deviation"),
    StageDef("params", "aliv3_ident.model.params:params_stage", after=IDENTIFY, role="params",
             help="assemble and validate params.yaml"),
    StageDef("export", "aliv3_ident.export:export_stage", after=("params",), role="model", optional=True,
             help="parameter files for MATLAB, RotorPy, Gazebo, URDF"),
    StageDef("linearize", "aliv3_ident.pipeline.simulator:linearize", after=("params",), role="model", optional=True,
             help="A, B, C, D at hover; controllability/observability"),
    StageDef("control", "aliv3_ident.pipeline.simulator:control", after=("params",), role="model", optional=True,
             help="4.1/4.3.1 LQR 12- and 6-state, continuous and discrete"),
    StageDef("scenarios", "aliv3_ident.pipeline.simulator:scenarios", after=("control",), role="model", optional=True,
             help="standard ideal-sensor scenarios (Figures 4.1-4.12)"),
    StageDef("realistic", "aliv3_ident.pipeline.simulator:realistic", after=("control",), role="model", optional=True,
             help="4.3.2 closed loop with EKF and noisy sensors"),
    StageDef("montecarlo", "aliv3_ident.pipeline.simulator:montecarlo", after=("realistic",), role="model", optional=True,
             help="robustness over the identified uncertainty"),
    StageDef("validate", "aliv3_ident.pipeline.simulator:validate",
             after=("linearize", "control", "realistic", "montecarlo"), role="model", optional=True,
             help="PASS/FAIL verdict against the criteria"),
    StageDef("report", "aliv3_ident.report.html:report_stage",
             after=IDENTIFY + ("params", "export", "linearize", "control", "scenarios", "realistic",
                               "montecarlo", "validate"), role="model", optional=True,
             help="self-contained report.html"),
]

MODEL_STAGES = [s.name for s in STAGES if s.role == "model"]
