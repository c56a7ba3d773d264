/* lfd_controller's 1 kHz path as a C thread on rcl (the ROS 2 C client library).
 *
 * Why: on rclpy each joint state costs the executor, the GIL and Python's share of the
 * tick; this thread waits on the joint-state and F/T subscriptions itself (rcl_wait),
 * takes the serialized messages, runs the tick (lfd_ros/core/control/csrc/tick.c: model,
 * reference, safety, the compiled law) and publishes the serialized torque command with
 * no Python and no GIL on the way. The rclpy node keeps everything that is not per tick:
 * parameters, the setpoint subscriptions (their values go into the tick's reference under
 * its mutex), services, the stats timer.
 *
 * The subscriptions and the publisher are created on the rclpy node's own rcl node
 * (``node.handle.pointer``), so the node's namespace and remappings apply as they do to
 * rclpy's; the message type supports come from rclpy's message classes (``_TYPE_SUPPORT``
 * capsules), so nothing here links against message libraries. rclpy must be imported
 * first: it loads librcl and the middleware this module links against.
 *
 * One mutex (priority inheritance) guards the tick's state: the thread holds it for a
 * tick, the Python methods for a push or a read. It is never held while waiting.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <pthread.h>
#include <stdatomic.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <rcl/error_handling.h>
#include <rcl/rcl.h>
#include <rmw/rmw.h>

#include "tick.h"

/* a result nobody can act on (teardown, a wake-up) */
#define IGNORE(call) do { int ret_ = (int)(call); (void)ret_; } while (0)

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static PyObject *rcl_failure(const char *what)
{
    PyErr_Format(PyExc_RuntimeError, "lfd_controller C tick: %s: %s", what,
                 rcl_get_error_string().str);
    rcl_reset_error();
    return NULL;
}

typedef struct {
    PyObject_HEAD
    PyObject *owner;                   /* the rclpy node handle (keeps the rcl node alive) */
    rcl_node_t *node;
    rcl_context_t *context;
    int io;                            /* 0: no topics (tests drive the tick directly) */
    rcl_subscription_t js_sub, ft_sub;
    int has_js, has_ft, has_pub, has_ws, has_gc;
    rcl_publisher_t cmd_pub;
    rcl_guard_condition_t wake;        /* a setpoint came, or stop */
    rcl_wait_set_t ws;
    rcl_serialized_message_t in_msg, cmd_msg;
    size_t cmd_data_offset;            /* byte offset of the command's first double */
    pthread_t thread;
    int thread_started;
    atomic_int running, setpoint_pending;
    atomic_long tid;
    pthread_mutex_t lock;
    lfd_ctl ctl;
    double tau[2 * NJ];                /* up to two commands of one call, in order */
    PyObject *keep;                    /* the config (the law's arrays, the model) */
    /* tick durations [s] (state in -> command published) and their end times [s, wall]:
     * a ring the thread writes and stats() drains */
    double *dur, *end;
    long ring_size;
    atomic_long ring_head;             /* written by the thread */
    long ring_tail;                    /* read under the GIL */
    long take_failures, publish_failures;
    int py_locked;                     /* the Python thread holds the mutex (lock()) */
} Controller;

/* The mutex from a Python method: not again while Python holds it through lock(). */
static void py_lock(Controller *self)
{
    if (!self->py_locked)
        pthread_mutex_lock(&self->lock);
}

static void py_unlock(Controller *self)
{
    if (!self->py_locked)
        pthread_mutex_unlock(&self->lock);
}

/* -- the command ------------------------------------------------------------------------ */
static void publish(Controller *self, const double *tau, double t_start)
{
    if (self->has_pub) {
        memcpy(self->cmd_msg.buffer + self->cmd_data_offset, tau, NJ * sizeof(double));
        if (rcl_publish_serialized_message(&self->cmd_pub, &self->cmd_msg, NULL) != RCL_RET_OK) {
            self->publish_failures++;
            rcl_reset_error();
        }
    }
    double t1 = wall_now();
    long h = atomic_load_explicit(&self->ring_head, memory_order_relaxed);
    self->dur[h % self->ring_size] = t1 - t_start;
    self->end[h % self->ring_size] = t1;
    atomic_store_explicit(&self->ring_head, h + 1, memory_order_release);
}

/* -- the thread ------------------------------------------------------------------------- */
static int take(Controller *self, rcl_subscription_t *sub)
{
    rmw_message_info_t info;
    rcl_ret_t ret = rcl_take_serialized_message(sub, &self->in_msg, &info, NULL);
    if (ret == RCL_RET_OK)
        return 1;
    if (ret != RCL_RET_SUBSCRIPTION_TAKE_FAILED)
        self->take_failures++;
    rcl_reset_error();
    return 0;
}

