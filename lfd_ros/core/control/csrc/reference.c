/* Port of lfd_ros.core.control.setpoints / .watchdog / .reference (the specification: see
 * reference.h). Each function follows its Python counterpart statement by statement, in
 * the same order of floating-point operations, so that results agree to rounding and
 * comparisons with NaN take the same branches. */
#include "reference.h"

#include <math.h>
#include <string.h>

#include "quat.h"

/* -- SetpointTrack ------------------------------------------------------------------- */

/* np.dot(a, b) of n doubles (sequential sum, as BLAS ddot for short vectors). */
static double dot(const double *a, const double *b, int n)
{
    double s = 0.0;
    for (int j = 0; j < n; j++)
        s += a[j] * b[j];
    return s;
}

int lfd_track_init(lfd_track *tr, int size, int quaternion, int capacity,
                   double max_extrapolation, double max_gap, double stamp_tolerance)
{
    if (quaternion && size != 4)
        return -1;
    if (size < 1 || size > LFD_TRACK_MAX_SIZE)
        return -1;
    if (capacity < 4 || capacity > LFD_TRACK_CAPACITY)
        return -1;
    memset(tr, 0, sizeof(*tr));
    tr->size = size;
    tr->quaternion = quaternion ? 1 : 0;
    tr->vsize = tr->quaternion ? 3 : size;
    tr->capacity = capacity;
    tr->max_extrapolation = max_extrapolation;
    tr->max_gap = max_gap;
    tr->stamp_tolerance = stamp_tolerance;
    if (tr->quaternion)
        tr->held[0] = 1.0;
    memcpy(tr->value, tr->held, sizeof(tr->held));
    return 0;
}

void lfd_track_reset(lfd_track *tr, const double *value)
{
    tr->n = 0;
    tr->anchored = 0;
    memmove(tr->held, value, (size_t)tr->size * sizeof(double));
    if (tr->quaternion) {
        double nrm = sqrt(dot(tr->held, tr->held, 4));
        for (int j = 0; j < 4; j++)
            tr->held[j] /= nrm;
    }
}

int lfd_track_newest_stamp(const lfd_track *tr, double *stamp)
{
    if (!tr->n)
        return 0;
    *stamp = tr->t[tr->n - 1];
    return 1;
}

/* _store: v[i] = value (a quaternion normalized and on the short arc from its reference). */
static void store(lfd_track *tr, int i, const double *value)
{
    double *v = tr->v[i];
    memmove(v, value, (size_t)tr->size * sizeof(double));
    if (tr->quaternion) {
        double nrm = sqrt(dot(v, v, 4));
        for (int j = 0; j < 4; j++)
            v[j] /= nrm;
        const double *ref = i > 0 ? tr->v[i - 1] : tr->held;
        if (dot(v, ref, 4) < 0.0)
            for (int j = 0; j < 4; j++)
                v[j] *= -1.0;
    }
}

static void append(lfd_track *tr, double stamp, const double *value)
{
    int i = tr->n;
    tr->t[i] = stamp;
    store(tr, i, value);
    memset(tr->rate[i], 0, sizeof(tr->rate[i]));
    memset(tr->accel[i], 0, sizeof(tr->accel[i]));
    tr->step[i] = 0;
    tr->n = i + 1;
}

/* _segment: velocity of segment i -> i+1 (zero and a step across a long gap) and its
 * acceleration against the previous segment (zero after a step). */
static void segment(lfd_track *tr, int i)
{
    int m = tr->vsize;
    double dt = tr->t[i + 1] - tr->t[i];
    double *rate = tr->rate[i], *acc = tr->accel[i];
    memset(acc, 0, (size_t)m * sizeof(double));
    if (dt <= 0.0 || dt > tr->max_gap) {
        memset(rate, 0, (size_t)m * sizeof(double));
        tr->step[i] = 1;
        return;
    }
    tr->step[i] = 0;
    if (tr->quaternion) {
        lfd_rotvec_between(tr->v[i + 1], tr->v[i], rate);
        for (int j = 0; j < 3; j++)
            rate[j] /= dt;
    } else {
        for (int j = 0; j < m; j++) {
            rate[j] = tr->v[i + 1][j] - tr->v[i][j];
            rate[j] /= dt;
        }
    }
    if (i >= 1 && !tr->step[i - 1]) {
        double mid = 0.5 * (tr->t[i + 1] - tr->t[i - 1]);
        for (int j = 0; j < m; j++) {
            acc[j] = rate[j] - tr->rate[i - 1][j];
            acc[j] /= mid;
        }
    }
}

