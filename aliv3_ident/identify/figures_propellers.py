"""Figures of the propellers stage (thesis 3.2.8, Figures 3.16-3.17), stand coefficients, catalogues."""

from __future__ import annotations

from aliv3_ident.core.figures import new_figure
from aliv3_ident.core.units import RPM
from aliv3_ident.identify.coefficients import power_coefficient, thrust_coefficient


def fig_coefficient(coef, col, means, region, combined):
    """Thesis Figures 3.16-3.17: C_T or C_P per motor and PWM, used and excluded points, Table A.5 as printed.

    Parameters
    ----------
    coef : pandas.DataFrame
        Table A.5's points with the recomputed coefficients [1], ``used_<col>`` and flags.
    col : str
        'C_T' or 'C_P'.
    means : dict
        Motor key -> per-motor means (:func:`~aliv3_ident.identify.propellers.motor_means`).
    region : (float, float)
        Operating region [us].
    combined : dict
        Means over motors (:func:`~aliv3_ident.identify.propellers.combine`).
    """
    fig, ax = new_figure(figsize=(7, 4.5), inches={"top": 0.45, "left": 0.95})
    ax.axvspan(region[0], region[1], color="0.92", label="operating region")
    tab = "c_t_tabulated" if col == "C_T" else "c_p_tabulated"
    flag = "c_t_flag" if col == "C_T" else "c_p_flag"
    for i, mk in enumerate(sorted(means)):
        d = coef[coef["motor"] == mk]
        c = f"C{i}"
        used = d[f"used_{col}"].to_numpy(bool)
        x = d["pwm_us"].to_numpy(float)
        y = d[col].to_numpy(float)
        ax.plot(x, y, "-", color=c, lw=0.8)
        ax.plot(x[used], y[used], "o", color=c, ms=5, label=f"motor {mk}: mean {means[mk][col]['mean']:.4f}")
        ax.plot(x[~used], y[~used], "o", mfc="none", color=c, ms=5)
        ax.plot(x, d[tab].to_numpy(float), "+", color=c, ms=7)
        fl = d[flag].to_numpy(bool)
        if fl.any():
            ax.plot(x[fl], d[tab].to_numpy(float)[fl], "s", mfc="none", color="r", ms=10)
    ax.axhline(combined[col]["value"], color="k", ls="--", lw=0.8, label=f"mean of motors {combined[col]['value']:.4f}")
    ax.set_xlabel("PWM [µs]")
    ax.set_ylabel(f"{col} [-]")
    fign = "3.16" if col == "C_T" else "3.17"
    ax.set_title(f"{col} per motor (thesis Figure {fign}): filled = used, open = excluded, + = Table A.5 as printed,\n"
                 f"red square = tabulated value that disagrees with the raw columns", fontsize=8)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return fig


def fig_stand_coefficients(steps, stand, rho, r, cats, table=None, combined=None):
    """Thrust-stand steps: T vs w^2 with K_T, and C_T, C_P (electrical), C_P_shaft per step against the
    rotor speed; operating steps filled, the others (idle holds, excluded, slow) hollow; the identified
    values as lines (with catalogues, converted to the thesis convention).

    Parameters
    ----------
    steps : pandas.DataFrame
        Thrust-stand steps (not drawn: ``table`` holds the per-step coefficients).
    stand : dict
        Motor key -> stand identification (K_T [N s^2/rad^2], C_T, C_P [1], estimator).
    rho : float
        Air density [kg/m^3] (not used: ``table``'s coefficients are already computed).
    r : float
        Propeller radius [m] (not used, as ``rho``).
    cats : dict
        Catalogue name -> UIUC table (``speed_rad_s`` [rad/s], ``c_t_1``, ``c_p_1`` [1]).
    table : pandas.DataFrame, optional
        Per-step coefficients (``speed_rad_s`` [rad/s], ``thrust_N`` [N], C_T, C_P [1], ``operating``).
    combined : dict, optional
        Not drawn (kept for the caller's signature).
    """
    import numpy as np

    fig, axs = new_figure(1, 2, figsize=(9, 4), inches={"top": 0.4, "wgap": 0.9})
    for i, (mk, m) in enumerate(sorted(stand.items())):
        d = table[table["motor"] == mk] if table is not None else None
        if d is None:
            continue
        w, T = d["speed_rad_s"].to_numpy(float), d["thrust_N"].to_numpy(float)
        op = d["operating"].to_numpy(bool)
        ok = np.isfinite(w) & (w > 0)
        c = f"C{i}"
        axs[0].plot(w[ok & op] ** 2, T[ok & op], "o", color=c, ms=4, label=f"motor {mk} operating steps")
        axs[0].plot(w[ok & ~op] ** 2, T[ok & ~op], "o", color=c, ms=4, mfc="none", label=f"motor {mk} other steps")
        q = np.linspace(0, np.nanmax(w[ok]) ** 2, 50)
        axs[0].plot(q, m["K_T"]["value"] * q, "-", color=c, lw=1,
                    label=f"K_T = {m['K_T']['value']:.4g} ({m['estimator']})")
        for col, mark, lab in (("C_T", "o", "C_T"), ("C_P", "s", "C_P electrical"), ("C_P_shaft", "^", "C_P shaft")):
            if col not in d:
                continue
            y = d[col].to_numpy(float)
            axs[1].plot(w[ok & op] / RPM, y[ok & op], mark, color=c, ms=4, label=f"{lab} motor {mk}")
            axs[1].plot(w[ok & ~op] / RPM, y[ok & ~op], mark, color=c, ms=4, mfc="none")
            if col in m:
                axs[1].axhline(m[col]["value"], color=c, lw=0.8, ls="--")
    for nm, cat in sorted((cats or {}).items()):
        axs[1].plot(cat["speed_rad_s"] / RPM, cat["c_t_1"], "-", label=f"{nm} C_T")
        axs[1].plot(cat["speed_rad_s"] / RPM, cat["c_p_1"], "--", label=f"{nm} C_P (shaft)")
    axs[0].set_xlabel("ω² [rad²/s²]")
    axs[0].set_ylabel("thrust [N] (tare subtracted)")
    axs[0].set_title("T against ω²; hollow: not used (idle holds, excluded, slow)", fontsize=8)
    axs[1].set_xlabel("rotor speed [rpm]")
    axs[1].set_ylabel("coefficient [-] (thesis convention)")
    axs[1].set_title("C_T, C_P per step; dashed: identified", fontsize=9)
    for a in axs:
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=6)
        a.grid(alpha=0.3)
    return fig


