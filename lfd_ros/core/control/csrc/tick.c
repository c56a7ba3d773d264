/* See tick.h. Line-by-line with lfd_ros/nodes/controller.py (ControllerNode._tick and its
 * helpers) and lfd_ros/core/control/lockstep.py (LockstepSync). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "tick.h"

const char *const lfd_ctl_counter_names[CT_N] = {
    "rejected_joint_state", "rejected_ft", "saturated_ticks", "nonfinite_ticks",
    "tank_scaled_ticks", "clock_jumps", "repeated_states", "stale_ft_ticks", "reflex_ticks",
    "ft_sync_waits", "ft_sync_timeouts", "setpoint_sync_waits", "setpoint_sync_timeouts",
    "ticks",
};

static void copy(double *dst, const double *src, int n) { memcpy(dst, src, n * sizeof(double)); }

int lfd_ctl_init(lfd_ctl *c, const lfd_ctl_config *cfg, double *const *tab,
                 const lfd_mjmodel *model, char *err, size_t err_size)
{
    memset(c, 0, sizeof(*c));
    c->cfg = *cfg;
    if (lfd_joint_reader_init(&c->joints, cfg->joint_names, cfg->n_joints) < 0 ||
        cfg->n_joints != NJ) {
        snprintf(err, err_size, "joint_names: %d names, expected %d (each < %d bytes)",
                 cfg->n_joints, NJ, LFD_CDR_NAME_MAX);
        return -1;
    }
    c->model = *model;
    for (int i = 0; i < A_N; i++)
        c->law[i] = tab[i];
    /* the tick's inputs: its own buffers */
    c->law[A_Q] = c->q;
    c->law[A_DQ] = c->dq;
    c->law[A_JAC] = c->m.jacobian;
    c->law[A_MASS] = c->m.mass_matrix;
    c->law[A_NLE] = c->m.nonlinear;
    c->law[A_GRAV] = c->m.gravity;
    c->law[A_POS] = c->m.tcp_position;
    c->law[A_QUAT] = c->m.tcp_quaternion;
    c->law[A_POS_D] = c->safety.pos;
    c->law[A_QUAT_D] = c->safety.quat;
    c->law[A_WD] = c->ref.wrench.value;
    c->law[A_KD] = c->ref.k.value;
    c->law[A_WM] = c->wrench_meas;
    c->law[A_TWIST] = c->twist;
    c->law[A_ACCEL] = c->accel_filter.y;
    c->law[A_TAU] = c->tau;
    lfd_reference_init(&c->ref, cfg->k_default, tab[A_FRAME], cfg->arrival, cfg->arrival_ramp,
                       cfg->max_extrapolation, cfg->max_gap, cfg->stamp_tolerance,
                       cfg->timeout, cfg->frame_default);
    if (lfd_latest_before_init(&c->ft, 6, 8, 0.5 * cfg->dt_nominal, cfg->stamp_tolerance) < 0 ||
        lfd_safety_init(&c->safety, &cfg->safety) < 0 ||
        lfd_lowpass_init(&c->accel_filter, 6, cfg->feedforward_cutoff) < 0) {
        snprintf(err, err_size, "invalid reference, safety or filter parameters");
        return -1;
    }
    c->gap = 1.0;
    c->sent = c->spacing = NAN;             /* None: no pose setpoint's send stamp yet */
    return 0;
}

