/* The per-tick parts of the controller's safety layer and the first-order low-pass, in
 * C99 for the 1 kHz controller thread (no Python, no globals, no allocation).
 *
 * The Python is the specification: lfd_ros/core/control/safety.py (clip_norm,
 * clip_pose_error, SpeedLimiter, JointLimitTerm), lfd_ros/nodes/controller_safety.py
 * (ControllerSafety.reference / torque / hold) and lfd_ros/core/control/components.py
 * (LowPassFilter). Change the Python first, then this port (test/test_csrc_safety.py
 * compares the two). Same rules and branch conditions; every limit is an exact no-op
 * below its threshold (the inputs pass through bit for bit).
 *
 * Units: m, rad, s, Nm; quaternions (w, x, y, z). The structs are plain data (embed them
 * anywhere); initialise them with their *_init function before use. */
#ifndef LFD_SAFETY_H
#define LFD_SAFETY_H

#include <stdint.h>

#define LFD_NJ 7            /* joints (at most; JointLimitTerm takes n <= LFD_NJ) */
#define LFD_LPF_MAXDIM 7    /* largest dimension of a low-pass */

/* -- safety.py ---------------------------------------------------------------------- */

/* Scale v (n,) in place to norm `limit` if its norm is above it; 1 if clipped.
 * limit <= 0, inf or NaN: no limit (0, v untouched). */
int lfd_clip_norm(double *v, int n, double limit);

/* The desired pose with its error to the measured one clipped by norm (clip_pose_error):
 * out_position = position + e max_error / |e| (e = position_d - position) if |e| >
 * max_error, else position_d; out_quaternion = normalize(exp(r_c / 2) * quaternion), r_c
 * the rotation error rotvec(quaternion_d * conj(quaternion)) clipped to max_angle, else
 * quaternion_d. Returns bit 0: translation clipped, bit 1: rotation clipped. The outputs
 * may alias the inputs. */
int lfd_clip_pose_error(const double *position, const double *quaternion,
                        const double *position_d, const double *quaternion_d,
                        double max_error, double max_angle,
                        double *out_position, double *out_quaternion);

/* SpeedLimiter: the held reference pose moves at most max_speed dt [m] and
 * max_angular_speed dt [rad] per step; 0 or inf: no limit on that part. */
typedef struct {
    double max_speed, max_angular_speed;   /* [m/s], [rad/s] */
    double position[3], quaternion[4];     /* the held (limited) pose */
    double velocity[6];   /* its twist of the last step, updated only where limited */
    int initialized;      /* 0: the next step takes its target as is */
    int limited[2];       /* the last step limited translation / rotation */
} lfd_speed_limiter;

/* Position 0, identity, not initialized, limited 0, velocity 0. */
void lfd_speed_limiter_init(lfd_speed_limiter *l, double max_speed, double max_angular_speed);
/* Hold position, quaternion (initialized; limited and velocity kept). */
void lfd_speed_limiter_reset(lfd_speed_limiter *l, const double *position,
                             const double *quaternion);
/* One step towards the target after dt [s]: the result is l->position, l->quaternion,
 * l->limited. Uninitialized: a reset to the target, limited 0. */
void lfd_speed_limiter_step(lfd_speed_limiter *l, const double *position,
                            const double *quaternion, double dt);

/* JointLimitTerm: a repulsion within `band` [rad] of a joint position limit (0 at the
 * band's edge to max_torque [Nm] at the limit) and a damping -gains_i (|dq| - v_on_i)
 * sign(dq) above v_on = onset fraction v_max. Exactly 0 away from the limits. */
typedef struct {
    int n;                /* joints */
    int enabled;          /* band > 0 or gain > 0 */
    int n_active;         /* nonzero entries of tau after the last torque() (0 at init) */
    double band, max_torque, gain;
    double q_lower[LFD_NJ], q_upper[LFD_NJ];
    double v_on[LFD_NJ];  /* [rad/s] */
    double gains[LFD_NJ]; /* gain scaled by torque_limits_i / max(torque_limits) */
    double tau[LFD_NJ];   /* the last term [Nm] */
} lfd_joint_limit_term;

/* torque_limits (n,) or NULL (all shares 1). Returns 0, or -1 for n outside 1..LFD_NJ. */
int lfd_joint_limit_init(lfd_joint_limit_term *j, int n, const double *q_lower,
                         const double *q_upper, const double *v_max, double band,
                         double max_torque, double fraction, double gain, double onset,
                         const double *torque_limits);
