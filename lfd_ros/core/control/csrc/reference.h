/* The controller's reference in C: stamped setpoint tracks, the latest-before sample, the
 * stream watchdog, arrival timing and the Reference that combines them, for a 1 kHz tick
 * without Python.
 *
 * The Python modules are the specification: lfd_ros.core.control.setpoints (SetpointTrack,
 * LatestBefore), .watchdog (StreamWatchdog) and .reference (ArrivalPlacer, Reference).
 * Change them first, then this port; test/test_csrc_reference.py drives both with the same
 * inputs and compares every output and counter.
 *
 * Contract: times are seconds on the controller clock, positions metres, wrenches N / Nm,
 * stiffness a (6, 6) matrix stored row-major (36 doubles), quaternions (w, x, y, z);
 * velocities of quaternion tracks are angular velocities (3,) [rad/s] in base axes. Plain
 * C99: no globals, no allocation (every buffer is a fixed array inside its struct, so the
 * caller owns the memory: a struct here is large, keep it off small thread stacks), and
 * the per-tick functions do no I/O. Python's None is a flag (has_*) or NaN as documented.
 * Non-finite inputs are not rejected: they propagate by the same comparisons as in Python.
 */
#ifndef LFD_REFERENCE_H
#define LFD_REFERENCE_H

#include <stddef.h>
#include <stdint.h>

#define LFD_TRACK_CAPACITY 64   /* most setpoints a track keeps (SetpointTrack default) */
#define LFD_TRACK_MAX_SIZE 36   /* most doubles of one value: the (6, 6) stiffness */
#define LFD_LATEST_CAPACITY 64  /* most samples a lfd_latest_before keeps */

/* lfd_track_push results (setpoints.ACCEPTED, REPLACED, RESTAMPED, DROPPED). */
typedef enum {
    LFD_ACCEPTED = 0,
    LFD_REPLACED = 1,   /* same stamp as the newest: its value replaced */
    LFD_RESTAMPED = 2,  /* zero stamp or one too far from the clock: placed at t_now */
    LFD_DROPPED = 3     /* older than the newest */
} lfd_status;

/* SetpointTrack: rendered by stamp (linear, or slerp for quaternions), extrapolated for at
 * most max_extrapolation past the newest stamp, a step across gaps above max_gap; the
 * oldest half is dropped when full. Fields mirror the Python attributes; rows t[n] and
 * v[n] exist for every n <= capacity (read, as in Python, only by a NaN sample time). */
typedef struct {
    int size;                 /* doubles per value: 3, 4 (quaternion), 6, 36 (row-major) */
    int vsize;                /* doubles per velocity: 3 for a quaternion, else size */
    int quaternion;
    int capacity;             /* 4 .. LFD_TRACK_CAPACITY */
    double max_extrapolation; /* [s] (0: hold at once) */
    double max_gap;           /* [s] */
    double stamp_tolerance;   /* [s] */
    int n;                    /* setpoints held */
    int anchored;             /* point 0 is the held value (no extrapolation from it) */
    int moving;               /* velocity / acceleration may be non-zero */
    double t[LFD_TRACK_CAPACITY + 1];
    double v[LFD_TRACK_CAPACITY + 1][LFD_TRACK_MAX_SIZE];
    double rate[LFD_TRACK_CAPACITY][LFD_TRACK_MAX_SIZE];  /* velocity of segment i -> i+1 */
    double accel[LFD_TRACK_CAPACITY][LFD_TRACK_MAX_SIZE]; /* its acceleration */
    unsigned char step[LFD_TRACK_CAPACITY];               /* segment i -> i+1 is a step */
    double held[LFD_TRACK_MAX_SIZE];                      /* value before the first push */
    double value[LFD_TRACK_MAX_SIZE];                     /* outputs of lfd_track_sample */
    double velocity[LFD_TRACK_MAX_SIZE];
    double acceleration[LFD_TRACK_MAX_SIZE];
} lfd_track;

/* 0, or -1 for invalid parameters (quaternion with size != 4, size outside
 * 1 .. LFD_TRACK_MAX_SIZE, capacity outside 4 .. LFD_TRACK_CAPACITY). Holds zeros
 * (identity for a quaternion). */
int lfd_track_init(lfd_track *tr, int size, int quaternion, int capacity,
                   double max_extrapolation, double max_gap, double stamp_tolerance);
/* Forget all setpoints and hold value (size doubles; a quaternion is normalized). */
void lfd_track_reset(lfd_track *tr, const double *value);
/* Setpoint value (size doubles) stamped stamp, arrived at t_now. */
lfd_status lfd_track_push(lfd_track *tr, double stamp, const double *value, double t_now);
/* Stamp of the newest setpoint into *stamp and 1, or 0 (None) when there is none. */
int lfd_track_newest_stamp(const lfd_track *tr, double *stamp);
/* Render at t into tr->value, tr->velocity, tr->acceleration. Returns 0, or -1 where the
 * Python raises IndexError (NaN t or NaN stamps with a full track; outputs then as for a
 * track that is not full: NaN value, zero velocity). */
int lfd_track_sample(lfd_track *tr, double t);

/* LatestBefore: the newest of a few stamped samples stamped at least min_age before t;
 * the newest received if its stamp is more than stamp_tolerance from t. */
typedef struct {
    int dim;                  /* 1 .. LFD_TRACK_MAX_SIZE */
    int capacity;             /* 1 .. LFD_LATEST_CAPACITY */
    double min_age;           /* [s] */
    double stamp_tolerance;   /* [s] */
    int i;                    /* slot of the next sample */
    int n;                    /* samples held */
    int newest;               /* slot of the newest sample, -1 (None) before the first */
    int has_last_stamp;       /* 0: last_stamp is None */
    double last_stamp;        /* [s] of the sample lfd_latest_before_get returned */
    double t[LFD_LATEST_CAPACITY];
    double v[LFD_LATEST_CAPACITY][LFD_TRACK_MAX_SIZE];
} lfd_latest_before;

