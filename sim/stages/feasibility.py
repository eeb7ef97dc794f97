"""What a simulator stage could not design, and whether the hover trim lies inside the actuators' range.

A stage wraps each LQR it designs in :func:`designing` (the failure then names the design) and is
decorated with :func:`records_design_failure`: a hover trim or an LQR that cannot be designed makes the
stage return a result that records the failure (``results["design_failure"]``) and is skipped with the
reason, instead of raising; the verdict turns it into a failed criterion.  :func:`trim_pwm_range` tells
which rotors of a hover trim lie below the dead zone or above ``pwm_max``.
"""
from __future__ import annotations

import functools
from contextlib import contextmanager

import numpy as np

from sim.control.lqr import LQRError
from sim.plant.model import TrimError

__all__ = ["NO_TRIM", "NOT_DESIGNED", "DesignError", "designing", "records_design_failure", "trim_pwm_range"]

#: start of the skip reason of a stage without a hover trim
NO_TRIM = "no hover trim"
#: start of the skip reason of a stage whose controller could not be designed
NOT_DESIGNED = "could not be designed"


class DesignError(RuntimeError):
    """A trim or an LQR a stage needs could not be designed.

    Parameters
    ----------
    what : str
        The design, e.g. "6-state LQR (weights Q6, R6)".
    cause : Exception
        The solver's error (:class:`sim.control.lqr.LQRError` or :class:`sim.plant.model.TrimError`).
    kind : str
        "LQR", "trim" (the nominal vehicle's hover trim) or "drawn trim" (a Monte Carlo vehicle's).
    """

    def __init__(self, what: str, cause: Exception, kind: str = "LQR"):
        super().__init__(f"{what}: {cause}")
        self.what = what
        self.cause = cause
        self.kind = kind


@contextmanager
def designing(what: str, trim: str | None = None):
    """Context of one design: an LQRError inside (a TrimError too when ``trim`` is given) becomes a DesignError.

    Parameters
    ----------
    what : str
        The design, named in the failure.
    trim : str, optional
        Kind of a :class:`~sim.plant.model.TrimError` raised inside (e.g. "drawn trim"); None: it
        propagates (the nominal vehicle has no hover trim).
    """
    try:
        yield
    except LQRError as exc:
        raise DesignError(what, exc) from exc
    except TrimError as exc:
        if trim is None:
            raise
        raise DesignError(what, exc, trim) from exc


def _failure(stage: str, kind: str, what: str, error: str) -> dict:
    """The stage result of a failed design: skipped with the reason, the failure in ``results``."""
    if kind == "trim":
        reason = f"{NO_TRIM}: {error}"
    elif kind == "drawn trim":
        reason = f"{NO_TRIM} for {what}: {error}"
    else:
        reason = f"{NOT_DESIGNED}: {what}: {error}"
    return {"skipped": reason,
            "results": {"design_failure": {"stage": stage, "kind": kind, "what": what, "error": error}},
            "tables": {}, "figures": {}, "checks": [], "warnings": [f"{stage}: {reason}"]}


def records_design_failure(stage: str):
    """Decorator of a stage function: a trim or LQR that cannot be designed returns a failure result.

    Parameters
    ----------
    stage : str
        The stage's name, recorded in ``results["design_failure"]["stage"]``.

    Returns
    -------
    callable
        The decorator; the wrapped stage returns ``{"skipped": reason, "results": {"design_failure":
        {stage, kind ('trim' | 'drawn trim' | 'LQR'), what, error}}, ...}`` instead of raising :class:`TrimError`,
        :class:`DesignError` or :class:`~sim.control.lqr.LQRError`.
    """

    def decorate(func):
        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            try:
                return func(*args, **kwargs)
            except TrimError as exc:
                return _failure(stage, "trim", "hover trim", str(exc))
            except DesignError as exc:
                return _failure(stage, exc.kind, exc.what, str(exc.cause))
            except LQRError as exc:
                return _failure(stage, "LQR", f"an LQR of the {stage} stage", str(exc))

        return wrapper

    return decorate


def trim_pwm_range(vehicle, pwm) -> dict:
    """Which rotors of a hover trim lie below the dead zone or above ``pwm_max``.

    Parameters
    ----------
    vehicle : Vehicle
        Its ``dead_zone`` and ``pwm_max`` [us] bound the PWM at which a rotor turns and can be commanded;
        ``rotor_ids`` name the rotors.
    pwm : array_like
        Trim PWM per rotor [us].

    Returns
    -------
    dict
        ``pwm_range_us`` [dead_zone, pwm_max] and ``outside_pwm_range``: one ``{rotor, pwm_us, bound}``
        per rotor outside it (empty when the trim is feasible).
    """
    lo, hi = float(vehicle.dead_zone), float(vehicle.pwm_max)
    ids = list(getattr(vehicle, "rotor_ids", ()) or [str(i + 1) for i in range(len(pwm))])
    outside = []
    for rid, p in zip(ids, np.asarray(pwm, float)):
        if not p >= lo:
            outside.append({"rotor": rid, "pwm_us": float(p), "bound": f"below the dead zone {lo:g} us"})
        elif p > hi:
            outside.append({"rotor": rid, "pwm_us": float(p), "bound": f"above pwm_max {hi:g} us"})
    return {"pwm_range_us": [lo, hi], "outside_pwm_range": outside}
