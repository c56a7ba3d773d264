/* Python entry points of the compiled law tick (csrc/law.c): compute() and Workspace.
 *
 * No numpy C-API: arrays arrive through the buffer protocol (float64, C-contiguous),
 * their sizes are checked on every call (compute) or once (Workspace). The tick itself,
 * shared with lfd_controller's C tick thread, is csrc/law.c; the numpy reference is
 * lfd_ros.core.control.law (test_control_law.py checks the two against each other).
 *
 * compute() returns 0 (torque in tau_out, limited, state advanced) or 1 (the raw torque
 * was not finite or a factorisation failed: nothing limited, the Python caller runs the
 * fallback path of the reference).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "csrc/law.h"

#define MAXB 48

typedef struct {
    Py_buffer views[MAXB];
    int n;
} Buffers;

static void release(Buffers *b)
{
    for (int i = 0; i < b->n; i++)
        PyBuffer_Release(&b->views[i]);
    b->n = 0;
}

/* float64 pointer to a C-contiguous buffer of exactly `count` doubles, or NULL. */
static double *buf(Buffers *b, PyObject *obj, Py_ssize_t count, int writable,
                   const char *name)
{
    if (b->n >= MAXB) {
        PyErr_SetString(PyExc_RuntimeError, "_fastlaw: too many buffers");
        return NULL;
    }
    Py_buffer *v = &b->views[b->n];
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, v, flags) < 0)
        return NULL;
    b->n++;
    const char *f = v->format;
    int is_double = f && ((f[0] == 'd' && f[1] == 0) ||
                          ((f[0] == '<' || f[0] == '=' || f[0] == '@') && f[1] == 'd' && f[2] == 0));
    if (!is_double || v->itemsize != 8 || v->len != count * 8) {
        PyErr_Format(PyExc_ValueError, "_fastlaw: %s must hold %zd float64 values", name,
                     count);
        return NULL;
    }
    return (double *)v->buf;
}

static const struct { const char *name; Py_ssize_t size; int writable; } ARGS[A_N] = {
    {"cfg", C_N, 0}, {"sc", S_N, 1}, {"selection", 6, 0}, {"force_damping", 6, 0},
    {"kp", 6, 0}, {"ki", 6, 0}, {"integral_limit", 6, 0}, {"contact_threshold", 6, 0},
    {"kn", NJ, 0}, {"dn", NJ, 0}, {"q_null", NJ, 0}, {"torque_limits", NJ, 0},
    {"fric_c", NJ, 0}, {"fric_v", NJ, 0}, {"approach_speed", 6, 0}, {"df_floor", 6, 0},
    {"k", 36, 1}, {"integral", 6, 1}, {"filter_y", 6, 1}, {"tau_prev", NJ, 1},
    {"damping", 36, 1}, {"frame", 4, 0}, {"frame_prev", 4, 1}, {"q", NJ, 0}, {"dq", NJ, 0}, {"jacobian", 6 * NJ, 0},
    {"mass_matrix", NJ * NJ, 0}, {"nonlinear", NJ, 0}, {"gravity", NJ, 0},
    {"position", 3, 0}, {"quaternion", 4, 0}, {"position_d", 3, 0},
    {"quaternion_d", 4, 0}, {"wrench_d", 6, 0}, {"stiffness_d", 36, 0},
    {"wrench_meas", 6, 0}, {"twist_d", 6, 0}, {"accel_d", 6, 0}, {"tau_out", NJ, 1},
};

/* Acquire the buffers of args[0..A_N-1] (None allowed for twist / accel) into ``a``. */
static int acquire(Buffers *b, PyObject *const *args, double **a)
{
    for (int i = 0; i < A_N; i++) {
        if ((i == A_TWIST || i == A_ACCEL) && args[i] == Py_None) {
            a[i] = NULL;
            continue;
        }
        a[i] = buf(b, args[i], ARGS[i].size, ARGS[i].writable, ARGS[i].name);
        if (!a[i])
            return -1;
    }
    return 0;
}

/* compute(cfg, sc, s, force_damping, kp, ki, ilim, thr, kn, dn, q_null, limits, fric_c,
 *         fric_v, approach_speed, df_floor,                       -- configuration
 *         k, integral, filt_y, tau_prev, damping, frame, frame_prev  -- state
 *         q, dq, J, M, nle, g, pos, quat, pos_d, quat_d, wrench_d, K_d, wrench_meas,
 *         twist_d or None, accel_d or None, tau_out, dt) -> int
 */
static PyObject *compute(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != A_N + 1) {
        PyErr_Format(PyExc_TypeError, "_fastlaw.compute: %d arguments, got %zd", A_N + 1,
                     nargs);
        return NULL;
    }
    double dt = PyFloat_AsDouble(args[A_N]);
    if (dt == -1.0 && PyErr_Occurred())
        return NULL;
    Buffers b = {.n = 0};
    double *a[A_N];
    if (acquire(&b, args, a) < 0) {
        release(&b);
        return NULL;
    }
    int status = lfd_law_tick(a, dt);
    release(&b);
    return PyLong_FromLong(status);
}