static void *loop(void *arg)
{
    Controller *self = (Controller *)arg;
    atomic_store(&self->tid, (long)syscall(SYS_gettid));
    while (atomic_load(&self->running)) {
        if (rcl_wait_set_clear(&self->ws) != RCL_RET_OK ||
            rcl_wait_set_add_subscription(&self->ws, &self->js_sub, NULL) != RCL_RET_OK ||
            (self->has_ft && rcl_wait_set_add_subscription(&self->ws, &self->ft_sub, NULL)
                                 != RCL_RET_OK) ||
            rcl_wait_set_add_guard_condition(&self->ws, &self->wake, NULL) != RCL_RET_OK) {
            rcl_reset_error();
            break;
        }
        rcl_ret_t ret = rcl_wait(&self->ws, RCL_MS_TO_NS(100));
        if (ret == RCL_RET_TIMEOUT)
            continue;
        if (ret != RCL_RET_OK) {
            rcl_reset_error();
            continue;
        }
        if (!atomic_load(&self->running))
            break;
        /* the F/T reading first: a tick deferred for it may run */
        if (self->has_ft && self->ws.subscriptions[1]) {
            while (take(self, &self->ft_sub)) {
                double t0 = wall_now();
                pthread_mutex_lock(&self->lock);
                int pub = lfd_ctl_ft(&self->ctl, self->in_msg.buffer,
                                     self->in_msg.buffer_length, t0, self->tau);
                pthread_mutex_unlock(&self->lock);
                for (int k = 0; k < pub; k++)
                    publish(self, self->tau + k * NJ, t0);
            }
        }
        if (atomic_exchange(&self->setpoint_pending, 0)) {
            double t0 = wall_now();
            pthread_mutex_lock(&self->lock);
            int pub = lfd_ctl_resume_setpoint(&self->ctl, t0, self->tau);
            pthread_mutex_unlock(&self->lock);
            for (int k = 0; k < pub; k++)
                publish(self, self->tau + k * NJ, t0);
        }
        if (self->ws.subscriptions[0]) {
            while (take(self, &self->js_sub)) {
                double t0 = wall_now();
                pthread_mutex_lock(&self->lock);
                int pub = lfd_ctl_state(&self->ctl, self->in_msg.buffer,
                                        self->in_msg.buffer_length, t0, self->tau);
                pthread_mutex_unlock(&self->lock);
                for (int k = 0; k < pub; k++)
                    publish(self, self->tau + k * NJ, t0);
            }
        }
    }
    return NULL;
}

/* -- construction ----------------------------------------------------------------------- */
static const rosidl_message_type_support_t *type_support(PyObject *capsule, const char *what)
{
    void *p = PyCapsule_GetPointer(capsule, NULL);
    if (!p) {
        PyErr_Format(PyExc_TypeError, "lfd_controller C tick: %s: not a message type support "
                     "capsule (msg_class._TYPE_SUPPORT)", what);
        return NULL;
    }
    return (const rosidl_message_type_support_t *)p;
}

static rmw_qos_profile_t qos_profile(int reliable, int depth)
{
    rmw_qos_profile_t q = rmw_qos_profile_default;
    q.history = RMW_QOS_POLICY_HISTORY_KEEP_LAST;
    q.depth = (size_t)depth;
    q.reliability = reliable ? RMW_QOS_POLICY_RELIABILITY_RELIABLE
                             : RMW_QOS_POLICY_RELIABILITY_BEST_EFFORT;
    q.durability = RMW_QOS_POLICY_DURABILITY_VOLATILE;
    return q;
}

