/* lfd_controller's tick in C: one joint state in, one torque command out, no Python.
 *
 * A port of lfd_ros.nodes.controller.ControllerNode's tick (_tick, _start, _hold_measured,
 * on_ft and the setpoint handlers after parsing) and of lfd_ros.core.control.lockstep's
 * LockstepSync, on the C parts: the joint-state reader (cdr.h), the model (mjmodel.h),
 * the reference (reference.h), the safety layer (safety.h) and the compiled law
 * (law.h, with its Python fallback path _finish / _sanitize_state ported here). The Python
 * tick is the specification: change it first, then this port; test_rt_controller.py runs
 * both on the same messages and compares the torques.
 *
 * Pure C99 (no rcl, no Python): lfd_ros/ros/_rtcontroller.c calls it from its thread
 * under a mutex, and from Python for the tests. Times: t [s] on the controller clock
 * (joint-state stamps), wall [s] on CLOCK_MONOTONIC (the sync timeouts).
 */
#ifndef LFD_TICK_H
#define LFD_TICK_H

#include <stddef.h>
#include <stdint.h>

#include "cdr.h"
#include "law.h"
#include "mjmodel.h"
#include "reference.h"
#include "safety.h"

/* lfd_ctl_push kinds */
enum { LFD_SP_POSE = 0, LFD_SP_WRENCH = 1, LFD_SP_STIFFNESS = 2, LFD_SP_FRAME = 3 };
/* or-ed into lfd_ctl_push's result: a deferred tick may now run (lfd_ctl_resume_setpoint) */
#define LFD_PUSH_WAKE 0x100
/* or-ed into lfd_ctl_push's result for a pose: the pose stream started with it */
#define LFD_PUSH_STARTED 0x200

/* The counters (ControllerNode.counts, the tick's share of ControllerSafety.counts, and
 * LockstepSync.counts); names in lfd_ctl_counter_names. */
enum {
    CT_REJECTED_JOINT_STATE, CT_REJECTED_FT, CT_SATURATED, CT_NONFINITE, CT_TANK_SCALED,
    CT_CLOCK_JUMPS, CT_REPEATED, CT_STALE_FT, CT_REFLEX_TICKS,
    CT_FT_WAITS, CT_FT_TIMEOUTS, CT_SP_WAITS, CT_SP_TIMEOUTS, CT_TICKS, CT_N
};
extern const char *const lfd_ctl_counter_names[CT_N];

/* Events the node logs (bit set since the last lfd_ctl_take_events). */
enum {
    EV_STARTED = 1, EV_CLOCK_JUMP = 2, EV_WATCHDOG = 4, EV_NONFINITE = 8, EV_REJECTED_JS = 16,
    EV_SETPOINTS_ACTIVE = 32
};

typedef struct {
    double dt_nominal;              /* [s] */
    double timeout;                 /* the watchdog [s] */
    double ft_sync_timeout, setpoint_sync_timeout;   /* [s, wall]; 0 = never wait */
    int arrival;                    /* arrival timing */
    double arrival_ramp, max_extrapolation, max_gap, stamp_tolerance;
    double k_default[36];
    double frame_default[4];        /* (w, x, y, z) */
    int use_twist;                  /* the law reads the reference's twist / acceleration */
    double feedforward_cutoff;      /* [Hz] */
    int posture_initial;            /* the null-space posture is the first measured q */
    int ft_stream;                  /* the F/T stream is read (S has a force axis) */
    double tank_initial;            /* EnergyTank.initial [J] */
    const double *k_initial;        /* law.k_initial (36), law._pp (36): the fallback's K */
    const double *pp;
    lfd_safety_params safety;
    int n_joints;
    const char *joint_names[LFD_CDR_MAX_JOINTS];
} lfd_ctl_config;

typedef struct {
    lfd_ctl_config cfg;
    lfd_joint_reader joints;
    lfd_mjmodel model;
    lfd_model_terms m;
    lfd_reference ref;
    lfd_latest_before ft;
    lfd_safety safety;
    lfd_lowpass accel_filter;
    double *law[A_N];               /* the compiled law's table: its state (Python's arrays)
                                       and the inputs below */
    double q[NJ], dq[NJ], twist[6], accel[6], wrench_meas[6], tau[NJ];
    int has_t;                      /* t_now is known (Python's t_now is not None) */
    double t_now;
    int started;
    int reflex_holding, reflex_released;
    /* LockstepSync */
    int idle, has_sent;
    double sent, spacing, gap;
    int deferred;                   /* a deferred tick: its message, stamp, wall, reason */
    uint8_t deferred_msg[2048];
    size_t deferred_len;
    double deferred_t, deferred_since;
    int deferred_reason;            /* 0 ft, 1 setpoint */
    int64_t counts[CT_N];
    int events;
    double watchdog_past;           /* [s] of the last watchdog trip (for its log line) */
    int last_js_error;              /* LFD_JS_* of the last rejected joint state */
} lfd_ctl;

/* Set up from cfg and the law's table (tab: the Workspace's, whose state slots are
 * kept and whose input slots are replaced by the tick's own buffers). 0, or -1 with a
 * message in err. */
int lfd_ctl_init(lfd_ctl *c, const lfd_ctl_config *cfg, double *const *tab,
                 const lfd_mjmodel *model, char *err, size_t err_size);
/* A serialized JointState at wall time wall: the number of commands (0, 1 or 2: a
 * deferred tick's, then this state's) in tau (2 x NJ), in publishing order; 0 when
 * deferred, or rejected before the first valid state. */
int lfd_ctl_state(lfd_ctl *c, const uint8_t *buf, size_t n, double wall, double *tau);
/* A serialized WrenchStamped (the F/T reading): 1 and tau if a deferred tick ran. */
int lfd_ctl_ft(lfd_ctl *c, const uint8_t *buf, size_t n, double wall, double *tau);
/* After a pose setpoint: 1 and tau if a tick deferred for it ran. */
int lfd_ctl_resume_setpoint(lfd_ctl *c, double wall, double *tau);
/* A setpoint (after the node's clamps): kind LFD_SP_*, stamp [s], values (pose: x, y, z,
 * w, qx, qy, qz; wrench 6; stiffness 36; frame w, x, y, z). Returns the track status
 * (lfd_status, | LFD_PUSH_* flags), or -1 for a wrong kind or size. Before the first
 * joint state nothing is pushed (0). */
int lfd_ctl_push(lfd_ctl *c, int kind, double stamp, const double *values, int n, double wall);
/* A runtime change between ticks: "timeout" (1 value), "frame_default" (4), "reflex"
 * (1: 1 error, 0 ok), "filter_reset" (0: the law's force filter after a selection
 * change), "ft_stream" (1). 0, or -1 for an unknown name or size. */
int lfd_ctl_command(lfd_ctl *c, const char *name, const double *values, int n);

#endif
