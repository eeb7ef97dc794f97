"""Numbers as printed in the thesis (Appendix C, Tables 4.1-4.4), for the stages' checks.

Values are kept as printed strings where the number of printed digits matters: a value
"matches to its printed digits" when it rounds to the printed string (within half a unit of the
last printed digit).
"""
from __future__ import annotations

import numpy as np

#: Appendix C, 6-state B (rows W, P, Q; rows Z, phi, theta are zero), columns PWM1..4
B6 = {("W", 1): "-0.00521", ("W", 2): "-0.00494", ("W", 3): "-0.00512", ("W", 4): "-0.00518",
      ("P", 2): "0.07685", ("P", 4): "-0.08065", ("Q", 1): "0.11344", ("Q", 3): "-0.11146"}
#: Appendix C, 6-state D (rows ax, ay)
D6 = {("ax", 1): "0.00363", ("ax", 3): "-0.00357", ("ay", 2): "-0.00246", ("ay", 4): "0.00258"}
#: Appendix C, 12-state B (rows W, P, Q, R); the R row of motor 1 is printed positive
B12 = {("W", 1): "-0.0052", ("W", 2): "-0.00490", ("W", 3): "-0.0051", ("W", 4): "-0.0052",
       ("P", 2): "0.0769", ("P", 4): "-0.0806", ("Q", 1): "0.1134", ("Q", 3): "-0.1115",
       ("R", 1): "0.0059", ("R", 2): "0.0056", ("R", 3): "0.0058", ("R", 4): "-0.0059"}
#: Appendix C, 12-state D (rows ax, ay)
D12 = {("ax", 1): "0.0036", ("ax", 3): "-0.0036", ("ay", 2): "-0.0025", ("ay", 4): "0.0026"}
#: Appendix C, 12-state A as printed: 12 x 13, non-zero entries (row, col), 1-based
A12_PRINTED_SHAPE = (12, 13)
A12_PRINTED_NONZERO = {(1, 12): -9.81, (2, 10): 9.81, (7, 1): 1.0, (8, 2): 1.0, (9, 3): 1.0,
                       (10, 4): 1.0, (11, 5): 1.0, (12, 6): 1.0}
#: Appendix C, 12-state C as printed: 11 x 13, non-zero entries (row, col), 1-based
C12_PRINTED_SHAPE = (11, 13)
C12_PRINTED_NONZERO = {(1, 12): -9.81, (4, 4): 1.0, (5, 5): 1.0, (6, 6): 1.0, (8, 13): -1.0,
                       (9, 11): 1.0, (10, 9): 1.0, (11, 3): 1.0}

#: Table 4.1 as printed [rad/s] (real, imag) strings
TABLE_4_1 = [("-15.9", "0"), ("-11.1", "0"), ("-1.09", "9.42"), ("-1.09", "-9.42"),
             ("-1.09", "0.945"), ("-1.09", "-0.945"), ("-0.95", "0"), ("-0.95", "0"),
             ("-0.55", "0.50"), ("-0.55", "-0.50"), ("2.19e-17", "1.97e-10"), ("2.19e-17", "1.97e-10")]
#: Table 4.1 with "9.42" read as 0.942 (thesis erratum E19 (docs/thesis_errata.md))
TABLE_4_1_READ = [(r, "0.942" if i == "9.42" else "-0.942" if i == "-9.42" else i) for r, i in TABLE_4_1]
#: Table 4.2 (continuous 6-state): state -> (rise [s], settle [s])
TABLE_4_2 = {"Z": (2.60, 3.04), "phi": (1.52, 2.60), "theta": (1.54, 2.52)}
#: Table 4.3 real parts as printed (imaginary parts not printed; titled "Discrete" but continuous)
TABLE_4_3_REAL = ["-15.80", "-11.00", "-0.80", "-0.80", "-1.60", "-1.59"]
#: Table 4.4 attitude statistics (deg^2, deg, deg)
TABLE_4_4 = {"continuous": {"phi": {"mse_deg2": 0.0042, "std_deg": 0.0002, "mean_deg": 0.0647},
                            "theta": {"mse_deg2": 0.0000, "std_deg": 0.0003, "mean_deg": -0.0014}},
             "discrete": {"phi": {"mse_deg2": 0.0029, "std_deg": 0.0041, "mean_deg": 0.0536},
                          "theta": {"mse_deg2": 0.0002, "std_deg": 0.0043, "mean_deg": 0.0122}}}
CTRB_RANK = 10
OBSV_RANK = 8
CO_DIM = 6
#: thesis printed K_T, K_Q (section 3.2.8, "1,40e-5", "4,2e-7")
K_T_PRINTED = 1.40e-5
K_Q_PRINTED = 4.2e-7


def half_unit(s: str) -> float:
    """Half a unit of the last printed digit of ``s`` ("0.07685" -> 5e-6).

    Parameters
    ----------
    s : str
        The number as printed (sign and exponent allowed).
    """
    s = s.strip().lstrip("+-")
    mant, _, exp = s.lower().partition("e")
    dec = len(mant.split(".")[1]) if "." in mant else 0
    return 0.5 * 10.0 ** (-dec + (int(exp) if exp else 0))


def half_unit_sig(x: float, digits: int) -> float:
    """Half a unit of the ``digits``-th significant digit of ``x``.

    Parameters
    ----------
    x : float
        The value (any unit; the result has the same).
    digits : int
        Significant digits printed.
    """
    if x == 0:
        return 0.0
    return 0.5 * 10.0 ** (np.floor(np.log10(abs(x))) - digits + 1)


def matches_printed(value: float, printed: str) -> bool:
    """True when ``value`` rounds to the printed string (|value - printed| <= half a unit).

    Parameters
    ----------
    value : float
        Our value, in the printed unit.
    printed : str
        The thesis's number as printed.
    """
    return abs(value - float(printed)) <= half_unit(printed) * (1 + 1e-9)


def complex_list(pairs) -> np.ndarray:
    """Complex array from printed (real, imaginary) string pairs, e.g. Table 4.1's poles [rad/s].

    Parameters
    ----------
    pairs : iterable of (str, str)
        Real and imaginary parts as printed.
    """
    return np.array([complex(float(r), float(i)) for r, i in pairs])
