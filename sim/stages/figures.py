"""Figures of the simulator stages (chapter 4, realistic loop, Monte Carlo).

Every figure is a matplotlib ``Figure`` built with :func:`sim.util.new_figure` (no pyplot, so no global
state: safe in threads and worker processes); the runner saves it as PNG.
"""
from __future__ import annotations

import textwrap

import numpy as np

from sim.util import new_figure, png_bytes

#: a long trajectory is drawn as the min/max envelope of this many consecutive buckets (at most twice
#: as many points per line, several per pixel column of the widest axes: the same picture)
PLOT_BUCKETS = 1000
#: fixed panel layout of :func:`fig_states` (ten figures per run; a layout engine would double the
#: cost of saving them); fits tick labels of up to 7 characters and a two-line title
STATES_MARGINS = {"left": 0.08, "right": 0.985, "bottom": 0.06, "top": 0.925, "wspace": 0.2, "hspace": 0.24}


def thin(t, y, buckets: int = PLOT_BUCKETS):
    """Points of the line (``t``, ``y``) to draw: each bucket's minimum and maximum, in order.

    Parameters
    ----------
    t, y : (K,) array_like
        Abscissa (e.g. time [s]) and values (any unit).
    buckets : int
        Number of consecutive buckets; a line of at most ``2 * buckets`` points is returned whole.

    Returns
    -------
    (ndarray, ndarray)
        The kept abscissae and values (the first and last points always kept; a NaN stays a gap).
    """
    t, y = np.asarray(t), np.asarray(y)
    n = y.shape[0]
    if n <= 2 * buckets:
        return t, y
    b = -(-n // buckets)
    m = n // b * b
    blk = y[:m].reshape(-1, b)
    base = np.arange(blk.shape[0]) * b
    idx = np.unique(np.concatenate([base + blk.argmin(axis=1), base + blk.argmax(axis=1),
                                    np.arange(m, n), [0, n - 1]]))
    return t[idx], y[idx]

__all__ = ["PLOT_BUCKETS", "thin", "fig_singular_values", "fig_poles12", "fig_discrete_poles", "fig_step6", "fig_states", "StatesFigure", "fig_quantiser", "fig_attitude_estimation", "fig_initial_condition", "fig_ekf_variants", "fig_montecarlo_distributions", "fig_sensitivity", "fig_accelerometer_models"]


def fig_singular_values(rc, ro, rc_fd):
    """Singular values of the 12-state controllability/observability matrices (``sim.control.linearize.rank_info`` results) [-].

    Parameters
    ----------
    rc, ro : RankInfo
        Of the controllability (complex-step B) and observability matrices; ``rc.tol`` is drawn.
    rc_fd : RankInfo
        Of the controllability matrix with the finite-difference B.
    """
    fig, ax = new_figure(figsize=(6.4, 4), inches={})
    k = np.arange(1, 13)
    floor = 1e-20
    ax.semilogy(k, np.maximum(rc.singular_values, floor), "o-", label="ctrb, complex-step B")
    ax.semilogy(k, np.maximum(rc_fd.singular_values, floor), "x--", label="ctrb, finite-difference B")
    ax.semilogy(k, np.maximum(ro.singular_values, floor), "s-", label="obsv")
    ax.axhline(rc.tol, color="k", lw=0.8, ls=":", label=f"rank tolerance {rc.tol:.1e}")
    ax.set_xlabel("singular value index [-]")
    ax.set_ylabel("singular value [-] (floored at 1e-20)")
    ax.set_title("Controllability / observability matrices (12 states)")
    ax.legend(fontsize=8)
    return fig


def fig_poles12(ours, printed=None):
    """12-state LQR closed-loop poles ``ours`` vs Table 4.1 ``printed`` (complex arrays) [rad/s] (Figure 4.5).

    Parameters
    ----------
    ours : complex ndarray
        Computed poles [rad/s].
    printed : complex ndarray, optional
        Table 4.1's poles [rad/s] (None: not drawn, the vehicle is not the thesis's).
    """
    fig, ax = new_figure(figsize=(6.4, 4.4), inches={})
    ax.plot(ours.real, ours.imag, "x", ms=9, label="ours")
    if printed is not None:
        ax.plot(printed.real, printed.imag, "o", mfc="none", ms=9, label="Table 4.1 ('9.42' read 0.942)")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("Re [rad/s]")
    ax.set_ylabel("Im [rad/s]")
    ax.set_title("12-state LQR closed-loop poles (Figure 4.5)")
    ax.legend()
    return fig


def fig_discrete_poles(p1, p2):
    """Discrete 6-state closed-loop poles of lqrd ``p1`` and dlqr ``p2`` (complex) in the z-plane [-] (Figure 4.13).

    Parameters
    ----------
    p1, p2 : complex ndarray
        Poles of :func:`sim.control.lqr.lqrd` and :func:`sim.control.lqr.dlqr_zoh` [-].
    """
    fig, ax = new_figure(figsize=(6, 6), inches={"right": 0.2, "top": 0.55})
    th_ = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th_), np.sin(th_), "k", lw=0.8, label="unit circle")
    ax.plot(p1.real, p1.imag, "x", ms=9, label="lqrd (Van Loan)")
    ax.plot(p2.real, p2.imag, "+", ms=9, label="dlqr on ZOH plant")
    ax.set_aspect("equal")
    ax.set_xlabel("Re(z) [-]")
    ax.set_ylabel("Im(z) [-]")
    ax.set_title("6-state discrete closed-loop poles,\nTs = 0.02 s (Figure 4.13)")
    ax.legend(fontsize=8)
    return fig