/* The term (j->tau) at q [rad], dq [rad/s]; sets j->n_active. */
const double *lfd_joint_limit_torque(lfd_joint_limit_term *j, const double *q,
                                     const double *dq);

/* -- controller_safety.py: ControllerSafety's tick ------------------------------------ */

/* The numbers after ControllerSafety.__init__'s limits.enabled mapping (enabled false:
 * max_error = max_angle = inf, max_speed = max_angular_speed = 0, max_accel =
 * max_angular_accel = 0, joint_band = joint_damping = 0). */
typedef struct {
    double max_error, max_angle;                 /* pose error clip [m], [rad]; inf: none */
    double max_speed, max_angular_speed;         /* [m/s], [rad/s]; 0: none */
    double max_accel, max_angular_accel;         /* feed-forward [m/s^2], [rad/s^2]; 0: none */
    int n;                                       /* joints */
    double q_lower[LFD_NJ], q_upper[LFD_NJ], v_max[LFD_NJ];
    double joint_band, joint_repulsion, joint_velocity_fraction, joint_damping;
    double joint_onset;                          /* JointLimitTerm's onset (0.75) */
    double torque_limits[LFD_NJ];                /* the law's [Nm], for the gain shares */
} lfd_safety_params;

typedef struct {
    lfd_speed_limiter limiter;
    double max_error, max_angle;
    double max_accel, max_angular_accel;
    lfd_joint_limit_term joints;
    double pos[3], quat[4];          /* the desired pose the law reads */
    int64_t speed_limited_ticks, clipped_pose_ticks, joint_limit_ticks;
} lfd_safety;

/* Returns 0, or -1 for p->n outside 1..LFD_NJ. Counters 0, pos 0, quat identity. */
int lfd_safety_init(lfd_safety *s, const lfd_safety_params *p);
/* The reference holds the measured pose (ControllerSafety.hold). */
void lfd_safety_hold(lfd_safety *s, const double *m_position, const double *m_quaternion);
/* ControllerSafety.reference: the reference pos_d, quat_d speed-limited and its error to
 * the measured pose clipped, into s->pos, s->quat. twist, accel (6,) [m/s, rad/s; m/s^2,
 * rad/s^2], changed in place: where the limiter limited, the limiter's velocity and 0;
 * then clipped to max_speed / max_angular_speed and max_accel / max_angular_accel. Both
 * NULL (Python None) or both given. Counts speed_limited_ticks, clipped_pose_ticks. */
void lfd_safety_reference(lfd_safety *s, const double *m_position, const double *m_quaternion,
                          const double *pos_d, const double *quat_d, double *twist,
                          double *accel, double dt);
/* ControllerSafety.torque: the law's tau (n,) plus the joint-limit term, clipped to
 * +-torque_limits, in place; tau untouched (returns 0) when the term is disabled or zero,
 * else returns 1 and counts joint_limit_ticks. */
int lfd_safety_torque(lfd_safety *s, const double *q, const double *dq, double *tau,
                      const double *torque_limits);

/* -- components.py: LowPassFilter ---------------------------------------------------- */

/* y += a (x - y), a = dt / (dt + 1 / (2 pi cutoff)); cutoff [Hz] <= 0, inf or NaN: y = x.
 * The first update after init / reset(NULL) takes x as is. */
typedef struct {
    int dim;
    int initialized;
    double cutoff;
    double y[LFD_LPF_MAXDIM];
} lfd_lowpass;

/* Returns 0, or -1 for dim outside 1..LFD_LPF_MAXDIM. */
int lfd_lowpass_init(lfd_lowpass *f, int dim, double cutoff);
/* value (dim,): y = value, initialized; NULL: y = 0, not initialized. */
void lfd_lowpass_reset(lfd_lowpass *f, const double *value);
/* Filter x (dim,) taken dt [s] after the previous sample; returns f->y. */
const double *lfd_lowpass_update(lfd_lowpass *f, const double *x, double dt);

/* sizeof of the structs (for the ctypes mirrors of the tests). */
int lfd_safety_sizeof(int which);   /* 0 limiter, 1 joint term, 2 params, 3 safety, 4 lpf */

#endif