/* -- the configuration from Python (lfd_ros/nodes/controller_rt.py config_for) ---------- */
static int get_f(PyObject *d, const char *key, double *out)
{
    PyObject *v = PyDict_GetItemString(d, key);
    if (!v) {
        PyErr_Format(PyExc_KeyError, "lfd_controller C tick config: %s missing", key);
        return -1;
    }
    *out = PyFloat_AsDouble(v);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int get_i(PyObject *d, const char *key, int *out)
{
    double v;
    if (get_f(d, key, &v) < 0)
        return -1;
    *out = (int)v;
    return 0;
}

/* n doubles of a float64 buffer (numpy array) under key into out, or its pointer */
static int get_a(PyObject *d, const char *key, double *out, int n, const double **ptr)
{
    PyObject *v = PyDict_GetItemString(d, key);
    Py_buffer b;
    if (!v) {
        PyErr_Format(PyExc_KeyError, "lfd_controller C tick config: %s missing", key);
        return -1;
    }
    if (PyObject_GetBuffer(v, &b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    int ok = b.len == (Py_ssize_t)(n * sizeof(double)) && b.format && strchr(b.format, 'd');
    if (ok && out)
        memcpy(out, b.buf, n * sizeof(double));
    if (ok && ptr)
        *ptr = (const double *)b.buf;   /* kept alive by the config dict (self->keep) */
    PyBuffer_Release(&b);
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "lfd_controller C tick config: %s: %d float64 expected",
                     key, n);
        return -1;
    }
    return 0;
}

static int get_p(PyObject *d, const char *key, void **out)
{
    PyObject *v = PyDict_GetItemString(d, key);
    if (!v) {
        PyErr_Format(PyExc_KeyError, "lfd_controller C tick model: %s missing", key);
        return -1;
    }
    *out = PyLong_AsVoidPtr(v);
    return PyErr_Occurred() ? -1 : 0;
}

static int configure(lfd_ctl *ctl, PyObject *d, PyObject *law, char *err, size_t err_size)
{
    lfd_ctl_config c;
    memset(&c, 0, sizeof(c));
    lfd_safety_params *sp = &c.safety;
    if (get_f(d, "dt_nominal", &c.dt_nominal) || get_f(d, "timeout", &c.timeout) ||
        get_f(d, "ft_sync_timeout", &c.ft_sync_timeout) ||
        get_f(d, "setpoint_sync_timeout", &c.setpoint_sync_timeout) ||
        get_i(d, "arrival", &c.arrival) || get_f(d, "arrival_ramp", &c.arrival_ramp) ||
        get_f(d, "max_extrapolation", &c.max_extrapolation) ||
        get_f(d, "max_gap", &c.max_gap) || get_f(d, "stamp_tolerance", &c.stamp_tolerance) ||
        get_a(d, "k_default", c.k_default, 36, NULL) ||
        get_a(d, "frame_default", c.frame_default, 4, NULL) ||
        get_i(d, "use_twist", &c.use_twist) ||
        get_f(d, "feedforward_cutoff", &c.feedforward_cutoff) ||
        get_i(d, "posture_initial", &c.posture_initial) || get_i(d, "ft_stream", &c.ft_stream) ||
        get_f(d, "tank_initial", &c.tank_initial) ||
        get_a(d, "k_initial", NULL, 36, &c.k_initial) || get_a(d, "pp", NULL, 36, &c.pp) ||
        get_f(d, "max_error", &sp->max_error) || get_f(d, "max_angle", &sp->max_angle) ||
        get_f(d, "max_speed", &sp->max_speed) ||
        get_f(d, "max_angular_speed", &sp->max_angular_speed) ||
        get_f(d, "max_accel", &sp->max_accel) ||
        get_f(d, "max_angular_accel", &sp->max_angular_accel) ||
        get_a(d, "q_lower", sp->q_lower, NJ, NULL) || get_a(d, "q_upper", sp->q_upper, NJ, NULL) ||
        get_a(d, "v_max", sp->v_max, NJ, NULL) || get_f(d, "joint_band", &sp->joint_band) ||
        get_f(d, "joint_repulsion", &sp->joint_repulsion) ||
        get_f(d, "joint_velocity_fraction", &sp->joint_velocity_fraction) ||
        get_f(d, "joint_damping", &sp->joint_damping) ||
        get_f(d, "joint_onset", &sp->joint_onset) ||
        get_a(d, "torque_limits", sp->torque_limits, NJ, NULL))
        return -1;
    sp->n = NJ;
    PyObject *names = PyDict_GetItemString(d, "joint_names");
    if (!names || !PyList_Check(names) || PyList_GET_SIZE(names) > LFD_CDR_MAX_JOINTS) {
        PyErr_SetString(PyExc_ValueError, "lfd_controller C tick config: joint_names: a list");
        return -1;
    }
    c.n_joints = (int)PyList_GET_SIZE(names);
    for (int i = 0; i < c.n_joints; i++)
        if (!(c.joint_names[i] = PyUnicode_AsUTF8(PyList_GET_ITEM(names, i))))
            return -1;
    PyObject *md = PyDict_GetItemString(d, "model");
    lfd_mjmodel mm;
    memset(&mm, 0, sizeof(mm));
    void *p;
    if (!md || !PyDict_Check(md)) {
        PyErr_SetString(PyExc_KeyError, "lfd_controller C tick config: model (a dict)");
        return -1;
    }
#define FN(field, key, type) if (get_p(md, key, &p)) return -1; mm.field = (type)p;
    FN(m, "m", const void *)
    FN(d, "d", void *)
    FN(kinematics, "mj_kinematics", lfd_mj_stage)
    FN(com_pos, "mj_comPos", lfd_mj_stage)
    FN(crb, "mj_crb", lfd_mj_stage)
    FN(com_vel, "mj_comVel", lfd_mj_stage)
    FN(rne, "mj_rne", lfd_mj_rne)
    FN(mul_m, "mj_mulM", lfd_mj_mul_m)
    FN(jac_body, "mj_jacBody", lfd_mj_jac_body)
    FN(qpos, "qpos", double *)
    FN(qvel, "qvel", double *)
    FN(xpos, "xpos", const double *)
    FN(xmat, "xmat", const double *)
#undef FN
    if (get_i(md, "body", &mm.body))
        return -1;
    if (!mm.m || !mm.d || !mm.kinematics || !mm.com_pos || !mm.crb || !mm.com_vel || !mm.rne ||
        !mm.mul_m || !mm.jac_body || !mm.qpos || !mm.qvel || !mm.xpos || !mm.xmat) {
        PyErr_SetString(PyExc_ValueError, "lfd_controller C tick model: a null address");
        return -1;
    }
    double **tab = PyCapsule_GetPointer(law, "lfd_law_table");
    if (!tab)
        return -1;
    return lfd_ctl_init(ctl, &c, tab, &mm, err, err_size);
}

static int set_count(PyObject *d, const char *key, long long v)
{
    PyObject *o = PyLong_FromLongLong(v);
    int rc = o ? PyDict_SetItemString(d, key, o) : -1;
    Py_XDECREF(o);
    return rc;
}

/* The tick's counters into d: its own, the reference's and the safety layer's tick-side
 * ones (the Python dicts' names), and its clock and events. */
static int counters(lfd_ctl *c, PyObject *d)
{
    for (int i = 0; i < CT_N; i++)
        if (set_count(d, lfd_ctl_counter_names[i], c->counts[i]) < 0)
            return -1;
    const lfd_reference *r = &c->ref;
    const lfd_safety *s = &c->safety;
    if (set_count(d, "setpoints_pose", r->setpoints_pose) < 0 ||
        set_count(d, "setpoints_frame", r->setpoints_frame) < 0 ||
        set_count(d, "restamped_setpoints", r->restamped_setpoints) < 0 ||
        set_count(d, "dropped_setpoints", r->dropped_setpoints) < 0 ||
        set_count(d, "late_setpoints", r->late_setpoints) < 0 ||
        set_count(d, "late_frames", r->late_frames) < 0 ||
        set_count(d, "watchdog_trips", r->watchdog_trips) < 0 ||
        set_count(d, "wrench_timeouts", r->wrench_timeouts) < 0 ||
        set_count(d, "frame_timeouts", r->frame_timeouts) < 0 ||
        set_count(d, "speed_limited_ticks", s->speed_limited_ticks) < 0 ||
        set_count(d, "clipped_pose_ticks", s->clipped_pose_ticks) < 0 ||
        set_count(d, "joint_limit_ticks", s->joint_limit_ticks) < 0 ||
        set_count(d, "events", c->events) < 0 ||
        set_count(d, "last_js_error", c->last_js_error) < 0 ||
        set_count(d, "started", c->started) < 0)
        return -1;
    c->events = 0;
    PyObject *v = c->has_t ? PyFloat_FromDouble(c->t_now) : (Py_INCREF(Py_None), Py_None);
    int rc = v ? PyDict_SetItemString(d, "t_now", v) : -1;
    Py_XDECREF(v);
    v = PyFloat_FromDouble(c->watchdog_past);
    rc |= v ? PyDict_SetItemString(d, "watchdog_past", v) : -1;
    Py_XDECREF(v);
    v = Py_BuildValue("[ddd]", c->m.tcp_position[0], c->m.tcp_position[1], c->m.tcp_position[2]);
    rc |= v ? PyDict_SetItemString(d, "tcp_position", v) : -1;
    Py_XDECREF(v);
    return rc;
}

static void ctl_dealloc(Controller *self);

/* Controller(config: dict, law_table: capsule, io: dict or None) -- see controller_rt.py */
static PyObject *ctl_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"config", "law", "io", NULL};
    PyObject *config, *law, *io = Py_None;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!O|O", kwlist, &PyDict_Type, &config, &law,
                                     &io))
        return NULL;
    Controller *self = (Controller *)type->tp_alloc(type, 0);
    if (!self)
        return NULL;
    pthread_mutexattr_t ma;
    pthread_mutexattr_init(&ma);
    pthread_mutexattr_setprotocol(&ma, PTHREAD_PRIO_INHERIT);
    pthread_mutex_init(&self->lock, &ma);
    pthread_mutexattr_destroy(&ma);
    char err[256] = "";
    Py_INCREF(config);
    self->keep = config;
    if (configure(&self->ctl, config, law, err, sizeof(err)) < 0) {
        if (!PyErr_Occurred())
            PyErr_Format(PyExc_ValueError, "lfd_controller C tick: %s", err);
        Py_DECREF(self);
        return NULL;
    }
    self->ring_size = 1 << 16;
    self->dur = PyMem_RawCalloc((size_t)self->ring_size, sizeof(double));
    self->end = PyMem_RawCalloc((size_t)self->ring_size, sizeof(double));
    if (!self->dur || !self->end) {
        Py_DECREF(self);
        return PyErr_NoMemory();
    }
    if (io == Py_None)
        return (PyObject *)self;
    /* io: node (int), context (int), owner, joint_state (topic, ts, reliable, depth),
     * ft (same or None), command (topic, ts, reliable, depth, template bytes, offset) */
    self->io = 1;
    PyObject *owner = PyDict_GetItemString(io, "owner");
    unsigned long long node_ptr, ctx_ptr;
    PyObject *js, *ft, *cmd;
    if (!owner || !(js = PyDict_GetItemString(io, "joint_state")) ||
        !(ft = PyDict_GetItemString(io, "ft")) || !(cmd = PyDict_GetItemString(io, "command"))) {
        PyErr_SetString(PyExc_KeyError, "io needs owner, node, context, joint_state, ft, command");
        Py_DECREF(self);
        return NULL;
    }
    node_ptr = PyLong_AsUnsignedLongLong(PyDict_GetItemString(io, "node"));
    ctx_ptr = PyLong_AsUnsignedLongLong(PyDict_GetItemString(io, "context"));
    if (PyErr_Occurred()) {
        Py_DECREF(self);
        return NULL;
    }
    Py_INCREF(owner);
    self->owner = owner;
    self->node = (rcl_node_t *)(uintptr_t)node_ptr;
    self->context = (rcl_context_t *)(uintptr_t)ctx_ptr;
    const char *topic;
    PyObject *ts;
    int reliable, depth;
    if (!PyArg_ParseTuple(js, "sOpi", &topic, &ts, &reliable, &depth))
        goto fail;
    const rosidl_message_type_support_t *t = type_support(ts, "joint_state");
    if (!t)
        goto fail;
    rcl_subscription_options_t so = rcl_subscription_get_default_options();
    so.qos = qos_profile(reliable, depth);
    self->js_sub = rcl_get_zero_initialized_subscription();
    if (rcl_subscription_init(&self->js_sub, self->node, t, topic, &so) != RCL_RET_OK) {
        rcl_failure("joint state subscription");
        goto fail;
    }
    self->has_js = 1;
    if (ft != Py_None) {
        if (!PyArg_ParseTuple(ft, "sOpi", &topic, &ts, &reliable, &depth))
            goto fail;
        if (!(t = type_support(ts, "ft")))
            goto fail;
        so = rcl_subscription_get_default_options();
        so.qos = qos_profile(reliable, depth);
        self->ft_sub = rcl_get_zero_initialized_subscription();
        if (rcl_subscription_init(&self->ft_sub, self->node, t, topic, &so) != RCL_RET_OK) {
            rcl_failure("F/T subscription");
            goto fail;
        }
        self->has_ft = 1;
    }
    const char *tmpl;
    Py_ssize_t tmpl_len, offset;
    if (!PyArg_ParseTuple(cmd, "sOpiy#n", &topic, &ts, &reliable, &depth, &tmpl, &tmpl_len,
                          &offset))
        goto fail;
    if (offset < 0 || (size_t)offset + NJ * sizeof(double) > (size_t)tmpl_len) {
        PyErr_SetString(PyExc_ValueError, "command template: data offset out of range");
        goto fail;
    }
    if (!(t = type_support(ts, "command")))
        goto fail;
    rcl_publisher_options_t po = rcl_publisher_get_default_options();
    po.qos = qos_profile(reliable, depth);
    self->cmd_pub = rcl_get_zero_initialized_publisher();
    if (rcl_publisher_init(&self->cmd_pub, self->node, t, topic, &po) != RCL_RET_OK) {
        rcl_failure("command publisher");
        goto fail;
    }
    self->has_pub = 1;
    rcutils_allocator_t alloc = rcutils_get_default_allocator();
    self->in_msg = rmw_get_zero_initialized_serialized_message();
    self->cmd_msg = rmw_get_zero_initialized_serialized_message();
    if (rmw_serialized_message_init(&self->in_msg, 4096, &alloc) != RMW_RET_OK ||
        rmw_serialized_message_init(&self->cmd_msg, (size_t)tmpl_len, &alloc) != RMW_RET_OK) {
        rcl_failure("serialized message buffers");
        goto fail;
    }
    memcpy(self->cmd_msg.buffer, tmpl, (size_t)tmpl_len);
    self->cmd_msg.buffer_length = (size_t)tmpl_len;
    self->cmd_data_offset = (size_t)offset;
    self->wake = rcl_get_zero_initialized_guard_condition();
    if (rcl_guard_condition_init(&self->wake, self->context,
                                 rcl_guard_condition_get_default_options()) != RCL_RET_OK) {
        rcl_failure("guard condition");
        goto fail;
    }
    self->has_gc = 1;
    self->ws = rcl_get_zero_initialized_wait_set();
    if (rcl_wait_set_init(&self->ws, 2, 1, 0, 0, 0, 0, self->context,
                          rcl_get_default_allocator()) != RCL_RET_OK) {
        rcl_failure("wait set");
        goto fail;
    }
    self->has_ws = 1;
    return (PyObject *)self;