def fig_step6(t, xs, step):
    """Normalised linear 6-state response ``xs`` (K, 6) over ``t`` [s] with the rise/settle times ``step`` [s].

    Parameters
    ----------
    t : (K,) array
        Times [s].
    xs : (K, 6) array
        States [W, P, Q, Z, phi, theta] (deviations) [m/s, rad/s, rad/s, m, rad, rad]; Z, phi and
        theta are drawn as 1 - x / x(0).
    step : dict
        {'Z', 'phi', 'theta': :func:`sim.control.lqr.step_metrics` dict} (``rise_s``, ``settle_s`` [s]).
    """
    fig, ax = new_figure(figsize=(6.4, 4), inches={})
    for name, i in (("Z", 3), ("phi", 4), ("theta", 5)):
        s = 1 - xs[:, i] / xs[0, i]
        ax.plot(*thin(t, s), label=f"{name}: rise {step[name]['rise_s']:.2f} s, settle {step[name]['settle_s']:.2f} s")
    ax.axhline(0.9, color="k", ls=":", lw=0.8)
    ax.axhspan(0.98, 1.02, color="0.9")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("normalised response [-]")
    ax.set_title("6-state linear closed loop from X0 = [0, 0, 0, -2, 0.2, 0.2]")
    ax.legend(fontsize=8)
    return fig


class StatesFigure:
    """The figure of :func:`fig_states`, built once and redrawn for each scenario run.

    Axes, lines, legends and labels are made once; :meth:`draw` only replaces the data and the
    title, so matplotlib keeps its tick artists and its text-metrics cache between runs (nine
    scenario figures: 5.9 -> 4.0 CPU-s, pixel-identical to figures built one by one).

    Parameters
    ----------
    rotor_ids : sequence of str
        The vehicle's rotor ids: one PWM and one rotor-speed line each.
    """

    GROUPS = [((0, 1, 2), "velocity [m/s]", ("U", "V", "W"), 1.0),
              ((3, 4, 5), "angular rate [rad/s]", ("P", "Q", "R"), 1.0),
              ((6, 7, 8), "position [m]", ("X", "Y", "Z"), 1.0),
              ((9, 10, 11), "angle [deg]", ("phi", "theta", "psi"), 180 / np.pi)]

    def __init__(self, rotor_ids=("1", "2", "3", "4")):
        fig, axs = new_figure(3, 2, figsize=(10, 8), sharex=True, margins=STATES_MARGINS)
        self.fig, self.axs, self.lines = fig, axs, []
        for ax, (idx, lab, names, k) in zip(axs.flat, self.GROUPS):
            for i, n in zip(idx, names):
                self.lines.append(("x", i, k, ax.plot([], [], label=n)[0]))
            ax.set_ylabel(lab)
            ax.set_xlabel("t [s]")
            ax.legend(fontsize=8, loc="best")
            ax.grid(alpha=0.3)
        for j, rid in enumerate(rotor_ids):
            self.lines.append(("pwm", j, 1.0, axs[2, 0].plot([], [], label=f"PWM{rid}")[0]))
            self.lines.append(("omega", j, 1.0, axs[2, 1].plot([], [], label=f"omega{rid}")[0]))
        axs[2, 0].set_ylabel("PWM command [us]")
        axs[2, 1].set_ylabel("rotor speed [rad/s]")
        for ax in axs[2]:
            ax.set_xlabel("t [s]")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        self.title = fig.suptitle("", fontsize=10)

    def draw(self, res, title):
        """The figure showing ``res`` (see :func:`fig_states`); the same Figure object every call."""
        t = res.sim.t
        src = {"x": res.sim.x[0], "pwm": res.sim.pwm[0], "omega": res.sim.omega[0]}
        for kind, i, k, line in self.lines:
            line.set_data(*thin(t, src[kind][:, i] * k))
        for ax in self.axs.flat:
            ax.relim()
            ax.autoscale_view()
        self.title.set_text("\n".join(textwrap.wrap(title, 110)))
        return self.fig

    def png(self, res, title) -> bytes:
        """PNG bytes of the figure showing ``res`` (:func:`sim.util.png_bytes`)."""
        return png_bytes(self.draw(res, title), release=False)


