/* The compiled tick of lfd_ros.core.control.law.HybridForceImpedanceLaw.compute (one 1 kHz tick).
 *
 * Why C: the numpy law makes ~110 calls on 3- to 7-element arrays per tick, each costing
 * 1-5 us of interpreter and numpy dispatch on the 2 GHz machines lfd_ros is tested on --
 * several hundred microseconds of a 1 ms budget for a few thousand floating-point
 * operations. This file is a line-by-line port of the numpy reference
 * (HybridForceImpedanceLaw._compute_raw + the limiting of compute); test_control_law.py
 * checks the two against each other on random states and over closed-loop sequences.
 * The numpy code stays the specification: change it first, then this port.
 *
 * Dense algebra is written out for n <= 7
 * (Cholesky, triangular inverse, cyclic Jacobi eigen-decomposition of a 6x6 symmetric
 * matrix): LAPACK's per-call set-up costs more than the arithmetic at these sizes.
 *
 * lfd_law_tick's contract: law.h.
 */
#include <math.h>
#include <string.h>

#include "law.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define EIG_ZERO 1e-10   /* control_law._EIG_ZERO */

/* ---------------------------------------------------------------- small dense algebra */

/* Lower Cholesky factor L of the symmetric positive definite n x n A (row major, only
 * the lower triangle of A is read). Returns -1 if A is not positive definite. */
static int cholesky(const double *a, int n, double *l)
{
    for (int i = 0; i < n * n; i++)
        l[i] = 0.0;
    for (int j = 0; j < n; j++) {
        double d = a[j * n + j];
        for (int k = 0; k < j; k++)
            d -= l[j * n + k] * l[j * n + k];
        if (!(d > 0.0))
            return -1;
        double ljj = sqrt(d);
        l[j * n + j] = ljj;
        for (int i = j + 1; i < n; i++) {
            double s = a[i * n + j];
            for (int k = 0; k < j; k++)
                s -= l[i * n + k] * l[j * n + k];
            l[i * n + j] = s / ljj;
        }
    }
    return 0;
}

/* Inverse of a lower-triangular n x n L (into X, lower triangular). */
static void lower_inverse(const double *l, int n, double *x)
{
    for (int i = 0; i < n * n; i++)
        x[i] = 0.0;
    for (int j = 0; j < n; j++) {
        x[j * n + j] = 1.0 / l[j * n + j];
        for (int i = j + 1; i < n; i++) {
            double s = 0.0;
            for (int k = j; k < i; k++)
                s -= l[i * n + k] * x[k * n + j];
            x[i * n + j] = s / l[i * n + i];
        }
    }
}

/* Eigen-decomposition of the symmetric 6x6 A by cyclic Jacobi rotations: A = V diag(w) V^T
 * (V row major, eigenvectors in columns). A is copied. */
