"""Bench-settings helpers of the identification stages (thesis 3.2-3.3): motor ids, ranges, numbers, signs."""

from __future__ import annotations

import math

from aliv3_ident.core.errors import InputError

__all__ = ["motor_key", "per_motor", "setting_range", "setting_float", "sign_setting", "column_header",
           "round_sig", "compare_thesis"]


def motor_key(m) -> str:
    """Motor id as the params.yaml key ("1".."n").

    Parameters
    ----------
    m : int or str
        Motor id as written (``1``, ``"01"``, ``"front"``).
    """
    try:
        return str(int(m))
    except (TypeError, ValueError):
        return str(m)


def per_motor(setting, default=None) -> dict:
    """A per-motor setting ``{1: x, "2": y}`` -> ``{"1": x, "2": y}`` (a non-mapping applies to all).

    A non-mapping value is returned as ``{"*": value}``; None gives ``{}``.

    Parameters
    ----------
    setting : Any
        The bench.yaml value.
    default : Any, optional
        Not used.
    """
    if setting is None:
        return {}
    if isinstance(setting, dict):
        return {motor_key(k): v for k, v in setting.items()}
    return {"*": setting}


def setting_range(v, key: str, default=None):
    """A ``[lo, hi]`` setting as two floats (InputError naming the bench.yaml key).

    Parameters
    ----------
    v : Any
        The bench.yaml value (None: ``default``).
    key : str
        Its bench.yaml key, for the error.
    default : Any, optional
        Returned when ``v`` is None.
    """
    if v is None:
        return default
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise InputError("expected [low, high]", file="bench.yaml", column=key)
    try:
        lo, hi = float(v[0]), float(v[1])
    except (TypeError, ValueError):
        raise InputError("expected two numbers [low, high]", file="bench.yaml", column=key) from None
    if lo > hi:
        raise InputError("low is above high", file="bench.yaml", column=key)
    return lo, hi


def setting_float(v, key: str, default=None) -> float:
    """A numeric setting as a float (``default`` when absent; InputError naming the bench.yaml key).

    Parameters
    ----------
    v : Any
        The bench.yaml value (None: ``default``).
    key : str
        Its bench.yaml key, for the error.
    default : float, optional
        Returned when ``v`` is None.
    """
    if v is None:
        return default
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputError(f"'{v}' is not a number", file="bench.yaml", column=key) from None


def sign_setting(setting, values, key):
    """A sign setting 1, -1 or ``auto`` as ``(sign, flipped)``.

    ``auto`` (or no setting) makes the values at high magnitude (top 20 %) positive; ``flipped`` is
    True when that needed a -1.

    Parameters
    ----------
    setting : {1, -1, 'auto', None}
        The bench.yaml value.
    values : numpy.ndarray
        The measured values the ``auto`` rule looks at.
    key : str
        Its bench.yaml key, for the error.
    """
    import numpy as np

    if setting in (None, "auto"):
        v = values[np.isfinite(values)]
        if len(v) == 0:
            return 1.0, False
        top = v[np.abs(v) >= np.quantile(np.abs(v), 0.8)]
        s = -1.0 if np.median(top) < 0 else 1.0
        return s, s < 0
    try:
        s = float(setting)
    except (TypeError, ValueError):
        raise InputError("must be 1, -1 or auto", file="bench.yaml", column=key) from None
    if s not in (1.0, -1.0):
        raise InputError("must be 1, -1 or auto", file="bench.yaml", column=key)
    return s, False


def column_header(df, col):
    """The log's own header of SI column ``col`` (for error messages), else ``col``.

    Parameters
    ----------
    df : pandas.DataFrame
        A table read by a reader (``attrs['headers']``).
    col : str
        SI column name.
    """
    return (df.attrs.get("headers") or {}).get(col, col)


def round_sig(v, n: int = 6):
    """``v`` rounded to ``n`` significant digits (lists elementwise); None stays None.

    Parameters
    ----------
    v : float, list or None
        The value(s).
    n : int
        Significant digits.
    """
    if v is None:
        return None
    if isinstance(v, (list, tuple)):
        return [round_sig(x, n) for x in v]
    v = float(v)
    if v == 0 or not math.isfinite(v):
        return v
    return float(f"{v:.{n}g}")


def compare_thesis(inp, stage: str | None = None, key: str = "compare_with_thesis") -> bool:
    """Whether an identification stage adds checks against the thesis's printed numbers.

    The campaign decides with the top-level bench.yaml key ``compare_thesis`` (default false: the
    thesis's numbers mean nothing for another vehicle); a stage's own ``settings.<stage>.<key>``,
    where the stage has one and bench.yaml gives it, overrides it.

    Parameters
    ----------
    inp : StageInput
        The stage's input (``bench``: the whole bench.yaml mapping; ``settings``: the stage's block).
    stage : str, optional
        The stage name, when the stage has a per-stage setting (None: the top-level key alone).
    key : str
        The per-stage setting's name (``compare_with_thesis``; the noise stage's is ``compare_thesis``).

    Raises
    ------
    InputError
        A value that is not true or false (naming the bench.yaml key).
    """
    if stage is not None:
        v = (inp.settings or {}).get(key)
        if v is not None:
            return _boolean(v, f"settings.{stage}.{key}")
    return _boolean((inp.bench or {}).get("compare_thesis", False), "compare_thesis")


def _boolean(v, key: str) -> bool:
    """``v`` when it is a bool, else InputError naming the bench.yaml key."""
    if not isinstance(v, bool):
        raise InputError("must be true or false", file="bench.yaml", column=key)
    return v