def fig_states(res, title):
    """States [m, m/s, deg, rad/s], PWM [us] and rotor speeds [rad/s] of vehicle 0 of a scenario result ``res``.

    Parameters
    ----------
    res : sim.analysis.scenarios.ScenarioResult
        The scenario run (its ``sim``: t [s], x SI, pwm [us], omega [rad/s]).
    title : str
        Figure title (wrapped at 110 characters).
    """
    return StatesFigure(res.sim.info.get("rotor_ids") or ("1", "2", "3", "4")).draw(res, title)


def fig_quantiser(with_q, without_q):
    """Attitude [deg] and horizontal drift [m] with and without the PWM quantiser (Figure 4.10).

    Parameters
    ----------
    with_q, without_q : sim.analysis.scenarios.ScenarioResult
        The same scenario with and without the quantiser (vehicle 0 is drawn).
    """
    fig, axs = new_figure(1, 2, figsize=(10, 4), inches={"top": 0.4})
    for res, lab in ((with_q, "with quantiser"), (without_q, "without quantiser")):
        t, x = res.sim.t, res.sim.x[0]
        axs[0].plot(*thin(t, np.degrees(x[:, 9])), label=f"phi, {lab}")
        axs[0].plot(*thin(t, np.degrees(x[:, 10])), "--", label=f"theta, {lab}")
        axs[1].plot(*thin(t, np.hypot(x[:, 6], x[:, 7])), label=lab)
    axs[0].set_xlabel("t [s]")
    axs[0].set_ylabel("attitude [deg]")
    axs[1].set_xlabel("t [s]")
    axs[1].set_ylabel("horizontal drift sqrt(X^2 + Y^2) [m]")
    for ax in axs:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle("Effect of the PWM quantiser (Figure 4.10)")
    return fig