lfd_status lfd_track_push(lfd_track *tr, double stamp, const double *value, double t_now)
{
    lfd_status status = LFD_ACCEPTED;
    if (stamp <= 0.0 || fabs(stamp - t_now) > tr->stamp_tolerance) {
        stamp = t_now;
        status = LFD_RESTAMPED;
    }
    int n = tr->n;
    if (n) {
        double last = tr->t[n - 1];
        if (stamp < last)
            return LFD_DROPPED;
        if (stamp == last) {
            store(tr, n - 1, value);
            if (n >= 2)
                segment(tr, n - 2);
            return status == LFD_ACCEPTED ? LFD_REPLACED : status;
        }
    }
    if (n == 0 && stamp > t_now) {          /* a ramp from what is held now */
        append(tr, t_now, tr->held);
        tr->anchored = 1;
    }
    if (tr->n == tr->capacity) {            /* keep the newest half */
        int keep = tr->capacity / 2, from = tr->n - keep;
        memmove(tr->t, tr->t + from, (size_t)keep * sizeof(tr->t[0]));
        memmove(tr->v, tr->v + from, (size_t)keep * sizeof(tr->v[0]));
        memmove(tr->rate, tr->rate + from, (size_t)keep * sizeof(tr->rate[0]));
        memmove(tr->accel, tr->accel + from, (size_t)keep * sizeof(tr->accel[0]));
        memmove(tr->step, tr->step + from, (size_t)keep * sizeof(tr->step[0]));
        tr->n = keep;
        tr->anchored = 0;
    }
    append(tr, stamp, value);
    if (tr->n >= 2)
        segment(tr, tr->n - 2);
    return status;
}

static void still(lfd_track *tr)
{
    if (tr->moving) {
        memset(tr->velocity, 0, sizeof(tr->velocity));
        memset(tr->acceleration, 0, sizeof(tr->acceleration));
        tr->moving = 0;
    }
}

static void set_value(lfd_track *tr, const double *src)
{
    memcpy(tr->value, src, (size_t)tr->size * sizeof(double));
}

/* value = point i moved on by segment seg's velocity for h s. */
static void advance(lfd_track *tr, int i, int seg, double h)
{
    const double *rate = tr->rate[seg];
    if (tr->quaternion) {
        double r[3] = {rate[0] * h, rate[1] * h, rate[2] * h}, q[4];
        lfd_quat_from_rotvec(r, q);
        lfd_quat_mul(q, tr->v[i], tr->value);
    } else {
        for (int j = 0; j < tr->size; j++)
            tr->value[j] = rate[j] * h + tr->v[i][j];
    }
}

static void interpolate(lfd_track *tr, int i, double a)
{
    if (tr->quaternion) {
        lfd_quat_slerp(tr->v[i], tr->v[i + 1], a, tr->value);
    } else {
        const double *a0 = tr->v[i], *a1 = tr->v[i + 1];
        for (int j = 0; j < tr->size; j++)
            tr->value[j] = (a1[j] - a0[j]) * a + a0[j];
    }
}

