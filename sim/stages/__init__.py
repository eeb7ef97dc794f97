"""The pipeline's simulator stages: they read settings, compose the library below and return result dicts.

chapter4    linearize, control, scenarios (thesis 4.1, 4.3.1)
realistic   the realistic loop with EKF (4.3.2)
montecarlo  robustness over the identified uncertainty
tilt        the tilt-rotor stage
verdict     PASS/FAIL from the criteria
figures     the stages' figures; thesis: printed thesis numbers for the checks
"""
