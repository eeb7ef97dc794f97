"""Figure of the holdout stage: held-out prediction error next to fit error."""

from __future__ import annotations

from aliv3_ident.core.figures import new_figure


def fig_prediction_vs_fit(crit: dict, loo_rows: list):
    """Bars of prediction vs fit error (and the limit) per criterion; leave-one-out residuals vs PWM.

    Parameters
    ----------
    crit : dict
        Criterion name -> ``value``, ``fit_error``, ``limit`` (relative RMS errors [1]) and ``pass``.
    loo_rows : list of dict
        Leave-one-out rows: ``motor``, ``pwm_us`` [us] and ``measured``, ``fit``, ``loo`` RPM/V [rad/s/V].
    """
    import numpy as np

    fig, (a1, a2) = new_figure(1, 2, figsize=(10.0, 4.0), inches={"wgap": 0.85, "bottom": 0.6})
    names = [n for n in ("rpm_per_volt_loo", "speed_other_logs", "thrust_K_T", "electrical_power_K_Q", "torque_K_Q")
             if n in crit]
    xs = np.arange(len(names))
    pv = [100 * (crit[n]["value"] or 0.0) if crit[n]["value"] is not None else 0.0 for n in names]
    fv = [100 * (crit[n].get("fit_error") or 0.0) for n in names]
    a1.bar(xs - 0.2, fv, 0.4, label="fit error (in-sample RMS)", color="tab:blue")
    a1.bar(xs + 0.2, pv, 0.4, label="prediction error (held out)", color="tab:orange")
    for x, n in zip(xs, names):
        lim = crit[n]["limit"]
        if lim is not None:
            a1.plot([x - 0.4, x + 0.4], [100 * lim] * 2, "k--", lw=1)
        if crit[n]["pass"] is None:
            a1.text(x, 0, "n/a", ha="center", va="bottom", fontsize=7)
    a1.plot([], [], "k--", lw=1, label="limit")
    a1.set_xticks(xs)
    a1.set_xticklabels([n.replace("_", "\n", 1) for n in names], fontsize=7)
    a1.set_ylabel("relative RMS error [%]")
    a1.set_title("held-out prediction vs fit")
    a1.legend()
    if loo_rows:
        for mk in sorted({r["motor"] for r in loo_rows}):
            rr = [r for r in loo_rows if r["motor"] == mk]
            p = np.array([r["pwm_us"] for r in rr])
            y = np.array([r["measured"] for r in rr])
            a2.plot(p, 100 * (np.array([r["loo"] for r in rr]) - y) / y, "o-", ms=4, label=f"motor {mk}")
            a2.plot(p, 100 * (np.array([r["fit"] for r in rr]) - y) / y, "x:", ms=4, color=a2.lines[-1].get_color())
        a2.axhline(0, color="k", lw=0.8)
        a2.set_xlabel("PWM [us]")
        a2.set_ylabel("(line - measured) / measured RPM/V [%]")
        a2.set_title("RPM/V lines: leave-one-out (o) and in-sample (x)")
        a2.legend(fontsize=7)
    else:
        a2.text(0.5, 0.5, "no RPM/V lines", ha="center", va="center", transform=a2.transAxes)
    return fig