static void jacobi6(const double *a_in, double *w, double *v)
{
    double a[36];
    memcpy(a, a_in, sizeof(a));
    for (int i = 0; i < 36; i++)
        v[i] = (i % 7 == 0) ? 1.0 : 0.0;
    for (int sweep = 0; sweep < 50; sweep++) {
        double off = 0.0, diag = 0.0;
        for (int p = 0; p < 6; p++) {
            diag += a[p * 6 + p] * a[p * 6 + p];
            for (int q = p + 1; q < 6; q++)
                off += a[p * 6 + q] * a[p * 6 + q];
        }
        if (off <= 1e-30 * diag || off == 0.0)
            break;
        for (int p = 0; p < 5; p++) {
            for (int q = p + 1; q < 6; q++) {
                double apq = a[p * 6 + q];
                if (apq == 0.0)
                    continue;
                double theta = (a[q * 6 + q] - a[p * 6 + p]) / (2.0 * apq);
                double t = (theta >= 0.0 ? 1.0 : -1.0) /
                           (fabs(theta) + sqrt(theta * theta + 1.0));
                double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < 6; k++) {          /* A <- A J (columns p, q) */
                    double akp = a[k * 6 + p], akq = a[k * 6 + q];
                    a[k * 6 + p] = c * akp - s * akq;
                    a[k * 6 + q] = s * akp + c * akq;
                }
                for (int k = 0; k < 6; k++) {          /* A <- J^T A (rows p, q) */
                    double apk = a[p * 6 + k], aqk = a[q * 6 + k];
                    a[p * 6 + k] = c * apk - s * aqk;
                    a[q * 6 + k] = s * apk + c * aqk;
                }
                for (int k = 0; k < 6; k++) {          /* V <- V J */
                    double vkp = v[k * 6 + p], vkq = v[k * 6 + q];
                    v[k * 6 + p] = c * vkp - s * vkq;
                    v[k * 6 + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    for (int i = 0; i < 6; i++)
        w[i] = a[i * 6 + i];
}

/* C = A B with A (n x m), B (m x p). */
static void matmul(const double *a, const double *b, int n, int m, int p, double *c)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < p; j++) {
            double s = 0.0;
            for (int k = 0; k < m; k++)
                s += a[i * m + k] * b[k * p + j];
            c[i * p + j] = s;
        }
}

/* C = A^T B with A (m x n), B (m x p). */
static void matmul_tn(const double *a, const double *b, int m, int n, int p, double *c)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < p; j++) {
            double s = 0.0;
            for (int k = 0; k < m; k++)
                s += a[k * n + i] * b[k * p + j];
            c[i * p + j] = s;
        }
}

/* y = A x with A (n x m). */
static void matvec(const double *a, const double *x, int n, int m, double *y)
{
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int k = 0; k < m; k++)
            s += a[i * m + k] * x[k];
        y[i] = s;
    }
}

/* y = A^T x with A (m x n). */
static void matvec_t(const double *a, const double *x, int m, int n, double *y)
{
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int k = 0; k < m; k++)
            s += a[k * n + i] * x[k];
        y[i] = s;
    }
}

/* Rotation vector of q_d * conj(q), shortest arc (control_law.orientation_error). */
static void orientation_error(const double *qd, const double *q, double *out)
{
    double w1 = qd[0], x1 = qd[1], y1 = qd[2], z1 = qd[3];
    double w2 = q[0], x2 = -q[1], y2 = -q[2], z2 = -q[3];
    double w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2;
    double x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2;
    double y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2;
    double z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2;
    if (w < 0.0) {
        w = -w; x = -x; y = -y; z = -z;
    }
    double vn = sqrt(x * x + y * y + z * z);
    double scale = vn > 1e-12 ? 2.0 * atan2(vn, w) / vn : 2.0 / (w > 1e-12 ? w : 1e-12);
    out[0] = x * scale;
    out[1] = y * scale;
    out[2] = z * scale;
}

/* R6 = blockdiag(R_c, R_c) (row major) of the constraint-frame quaternion q (w, x, y, z),
 * normalised (control_law.frame_rotation); -1 if q is not finite or zero. */
static int frame_r6(const double *q, double *r6)
{
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double n2 = w * w + x * x + y * y + z * z;
    if (!(isfinite(n2) && n2 > 1e-18))
        return -1;
    double s = 2.0 / n2;
    double r[9] = {1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y),
                   s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x),
                   s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)};
    for (int i = 0; i < 36; i++)
        r6[i] = 0.0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            r6[i * 6 + j] = r[i * 3 + j];
            r6[(i + 3) * 6 + j + 3] = r[i * 3 + j];
        }
    return 0;
}

/* The identity frame: vector part exactly zero (control_law.is_identity_frame). */
static int is_identity(const double *q)
{
    return q[1] == 0.0 && q[2] == 0.0 && q[3] == 0.0;
}


