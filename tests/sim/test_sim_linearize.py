"""Appendix C matrices, ranks (10 and 8) and the Kalman decomposition (thesis 4.1.2).

Expected numbers are the thesis's printed ones, typed here from Appendix C.
"""
from pathlib import Path

import numpy as np
import pytest

from sim.control.linearize import (controllability, kalman_decomposition, linearize, observability, rank_info,
                           reduce_to_6)

ROOT = Path(__file__).resolve().parents[2]

# Appendix C, 6-state model, as printed (row, PWM column 1..4)
B6_PRINTED = {("W", 1): "-0.00521", ("W", 2): "-0.00494", ("W", 3): "-0.00512", ("W", 4): "-0.00518",
              ("P", 2): "0.07685", ("P", 4): "-0.08065", ("Q", 1): "0.11344", ("Q", 3): "-0.11146"}
D6_PRINTED = {("ax", 1): "0.00363", ("ax", 3): "-0.00357", ("ay", 2): "-0.00246", ("ay", 4): "0.00258"}
# Appendix C, 12-state yaw row as printed (motor 1's sign is the typo)
B12_R_PRINTED = [0.0059, 0.0056, 0.0058, -0.0059]


def _half_unit(s):
    return 0.5 * 10.0 ** -len(s.split(".")[1])


def _get(L, kind, row, col):
    M, names = (L.B, L.state_names) if kind == "B" else (L.D, L.output_names)
    return M[names.index(row), col - 1]


def test_6state_B_D_to_printed_digits_with_printed_KT(veh_printed):
    """With the thesis's printed K_T = 1.40e-5, K_Q = 4.2e-7 every printed B and D digit is reproduced."""
    L6 = reduce_to_6(linearize(veh_printed))
    for (kind, table) in (("B", B6_PRINTED), ("D", D6_PRINTED)):
        for (row, col), s in table.items():
            assert abs(_get(L6, kind, row, col) - float(s)) <= _half_unit(s) * 1.000001, (kind, row, col)
    # all other entries are exact zeros
    mask = np.ones_like(L6.B, bool)
    for (row, col) in B6_PRINTED:
        mask[L6.state_names.index(row), col - 1] = False
    assert np.all(L6.B[mask] == 0)


def test_6state_B_D_with_fixture(lin6):
    """The fixture's K_T = 1.4016e-5 (more digits than printed) moves B by 0.06 % (sqrt(1.4016/1.40)):
    within 0.15 % of every printed entry, and D (3 digits) still to its printed digits."""
    for (row, col), s in B6_PRINTED.items():
        assert _get(lin6, "B", row, col) == pytest.approx(float(s), rel=1.5e-3)
    for (row, col), s in D6_PRINTED.items():
        assert abs(_get(lin6, "D", row, col) - float(s)) <= _half_unit(s) * 1.000001
    for k in ("W", "P", "Q"):
        assert lin6.state_names.index(k) < 3
    # A6 and C6 as printed
    np.testing.assert_array_equal(lin6.A[3:, :3], np.eye(3))
    assert np.count_nonzero(lin6.A) == 3
    C = np.zeros((6, 6))
    C[0, 5], C[1, 4] = -9.81, 9.81
    C[2, 1] = C[3, 2] = C[4, 3] = C[5, 0] = 1
    np.testing.assert_allclose(lin6.C, C, atol=1e-12)


def test_12state_yaw_row(lin):
    R = lin.B[lin.state_names.index("R")]
    np.testing.assert_allclose(np.abs(R), np.abs(B12_R_PRINTED), atol=0.5e-4)  # printed magnitudes
    # Mz = -Q1 + Q2 + Q3 - Q4: rotor 1 lowers R like rotor 4; the printed "+0.0059" is a typo
    assert np.sign(R[0]) == -1 and np.sign(B12_R_PRINTED[0]) == 1
    np.testing.assert_array_equal(np.sign(R[1:]), np.sign(B12_R_PRINTED[1:]))


def test_12state_A_C(lin, veh):
    A = np.zeros((12, 12))
    A[0, 10], A[1, 9] = -veh.gravity, veh.gravity
    A[6:9, 0:3] = np.eye(3)
    A[9:12, 3:6] = np.eye(3)
    np.testing.assert_allclose(lin.A, A, atol=1e-12)
    C = lin.C
    o = lin.output_names
    assert C[o.index("ax"), 10] == pytest.approx(-9.81)
    assert C[o.index("ay"), 9] == pytest.approx(9.81)
    assert C[o.index("Ny"), 11] == pytest.approx(-1.0)
    assert C[o.index("Nz"), 10] == pytest.approx(1.0)
    assert C[o.index("Z"), 8] == pytest.approx(1.0)
    assert C[o.index("W"), 2] == pytest.approx(1.0)


