"""Write this example campaign's SYNTHETIC bench logs from a known truth (seeded: rerunning rewrites them
identically).  ``python make_logs.py`` in this folder; ``TRUTH`` is what the identification must recover.

The truth: an X quadrotor (rotors at +-45 deg, 0.25 m from the CG), one motor/propeller type with a
slightly different RPM/V line per motor.  What is drawn or rounded: ../example_logs.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from example_logs import truth, write_logs  # noqa: E402

VEHICLE = {
    "seed": 11,
    "mass_kg": 1.50,
    "rig_stiffness_N_m_rad": 0.224,     # k of the torsion rig
    "prism_inertia_kg_m2": 0.0051,
    "rig_inertia_kg_m2": 0.0800,
    "inertia_kg_m2": {"x": 0.0300, "y": 0.0320, "z": 0.0550},
    "decay_1_s": {"prism": 0.55, "structure": 0.12, "x": 0.13, "y": 0.11, "z": 0.10},
    "amplitude_deg": 40.0,
    "period_resolution_s": 0.001,
    "amplitude_resolution_deg": 0.25,
    # RPM/V = slope * PWM + intercept (rpm/V) per motor
    "lines_rpm": {"1": (0.520, -340.0), "2": (0.515, -335.0), "3": (0.525, -345.0), "4": (0.518, -338.0)},
}
TRUTH = truth(VEHICLE)


def main(out: Path = HERE) -> None:
    """Write every log of the campaign into ``out``."""
    write_logs(TRUTH, out)


if __name__ == "__main__":
    main()
