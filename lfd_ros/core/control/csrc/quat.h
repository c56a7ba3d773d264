/* Unit quaternions (w, x, y, z) for the C paths of the 1 kHz loops: line-by-line ports of
 * lfd_ros.core.quaternion's scalar helpers (mul1, rotvec_between1, from_rotvec1, slerp1,
 * exp), so that the C paths agree with the Python references to rounding. Header-only
 * (static inline): each C unit that needs them includes this file. */
#ifndef LFD_QUAT_H
#define LFD_QUAT_H

#include <math.h>

#define LFD_QUAT_EPS 1e-12   /* lfd_ros.core.quaternion._EPS */

/* out = a * b (Hamilton product); out may alias neither a nor b. */
static inline void lfd_quat_mul(const double *a, const double *b, double *out)
{
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

/* Rotation vector [rad] of q_to * conj(q_from), shortest arc: the rotation (base axes)
 * taking q_from to q_to (quaternion.rotvec_between1, control.terms.orientation_error). */
static inline void lfd_rotvec_between(const double *qt, const double *qf, double *r)
{
    double w = qt[0] * qf[0] + qt[1] * qf[1] + qt[2] * qf[2] + qt[3] * qf[3];
    double x = -qt[0] * qf[1] + qt[1] * qf[0] - qt[2] * qf[3] + qt[3] * qf[2];
    double y = -qt[0] * qf[2] + qt[1] * qf[3] + qt[2] * qf[0] - qt[3] * qf[1];
    double z = -qt[0] * qf[3] - qt[1] * qf[2] + qt[2] * qf[1] + qt[3] * qf[0];
    if (w < 0.0) {
        w = -w; x = -x; y = -y; z = -z;
    }
    double vn = sqrt(x * x + y * y + z * z);
    double scale = vn > LFD_QUAT_EPS ? 2.0 * atan2(vn, w) / vn
                                     : 2.0 / (w > LFD_QUAT_EPS ? w : LFD_QUAT_EPS);
    r[0] = x * scale;
    r[1] = y * scale;
    r[2] = z * scale;
}

/* Unit quaternion of the rotation vector r [rad] (quaternion.from_rotvec1). */
static inline void lfd_quat_from_rotvec(const double *r, double *q)
{
    double h = 0.5 * sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    double s = h > LFD_QUAT_EPS ? sin(h) / (2.0 * h) : 0.5 - h * h / 12.0;
    q[0] = cos(h);
    q[1] = r[0] * s;
    q[2] = r[1] * s;
    q[3] = r[2] * s;
}

/* exp of the pure quaternion v (quaternion.exp; quat_from_rotvec(r) = exp(r / 2)). */
static inline void lfd_quat_exp(const double *v, double *q)
{
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double sinc = n > LFD_QUAT_EPS ? sin(n) / n : 1.0 - n * n / 6.0;
    q[0] = cos(n);
    q[1] = v[0] * sinc;
    q[2] = v[1] * sinc;
    q[3] = v[2] * sinc;
}

/* q scaled to unit norm in place; returns 0, or -1 (q left alone) for a (near) zero or
 * non-finite norm (quaternion.normalize raises there). */
static inline int lfd_quat_normalize(double *q)
{
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(n >= 1e-9) || !isfinite(n))
        return -1;
    for (int i = 0; i < 4; i++)
        q[i] /= n;
    return 0;
}

/* Slerp from a to b at t in [0, 1] (a . b >= 0 assumed; quaternion.slerp1). */
static inline void lfd_quat_slerp(const double *a, const double *b, double t, double *out)
{
    double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    if (dot > 1.0)
        dot = 1.0;
    double om = acos(dot), ca, cb;
    if (om < 1e-9) {
        ca = 1.0 - t;
        cb = t;
    } else {
        double s = sin(om);
        ca = sin((1.0 - t) * om) / s;
        cb = sin(t * om) / s;
    }
    double w = ca * a[0] + cb * b[0], x = ca * a[1] + cb * b[1];
    double y = ca * a[2] + cb * b[2], z = ca * a[3] + cb * b[3];
    double n = 1.0 / sqrt(w * w + x * x + y * y + z * z);
    out[0] = w * n;
    out[1] = x * n;
    out[2] = y * n;
    out[3] = z * n;
}

#endif