/* 0, or -1 for invalid parameters (Python defaults: capacity 8, min_age 0.0005,
 * stamp_tolerance 1.0). */
int lfd_latest_before_init(lfd_latest_before *lb, int dim, int capacity, double min_age,
                           double stamp_tolerance);
void lfd_latest_before_push(lfd_latest_before *lb, double stamp, const double *value);
/* The sample (dim doubles, inside lb) for a tick at t, or NULL before the first. */
const double *lfd_latest_before_get(lfd_latest_before *lb, double t);
/* [s] of the newest sample, -inf before the first. */
double lfd_latest_before_newest_stamp(const lfd_latest_before *lb);

/* StreamWatchdog: trips once the clock is more than timeout past known_until. */
typedef struct {
    double timeout;           /* [s]; may be changed at run time */
    int active;               /* a setpoint came since the last stop */
    double known_until;       /* [s]; NaN (None) before the first feed */
} lfd_watchdog;

void lfd_watchdog_init(lfd_watchdog *w, double timeout);
/* A setpoint arrived at t_now, the stream's newest is placed at newest_place. */
void lfd_watchdog_feed(lfd_watchdog *w, double t_now, double newest_place);
/* 1 if active and t - known_until > timeout, else 0. */
int lfd_watchdog_expired(const lfd_watchdog *w, double t);
void lfd_watchdog_stop(lfd_watchdog *w);

/* ArrivalPlacer: the streams (Python's string keys) and the places of their newest. */
typedef enum {
    LFD_STREAM_POSE = 0, LFD_STREAM_WRENCH = 1, LFD_STREAM_FRAME = 2, LFD_STREAM_K = 3,
    LFD_STREAM_COUNT = 4
} lfd_stream;

typedef struct {
    double ramp;                          /* [s] */
    int has_last[LFD_STREAM_COUNT];
    double last[LFD_STREAM_COUNT];        /* [s] place of the stream's newest setpoint */
} lfd_arrival_placer;

void lfd_arrival_placer_init(lfd_arrival_placer *p, double ramp);
/* The place [s] of a setpoint of stream key arriving at t (NaN for an invalid key). */
double lfd_arrival_place(lfd_arrival_placer *p, lfd_stream key, double t);

/* Reference: pose (pos + quat), wrench, stiffness k and constraint frame tracks, placed by
 * stamp or by arrival, watched and rendered. The counters are Python's counts dict. */
typedef struct {
    lfd_track pos, quat, wrench, k, frame;
    int arrival;                          /* arrival timing (placer used) */
    lfd_arrival_placer placer;
    lfd_watchdog pose_watch, wrench_watch, frame_watch;
    int64_t setpoints_pose, setpoints_frame, restamped_setpoints, dropped_setpoints,
        late_setpoints, late_frames, watchdog_trips, wrench_timeouts, frame_timeouts;
    double frame_out[4];                  /* the law's constraint frame (w, x, y, z) */
} lfd_reference;

/* Python Reference(k_default, frame_out, arrival=..., ...): frame_out's initial value is
 * copied into r->frame_out; frame_default NULL means frame_out (Python defaults:
 * arrival_ramp 0.01, max_extrapolation 0.02, max_gap 0.1, stamp_tolerance 1.0,
 * timeout 0.1). */
void lfd_reference_init(lfd_reference *r, const double *k_default, const double *frame_out,
                        int arrival, double arrival_ramp, double max_extrapolation,
                        double max_gap, double stamp_tolerance, double timeout,
                        const double *frame_default);
void lfd_reference_set_timeout(lfd_reference *r, double timeout);
/* Pose setpoint (position (3,), quaternion (4,)); 1 if the pose stream was not active. */
int lfd_reference_push_pose(lfd_reference *r, double stamp, const double *position,
                            const double *quaternion, double t_now);
void lfd_reference_push_wrench(lfd_reference *r, double stamp, const double *wrench,
                               double t_now);
void lfd_reference_push_frame(lfd_reference *r, double stamp, const double *quaternion,
                              double t_now);
/* Stiffness (36 doubles, row-major; no header). */
void lfd_reference_push_stiffness(lfd_reference *r, const double *k, double t_now);
/* Hold the measured pose with zero wrench (pose and wrench setpoints dropped). */
void lfd_reference_hold(lfd_reference *r, const double *position, const double *quaternion);
void lfd_reference_reset_frame(lfd_reference *r, const double *quaternion);
/* The watchdogs at a tick at t (measured pose position, quaternion); renders the frame
 * into r->frame_out while it streams. Returns 1 and *tripped (how far [s] the clock was
 * past the pose reference; tripped may be NULL) if the pose watchdog tripped, else 0. */
int lfd_reference_expire(lfd_reference *r, double t, const double *position,
                         const double *quaternion, double *tripped);
/* Render at t into r->pos.value, r->quat.value, r->wrench.value, r->k.value; twist and
 * accel (6,) [m/s, rad/s], [m/s^2, rad/s^2] receive the pose's derivatives unless NULL.
 * Returns 0, or -1 if a track sample returned -1. */
int lfd_reference_sample(lfd_reference *r, double t, double *twist, double *accel);

/* Struct sizes, for bindings that allocate or mirror the structs (the ctypes tests). */
size_t lfd_track_sizeof(void);
size_t lfd_latest_before_sizeof(void);
size_t lfd_watchdog_sizeof(void);
size_t lfd_arrival_placer_sizeof(void);
size_t lfd_reference_sizeof(void);

#endif
