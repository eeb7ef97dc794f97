"""The pipeline's simulator stages: they read settings, compose the library below and return result dicts.

chapter4    linearize, control, scenarios (thesis 4.1, 4.3.1)
realistic   the realistic loop with EKF (4.3.2)
montecarlo  robustness over the identified uncertainty
tilt        the tilt-rotor stage (skipped for a vehicle without vehicle.tilt)
verdict     PASS/FAIL from the criteria
feasibility a trim or LQR that cannot be designed, recorded as the stage's result; trim PWM vs the actuators
figures     the stages' figures; thesis: printed thesis numbers for the checks (only with compare_thesis)
"""
