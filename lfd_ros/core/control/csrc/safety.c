/* Port of the controller's per-tick safety layer and LowPassFilter (see safety.h; the
 * Python is the specification). Each expression keeps the Python's order of operations,
 * so that the results agree to rounding and the branch conditions are the same. */
#include "safety.h"

#include <math.h>
#include <string.h>

#include "quat.h"

#define LFD_PI 3.141592653589793   /* math.pi */

/* numpy's clip of one float (np.clip: max then min, a NaN x or bound propagates). */
static double clip1(double x, double lo, double hi)
{
    double t = isnan(x) ? x : (x > lo ? x : lo);
    return isnan(t) ? t : (t < hi ? t : hi);
}

/* np.sign: -1, 0, 1 (0 for +-0), NaN for NaN. */
static double sign1(double x)
{
    return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : (x == 0.0 ? 0.0 : x));
}

int lfd_clip_norm(double *v, int n, double limit)
{
    if (!(0.0 < limit && limit < INFINITY))
        return 0;
    double ss = 0.0;
    for (int i = 0; i < n; i++)
        ss += v[i] * v[i];
    double nrm = sqrt(ss);
    if (nrm <= limit)
        return 0;
    double f = limit / nrm;
    for (int i = 0; i < n; i++)
        v[i] *= f;
    return 1;
}

/* q = normalize(exp(r / 2) * q0): the clipped rotation applied to q0 (Q.quat_from_rotvec
 * is exp of r / 2). q may alias q0. */
static void rotate_by(const double *r, const double *q0, double *q)
{
    double h[3] = {0.5 * r[0], 0.5 * r[1], 0.5 * r[2]}, e[4], t[4];
    lfd_quat_exp(h, e);
    lfd_quat_mul(e, q0, t);
    lfd_quat_normalize(t);   /* unit times unit: never near zero for finite inputs */
    memcpy(q, t, sizeof t);
}

int lfd_clip_pose_error(const double *position, const double *quaternion,
                        const double *position_d, const double *quaternion_d,
                        double max_error, double max_angle,
                        double *out_position, double *out_quaternion)
{
    double e[3], r[3];
    for (int i = 0; i < 3; i++)
        e[i] = position_d[i] - position[i];
    int ct = lfd_clip_norm(e, 3, max_error);
    if (ct) {
        for (int i = 0; i < 3; i++)
            out_position[i] = position[i] + e[i];
    } else if (out_position != position_d) {
        memmove(out_position, position_d, 3 * sizeof(double));
    }
    lfd_rotvec_between(quaternion_d, quaternion, r);
    int cr = lfd_clip_norm(r, 3, max_angle);
    if (cr)
        rotate_by(r, quaternion, out_quaternion);
    else if (out_quaternion != quaternion_d)
        memmove(out_quaternion, quaternion_d, 4 * sizeof(double));
    return ct | (cr << 1);
}

void lfd_speed_limiter_init(lfd_speed_limiter *l, double max_speed, double max_angular_speed)
{
    memset(l, 0, sizeof *l);
    l->max_speed = max_speed;
    l->max_angular_speed = max_angular_speed;
    l->quaternion[0] = 1.0;
}

void lfd_speed_limiter_reset(lfd_speed_limiter *l, const double *position,
                             const double *quaternion)
{
    memmove(l->position, position, sizeof l->position);
    memmove(l->quaternion, quaternion, sizeof l->quaternion);
    l->initialized = 1;
}

void lfd_speed_limiter_step(lfd_speed_limiter *l, const double *position,
                            const double *quaternion, double dt)
{
    if (!l->initialized) {
        lfd_speed_limiter_reset(l, position, quaternion);
        l->limited[0] = l->limited[1] = 0;
        return;
    }
    double e[3], r[3];
    for (int i = 0; i < 3; i++)
        e[i] = position[i] - l->position[i];
    int lt = lfd_clip_norm(e, 3, l->max_speed * dt);
    if (lt) {
        for (int i = 0; i < 3; i++) {
            l->position[i] += e[i];
            l->velocity[i] = e[i] / dt;
        }
    } else {
        memmove(l->position, position, sizeof l->position);
    }
    lfd_rotvec_between(quaternion, l->quaternion, r);
    int lr = lfd_clip_norm(r, 3, l->max_angular_speed * dt);
    if (lr) {
        rotate_by(r, l->quaternion, l->quaternion);
        for (int i = 0; i < 3; i++)
            l->velocity[3 + i] = r[i] / dt;
    } else {
        memmove(l->quaternion, quaternion, sizeof l->quaternion);
    }
    l->limited[0] = lt;
    l->limited[1] = lr;
}

int lfd_joint_limit_init(lfd_joint_limit_term *j, int n, const double *q_lower,
                         const double *q_upper, const double *v_max, double band,
                         double max_torque, double fraction, double gain, double onset,
                         const double *torque_limits)
{
    if (n < 1 || n > LFD_NJ)
        return -1;
    memset(j, 0, sizeof *j);
    j->n = n;
    j->band = band;
    j->max_torque = max_torque;
    j->gain = gain;
    double of = onset * fraction, tmax = 0.0;
    if (torque_limits) {   /* np.max: a NaN propagates */
        tmax = torque_limits[0];
        for (int i = 1; i < n; i++)
            if (!isnan(tmax) && (isnan(torque_limits[i]) || torque_limits[i] > tmax))
                tmax = torque_limits[i];
    }
    for (int i = 0; i < n; i++) {
        j->q_lower[i] = q_lower[i];
        j->q_upper[i] = q_upper[i];
        j->v_on[i] = of * v_max[i];
        j->gains[i] = gain * (torque_limits ? torque_limits[i] / tmax : 1.0);
    }
    j->enabled = band > 0.0 || gain > 0.0;
    return 0;
}

