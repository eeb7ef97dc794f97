"""Controllability and observability with tilt inputs and GPS (thesis 4.1.2, 5.2), computed not hard-coded."""
import numpy as np

from sim.control.linearize import controllability as _c, kalman_decomposition, linearize, observability as _o
from sim.tilt.model import TILT_OUTPUT_NAMES, linearize_tilt


def test_ranks_rotor_only_and_with_tilt_and_gps(veh):
    lin, lt = linearize(veh), linearize_tilt(veh)
    assert _c(lin.A, lin.B).rank == 10
    assert _o(lin.A, lin.C).rank == 8
    rc = _c(lt.A, lt.B)
    assert rc.rank == 12 and rc.singular_values[-1] > 1e-6 * rc.singular_values[0] * 1e-6
    assert _c(lt.A, lt.B[:, :4]).rank == 10          # tilt columns are what adds yaw
    assert _o(lt.A, lt.C).rank == 12
    assert _o(lt.A, lt.C[:11]).rank == 8             # no GPS: X, Y, U, V unobservable
    gps_mag = [TILT_OUTPUT_NAMES.index(n) for n in ("X_gps", "Y_gps", "Z_gps", "VN_gps", "VE_gps", "VD_gps",
                                                     "Nx", "Ny", "Nz")]
    assert _o(lt.A, lt.C[gps_mag]).rank == 12


def test_kalman_decomposition_dims(veh):
    lin, lt = linearize(veh), linearize_tilt(veh)
    assert kalman_decomposition(lin.A, lin.B, lin.C).dims == {"co": 6, "c_no": 4, "nc_o": 2, "nc_no": 0}
    assert kalman_decomposition(lt.A, lt.B, lt.C).dims == {"co": 12, "c_no": 0, "nc_o": 0, "nc_no": 0}


def test_yaw_column_of_the_tilt_inputs(veh):
    """Differential theta2 - theta4 yaws (lever l, not d/2); theta2 + theta4 pushes along x."""
    lt = linearize_tilt(veh)
    T = veh.mass * veh.gravity / 4
    l = veh.arm_length
    j2, j4 = lt.input_names.index("theta2"), lt.input_names.index("theta4")
    assert np.isclose(lt.B[5, j2], -l * T / veh.inertia[2], rtol=1e-12)
    assert np.isclose(lt.B[5, j4], +l * T / veh.inertia[2], rtol=1e-12)
    assert np.isclose(lt.B[0, j2] + lt.B[0, j4], -2 * T / veh.mass, rtol=1e-12)