/* -- the law's state (HybridForceImpedanceLaw's resets and fallback) ------------------- */
static int all_finite(const double *x, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

static void force_pi_reset(lfd_ctl *c) { memset(c->law[A_INT], 0, 6 * sizeof(double)); }

/* law.reset(tau_init=gravity) */
static void law_reset(lfd_ctl *c, const double *tau_init)
{
    double *sc = c->law[A_SC], *cfg = c->law[A_CFG];
    force_pi_reset(c);
    memset(c->law[A_FY], 0, 6 * sizeof(double));     /* force_filter.reset() */
    sc[S_FILTER_INIT] = 0.0;
    sc[S_TANK] = c->cfg.tank_initial;                  /* tank.reset() */
    copy(c->law[A_FRAME_PREV], c->law[A_FRAME], 4);
    if (cfg[C_GRAVITY] == 0.0)
        memset(c->law[A_TAU_PREV], 0, NJ * sizeof(double));
    else
        copy(c->law[A_TAU_PREV], tau_init, NJ);
    sc[S_HAS_PREV] = 1.0;
}

/* law._finish(ok=False, gravity, dt): hold gravity (or the previous command), limited */
static void law_fallback(lfd_ctl *c, double dt)
{
    double *sc = c->law[A_SC], *cfg = c->law[A_CFG], *tau_prev = c->law[A_TAU_PREV];
    double *lim = c->law[A_LIM], *g = c->m.gravity, raw[NJ];
    c->counts[CT_NONFINITE]++;
    c->events |= EV_NONFINITE;
    /* _sanitize_state */
    force_pi_reset(c);
    if (!all_finite(c->law[A_FY], 6)) {
        memset(c->law[A_FY], 0, 6 * sizeof(double));
        sc[S_FILTER_INIT] = 0.0;
    }
    if (!all_finite(c->law[A_K], 36))
        for (int i = 0; i < 36; i++)
            c->law[A_K][i] = c->cfg.k_initial[i] * c->cfg.pp[i];
    if (!isfinite(sc[S_TANK]))
        sc[S_TANK] = cfg[C_TANK_MIN];
    int has_prev = sc[S_HAS_PREV] != 0.0, gc = cfg[C_GRAVITY] != 0.0;
    for (int i = 0; i < NJ; i++)
        raw[i] = !gc ? 0.0 : all_finite(g, NJ) ? g[i] : has_prev ? tau_prev[i] : 0.0;
    if (!has_prev) {
        int gok = gc && all_finite(g, NJ);
        for (int i = 0; i < NJ; i++)
            tau_prev[i] = gok ? g[i] : 0.0;
        sc[S_HAS_PREV] = 1.0;
    }
    double step = cfg[C_RATE] * dt;                    /* limit_torque */
    int n_lim = 0;
    for (int i = 0; i < NJ; i++) {
        double o = fmin(fmax(raw[i], tau_prev[i] - step), tau_prev[i] + step);
        o = fmin(fmax(o, -lim[i]), lim[i]);
        if (o != raw[i])
            n_lim++;
        c->tau[i] = o;
        tau_prev[i] = o;
    }
    sc[S_N_LIMITED] = n_lim;
    sc[S_FREEZE] = n_lim > 0;
    if (n_lim)
        c->counts[CT_SATURATED]++;
}

/* -- holding ------------------------------------------------------------------------- */
static void hold_measured(lfd_ctl *c)
{
    lfd_reference_hold(&c->ref, c->m.tcp_position, c->m.tcp_quaternion);
    lfd_safety_hold(&c->safety, c->m.tcp_position, c->m.tcp_quaternion);
    lfd_lowpass_reset(&c->accel_filter, NULL);
}

static void publish_prev(lfd_ctl *c, double *tau)
{
    copy(tau, c->law[A_TAU_PREV], NJ);
}

/* -- the tick (ControllerNode._tick) -------------------------------------------------- */
static int tick(lfd_ctl *c, const uint8_t *buf, size_t n, double wall, double *tau)
{
    int32_t sec;
    uint32_t nsec;
    int rc = lfd_joint_reader_read(&c->joints, buf, n, &sec, &nsec, c->q, c->dq);
    if (rc != LFD_JS_OK) {
        c->counts[CT_REJECTED_JOINT_STATE]++;
        c->last_js_error = rc;
        c->events |= EV_REJECTED_JS;
        if (c->started) {                   /* keep lockstep going: hold the torque */
            publish_prev(c, tau);
            return 1;
        }
        return 0;
    }
    double t = (double)sec + 1e-9 * (double)nsec;
    double dtn = c->cfg.dt_nominal;
    if (t <= 0.0 && c->has_t)               /* unstamped states */
        t = wall;
    if (c->has_t && t == c->t_now && c->started) {
        c->counts[CT_REPEATED]++;
        publish_prev(c, tau);
        return 1;
    }
    int jumped = c->has_t && t < c->t_now - 0.5 * c->ref.pose_watch.timeout;
    if (jumped) {                           /* a simulation reset: drop the setpoints */
        c->has_t = 0;
        lfd_reference_reset_frame(&c->ref, c->cfg.frame_default);
        c->has_sent = 0;                    /* sync.clock_jumped() */
        c->spacing = NAN;
    }
    double dt = c->has_t ? t - c->t_now : dtn;
    dt = fmin(fmax(dt, 0.2 * dtn), 5.0 * dtn);
    c->t_now = t;
    c->has_t = 1;
    lfd_mjmodel_update(&c->model, c->q, c->dq, &c->m);
    if (!c->started) {                      /* _start */
        c->started = 1;
        hold_measured(c);
        if (c->cfg.posture_initial)
            copy(c->law[A_QN], c->q, NJ);
        law_reset(c, c->m.gravity);
        c->events |= EV_STARTED;
    } else if (jumped) {
        c->counts[CT_CLOCK_JUMPS]++;
        hold_measured(c);
        c->events |= EV_CLOCK_JUMP;
    }
    /* safety.reflex_hold */
    int reflex = 0;
    if (c->reflex_holding) {
        c->counts[CT_REFLEX_TICKS]++;
        reflex = 1;
    } else if (c->reflex_released) {
        c->reflex_released = 0;
        reflex = 1;
    }
    if (reflex) {
        lfd_reference_hold(&c->ref, c->m.tcp_position, c->m.tcp_quaternion);
        lfd_safety_hold(&c->safety, c->m.tcp_position, c->m.tcp_quaternion);
        force_pi_reset(c);
    }
    double past;
    if (lfd_reference_expire(&c->ref, t, c->m.tcp_position, c->m.tcp_quaternion, &past)) {
        lfd_safety_hold(&c->safety, c->m.tcp_position, c->m.tcp_quaternion);
        lfd_lowpass_reset(&c->accel_filter, NULL);
        force_pi_reset(c);
        c->watchdog_past = past;
        c->events |= EV_WATCHDOG;
    }
    copy(c->law[A_FRAME], c->ref.frame_out, 4);   /* the law reads the rendered frame */
    const double *wm = lfd_latest_before_get(&c->ft, t);
    if (wm) {
        copy(c->wrench_meas, wm, 6);
        if (c->ft.has_last_stamp && c->ft.last_stamp < t - 1.5 * dtn)
            c->counts[CT_STALE_FT]++;
    }
    int use_twist = c->cfg.use_twist;
    lfd_reference_sample(&c->ref, t, use_twist ? c->twist : NULL, use_twist ? c->accel : NULL);
    lfd_safety_reference(&c->safety, c->m.tcp_position, c->m.tcp_quaternion, c->ref.pos.value,
                         c->ref.quat.value, use_twist ? c->twist : NULL,
                         use_twist ? c->accel : NULL, dt);
    if (use_twist)
        lfd_lowpass_update(&c->accel_filter, c->accel, dt);
    /* the law (HybridForceImpedanceLaw.compute_bound) */
    double *sc = c->law[A_SC];
    c->law[A_TWIST] = use_twist ? c->twist : NULL;
    c->law[A_ACCEL] = use_twist ? c->accel_filter.y : NULL;
    int status = lfd_law_tick(c->law, dt);
    if (status) {
        law_fallback(c, dt);
    } else if (sc[S_N_LIMITED] > 0) {
        c->counts[CT_SATURATED]++;
    }
    if (sc[S_TANK_FRACTION] < 1.0 || sc[S_FRAME_SCALE] < 1.0)
        c->counts[CT_TANK_SCALED]++;
    lfd_safety_torque(&c->safety, c->q, c->dq, c->tau, c->law[A_LIM]);
    copy(tau, c->tau, NJ);
    c->counts[CT_TICKS]++;
    return 1;
}

/* -- LockstepSync ---------------------------------------------------------------------- */
static int enabled(const lfd_ctl *c)
{
    return c->cfg.ft_sync_timeout > 0.0 || c->cfg.setpoint_sync_timeout > 0.0;
}

static double limit_of(const lfd_ctl *c, int reason)
{
    return reason == 0 ? c->cfg.ft_sync_timeout : c->cfg.setpoint_sync_timeout;
}

static int setpoints_behind(const lfd_ctl *c, double t)
{
    if (!c->cfg.arrival)
        return c->ref.pose_watch.known_until < t;
    return isfinite(c->spacing) && t > c->sent + c->gap * c->spacing + 2.0 * c->cfg.dt_nominal;
}

/* 0 ft, 1 setpoint, -1 none */
static int wait_reason(const lfd_ctl *c, double t)
{
    if (!c->started)
        return -1;
    double dt = c->cfg.dt_nominal;
    if (c->cfg.ft_sync_timeout > 0.0 && c->cfg.ft_stream) {
        double age = t - lfd_latest_before_newest_stamp(&c->ft);
        if (1.5 * dt < age && age <= 3.5 * dt)
            return 0;
    }
    const lfd_watchdog *w = &c->ref.pose_watch;
    if (c->cfg.setpoint_sync_timeout > 0.0 && w->active && !c->idle && setpoints_behind(c, t) &&
        t <= w->known_until + w->timeout)
        return 1;
    return -1;
}

static void timed_out(lfd_ctl *c, int reason, int really)
{
    if (!really)
        return;
    c->counts[reason == 0 ? CT_FT_TIMEOUTS : CT_SP_TIMEOUTS]++;
    if (reason == 1) {
        c->idle = 1;
        if (c->cfg.arrival && c->gap < 48.0)
            c->gap *= 2.0;
    }
}

static double stamp_of(const uint8_t *buf, size_t n)
{
    if (n < 12)
        return 0.0;
    int32_t sec;
    uint32_t nsec;
    memcpy(&sec, buf + 4, 4);
    memcpy(&nsec, buf + 8, 4);
    return (double)sec + 1e-9 * (double)nsec;
}

static int defer_or_tick(lfd_ctl *c, const uint8_t *buf, size_t n, double t, double wall,
                         double *tau)
{
    int reason = wait_reason(c, t);
    if (reason < 0 || n > sizeof(c->deferred_msg))
        return tick(c, buf, n, wall, tau);
    c->counts[reason == 0 ? CT_FT_WAITS : CT_SP_WAITS]++;
    if (buf != c->deferred_msg)             /* (a resumed tick deferred again) */
        memcpy(c->deferred_msg, buf, n);
    c->deferred_len = n;
    c->deferred_t = t;
    c->deferred_since = wall;
    c->deferred_reason = reason;
    c->deferred = 1;
    return 0;
}

/* LockstepSync.on_state: a deferred tick runs first (its command into tau), then this
 * state's tick unless it is deferred (its command next: tau + NJ). */
int lfd_ctl_state(lfd_ctl *c, const uint8_t *buf, size_t n, double wall, double *tau)
{
    double t = stamp_of(buf, n);
    int out = 0;
    if (c->deferred) {
        if (t == c->deferred_t && wall - c->deferred_since <= limit_of(c, c->deferred_reason))
            return 0;                       /* the state it waits on again: wait on */
        c->deferred = 0;
        timed_out(c, c->deferred_reason, 1);
        /* deferred_msg is free again once its tick has read it */
        out = tick(c, c->deferred_msg, c->deferred_len, wall, tau);
    }
    double *next = tau + out * NJ;
    if (enabled(c))
        return out + defer_or_tick(c, buf, n, t, wall, next);
    return out + tick(c, buf, n, wall, next);
}

static int resume(lfd_ctl *c, int reason, double wall, double *tau)
{
    if (!c->deferred || c->deferred_reason != reason)
        return 0;
    double t = c->deferred_t;
    int really = wall - c->deferred_since > limit_of(c, reason);
    int ready = reason == 0 ? lfd_latest_before_newest_stamp(&c->ft) >= t - 1.5 * c->cfg.dt_nominal
                            : !setpoints_behind(c, t);
    if (!(really || ready))
        return 0;
    c->deferred = 0;
    timed_out(c, reason, really);
    return defer_or_tick(c, c->deferred_msg, c->deferred_len, t, wall, tau);
}

int lfd_ctl_ft(lfd_ctl *c, const uint8_t *buf, size_t n, double wall, double *tau)
{
    int32_t sec;
    uint32_t nsec;
    double w[6];
    if (lfd_read_wrench_stamped(buf, n, &sec, &nsec, w) < 0 || !all_finite(w, 6)) {
        c->counts[CT_REJECTED_FT]++;
        return 0;
    }
    if (!c->cfg.ft_stream)                  /* the Python node is not subscribed then */
        return 0;
    lfd_latest_before_push(&c->ft, (double)sec + 1e-9 * (double)nsec, w);
    return resume(c, 0, wall, tau);
}

int lfd_ctl_resume_setpoint(lfd_ctl *c, double wall, double *tau)
{
    return resume(c, 1, wall, tau);
}

int lfd_ctl_push(lfd_ctl *c, int kind, double stamp, const double *v, int n, double wall)
{
    (void)wall;
    static const int sizes[] = {7, 6, 36, 4};
    if (kind < 0 || kind > LFD_SP_FRAME || n != sizes[kind])
        return -1;
    if (!c->has_t)
        return 0;                           /* nothing to refer to before the first state */
    lfd_reference *r = &c->ref;
    int64_t restamped = r->restamped_setpoints, dropped = r->dropped_setpoints;
    int out = 0;
    switch (kind) {
    case LFD_SP_POSE:
        if (lfd_reference_push_pose(r, stamp, v, v + 3, c->t_now)) {
            out |= LFD_PUSH_STARTED;
            c->events |= EV_SETPOINTS_ACTIVE;
        }
        /* sync.on_pose_setpoint */
        if (c->cfg.arrival && stamp > 0.0 && (!c->has_sent || stamp > c->sent)) {
            if (c->has_sent) {
                double gap = stamp - c->sent;
                c->spacing = isfinite(c->spacing) ? fmin(c->spacing, gap) : gap;
            }
            c->sent = stamp;
            c->has_sent = 1;
        }
        c->idle = 0;
        out |= LFD_PUSH_WAKE;
        break;
    case LFD_SP_WRENCH:
        lfd_reference_push_wrench(r, stamp, v, c->t_now);
        break;
    case LFD_SP_STIFFNESS:
        lfd_reference_push_stiffness(r, v, c->t_now);
        break;
    default:
        lfd_reference_push_frame(r, stamp, v, c->t_now);
        break;
    }
    if (r->restamped_setpoints != restamped)
        out |= LFD_RESTAMPED;
    else if (r->dropped_setpoints != dropped)
        out |= LFD_DROPPED;
    return out;
}

int lfd_ctl_command(lfd_ctl *c, const char *name, const double *v, int n)
{
    if (!strcmp(name, "timeout") && n == 1) {
        lfd_reference_set_timeout(&c->ref, v[0]);
    } else if (!strcmp(name, "frame_default") && n == 4) {
        copy(c->cfg.frame_default, v, 4);
        lfd_reference_reset_frame(&c->ref, v);
        copy(c->law[A_FRAME], c->ref.frame_out, 4);
    } else if (!strcmp(name, "reflex") && n == 1) {
        int error = v[0] != 0.0;            /* ReflexHold.on_status */
        if (error && !c->reflex_holding) {
            c->reflex_holding = 1;
        } else if (!error && c->reflex_holding) {
            c->reflex_holding = 0;
            c->reflex_released = 1;
        }
    } else if (!strcmp(name, "filter_reset") && n == 0) {
        c->law[A_SC][S_FILTER_INIT] = 0.0;
    } else if (!strcmp(name, "ft_stream") && n == 1) {
        c->cfg.ft_stream = v[0] != 0.0;
    } else {
        return -1;
    }
    return 0;
}
