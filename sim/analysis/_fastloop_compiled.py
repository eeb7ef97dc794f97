"""The numba kernel of :func:`sim.analysis.fastloop.fly` (imported only when numba is installed).

One function flies rows ``b0 .. b1`` of a batch through the whole closed loop: RK4 plant
(:mod:`sim.plant.equations`), sensors and static motor chain (:mod:`sim.plant.sensor_equations`),
estimator (true state, or the linear attitude EKF + high-pass W of :mod:`sim.estimation.equations`) and
LQR / LQI (:mod:`sim.control.laws`), all registered with numba by :func:`sim.plant._jitable.register` (they stay the plain
Python functions the numpy classes call on rows). Rows are independent: the wrapper runs slices of
rows in threads (``nogil``), so no numba parallel runtime has to be compiled or started.
Hand-written loops only here, because per-call overhead of numpy is what a loop of one or a few
vehicles pays otherwise.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from sim.control import laws
from sim.estimation import equations as est_eq
from sim.plant import equations, sensor_equations
from sim.plant._jitable import register

register(est_eq, ("ekf_linear_step", "highpass_step", "height_kf_step"))
register(laws, ("state_feedback", "integrate_clamped"))

_rk4_step = equations.rk4_step
_scratch = equations.rk4_scratch
_rotor_wrench = equations.rotor_wrench
_rigid_body = equations.rigid_body
_measure_row = sensor_equations.measure_row
_motor_speed = sensor_equations.motor_speed
_baro_altitude = sensor_equations.baro_altitude
_ekf_step = est_eq.ekf_linear_step
_hp_step = est_eq.highpass_step
_kf_step = est_eq.height_kf_step
_feedback = laws.state_feedback
_integrate = laws.integrate_clamped


@njit(cache=True, nogil=True)
def _fly(b0, b1, S, E, prm, lag, n_rot, h, ec_rows, every_rec, n_steps, n_end,
         mot, mflags, imp_step, imp_dx,
         sens_on, rs, gs, p0, spec, noise, mag_bias,
         est_kind, idx, wrap, qd, rd, P0, T, g_ekf, hp, wsrc,
         zsrc, kf_on, kf_sz2, kf_sa2, kf_bq, kf_P0, acc_noise, acc_sigma, acc_bias, acc_dt,
         ctype, K, u0, ref, ref_timed, xi_max, lqi_rows, Ts,
         rec, rec_pwm, rec_est, keep_meas, rec_meas):
    ns = S.shape[1]
    nx = idx.shape[1]
    n_imp = imp_step.shape[1]
    k1, k2, k3, k4, tmp, F = _scratch(ns)
    xd = np.empty(12)
    m = np.empty(sensor_equations.N_MEAS)
    wcmd = np.empty(n_rot)
    pwm = np.empty(n_rot)
    e = np.empty(nx + 3)
    xi = np.empty(3)
    xe = np.empty(2)
    Pe = np.empty(4)
    nu = np.empty(2)
    Se = np.empty(4)
    gyro = np.empty(3)
    xk = np.empty(3)
    Pk = np.empty(9)
    for b in range(b0, b1):
        s = S[b]
        lg = lag[b]
        sv = s if lg else s[:12]
        Eb = E[b]
        pb = prm[b]
        xe[0] = 0.0
        xe[1] = 0.0
        for k in range(4):
            Pe[k] = P0[b, k]
        for k in range(3):
            xi[k] = 0.0
        hp_u = 0.0
        hp_y = 0.0
        hb_u = 0.0
        hb_y = 0.0
        zd_prev = 0.0
        every_ctrl = ec_rows[b]
        n_ev = n_steps // every_ctrl + 1
        sat, dead, quant = mflags[b, 0], mflags[b, 1], mflags[b, 2]
        n_in = nx + 3 if ctype[b] == 1 else nx
        rb = ref[b]
        for kc in range(n_ev):
            j = kc * every_ctrl
            for q in range(n_imp):
                if imp_step[b, q] == j:
                    for k in range(12):
                        s[k] += imp_dx[b, q, k]
            # ---------------------------------------------------------------- sensors
            baro_z = 0.0
            if sens_on:
                _rotor_wrench(s[12:12 + n_rot], Eb, n_rot, F)
                _rigid_body(s, F, pb, xd)
                _measure_row(s, xd, rs[b], gs[b], p0[b], spec[b], m)
                nz = noise[b, kc]
                for a in range(3):
                    gyro[a] = m[a] + nz[a] + nz[3 + a]
                baro_p = m[9] + nz[12]
                baro_z = _baro_altitude(baro_p, p0[b])
                if keep_meas:
                    rm = rec_meas[b, kc]
                    for a in range(3):
                        rm[a] = gyro[a]
                        rm[3 + a] = m[3 + a] + nz[6 + a]
                        rm[6 + a] = m[6 + a] + nz[9 + a] + mag_bias[a]
                        rm[11 + a] = nz[3 + a]
                    rm[9] = baro_p
                    rm[10] = baro_z
            # ---------------------------------------------------------------- estimator
            rk = rb[kc] if ref_timed else rb[0]
            if est_kind[b] == 0:
                for a in range(nx):
                    v = s[idx[b, a]] - rk[a]
                    if wrap[b, a]:
                        v = (v + np.pi) % (2 * np.pi) - np.pi
                    e[a] = v
            else:
                ax = m[3] + noise[b, kc, 6]
                ay = m[4] + noise[b, kc, 7]
                _ekf_step(xe, Pe, qd[b], rd[b], gyro[0], gyro[1], ax, ay, T, g_ekf[b], nu, Se)
                zt = s[8]
                if kc == 0:
                    hp_u = zt
                    hb_u = baro_z
                hp_y = _hp_step(zt, hp_u, hp_y, hp[0], hp[1], hp[2])
                hp_u = zt
                hb_y = _hp_step(baro_z, hb_u, hb_y, hp[0], hp[1], hp[2])
                hb_u = baro_z
                src = wsrc[b]
                W = hp[3] * hp_y if src == 0 else (hp[3] * hb_y if src == 1 else s[2])
                Z = zt
                if kf_on[b]:
                    # vertical accelerometer channel: change of the true dZ/dt over the period
                    ph, th = s[9], s[10]
                    zd = -np.sin(th) * s[0] + np.sin(ph) * np.cos(th) * s[1] + np.cos(ph) * np.cos(th) * s[2]
                    acc = 0.0 if kc == 0 else (zd - zd_prev) / acc_dt
                    zd_prev = zd
                    a_z = acc + acc_bias[b] + acc_sigma[b] * acc_noise[b, kc]
                    if kc == 0:
                        xk[0] = baro_z
                        xk[1] = 0.0
                        xk[2] = 0.0
                        for k in range(9):
                            Pk[k] = kf_P0[k]
                    _kf_step(xk, Pk, kf_sz2[b], kf_sa2[b], kf_bq, T, baro_z, a_z)
                    if src == 3:
                        W = xk[1]
                    if zsrc[b] == 1:
                        Z = xk[0]
                xh = (W, gyro[0], gyro[1], Z, xe[0], xe[1])
                for a in range(6):
                    v = xh[a] - rk[a]
                    e[a] = v if np.isfinite(v) else 0.0
                re = rec_est[b, kc]
                re[0] = xe[0]
                re[1] = xe[1]
                re[2] = W
                re[3] = Z
            # ---------------------------------------------------------------- controller, motors
            if ctype[b] == 1:
                for a in range(3):
                    e[nx + a] = xi[a]
            if ctype[b] == 2:                 # open loop: the trim held
                for i in range(n_rot):
                    pwm[i] = u0[b, i]
            else:
                _feedback(e, K[b], u0[b], n_rot, n_in, pwm)
            if ctype[b] == 1:
                _integrate(xi, e, lqi_rows, Ts, xi_max[b], 3)
            mb = mot[b]
            for i in range(n_rot):
                wcmd[i] = _motor_speed(pwm[i], mb[i, 0], mb[i, 1], mb[i, 2], mb[i, 3], mb[i, 4], mb[i, 5],
                                       mb[i, 6], sat, dead, quant)
                if not lg:
                    s[12 + i] = wcmd[i]
            r = j // every_rec
            for k in range(12 + n_rot):
                rec[b, r, k] = s[k]
            for i in range(n_rot):
                rec_pwm[b, r, i] = pwm[i]
            if kc == n_ev - 1:
                break
            # ---------------------------------------------------------------- plant
            for jj in range(j, j + every_ctrl):
                if jj < n_end[b]:
                    _rk4_step(sv, wcmd, Eb, pb, n_rot, lg, h, k1, k2, k3, k4, tmp, F)
                jn = jj + 1
                if jn < j + every_ctrl:
                    for q in range(n_imp):
                        if imp_step[b, q] == jn:
                            for k in range(12):
                                s[k] += imp_dx[b, q, k]
                if jn < j + every_ctrl and jn % every_rec == 0:
                    r = jn // every_rec
                    for k in range(12 + n_rot):
                        rec[b, r, k] = s[k]
                    for i in range(n_rot):
                        rec_pwm[b, r, i] = pwm[i]


def build():
    """The compiled kernel (compiles on first use, from the disk cache afterwards)."""
    return _fly
