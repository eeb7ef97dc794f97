"""Figures of the noise stage (thesis 3.3.2): Welch PSD and Allan deviation per sensor, motors off vs on."""

from __future__ import annotations

import math

from aliv3_ident.core.figures import light_log_ticks, new_figure
from aliv3_ident.identify.sensors import AXES


_COLORS = {"motors_off": "tab:blue", "motors_on": "tab:red"}


def _theory_level(theory: dict, sensor: str, axis: str):
    """The datasheet Pow (SI) of a channel, or None."""
    key = {"accelerometer": "accelerometer_power", "gyroscope": "gyroscope_power", "barometer": "barometer_power",
           "barometer_altitude": "barometer_altitude_power"}.get(sensor)
    v = theory.get(key) if key else None
    if v is None:
        return None
    if isinstance(v, list):
        return float(v[AXES.index(axis)])
    return float(v)


def _width(n: int) -> float:
    """Figure width [in]: 4.2 in per panel, at least 6.5 in so that the title fits one panel."""
    return max(4.2 * n, 6.5)


def _margins(n: int) -> dict:
    """Fixed layout of a row of ``n`` log-log panels, 3.4 in tall, :func:`_width` wide (no layout
    engine: eight such figures per run, each twice as slow to save with one)."""
    w, left, right, gap = _width(n), 0.95, 0.12, 1.05      # [in]: minor labels such as 2x10^-1 need ~0.95 in
    ax_w = (w - left - right - (n - 1) * gap) / n
    return {"left": left / w, "right": 1 - right / w, "bottom": 0.15, "top": 0.83, "wspace": gap / ax_w}


def noise_figures(stats: dict, theory: dict, channels) -> dict:
    """Welch PSD and Allan deviation figures, one per sensor group (``psd_<group>``, ``allan_<group>``).

    ``stats`` is the noise stage's sensor -> condition -> axis statistics, ``theory`` the datasheet
    powers (SI) of the ``sensors`` stage, ``channels`` the stage's channel table (sensor, axis, kind,
    column, SI unit, plot unit, factor SI -> plot unit).

    Parameters
    ----------
    stats : dict
        Sensor -> condition -> axis statistics of the noise stage (SI).
    theory : dict
        The ``sensors`` stage's theoretical powers (SI); {} when unavailable.
    channels : iterable of tuple
        The channel table: (sensor, axis, kind, column, SI unit, plot unit, factor SI -> plot unit).

    Returns
    -------
    dict
        Figure name -> figure.
    """
    import numpy as np

    figs = {}
    plot_groups = {"accelerometer": ["accelerometer"], "gyroscope": ["gyroscope"], "magnetometer": ["magnetometer"],
                   "barometer": ["barometer", "barometer_altitude"]}
    meta = {c[0] + ":" + c[1]: c for c in channels}
    for name, sensors in plot_groups.items():
        panels = [(s, a) for s in sensors if s in stats for a in sorted({a for ce in stats[s].values() for a in ce},
                                                                        key=lambda a: (a not in AXES, a))]
        if not panels:
            continue
        for what in ("psd", "allan"):
            n = len(panels)
            fig, axs = new_figure(1, n, figsize=(_width(n), 3.4), margins=_margins(n))
            for ax, (sensor, axis) in zip(np.atleast_1d(axs), panels):
                ch = meta[f"{sensor}:{axis}"]
                pu, fac = ch[5], ch[6]
                for cond, ce in stats[sensor].items():
                    e = ce.get(axis)
                    if e is None:
                        continue
                    col = _COLORS.get(cond, None)
                    syn = " (synthetic)" if e["synthetic"] else ""
                    if what == "psd" and e.get("welch"):
                        w = e["welch"]
                        f = np.asarray(w["f_hz"])
                        ax.loglog(f[1:], np.asarray(w["psd"])[1:] * fac ** 2, color=col, lw=0.8,
                                  label=f"{cond.replace('_', ' ')}{syn}")
                        ax.axhline(2 * e["sigma"] ** 2 / e["rate_measured_hz"] * fac ** 2, color=col, ls=":", lw=0.8)
                    elif what == "allan" and e.get("allan"):
                        al = e["allan"]
                        ax.loglog(al["taus_s"], np.asarray(al["adev"]) * fac, "o-", ms=3, color=col,
                                  label=f"{cond.replace('_', ' ')}{syn}")
                th = _theory_level(theory, sensor, axis)
                if th is not None:
                    if what == "psd":
                        ax.axhline(2 * th * fac ** 2, color="k", ls="--", lw=1, label="datasheet (2 Pow, one-sided)")
                    else:
                        taus = [t for ce in stats[sensor].values() if ce.get(axis) and ce[axis].get("allan")
                                for t in ce[axis]["allan"]["taus_s"]]
                        tt = np.array([min(taus), max(taus)]) if taus else np.array([0.02, 20.0])
                        ax.loglog(tt, math.sqrt(th) * fac / np.sqrt(tt), "k--", lw=1, label="datasheet N/sqrt(tau)")
                title = {"accelerometer": "accelerometer", "gyroscope": "gyroscope", "magnetometer": "heading",
                         "barometer": "pressure", "barometer_altitude": "altitude (eq. 2.105)"}[sensor]
                ax.set_title(f"{title} {axis if axis in AXES else ''}".strip(), fontsize=9)
                if what == "psd":
                    ax.set_xlabel("frequency [Hz]")
                    ax.set_ylabel(f"one-sided PSD [({pu})$^2$/Hz]")
                else:
                    ax.set_xlabel("averaging time tau [s]")
                    ax.set_ylabel(f"Allan deviation [{pu}]")
                ax.grid(True, which="major", lw=0.3)
                ax.legend(fontsize=7)
                light_log_ticks(ax)
            fig.suptitle(f"{name}: {'Welch PSD (dotted: 2 sigma^2/f_s)' if what == 'psd' else 'overlapping Allan deviation'}"
                         f", motors off vs on", fontsize=10)
            figs[f"{what}_{name}"] = fig
    return figs