def fig_catalogue(cats, coef, steps, rho, r, combined, stand=None):
    """The measured C_T, C_P vs catalogue propellers (UIUC converted to the thesis convention).

    Parameters
    ----------
    cats : dict
        Catalogue name -> UIUC table (``speed_rad_s`` [rad/s], ``c_t_1``, ``c_p_1`` [1]).
    coef : pandas.DataFrame or None
        Table A.5's points with C_T, C_P [1] and ``omega_rad_s`` [rad/s].
    steps : pandas.DataFrame or None
        Thrust-stand steps (SI), drawn when there is no ``coef``.
    rho : float
        Air density [kg/m^3].
    r : float
        Propeller radius [m].
    combined : dict or None
        The identified C_T, C_P [1], drawn as lines.
    stand : dict, optional
        Motor key -> per-motor ``radius_m`` [m], ``air_density_kg_m3`` [kg/m^3].
    """
    import numpy as np

    fig, axs = new_figure(1, 2, figsize=(9, 4), inches={"top": 0.4, "wgap": 0.9})
    for nm, c in sorted(cats.items()):
        axs[0].plot(c["speed_rad_s"] / RPM, c["c_t_1"], "-", lw=1.5, label=f"catalogue {nm}")
        axs[1].plot(c["speed_rad_s"] / RPM, c["c_p_1"], "-", lw=1.5, label=f"catalogue {nm} (shaft power)")
    if coef is not None:
        axs[0].plot(coef["omega_rad_s"] / RPM, coef["C_T"], "o", ms=3, color="k", label="Table A.5 (recomputed)")
        axs[1].plot(coef["omega_rad_s"] / RPM, coef["C_P"], "o", ms=3, color="k", label="Table A.5 (electrical power)")
    elif steps is not None and "speed_rad_s" in steps:
        for i, (mk, d) in enumerate(steps.groupby("motor")):
            m = (stand or {}).get(mk) or {}
            rr, rh = m.get("radius_m", r), m.get("air_density_kg_m3", rho)
            w = d["speed_rad_s"].to_numpy(float)
            ok = w > 0.05 * np.nanmax(w)
            c = f"C{i + 1}"
            axs[0].plot(w[ok] / RPM, thrust_coefficient(d["thrust_N"].to_numpy(float)[ok], w[ok], rh, rr), "o", ms=3,
                        color=c, label=f"motor {mk} stand steps (r = {rr:g} m)")
            if {"voltage_V", "current_A"} <= set(d.columns):
                P = (d["voltage_V"] * d["current_A"]).to_numpy(float)[ok]
                axs[1].plot(w[ok] / RPM, power_coefficient(P, w[ok], rh, rr), "o", ms=3, color=c,
                            label=f"motor {mk} stand steps (electrical)")
    if combined is not None:
        axs[0].axhline(combined["C_T"]["value"], color="k", ls="--", lw=0.8, label="identified")
        if np.isfinite(combined["C_P"]["value"]):
            axs[1].axhline(combined["C_P"]["value"], color="k", ls="--", lw=0.8, label="identified")
    axs[0].set_ylabel("C_T [-] = T/(ρπr⁴ω²)")
    axs[1].set_ylabel("C_P [-] = P/(ρπr⁵ω³)")
    for a in axs:
        a.set_xlabel("rotor speed [rpm]")
        a.legend(fontsize=6)
        a.grid(alpha=0.3)
    fig.suptitle("Measured propeller vs catalogue (UIUC converted: C_T×4/π³, C_P×4/π⁴)", fontsize=9)
    return fig