fail:
    Py_DECREF(self);
    return NULL;
}

static void stop_thread(Controller *self)
{
    if (!self->thread_started)
        return;
    atomic_store(&self->running, 0);
    IGNORE(rcl_trigger_guard_condition(&self->wake));
    Py_BEGIN_ALLOW_THREADS
    pthread_join(self->thread, NULL);
    Py_END_ALLOW_THREADS
    self->thread_started = 0;
}

static void ctl_close(Controller *self)
{
    stop_thread(self);
    if (self->has_ws)
        IGNORE(rcl_wait_set_fini(&self->ws));
    if (self->has_gc)
        IGNORE(rcl_guard_condition_fini(&self->wake));
    if (self->has_js)
        IGNORE(rcl_subscription_fini(&self->js_sub, self->node));
    if (self->has_ft)
        IGNORE(rcl_subscription_fini(&self->ft_sub, self->node));
    if (self->has_pub)
        IGNORE(rcl_publisher_fini(&self->cmd_pub, self->node));
    if (self->io) {
        IGNORE(rmw_serialized_message_fini(&self->in_msg));
        IGNORE(rmw_serialized_message_fini(&self->cmd_msg));
    }
    rcl_reset_error();
    self->has_ws = self->has_gc = self->has_js = self->has_ft = self->has_pub = self->io = 0;
    Py_CLEAR(self->owner);
}