def test_complex_step_equals_analytic(veh):
    a, c = linearize(veh, method="analytic"), linearize(veh, method="complex-step")
    for M in "ABCD":
        np.testing.assert_allclose(getattr(c, M), getattr(a, M), rtol=1e-12, atol=1e-15)


def test_ranks_10_and_8(lin):
    rc = controllability(lin.A, lin.B)
    ro = observability(lin.A, lin.C)
    assert rc.rank == 10 and ro.rank == 8
    # the decision has a wide margin: 2 singular values at rounding level, the 10th ~1e-2
    assert rc.singular_values[9] > 1e-3 and rc.singular_values[10] < 1e-15
    assert rc.gap > 1e10


def test_finite_differences_lift_the_zero_singular_values(veh):
    """Numerical trap (docs/numerics.md): finite differences break the exact dependence of the yaw row.

    Their two smallest singular values sit orders of magnitude above the exact ones (complex step), within
    a factor ~50 of numpy's default rank tolerance; how far depends on the rounding of the parameters.
    """
    fd = controllability(*(lambda m: (m.A, m.B))(linearize(veh, method="finite-difference")))
    cs = controllability(*(lambda m: (m.A, m.B))(linearize(veh)))
    assert fd.singular_values[-1] > 100 * cs.singular_values[-1]
    assert fd.singular_values[-1] > fd.tol / 1000


def test_rank_info_tolerance():
    r = rank_info(np.diag([1.0, 1e-3, 1e-20]))
    assert r.rank == 2 and r.tol == pytest.approx(3 * np.finfo(float).eps)
    assert rank_info(np.diag([1.0, 1e-3, 1e-20]), tol=1e-2).rank == 1


def test_kalman_decomposition(lin, veh):
    kd = kalman_decomposition(lin.A, lin.B, lin.C)
    assert kd.dims == {"co": 6, "c_no": 4, "nc_o": 2, "nc_no": 0}
    assert sorted(kd.unobservable_text) == ["U", "V", "X", "Y"]
    # uncontrollable: R - k(Ix P - Iy Q)/Iz and psi - k(Ix phi - Iy theta)/Iz, k = K_Q / (K_T l)
    k = veh.K_Q / (veh.K_T * veh.arm_length)
    Ix, Iy, Iz = veh.inertia
    names = lin.state_names
    w = np.zeros((2, 12))
    w[0, names.index("R")], w[0, names.index("P")], w[0, names.index("Q")] = 1, -k * Ix / Iz, k * Iy / Iz
    w[1, names.index("psi")], w[1, names.index("phi")], w[1, names.index("theta")] = 1, -k * Ix / Iz, k * Iy / Iz
    np.testing.assert_allclose(kd.uncontrollable, w, atol=1e-9)
    # T is orthonormal and block-triangularises A
    np.testing.assert_allclose(kd.T.T @ kd.T, np.eye(12), atol=1e-10)


def test_ctrb_is_python_controls(lin):
    """Our controllability matrix is python-control's (it is written here only to spare the import)."""
    import control

    from sim.control.linearize import ctrb

    np.testing.assert_allclose(ctrb(lin.A, lin.B), control.ctrb(lin.A, lin.B), rtol=1e-12, atol=0)
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    np.testing.assert_array_equal(ctrb(A, [[0.0], [1.0]]), control.ctrb(A, [[0.0], [1.0]]))


def test_obsv_is_python_controls(lin):
    """Our observability matrix is python-control's, bit for bit (same recursion, written here only
    to spare the import in the linearize and tilt stages)."""
    import control

    from sim.control.linearize import obsv

    np.testing.assert_array_equal(obsv(lin.A, lin.C), control.obsv(lin.A, lin.C))
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    np.testing.assert_array_equal(obsv(A, [[1.0, 0.0]]), [[1.0, 0.0], [0.0, 1.0]])


def test_linearize_scenarios_and_tilt_stages_do_not_import_python_control():
    """python-control (with scipy.signal, ~0.8 s per process) is left to the control stage."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from sim.plant.params import load_params\n"
            "from sim.stages.chapter4 import linearize_stage, scenarios_stage\n"
            "from sim.stages.tilt import tilt_stage\n"
            "v = load_params('tests/fixtures/params_thesis.yaml')\n"
            "linearize_stage(v); tilt_stage(v); scenarios_stage(v, seed=0)\n"
            "print('control' in sys.modules, 'scipy.signal' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"], out.stdout + out.stderr