def fig_attitude_estimation(t, x, est, title):
    """True and EKF-estimated phi, theta [deg] of one run over ``t`` [s] (Figure 4.15); ``x`` (K, 12), ``est`` {phi, theta} (K,) [rad].

    Parameters
    ----------
    t : (K,) array
        Times [s].
    x : (K, 12) array
        True states (SI).
    est : dict
        ``phi``, ``theta`` (K,) estimates [rad].
    title : str
        Figure title.
    """
    fig, axs = new_figure(2, 1, figsize=(9, 6), sharex=True, inches={"top": 0.45, "hgap": 0.2})
    for ax, name, j in ((axs[0], "phi", 9), (axs[1], "theta", 10)):
        ax.plot(t, np.degrees(x[:, j]), lw=1.0, label=f"{name} true")
        ax.plot(t, np.degrees(est[name]), lw=0.8, alpha=0.8, label=f"{name} EKF estimate")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axs[1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def fig_initial_condition(t, x, est, title, height="ideal"):
    """Z [m], phi, theta [deg] (true and estimated) of test 2 over ``t`` [s] (Figure 4.16); ``x`` (K, 12), ``est`` [rad, m].

    Parameters
    ----------
    t : (K,) array
        Times [s].
    x : (K, 12) array
        True states (SI).
    est : dict
        ``phi``, ``theta`` (K,) estimates [rad]; ``Z`` (K,) [m] when ``height`` is not 'ideal'.
    title : str
        Figure title.
    height : str
        'ideal' (Z fed back ideal, no Z estimate drawn) or else the HeightKF's Z is drawn.
    """
    fig, axs = new_figure(3, 1, figsize=(9, 8), sharex=True, inches={"top": 0.4, "hgap": 0.2})
    axs[0].plot(t, x[:, 8], label=f"Z true (fed back: {'ideal' if height == 'ideal' else 'HeightKF'})")
    if height != "ideal":
        axs[0].plot(t, est["Z"], lw=0.8, alpha=0.8, label="Z HeightKF estimate")
    axs[0].axhline(-1.0, color="k", ls=":", lw=0.8, label="reference")
    axs[0].set_ylabel("Z [m] (NED)")
    for ax, name, j in ((axs[1], "phi", 9), (axs[2], "theta", 10)):
        ax.plot(t, np.degrees(x[:, j]), label=f"{name} true")
        ax.plot(t, np.degrees(est[name]), lw=0.8, alpha=0.8, label=f"{name} EKF estimate")
        ax.axhline(0.0, color="k", ls=":", lw=0.8)
        ax.set_ylabel(f"{name} [deg]")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axs[2].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def fig_ekf_variants(t, x, est, labels, stats_from):
    """phi estimation error and true phi [deg] of the EKF readings ``labels`` (rows of ``x`` (n, K, 12), ``est``) for t >= ``stats_from`` [s].

    Parameters
    ----------
    t : (K,) array
        Times [s].
    x : (n, K, 12) array
        True states (SI), one row per reading.
    est : dict
        ``phi`` (n, K) estimates [rad].
    labels : sequence of n str
        Names of the readings.
    stats_from : float
        Start of the drawn window [s].
    """
    fig, axs = new_figure(1, 2, figsize=(11, 4), inches={"top": 0.4})
    sel = t >= stats_from
    for i, lab in enumerate(labels):
        axs[0].plot(t[sel], np.degrees(est["phi"][i, sel] - x[i, sel, 9]), lw=0.7, label=lab)
        axs[1].plot(t[sel], np.degrees(x[i, sel, 9]), lw=0.7, label=lab)
    axs[0].set_ylabel("phi estimation error [deg]")
    axs[1].set_ylabel("phi true [deg]")
    for ax in axs:
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("EKF readings of eqs. 4.18/4.26/4.27 on the same noise realisation")
    return fig


def fig_montecarlo_distributions(df, crit):
    """Histograms of the Monte Carlo vehicles ``df`` (attitude [deg], times [s]) with the limits of ``crit``.

    Parameters
    ----------
    df : pandas.DataFrame
        One row per vehicle; columns ``phi_std_deg``, ``theta_std_deg``, ``phi_max_err_deg``,
        ``theta_max_err_deg`` [deg], ``z_settle_s``, ``phi_rise_s``, ``theta_rise_s``, ``z_rise_s`` [s]
        (missing columns are skipped).
    crit : dict
        Criteria with ``attitude_std_max_deg``, ``attitude_max_err_max_deg`` [deg] and
        ``z_settle_max_s`` [s] (:data:`sim.stages.verdict.DEFAULT_CRITERIA`).
    """
    fig, axs = new_figure(2, 2, figsize=(10, 7), inches={"top": 0.4, "hgap": 0.75})
    panels = [(axs[0, 0], ("phi_std_deg", "theta_std_deg"), crit["attitude_std_max_deg"], "attitude std [deg]"),
              (axs[0, 1], ("phi_max_err_deg", "theta_max_err_deg"), crit["attitude_max_err_max_deg"],
               "attitude max |error| [deg]"),
              (axs[1, 0], ("z_settle_s",), crit["z_settle_max_s"], "Z settling time, test 2 [s]"),
              (axs[1, 1], ("phi_rise_s", "theta_rise_s", "z_rise_s"), None, "rise time 0-90 %, test 2 [s]")]
    for ax, cols, lim, lab in panels:
        for c in cols:
            if c in df:
                v = df[c].to_numpy(dtype=float)
                v = v[np.isfinite(v)]
                if v.size:
                    # one filled outline per histogram instead of a rectangle per bin (~8x fewer
                    # artists to make and draw; the same picture without bar edges)
                    ax.hist(v, bins=min(30, max(5, v.size // 5)), alpha=0.6, label=c, histtype="stepfilled")
        if lim is not None:
            ax.axvline(lim, color="r", ls="--", lw=1.0, label=f"limit {lim:g}")
        ax.set_xlabel(lab)
        ax.set_ylabel("vehicles [-]")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    if "z_settle_s" in df:
        n_ns = int(df["z_settle_s"].isna().sum())
        axs[1, 0].set_title(f"not settled: {n_ns}", fontsize=9)
    fig.suptitle(f"Monte Carlo over the identified uncertainty: {len(df)} vehicles")
    return fig


def fig_sensitivity(sens, counts, top: int = 10):
    """Sensitivity ranking per controller: score [-] of the ``top`` parameters, with their bench tests.

    Parameters
    ----------
    sens : dict
        {controller: :func:`sim.analysis.metrics.sensitivity_ranking` list}.
    counts : dict
        {controller: (n_success, n)}.
    top : int
        Parameters shown per controller.
    """
    names = list(sens)
    # fixed margins sized to the longest parameter label (7-point text: ~0.055 in per character)
    width = [0.055 * max((len(f"{q['parameter']} ({q['direction']})") for q in sens[c][:top]), default=0) + 0.3
             for c in names] or [0.3]
    fig, axs = new_figure(1, max(1, len(names)), figsize=(6.0 * max(1, len(names)), 4.8),
                          inches={"left": max(width[0], 0.5), "top": 0.62, "right": 0.2,
                                  "wgap": max(max(width[1:], default=0.5), 0.5)})
    axs = np.atleast_1d(axs)
    for ax, c in zip(axs, names):
        e = sens[c][:top]
        k, n = counts.get(c, (None, None))
        if not e:
            ax.text(0.5, 0.5, "no failures (or no successes):\nnothing to separate", ha="center", va="center",
                    transform=ax.transAxes)
        else:
            y = np.arange(len(e))[::-1]
            ax.barh(y, [q["score"] for q in e], color="C0")
            ax.set_yticks(y)
            ax.set_yticklabels([f"{q['parameter']} ({q['direction']})" for q in e], fontsize=7)
            for yi, q in zip(y, e):
                ax.text(0.01, yi, textwrap.shorten(q["bench_test"], 48), va="center", fontsize=6, color="w")
            ax.set_xlim(0, 1)
        ax.set_xlabel("separation score 2|AUC - 0.5| [-]")
        ax.set_title(f"{c}: {k}/{n} succeed" if k is not None else c)
    fig.suptitle("Which identified parameters drive the Monte Carlo failures (repeat that bench test)")
    return fig


def fig_accelerometer_models(t, x_th, est_th, x_sf, est_sf, stats, stats_from, k_d):
    """Test 1 with the thesis accelerometer (gravity) and the specific-force one (with rotor drag).

    ``x_*`` (K, 12) true states, ``est_*`` {phi, theta} (K,) [rad] over ``t`` [s] of one noise
    realisation; ``stats`` {model: {phi_std_deg, ...}} [deg] (means over the realisations).

    Parameters
    ----------
    t : (K,) array
        Times [s].
    x_th, x_sf : (K, 12) array
        True states (SI) with the thesis and the specific-force accelerometer.
    est_th, est_sf : dict
        ``phi``, ``theta`` (K,) estimates [rad] of the same runs.
    stats : dict
        {'thesis_gravity' | 'specific_force': {``phi_std_deg``, ``phi_max_err_deg``, ...}} [deg].
    stats_from : float
        Start of the statistics window, drawn as a dotted line [s].
    k_d : float
        Rotor drag coefficient of the specific-force run [N s/m] (for the title).
    """
    fig, axs = new_figure(2, 2, figsize=(11, 6), sharex=True, inches={"top": 0.62, "hgap": 0.35})
    for col, (lab, x, est) in enumerate((("thesis_gravity", x_th, est_th), ("specific_force", x_sf, est_sf))):
        for row, (name, j) in enumerate((("phi", 9), ("theta", 10))):
            ax = axs[row, col]
            ax.plot(t, np.degrees(x[:, j]), lw=0.9, label=f"{name} true")
            ax.plot(t, np.degrees(est[name]), lw=0.7, alpha=0.8, label=f"{name} EKF estimate")
            ax.axvline(stats_from, color="k", ls=":", lw=0.7)
            st = stats.get(lab) or {}
            ax.set_title(f"{lab}: std {st.get(name + '_std_deg') or float('nan'):.2f} deg, "
                         f"max |err| {st.get(name + '_max_err_deg') or float('nan'):.2f} deg", fontsize=9)
            ax.set_ylabel(f"{name} [deg]")
            ax.legend(fontsize=7, loc="upper right")
    for ax in axs[1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("Realistic loop, test 1: accelerometer reading gravity (thesis eq. 2.100) vs the specific "
                 f"force with rotor drag k_d = {k_d:g} N s/m (ASSUMED)")
    return fig