const double *lfd_joint_limit_torque(lfd_joint_limit_term *j, const double *q,
                                     const double *dq)
{
    int n = j->n;
    double *tau = j->tau;
    for (int i = 0; i < n; i++)
        tau[i] = 0.0;
    if (!j->enabled) {
        j->n_active = 0;
        return tau;
    }
    if (j->band > 0.0) {
        for (int i = 0; i < n; i++) {
            double lo = clip1(1.0 - (q[i] - j->q_lower[i]) / j->band, 0.0, 1.0);
            double hi = clip1(1.0 - (j->q_upper[i] - q[i]) / j->band, 0.0, 1.0);
            tau[i] += j->max_torque * (lo - hi);
        }
    }
    if (j->gain > 0.0) {
        for (int i = 0; i < n; i++) {
            double over = fabs(dq[i]) - j->v_on[i];
            over = isnan(over) ? over : (over > 0.0 ? over : 0.0);   /* np.maximum */
            tau[i] -= j->gains[i] * over * sign1(dq[i]);
        }
    }
    int k = 0;
    for (int i = 0; i < n; i++)
        k += tau[i] != 0.0;   /* np.count_nonzero: NaN counts */
    j->n_active = k;
    return tau;
}

int lfd_safety_init(lfd_safety *s, const lfd_safety_params *p)
{
    memset(s, 0, sizeof *s);
    if (lfd_joint_limit_init(&s->joints, p->n, p->q_lower, p->q_upper, p->v_max,
                             p->joint_band, p->joint_repulsion, p->joint_velocity_fraction,
                             p->joint_damping, p->joint_onset, p->torque_limits))
        return -1;
    lfd_speed_limiter_init(&s->limiter, p->max_speed, p->max_angular_speed);
    s->max_error = p->max_error;
    s->max_angle = p->max_angle;
    s->max_accel = p->max_accel;
    s->max_angular_accel = p->max_angular_accel;
    s->quat[0] = 1.0;
    return 0;
}

void lfd_safety_hold(lfd_safety *s, const double *m_position, const double *m_quaternion)
{
    lfd_speed_limiter_reset(&s->limiter, m_position, m_quaternion);
}

void lfd_safety_reference(lfd_safety *s, const double *m_position, const double *m_quaternion,
                          const double *pos_d, const double *quat_d, double *twist,
                          double *accel, double dt)
{
    lfd_speed_limiter *l = &s->limiter;
    lfd_speed_limiter_step(l, pos_d, quat_d, dt);
    int lt = l->limited[0], lr = l->limited[1];
    int limited = lt || lr;
    if (twist) {
        for (int k = 0; k < 2; k++) {
            if (k ? lr : lt) {
                for (int i = 3 * k; i < 3 * k + 3; i++) {
                    twist[i] = l->velocity[i];
                    accel[i] = 0.0;
                }
            }
        }
        /* the feed-forward of a reference within the speed limit can still be far above
         * it; all four clips run (the Python's | does not short-circuit) */
        limited |= lfd_clip_norm(twist, 3, l->max_speed) |
                   lfd_clip_norm(twist + 3, 3, l->max_angular_speed);
        limited |= lfd_clip_norm(accel, 3, s->max_accel) |
                   lfd_clip_norm(accel + 3, 3, s->max_angular_accel);
    }
    if (limited)
        s->speed_limited_ticks++;
    int c = lfd_clip_pose_error(m_position, m_quaternion, l->position, l->quaternion,
                                s->max_error, s->max_angle, s->pos, s->quat);
    s->clipped_pose_ticks += c != 0;
}

int lfd_safety_torque(lfd_safety *s, const double *q, const double *dq, double *tau,
                      const double *torque_limits)
{
    lfd_joint_limit_term *j = &s->joints;
    const double *jt = lfd_joint_limit_torque(j, q, dq);
    if (!j->enabled || !j->n_active)
        return 0;
    s->joint_limit_ticks++;
    for (int i = 0; i < j->n; i++)
        tau[i] = clip1(tau[i] + jt[i], -torque_limits[i], torque_limits[i]);
    return 1;
}

int lfd_lowpass_init(lfd_lowpass *f, int dim, double cutoff)
{
    if (dim < 1 || dim > LFD_LPF_MAXDIM)
        return -1;
    memset(f, 0, sizeof *f);
    f->dim = dim;
    f->cutoff = cutoff;
    return 0;
}

void lfd_lowpass_reset(lfd_lowpass *f, const double *value)
{
    for (int i = 0; i < f->dim; i++)
        f->y[i] = value ? value[i] : 0.0;
    f->initialized = value != NULL;
}

const double *lfd_lowpass_update(lfd_lowpass *f, const double *x, double dt)
{
    if (!f->initialized || f->cutoff <= 0.0 || !isfinite(f->cutoff)) {
        memmove(f->y, x, f->dim * sizeof(double));
        f->initialized = 1;
        return f->y;
    }
    double a = dt / (dt + 1.0 / (2.0 * LFD_PI * f->cutoff));
    for (int i = 0; i < f->dim; i++)
        f->y[i] += a * (x[i] - f->y[i]);
    return f->y;
}

int lfd_safety_sizeof(int which)
{
    switch (which) {
    case 0: return (int)sizeof(lfd_speed_limiter);
    case 1: return (int)sizeof(lfd_joint_limit_term);
    case 2: return (int)sizeof(lfd_safety_params);
    case 3: return (int)sizeof(lfd_safety);
    case 4: return (int)sizeof(lfd_lowpass);
    default: return -1;
    }
}
