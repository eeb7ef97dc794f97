"""Physical plausibility criteria: known-impossible inputs fail, the thesis's numbers pass."""

from __future__ import annotations

from aliv3_ident.identify.plausibility import criteria

OK = dict(mass=1.903, inertia=[0.0367, 0.0262, 0.0504], arm=0.30, radius=0.127, cells=3,
          endurance_V=[11.73, 11.2, 9.5], pwm_rpm=[(952.0, 100.0), (1000.0, 200.0)], dead_zone=950.0,
          noise={"motors_off": {"gyro": [1, 1, 1], "accel": [1, 1, 1]},
                 "motors_on": {"gyro": [5, 5, 5], "accel": [5, 5, 5]}})


def test_thesis_numbers_pass():
    c = criteria(**OK)
    assert all(v["pass"] is True for k, v in c.items() if k != "noise_motors_on")
    assert c["noise_motors_on"]["value"] == 0


def test_impossible_values_fail():
    assert criteria(**{**OK, "inertia": [0.01, 0.01, 0.05]})["inertia_triangle"]["pass"] is False
    # 1.903 kg * (0.427 m)^2 = 0.347 kg m^2 is the most a 0.30 m arm with 0.127 m props can hold
    assert criteria(**{**OK, "inertia": [0.2, 0.2, 0.36]})["inertia_bound"]["pass"] is False
    assert criteria(**{**OK, "cells": 2})["battery_cells"]["pass"] is False          # 5.9 V per cell
    assert criteria(**{**OK, "dead_zone": 1100.0})["dead_zone_vs_pwm_rpm"]["pass"] is False
    swapped = {"motors_off": OK["noise"]["motors_on"], "motors_on": OK["noise"]["motors_off"]}
    assert criteria(**{**OK, "noise": swapped})["noise_motors_on"]["value"] == 6