static void ctl_dealloc(Controller *self)
{
    ctl_close(self);
    Py_CLEAR(self->keep);
    PyMem_RawFree(self->dur);
    PyMem_RawFree(self->end);
    pthread_mutex_destroy(&self->lock);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* -- Python methods --------------------------------------------------------------------- */
static PyObject *m_start(Controller *self, PyObject *unused)
{
    (void)unused;
    if (!self->io) {
        PyErr_SetString(PyExc_RuntimeError, "start(): made without io (a test instance)");
        return NULL;
    }
    if (self->thread_started)
        Py_RETURN_NONE;
    atomic_store(&self->running, 1);
    pthread_attr_t attr;
    pthread_attr_init(&attr);
    /* a small stack: mlockall(MCL_ONFAULT) pins only what the loop touches */
    pthread_attr_setstacksize(&attr, 256 * 1024);
    int rc = pthread_create(&self->thread, &attr, loop, self);
    pthread_attr_destroy(&attr);
    if (rc) {
        PyErr_Format(PyExc_RuntimeError, "lfd_controller C tick: pthread_create: %d", rc);
        return NULL;
    }
    self->thread_started = 1;
    Py_BEGIN_ALLOW_THREADS
    while (atomic_load(&self->tid) == 0)
        usleep(100);
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

static PyObject *m_close(Controller *self, PyObject *unused)
{
    (void)unused;
    ctl_close(self);
    Py_RETURN_NONE;
}

static PyObject *m_tid(Controller *self, void *closure)
{
    (void)closure;
    return PyLong_FromLong(atomic_load(&self->tid));
}

/* state(bytes, wall), ft(bytes, wall), resume(wall) -> the commands published, a list of
 * 7-torque lists: the tick driven directly (tests; without the thread) */
static PyObject *commands(Controller *self, int pub)
{
    PyObject *out = PyList_New(pub);
    for (int k = 0; out && k < pub; k++) {
        PyObject *tau = PyList_New(NJ);
        if (!tau) {
            Py_CLEAR(out);
            break;
        }
        for (int i = 0; i < NJ; i++)
            PyList_SET_ITEM(tau, i, PyFloat_FromDouble(self->tau[k * NJ + i]));
        PyList_SET_ITEM(out, k, tau);
    }
    return out;
}

static PyObject *drive(Controller *self, PyObject *args, int which)
{
    Py_buffer b;
    double wall;
    if (!PyArg_ParseTuple(args, "y*d", &b, &wall))
        return NULL;
    if (self->thread_started) {
        PyBuffer_Release(&b);
        PyErr_SetString(PyExc_RuntimeError, "the thread runs the tick");
        return NULL;
    }
    py_lock(self);
    int pub = which == 0 ? lfd_ctl_state(&self->ctl, b.buf, (size_t)b.len, wall, self->tau)
                         : lfd_ctl_ft(&self->ctl, b.buf, (size_t)b.len, wall, self->tau);
    py_unlock(self);
    PyBuffer_Release(&b);
    return commands(self, pub);
}

static PyObject *m_state(Controller *self, PyObject *args) { return drive(self, args, 0); }
static PyObject *m_ft(Controller *self, PyObject *args) { return drive(self, args, 1); }

static PyObject *m_resume(Controller *self, PyObject *args)
{
    double wall;
    if (!PyArg_ParseTuple(args, "d", &wall))
        return NULL;
    py_lock(self);
    int pub = lfd_ctl_resume_setpoint(&self->ctl, wall, self->tau);
    py_unlock(self);
    return commands(self, pub);
}

/* push(kind, stamp, values, wall) -> status: a setpoint into the tick's reference */
static PyObject *m_push(Controller *self, PyObject *args)
{
    int kind;
    double stamp, wall;
    Py_buffer b;
    if (!PyArg_ParseTuple(args, "idy*d", &kind, &stamp, &b, &wall))
        return NULL;
    if (b.len % 8 || b.len > 36 * 8) {
        PyBuffer_Release(&b);
        PyErr_SetString(PyExc_ValueError, "push: values must be float64, at most 36");
        return NULL;
    }
    py_lock(self);
    int status = lfd_ctl_push(&self->ctl, kind, stamp, (const double *)b.buf,
                              (int)(b.len / 8), wall);
    py_unlock(self);
    PyBuffer_Release(&b);
    if (status < 0) {
        PyErr_Format(PyExc_ValueError, "push: setpoint kind %d with %zd values", kind,
                     b.len / 8);
        return NULL;
    }
    if (status & LFD_PUSH_WAKE) {
        atomic_store(&self->setpoint_pending, 1);
        if (self->has_gc)
            IGNORE(rcl_trigger_guard_condition(&self->wake));
    }
    return PyLong_FromLong(status & ~LFD_PUSH_WAKE);
}

/* command(name, values) -> None: a runtime change (selection, gains, timeout, frame, reflex,
 * hold) applied between two ticks */
static PyObject *m_command(Controller *self, PyObject *args)
{
    const char *name;
    Py_buffer b;
    if (!PyArg_ParseTuple(args, "sy*", &name, &b))
        return NULL;
    py_lock(self);
    int rc = lfd_ctl_command(&self->ctl, name, (const double *)b.buf, (int)(b.len / 8));
    py_unlock(self);
    PyBuffer_Release(&b);
    if (rc < 0) {
        PyErr_Format(PyExc_ValueError, "command %s: unknown or wrong size", name);
        return NULL;
    }
    Py_RETURN_NONE;
}

/* stats() -> (counters dict, durations list [s], end times list [s]) since the last call */
static PyObject *m_stats(Controller *self, PyObject *unused)
{
    (void)unused;
    PyObject *d = PyDict_New();
    if (!d)
        return NULL;
    py_lock(self);
    int rc = counters(&self->ctl, d);
    py_unlock(self);
    if (rc < 0) {
        Py_DECREF(d);
        return NULL;
    }
    PyObject *v = PyLong_FromLong(self->take_failures);
    PyDict_SetItemString(d, "take_failures", v);
    Py_XDECREF(v);
    v = PyLong_FromLong(self->publish_failures);
    PyDict_SetItemString(d, "publish_failures", v);
    Py_XDECREF(v);
    long head = atomic_load_explicit(&self->ring_head, memory_order_acquire);
    long tail = self->ring_tail;
    if (head - tail > self->ring_size)
        tail = head - self->ring_size;
    PyObject *dur = PyList_New(head - tail), *end = PyList_New(head - tail);
    if (!dur || !end) {
        Py_XDECREF(dur);
        Py_XDECREF(end);
        Py_DECREF(d);
        return NULL;
    }
    for (long i = tail; i < head; i++) {
        PyList_SET_ITEM(dur, i - tail, PyFloat_FromDouble(self->dur[i % self->ring_size]));
        PyList_SET_ITEM(end, i - tail, PyFloat_FromDouble(self->end[i % self->ring_size]));
    }
    self->ring_tail = head;
    return Py_BuildValue("(NNN)", d, dur, end);
}

/* lock() / unlock(): hold the tick's mutex while Python changes the law's arrays in place
 * (runtime parameters); the thread waits between two ticks meanwhile. */
static PyObject *m_lock(Controller *self, PyObject *unused)
{
    (void)unused;
    if (self->py_locked) {
        PyErr_SetString(PyExc_RuntimeError, "lock(): already held");
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    pthread_mutex_lock(&self->lock);
    Py_END_ALLOW_THREADS
    self->py_locked = 1;
    Py_RETURN_NONE;
}

static PyObject *m_unlock(Controller *self, PyObject *unused)
{
    (void)unused;
    if (!self->py_locked)
        Py_RETURN_NONE;
    self->py_locked = 0;
    pthread_mutex_unlock(&self->lock);
    Py_RETURN_NONE;
}

static PyObject *m_started(Controller *self, void *closure)
{
    (void)closure;
    return PyBool_FromLong(self->ctl.started);   /* a plain read: set once, never reset */
}

static PyMethodDef ctl_methods[] = {
    {"lock", (PyCFunction)m_lock, METH_NOARGS, "Hold the tick's mutex (between two ticks)."},
    {"unlock", (PyCFunction)m_unlock, METH_NOARGS, "Release it."},
    {"start", (PyCFunction)m_start, METH_NOARGS, "Start the tick thread."},
    {"close", (PyCFunction)m_close, METH_NOARGS,
     "Stop the thread and destroy the subscriptions and the publisher (before the node)."},
    {"state", (PyCFunction)m_state, METH_VARARGS,
     "state(serialized JointState, wall [s]) -> commands (without the thread)."},
    {"ft", (PyCFunction)m_ft, METH_VARARGS,
     "ft(serialized WrenchStamped, wall [s]) -> commands (without the thread)."},
    {"resume", (PyCFunction)m_resume, METH_VARARGS,
     "resume(wall [s]) -> commands: a tick deferred for a setpoint (without the thread)."},
    {"push", (PyCFunction)m_push, METH_VARARGS,
     "push(kind, stamp [s], float64 values, wall [s]) -> status of the setpoint."},
    {"command", (PyCFunction)m_command, METH_VARARGS, "command(name, float64 values)."},
    {"stats", (PyCFunction)m_stats, METH_NOARGS,
     "(counters, tick durations [s], their end times [s]) since the last call."},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef ctl_getset[] = {
    {"tid", (getter)m_tid, NULL, "Linux thread id of the tick thread (0 before start).", NULL},
    {"started", (getter)m_started, NULL, "A joint state was ticked (setpoints are taken).", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject ControllerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lfd_ros.ros._rtcontroller.Controller",
    .tp_basicsize = sizeof(Controller),
    .tp_dealloc = (destructor)ctl_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "lfd_controller's tick as a C thread on rcl (see lfd_ros/ros/_rtcontroller.c).",
    .tp_methods = ctl_methods,
    .tp_getset = ctl_getset,
    .tp_new = ctl_new,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rtcontroller",
    "lfd_controller's 1 kHz tick as a C thread on rcl (the Python tick is its reference).", -1,
    NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__rtcontroller(void)
{
    if (PyType_Ready(&ControllerType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&module);
    if (!m)
        return NULL;
    Py_INCREF(&ControllerType);
    if (PyModule_AddObject(m, "Controller", (PyObject *)&ControllerType) < 0 ||
        PyModule_AddIntConstant(m, "POSE", LFD_SP_POSE) < 0 ||
        PyModule_AddIntConstant(m, "WRENCH", LFD_SP_WRENCH) < 0 ||
        PyModule_AddIntConstant(m, "STIFFNESS", LFD_SP_STIFFNESS) < 0 ||
        PyModule_AddIntConstant(m, "FRAME", LFD_SP_FRAME) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