/* bisect.bisect_right(t, x, 0, n), with the same comparisons (NaN included). */
static int bisect_right(const double *t, double x, int n)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (x < t[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    return lo;
}

int lfd_track_sample(lfd_track *tr, double t)
{
    int n = tr->n, m = tr->vsize;
    const double *tl = tr->t;
    if (n == 0) {
        set_value(tr, tr->held);
        still(tr);
        return 0;
    }
    if (t <= tl[0]) {
        set_value(tr, tr->v[0]);
        still(tr);
        return 0;
    }
    if (t >= tl[n - 1]) {
        if (n >= (tr->anchored ? 3 : 2) && !tr->step[n - 2] && tr->max_extrapolation > 0.0) {
            double h = t - tl[n - 1];
            if (h <= tr->max_extrapolation) {
                tr->moving = 1;
                memcpy(tr->velocity, tr->rate[n - 2], (size_t)m * sizeof(double));
                memcpy(tr->acceleration, tr->accel[n - 2], (size_t)m * sizeof(double));
            } else {
                h = tr->max_extrapolation;
                still(tr);
            }
            advance(tr, n - 1, n - 2, h);
            return 0;
        }
        set_value(tr, tr->v[n - 1]);
        still(tr);
        return 0;
    }
    /* tl[i] <= t < tl[i+1]; i == n - 1 only with NaN (t or stamps), where the Python reads
     * the row past the newest (IndexError if the track is full). */
    int i = bisect_right(tl, t, n) - 1;
    if (tr->step[i]) {
        set_value(tr, tr->v[i]);
        still(tr);
        return 0;
    }
    tr->moving = 1;
    memcpy(tr->velocity, tr->rate[i], (size_t)m * sizeof(double));
    memcpy(tr->acceleration, tr->accel[i], (size_t)m * sizeof(double));
    interpolate(tr, i, (t - tl[i]) / (tl[i + 1] - tl[i]));
    return i + 1 < tr->capacity ? 0 : -1;
}

/* -- LatestBefore -------------------------------------------------------------------- */

int lfd_latest_before_init(lfd_latest_before *lb, int dim, int capacity, double min_age,
                           double stamp_tolerance)
{
    if (dim < 1 || dim > LFD_TRACK_MAX_SIZE || capacity < 1 || capacity > LFD_LATEST_CAPACITY)
        return -1;
    memset(lb, 0, sizeof(*lb));
    lb->dim = dim;
    lb->capacity = capacity;
    lb->min_age = min_age;
    lb->stamp_tolerance = stamp_tolerance;
    lb->newest = -1;
    lb->last_stamp = NAN;
    for (int j = 0; j < capacity; j++)
        lb->t[j] = -INFINITY;
    return 0;
}

void lfd_latest_before_push(lfd_latest_before *lb, double stamp, const double *value)
{
    int i = lb->i;
    lb->t[i] = stamp;
    memmove(lb->v[i], value, (size_t)lb->dim * sizeof(double));
    lb->newest = i;
    lb->i = (i + 1) % lb->capacity;
    lb->n = lb->n + 1 < lb->capacity ? lb->n + 1 : lb->capacity;
}

const double *lfd_latest_before_get(lfd_latest_before *lb, double t)
{
    if (lb->newest < 0)
        return NULL;
    if (fabs(lb->t[lb->newest] - t) > lb->stamp_tolerance) {
        lb->has_last_stamp = 0;
        lb->last_stamp = NAN;
        return lb->v[lb->newest];
    }
    double limit = t - lb->min_age, best_t = -INFINITY;
    int best = -1;
    for (int j = 0; j < lb->n; j++) {
        double tj = lb->t[j];
        if (best_t < tj && tj <= limit) {
            best = j;
            best_t = tj;
        }
    }
    int j = best < 0 ? lb->newest : best;
    lb->has_last_stamp = 1;
    lb->last_stamp = lb->t[j];
    return lb->v[j];
}

double lfd_latest_before_newest_stamp(const lfd_latest_before *lb)
{
    return lb->newest < 0 ? -INFINITY : lb->t[lb->newest];
}

/* -- StreamWatchdog ------------------------------------------------------------------ */

void lfd_watchdog_init(lfd_watchdog *w, double timeout)
{
    w->timeout = timeout;
    w->active = 0;
    w->known_until = NAN;
}

void lfd_watchdog_feed(lfd_watchdog *w, double t_now, double newest_place)
{
    w->known_until = newest_place > t_now ? newest_place : t_now;   /* max(t_now, place) */
    w->active = 1;
}

int lfd_watchdog_expired(const lfd_watchdog *w, double t)
{
    return w->active && t - w->known_until > w->timeout;
}

void lfd_watchdog_stop(lfd_watchdog *w)
{
    w->active = 0;
}

/* -- ArrivalPlacer ------------------------------------------------------------------- */

void lfd_arrival_placer_init(lfd_arrival_placer *p, double ramp)
{
    memset(p, 0, sizeof(*p));
    p->ramp = ramp;
}

double lfd_arrival_place(lfd_arrival_placer *p, lfd_stream key, double t)
{
    if ((int)key < 0 || key >= LFD_STREAM_COUNT)
        return NAN;
    double ramp = p->ramp, stamp;
    double last = p->last[key];
    if (!p->has_last[key] || last > t + 2.0 * ramp) {
        stamp = t + ramp;
    } else {
        double a = (last > t ? last : t) + ramp, b = t + 2.0 * ramp;   /* min(max(..)) */
        stamp = b < a ? b : a;
    }
    p->has_last[key] = 1;
    p->last[key] = stamp;
    return stamp;
}

/* -- Reference ----------------------------------------------------------------------- */

static const double ZERO6[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};

void lfd_reference_init(lfd_reference *r, const double *k_default, const double *frame_out,
                        int arrival, double arrival_ramp, double max_extrapolation,
                        double max_gap, double stamp_tolerance, double timeout,
                        const double *frame_default)
{
    /* arrival timing: no extrapolation (jittered arrival intervals); stiffness never */
    double ex = arrival ? 0.0 : max_extrapolation;
    int cap = LFD_TRACK_CAPACITY;
    memset(r, 0, sizeof(*r));
    lfd_track_init(&r->pos, 3, 0, cap, ex, max_gap, stamp_tolerance);
    lfd_track_init(&r->quat, 4, 1, cap, ex, max_gap, stamp_tolerance);
    lfd_track_init(&r->wrench, 6, 0, cap, ex, max_gap, stamp_tolerance);
    lfd_track_init(&r->k, 36, 0, cap, 0.0, max_gap, stamp_tolerance);
    lfd_track_init(&r->frame, 4, 1, cap, ex, max_gap, stamp_tolerance);
    lfd_track_reset(&r->wrench, ZERO6);
    lfd_track_reset(&r->k, k_default);
    memmove(r->frame_out, frame_out, sizeof(r->frame_out));
    lfd_track_reset(&r->frame, frame_default ? frame_default : r->frame_out);
    r->arrival = arrival ? 1 : 0;
    lfd_arrival_placer_init(&r->placer, arrival_ramp);
    lfd_watchdog_init(&r->pose_watch, timeout);
    lfd_watchdog_init(&r->wrench_watch, timeout);
    lfd_watchdog_init(&r->frame_watch, timeout);
}

void lfd_reference_set_timeout(lfd_reference *r, double timeout)
{
    r->pose_watch.timeout = timeout;
    r->wrench_watch.timeout = timeout;
    r->frame_watch.timeout = timeout;
}

/* _place for one or two tracks (the status is the first's); late: counter of a setpoint
 * placed before it arrived, or NULL. */
static void place(lfd_reference *r, lfd_stream key, double stamp, lfd_track *tr0,
                  const double *v0, lfd_track *tr1, const double *v1, double t_now,
                  int64_t *late)
{
    if (r->arrival) {
        double at = lfd_arrival_place(&r->placer, key, t_now);
        lfd_track_push(tr0, at, v0, t_now);
        if (tr1)
            lfd_track_push(tr1, at, v1, t_now);
        return;
    }
    lfd_status status = lfd_track_push(tr0, stamp, v0, t_now);
    if (tr1)
        lfd_track_push(tr1, stamp, v1, t_now);
    if (status == LFD_RESTAMPED)
        r->restamped_setpoints += 1;
    else if (status == LFD_DROPPED)
        r->dropped_setpoints += 1;
    if (late && status != LFD_RESTAMPED && stamp < t_now)
        *late += 1;
}

/* newest_stamp of a track just pushed to (never None there). */
static double newest(const lfd_track *tr)
{
    return tr->t[tr->n - 1];
}

int lfd_reference_push_pose(lfd_reference *r, double stamp, const double *position,
                            const double *quaternion, double t_now)
{
    place(r, LFD_STREAM_POSE, stamp, &r->pos, position, &r->quat, quaternion, t_now,
          &r->late_setpoints);
    int started = !r->pose_watch.active;
    lfd_watchdog_feed(&r->pose_watch, t_now, newest(&r->pos));
    r->setpoints_pose += 1;
    return started;
}

void lfd_reference_push_wrench(lfd_reference *r, double stamp, const double *wrench,
                               double t_now)
{
    place(r, LFD_STREAM_WRENCH, stamp, &r->wrench, wrench, NULL, NULL, t_now, NULL);
    lfd_watchdog_feed(&r->wrench_watch, t_now, newest(&r->wrench));
}

void lfd_reference_push_frame(lfd_reference *r, double stamp, const double *quaternion,
                              double t_now)
{
    place(r, LFD_STREAM_FRAME, stamp, &r->frame, quaternion, NULL, NULL, t_now,
          &r->late_frames);
    lfd_watchdog_feed(&r->frame_watch, t_now, newest(&r->frame));
    r->setpoints_frame += 1;
}

void lfd_reference_push_stiffness(lfd_reference *r, const double *k, double t_now)
{
    if (r->arrival) {
        lfd_track_push(&r->k, lfd_arrival_place(&r->placer, LFD_STREAM_K, t_now), k, t_now);
        return;
    }
    /* at the newest pose's place while the pose streams, else at its arrival */
    double stamp = t_now;
    if (r->pose_watch.active)
        lfd_track_newest_stamp(&r->pos, &stamp);
    lfd_track_push(&r->k, stamp, k, t_now);
}

void lfd_reference_hold(lfd_reference *r, const double *position, const double *quaternion)
{
    lfd_track_reset(&r->pos, position);
    lfd_track_reset(&r->quat, quaternion);
    lfd_track_reset(&r->wrench, ZERO6);
    lfd_watchdog_stop(&r->pose_watch);
    lfd_watchdog_stop(&r->wrench_watch);
}

void lfd_reference_reset_frame(lfd_reference *r, const double *quaternion)
{
    lfd_track_reset(&r->frame, quaternion);
    memcpy(r->frame_out, r->frame.held, sizeof(r->frame_out));
    lfd_watchdog_stop(&r->frame_watch);
}

int lfd_reference_expire(lfd_reference *r, double t, const double *position,
                         const double *quaternion, double *tripped)
{
    int trip = 0;
    if (lfd_watchdog_expired(&r->pose_watch, t)) {
        trip = 1;
        if (tripped)
            *tripped = t - r->pose_watch.known_until;
        r->watchdog_trips += 1;
        lfd_reference_hold(r, position, quaternion);
    }
    if (lfd_watchdog_expired(&r->wrench_watch, t)) {
        lfd_watchdog_stop(&r->wrench_watch);
        lfd_track_reset(&r->wrench, ZERO6);
        r->wrench_timeouts += 1;
    }
    if (r->frame_watch.active) {
        lfd_track_sample(&r->frame, t);
        memcpy(r->frame_out, r->frame.value, sizeof(r->frame_out));
        if (lfd_watchdog_expired(&r->frame_watch, t)) {
            r->frame_timeouts += 1;
            lfd_reference_reset_frame(r, r->frame_out);
        }
    }
    return trip;
}

int lfd_reference_sample(lfd_reference *r, double t, double *twist, double *accel)
{
    int rc = 0;
    rc |= lfd_track_sample(&r->pos, t);
    rc |= lfd_track_sample(&r->quat, t);
    rc |= lfd_track_sample(&r->wrench, t);
    rc |= lfd_track_sample(&r->k, t);
    if (twist) {
        memcpy(twist, r->pos.velocity, 3 * sizeof(double));
        memcpy(twist + 3, r->quat.velocity, 3 * sizeof(double));
    }
    if (accel) {
        memcpy(accel, r->pos.acceleration, 3 * sizeof(double));
        memcpy(accel + 3, r->quat.acceleration, 3 * sizeof(double));
    }
    return rc ? -1 : 0;
}

/* -- for bindings ---------------------------------------------------------------------- */

size_t lfd_track_sizeof(void) { return sizeof(lfd_track); }
size_t lfd_latest_before_sizeof(void) { return sizeof(lfd_latest_before); }
size_t lfd_watchdog_sizeof(void) { return sizeof(lfd_watchdog); }
size_t lfd_arrival_placer_sizeof(void) { return sizeof(lfd_arrival_placer); }
size_t lfd_reference_sizeof(void) { return sizeof(lfd_reference); }