/* Workspace: the same arrays bound once (a 1 kHz caller whose arrays never move), so a
 * tick costs no buffer acquisition: Workspace(*arrays).compute(dt, twist, accel). */
typedef struct {
    PyObject_HEAD
    Buffers b;
    double *a[A_N];
    double *twist, *accel;
} Workspace;

static void ws_dealloc(Workspace *self)
{
    release(&self->b);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *ws_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{
    (void)kwds;
    if (!PyTuple_Check(args) || PyTuple_GET_SIZE(args) != A_N) {
        PyErr_Format(PyExc_TypeError, "_fastlaw.Workspace: %d arrays", A_N);
        return NULL;
    }
    Workspace *self = (Workspace *)type->tp_alloc(type, 0);
    if (!self)
        return NULL;
    self->b.n = 0;
    if (acquire(&self->b, &PyTuple_GET_ITEM(args, 0), self->a) < 0) {
        Py_DECREF(self);
        return NULL;
    }
    self->twist = self->a[A_TWIST];
    self->accel = self->a[A_ACCEL];
    return (PyObject *)self;
}

/* compute(dt, use_twist, use_accel) -> int */
static PyObject *ws_compute(Workspace *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "Workspace.compute(dt, use_twist, use_accel)");
        return NULL;
    }
    double dt = PyFloat_AsDouble(args[0]);
    if (dt == -1.0 && PyErr_Occurred())
        return NULL;
    self->a[A_TWIST] = PyObject_IsTrue(args[1]) ? self->twist : NULL;
    self->a[A_ACCEL] = PyObject_IsTrue(args[2]) ? self->accel : NULL;
    return PyLong_FromLong(lfd_law_tick(self->a, dt));
}

/* table() -> capsule "lfd_law_table" of the bound array table (double *[A_N]), for
 * lfd_controller's C tick (lfd_ros/ros/_rtcontroller.c); valid while this Workspace
 * lives (the caller keeps a reference). */
static PyObject *ws_table(Workspace *self, PyObject *unused)
{
    (void)unused;
    self->a[A_TWIST] = self->twist;
    self->a[A_ACCEL] = self->accel;
    return PyCapsule_New(self->a, "lfd_law_table", NULL);
}

static PyMethodDef ws_methods[] = {
    {"compute", (PyCFunction)(void (*)(void))ws_compute, METH_FASTCALL,
     "compute(dt, use_twist, use_accel): one tick on the bound arrays."},
    {"table", (PyCFunction)ws_table, METH_NOARGS,
     "Capsule of the bound array table (for lfd_controller's C tick)."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject WorkspaceType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lfd_ros.core.control._fastlaw.Workspace",
    .tp_basicsize = sizeof(Workspace),
    .tp_dealloc = (destructor)ws_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The arrays of one HybridForceImpedanceLaw tick, bound once.",
    .tp_methods = ws_methods,
    .tp_new = ws_new,
};

static PyObject *layout(PyObject *self, PyObject *unused)
{
    (void)self;
    (void)unused;
    /* the positional arrays of compute() / Workspace(), from the ARGS table */
    PyObject *args = PyTuple_New(A_N);
    if (!args)
        return NULL;
    for (int i = 0; i < A_N; i++) {
        PyObject *name = PyUnicode_FromString(ARGS[i].name);
        if (!name) {
            Py_DECREF(args);
            return NULL;
        }
        PyTuple_SET_ITEM(args, i, name);
    }
    return Py_BuildValue(
        "{s:(sssssssssssssssss),s:(ssssssss),s:(ssss),s:N}",
        "cfg", "zeta", "cutoff", "rate", "fric_eps", "fric_vel_eps", "tank_max", "tank_min",
        "regularization", "coriolis", "gravity", "reference_velocity_damping",
        "acceleration_feedforward", "friction_approach", "friction_mode", "any_s",
        "any_friction", "end",
        "sc", "tank", "filter_initialized", "has_prev", "freeze", "tank_fraction",
        "n_limited", "tank_scaled", "frame_scale",
        "friction_modes", "torque", "velocity", "reference", "blend", "args", args);
}

static PyMethodDef methods[] = {
    {"compute", (PyCFunction)(void (*)(void))compute, METH_FASTCALL,
     "One tick of HybridForceImpedanceLaw (see lfd_ros/core/control/_fastlaw.c)."},
    {"layout", layout, METH_NOARGS,
     "Names of the cfg / sc slots, the friction modes and compute()'s arrays, in order."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_fastlaw",
    "Compiled tick of lfd_ros.core.control.law (checked against the numpy reference).", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__fastlaw(void)
{
    if (PyType_Ready(&WorkspaceType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&module);
    if (!m)
        return NULL;
    Py_INCREF(&WorkspaceType);
    if (PyModule_AddObject(m, "Workspace", (PyObject *)&WorkspaceType) < 0) {
        Py_DECREF(&WorkspaceType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