static int all_finite(const double *x, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

/* One tick on the arrays of the table ``a``; returns 0 or 1 (see the file comment). */
int lfd_law_tick(double **tab, double dt)
{
    double *cfg = tab[A_CFG], *sc = tab[A_SC], *s = tab[A_S], *fdamp = tab[A_FDAMP], *kp = tab[A_KP];
    double *ki = tab[A_KI], *ilim = tab[A_ILIM], *thr = tab[A_THR], *kn = tab[A_KN], *dn = tab[A_DN];
    double *qn = tab[A_QN], *lim = tab[A_LIM], *fc = tab[A_FC], *fv = tab[A_FV];
    double *aspeed = tab[A_ASPEED], *dfloor = tab[A_DFLOOR], *k = tab[A_K], *integral = tab[A_INT];
    double *fy = tab[A_FY], *tau_prev = tab[A_TAU_PREV], *damping = tab[A_DAMPING], *q = tab[A_Q];
    double *dq = tab[A_DQ], *jac = tab[A_JAC], *mass = tab[A_MASS], *nle = tab[A_NLE];
    double *grav = tab[A_GRAV], *pos = tab[A_POS], *quat = tab[A_QUAT], *pos_d = tab[A_POS_D];
    double *quat_d = tab[A_QUAT_D], *wd = tab[A_WD], *kd = tab[A_KD], *wm = tab[A_WM];
    double *twist_d = tab[A_TWIST], *accel_d = tab[A_ACCEL], *tau_out = tab[A_TAU];
    double *frame = tab[A_FRAME], *frame_prev = tab[A_FRAME_PREV];
    int status = 1;
    double p[6], err[6], vel[6], w[6], verr[6], tmp6[6];
    double kreq[36], dk[36];
    double tau[NJ];
    /* constraint frame: R6 and the inputs in its axes (the module docstring of law.py) */
    double r6[36], err_b[6], jac_c[6 * NJ], kd_c[36], wd_c[6], wm_c[6], tw_c[6], ac_c[6];
    double *fm = fy;                   /* measured wrench of the tick, constraint frame */
    int rot = !is_identity(frame);
    int changed = 0;
    for (int i = 0; i < 4; i++)
        changed |= frame[i] != frame_prev[i];
    if (rot && frame_r6(frame, r6) < 0)
        goto done;
    for (int i = 0; i < 6; i++)
        p[i] = 1.0 - s[i];
    /* (24): spring elongation (base axes) */
    for (int i = 0; i < 3; i++)
        err[i] = pos_d[i] - pos[i];
    orientation_error(quat_d, quat, err + 3);
    memcpy(err_b, err, sizeof(err));
    if (rot) {   /* J_c = R6^T J, e_c, K_c = R6^T K R6, w_c, twist, accel: R6^T */
        double t36[36];
        matvec_t(r6, err_b, 6, 6, err);
        matmul_tn(r6, jac, 6, 6, NJ, jac_c);
        jac = jac_c;
        matmul(kd, r6, 6, 6, 6, t36);
        matmul_tn(r6, t36, 6, 6, 6, kd_c);
        kd = kd_c;
        matvec_t(r6, wd, 6, 6, wd_c);
        wd = wd_c;
        if (twist_d) {
            matvec_t(r6, twist_d, 6, 6, tw_c);
            twist_d = tw_c;
        }
        if (accel_d) {
            matvec_t(r6, accel_d, 6, 6, ac_c);
            accel_d = ac_c;
        }
    }
    for (int i = 0; i < 6; i++)
        err[i] *= p[i];
    matvec(jac, dq, 6, NJ, vel);       /* the TCP twist J dq */
    /* stiffness: requested K masked to the impedance axes, reached through the tank */
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++)
            kreq[i * 6 + j] = kd[i * 6 + j] * p[i] * p[j];
    sc[S_TANK_SCALED] = 0.0;
    sc[S_FRAME_SCALE] = 1.0;
    if (changed) {   /* the frame rotated: the tank pays for the spring's energy change */
        double eo[6], rp[36], kv[6], v_old = 0.0, v_new = 0.0;
        if (is_identity(frame_prev) || frame_r6(frame_prev, rp) < 0)
            memcpy(eo, err_b, sizeof(eo));
        else
            matvec_t(rp, err_b, 6, 6, eo);
        for (int i = 0; i < 6; i++)
            eo[i] *= p[i];
        matvec(k, eo, 6, 6, kv);
        for (int i = 0; i < 6; i++)
            v_old += eo[i] * kv[i];
        v_old *= 0.5;
        matvec(k, err, 6, 6, kv);
        for (int i = 0; i < 6; i++)
            v_new += err[i] * kv[i];
        v_new *= 0.5;
        double cost = v_new - v_old, tank = sc[S_TANK];   /* EnergyTank.reframe */
        if (isfinite(cost)) {
            if (cost <= 0.0) {
                tank = fmin(tank - cost, cfg[C_TANK_MAX]);
            } else {
                double available = tank - cfg[C_TANK_MIN];
                if (cost <= available) {
                    tank -= cost;
                } else {
                    double beta = (fmax(available, 0.0) + v_old) / v_new;
                    for (int i = 0; i < 36; i++)
                        k[i] *= beta;
                    tank -= beta * v_new - v_old;
                    sc[S_FRAME_SCALE] = beta;
                    sc[S_TANK_SCALED] += 1.0;
                }
            }
        }
        sc[S_TANK] = tank;
        memcpy(frame_prev, frame, 4 * sizeof(double));
    }
    {
        for (int i = 0; i < 36; i++)
            dk[i] = kreq[i] - k[i];
        matvec(dk, err, 6, 6, tmp6);
        double cost = 0.0;
        for (int i = 0; i < 6; i++)
            cost += err[i] * tmp6[i];
        cost *= 0.5;
        double tank = sc[S_TANK], frac;
        if (!isfinite(cost)) {
            frac = 0.0;
        } else if (cost <= 0.0) {
            memcpy(k, kreq, sizeof(kreq));
            tank = fmin(tank - cost, cfg[C_TANK_MAX]);
            frac = 1.0;
        } else {
            double available = tank - cfg[C_TANK_MIN];
            if (cost <= available) {
                memcpy(k, kreq, sizeof(kreq));
                tank -= cost;
                frac = 1.0;
            } else {
                frac = fmax(available, 0.0) / cost;
                for (int i = 0; i < 36; i++)
                    k[i] += frac * dk[i];
                tank -= frac * cost;
                sc[S_TANK_SCALED] += 1.0;
            }
        }
        sc[S_TANK] = tank;
        sc[S_TANK_FRACTION] = frac;
    }
    /* task-space inertia Lambda = (J M^-1 J^T)^-1 and its factors (task_space_inertia) */
    double lm[NJ * NJ], minv_jt[NJ * 6], a[36], r[36], r_inv[36], lam[36];
    if (!all_finite(mass, NJ * NJ) || !all_finite(jac, 6 * NJ))
        goto done;
    {
        double msym[NJ * NJ];
        /* dposv reads the upper triangle: use it, mirrored */
        for (int i = 0; i < NJ; i++)
            for (int j = 0; j < NJ; j++)
                msym[i * NJ + j] = i <= j ? mass[i * NJ + j] : mass[j * NJ + i];
        if (cholesky(msym, NJ, lm) < 0)
            goto done;
        for (int c = 0; c < 6; c++) {          /* M X = J^T, column c of X */
            double y[NJ];
            for (int i = 0; i < NJ; i++) {
                double t = jac[c * NJ + i];
                for (int kk = 0; kk < i; kk++)
                    t -= lm[i * NJ + kk] * y[kk];
                y[i] = t / lm[i * NJ + i];
            }
            for (int i = NJ - 1; i >= 0; i--) {
                double t = y[i];
                for (int kk = i + 1; kk < NJ; kk++)
                    t -= lm[kk * NJ + i] * minv_jt[kk * 6 + c];
                minv_jt[i * 6 + c] = t / lm[i * NJ + i];
            }
        }
    }
    matmul(jac, minv_jt, 6, NJ, 6, a);
    for (int i = 0; i < 6; i++)
        a[i * 6 + i] += cfg[C_REG];
    if (cholesky(a, 6, r) < 0)
        goto done;
    lower_inverse(r, 6, r_inv);
    matmul_tn(r_inv, r_inv, 6, 6, 6, lam);
    /* critical damping by double diagonalisation: D = 2 zeta R^-T sqrt(R^T K R) R^-1 */
    {
        double kr[36], bm[36], ev[6], u[36], sqb[36], t1[36];
        matmul(k, r, 6, 6, 6, kr);
        matmul_tn(r, kr, 6, 6, 6, bm);
        jacobi6(bm, ev, u);
        double evmax = 0.0;
        for (int i = 0; i < 6; i++)
            evmax = fmax(evmax, ev[i]);
        for (int i = 0; i < 6; i++)   /* rounding noise of a masked K's zero modes: 0 */
            ev[i] = ev[i] <= EIG_ZERO * evmax ? 0.0 : sqrt(ev[i]);
        for (int i = 0; i < 6; i++)
            for (int j = 0; j < 6; j++) {
                double t = 0.0;
                for (int kk = 0; kk < 6; kk++)
                    t += u[i * 6 + kk] * ev[kk] * u[j * 6 + kk];
                sqb[i * 6 + j] = t;
            }
        matmul(sqb, r_inv, 6, 6, 6, t1);
        matmul_tn(r_inv, t1, 6, 6, 6, damping);
        double z2 = 2.0 * cfg[C_ZETA];
        for (int i = 0; i < 6; i++)
            for (int j = 0; j < 6; j++)
                damping[i * 6 + j] *= z2 * p[i] * p[j];
    }
    /* F_imp on the impedance axes */
    matvec(k, err, 6, 6, w);
    for (int i = 0; i < 6; i++)
        verr[i] = (twist_d && cfg[C_REFVEL] != 0.0) ? twist_d[i] - vel[i] : -vel[i];
    matvec(damping, verr, 6, 6, tmp6);
    for (int i = 0; i < 6; i++)
        w[i] += tmp6[i];
    if (accel_d && cfg[C_ACCFF] != 0.0) {
        double ff[6];
        for (int i = 0; i < 6; i++)
            ff[i] = p[i] * accel_d[i];
        matvec(lam, ff, 6, 6, tmp6);
        for (int i = 0; i < 6; i++)
            w[i] += tmp6[i];
    }
    {
        matvec(damping, vel, 6, 6, tmp6);
        double diss = 0.0;
        for (int i = 0; i < 6; i++)
            diss += vel[i] * tmp6[i];
        diss *= dt;
        if (diss > 0.0 && isfinite(diss))
            sc[S_TANK] = fmin(sc[S_TANK] + diss, cfg[C_TANK_MAX]);
    }
    /* (26): force feedback on the S axes, on the low-passed measured wrench */
    if (cfg[C_ANY_S] != 0.0) {
        double cutoff = cfg[C_CUTOFF];
        if (sc[S_FILTER_INIT] == 0.0 || cutoff <= 0.0 || !isfinite(cutoff)) {
            memcpy(fy, wm, 6 * sizeof(double));
            sc[S_FILTER_INIT] = 1.0;
        } else {
            double al = dt / (dt + 1.0 / (2.0 * M_PI * cutoff));
            for (int i = 0; i < 6; i++)
                fy[i] += al * (wm[i] - fy[i]);
        }
        if (rot) {   /* filtered in base axes, then into the constraint frame */
            matvec_t(r6, fy, 6, 6, wm_c);
            fm = wm_c;
        }
        int freeze = sc[S_FREEZE] != 0.0;
        for (int i = 0; i < 6; i++) {
            double e = (wd[i] - fm[i]) * s[i];
            double gate = fabs(fm[i]) >= thr[i] ? 1.0 : 0.0;
            e *= gate;
            integral[i] *= gate;
            if (!freeze) {
                integral[i] += (ki[i] * dt) * e;
                integral[i] = fmax(fmin(integral[i], ilim[i]), -ilim[i]);
            }
            double out = kp[i] * e + wd[i] + integral[i];
            w[i] += out * s[i];
            w[i] -= s[i] * fdamp[i] * vel[i];
        }
    }
    /* (25): tau = J^T W + N^T tau_0 + tau_comp (+ friction feed-forward) */
    matvec_t(jac, w, 6, NJ, tau);
    {
        double t0[NJ], lv[6], mv[NJ], f6[6], jf[NJ];
        matvec(lam, vel, 6, 6, lv);
        matvec(minv_jt, lv, NJ, 6, mv);
        for (int i = 0; i < NJ; i++)
            t0[i] = kn[i] * (qn[i] - q[i]) - dn[i] * (dq[i] - mv[i]);
        matvec_t(minv_jt, t0, NJ, 6, tmp6);      /* J M^-1 tau0 = (M^-1 J^T)^T tau0 */
        matvec(lam, tmp6, 6, 6, f6);
        matvec_t(jac, f6, 6, NJ, jf);
        for (int i = 0; i < NJ; i++)
            tau[i] += t0[i] - jf[i];
    }
    if (cfg[C_ANY_FRIC] != 0.0) {
        double fr[NJ];
        int mode = (int)cfg[C_FRIC_MODE];
        if (mode == FRIC_VELOCITY) {
            for (int i = 0; i < NJ; i++)
                fr[i] = dq[i] / cfg[C_FRIC_VEL_EPS];
        } else if (mode == FRIC_REFERENCE || mode == FRIC_BLEND) {
            double v[6], lv[6];
            for (int i = 0; i < 6; i++)
                v[i] = twist_d ? p[i] * twist_d[i] : 0.0;
            if (cfg[C_FRIC_APPROACH] != 0.0 && cfg[C_ANY_S] != 0.0) {
                for (int i = 0; i < 6; i++) {   /* _approach_velocity */
                    double thr_inv = thr[i] > 0.0 ? 1.0 / thr[i] : 0.0;
                    double fr_ = 1.0 - fabs(fm[i]) * thr_inv;
                    fr_ = fmin(fmax(fr_, 0.0), 1.0) * (thr[i] > 0.0 ? 1.0 : 0.0) * s[i];
                    double va = wd[i] / dfloor[i];
                    va = fmin(fmax(va, -aspeed[i]), aspeed[i]);
                    v[i] += (va - vel[i]) * fr_;
                }
            }
            matvec(lam, v, 6, 6, lv);
            matvec(minv_jt, lv, NJ, 6, fr);
            for (int i = 0; i < NJ; i++)
                fr[i] /= cfg[C_FRIC_VEL_EPS];
            if (mode == FRIC_BLEND)
                for (int i = 0; i < NJ; i++)
                    fr[i] += tau[i] / cfg[C_FRIC_EPS];
        } else {
            for (int i = 0; i < NJ; i++)
                fr[i] = tau[i] / cfg[C_FRIC_EPS];
        }
        for (int i = 0; i < NJ; i++)
            tau[i] += tanh(fr[i]) * fc[i] + fv[i] * dq[i];
    }
    if (cfg[C_GRAVITY] != 0.0) {
        for (int i = 0; i < NJ; i++)
            tau[i] += cfg[C_CORIOLIS] != 0.0 ? nle[i] : grav[i];
    } else if (cfg[C_CORIOLIS] != 0.0) {
        for (int i = 0; i < NJ; i++)
            tau[i] += nle[i] - grav[i];
    }
    if (!all_finite(tau, NJ))
        goto done;
    /* safety: rate limit, then saturation (limit_torque) */
    if (sc[S_HAS_PREV] == 0.0) {
        int gok = cfg[C_GRAVITY] != 0.0 && all_finite(grav, NJ);
        for (int i = 0; i < NJ; i++)
            tau_prev[i] = gok ? grav[i] : 0.0;
        sc[S_HAS_PREV] = 1.0;
    }
    {
        double step = cfg[C_RATE] * dt;
        int n_lim = 0;
        for (int i = 0; i < NJ; i++) {
            double o = fmin(tau[i], tau_prev[i] + step);
            o = fmax(o, tau_prev[i] - step);
            o = fmin(o, lim[i]);
            o = fmax(o, -lim[i]);
            if (o != tau[i])
                n_lim++;
            tau_out[i] = o;
            tau_prev[i] = o;
        }
        sc[S_N_LIMITED] = n_lim;
        sc[S_FREEZE] = n_lim > 0 ? 1.0 : 0.0;
    }
    status = 0;
done:
    return status;
}
