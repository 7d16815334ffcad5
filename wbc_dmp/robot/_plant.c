/*
 * The plant's per-step arithmetic around pinocchio.aba, compiled: the drive saturation of a new
 * command and the semi-implicit Euler step with the limit check (plant.py).
 *
 * The numpy code in plant.py is the reference: this file does the same element-wise operations in
 * the same order on the plant's own preallocated buffers (bound once), so the two paths give the
 * same numbers bit for bit; tests/test_plant_compiled.py holds them against each other. Everything
 * that is not arithmetic (the braking command, friction, RK4, the record of violations and
 * saturations) stays in Python.
 *
 *   Kernel(q, v, tmp, z, z_mid, z_half, z_tmp, tau_max, neg_tau_max, tau_cmd, tau_applied)
 *   .command(tau) -> int      Plant.set_torque's arithmetic: 0 (tau * tau not finite: nothing
 *                             written), 1 (held as it is) or 2 (clipped to +-tau_max somewhere)
 *   .euler(a, dt) -> bool     a *= dt; v += a; q += v dt; then whether |z - z_mid| <= z_half
 *                             everywhere (False for NaN), z_tmp = |z - z_mid| - z_half
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "../_avx.h" /* CLEAR_UPPER(), DETECT_AVX(): see there */
#include "../_float64.h" /* native_float64, dmin / dmax: see there */

#define MAXN 64

typedef struct {
    PyObject_HEAD
    PyObject *keep;
    int n;
    double *q, *v, *tmp, *z, *z_mid, *z_half, *z_tmp, *tau_max, *neg_tau_max, *cmd, *applied;
} Kernel;

/* a native float64 buffer of n elements: data pointer and stride in elements (writable,
   C-contiguous when bound; any whole-element stride for a per-call argument) */
static int
get(PyObject *o, Py_ssize_t n, int bound, double **p, Py_ssize_t *stride, const char *name)
{
    Py_buffer b;
    int flags = PyBUF_FORMAT | PyBUF_STRIDES | (bound ? (PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) : 0);
    if (PyObject_GetBuffer(o, &b, flags) < 0)
        return -1;
    int ok = native_float64(&b) && b.ndim == 1 && b.shape[0] == n;
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s: expected a native float64 array of shape (%zd,)", name, n);
        PyBuffer_Release(&b);
        return -1;
    }
    *p = (double *)b.buf;
    if (stride != NULL)
        *stride = b.strides[0] / 8;
    PyBuffer_Release(&b); /* bound arrays are kept alive by Kernel.keep; numpy buffers do not move */
    return 0;
}

static void
Kernel_dealloc(Kernel *self)
{
    Py_XDECREF(self->keep);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int
Kernel_init(Kernel *self, PyObject *args, PyObject *kwds)
{
    (void)kwds;
    if (self->keep != NULL) {
        PyErr_SetString(PyExc_TypeError, "Kernel is already bound to its buffers");
        return -1;
    }
    if (!PyTuple_Check(args) || PyTuple_GET_SIZE(args) != 11) {
        PyErr_SetString(PyExc_TypeError,
                        "Kernel(q, v, tmp, z, z_mid, z_half, z_tmp, tau_max, neg_tau_max, tau_cmd, tau_applied)");
        return -1;
    }
    Py_buffer b;
    if (PyObject_GetBuffer(PyTuple_GET_ITEM(args, 0), &b, PyBUF_ND) < 0)
        return -1;
    Py_ssize_t n = b.ndim == 1 ? b.shape[0] : 0;
    PyBuffer_Release(&b);
    if (n < 1 || n > MAXN) {
        PyErr_Format(PyExc_ValueError, "q: expected 1 to %d joints", MAXN);
        return -1;
    }
    static const char *names[11] = {"q",      "v",       "tmp",         "z",       "z_mid",      "z_half",
                                    "z_tmp",  "tau_max", "neg_tau_max", "tau_cmd", "tau_applied"};
    const Py_ssize_t len[11] = {n, n, n, 2 * n, 2 * n, 2 * n, 2 * n, n, n, n, n};
    double *p[11];
    for (int i = 0; i < 11; i++)
        if (get(PyTuple_GET_ITEM(args, i), len[i], 1, &p[i], NULL, names[i]) < 0)
            return -1;
    if (p[0] != p[3] || p[1] != p[3] + n) {
        PyErr_SetString(PyExc_ValueError, "q, v: expected the two halves of z");
        return -1;
    }
    self->n = (int)n;
    self->q = p[0];
    self->v = p[1];
    self->tmp = p[2];
    self->z = p[3];
    self->z_mid = p[4];
    self->z_half = p[5];
    self->z_tmp = p[6];
    self->tau_max = p[7];
    self->neg_tau_max = p[8];
    self->cmd = p[9];
    self->applied = p[10];
    Py_INCREF(args);
    self->keep = args;
    return 0;
}

static int
ready(const Kernel *self)
{
    CLEAR_UPPER();
    if (self->keep == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Kernel is not bound to its buffers (__init__ did not complete)");
        return 0;
    }
    return 1;
}

static PyObject *
Kernel_command(Kernel *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 1) {
        PyErr_SetString(PyExc_TypeError, "command(tau)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    const int n = self->n;
    double *tau;
    Py_ssize_t st;
    if (get(args[0], n, 0, &tau, &st, "tau") < 0)
        return NULL;
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += tau[i * st] * tau[i * st];
    if (!isfinite(s))
        return PyLong_FromLong(0);
    int clipped = 0;
    for (int i = 0; i < n; i++) {
        double c = dmax(dmin(tau[i * st], self->tau_max[i]), self->neg_tau_max[i]);
        clipped |= c != tau[i * st];
        self->cmd[i] = c;
        self->applied[i] = c;
    }
    return PyLong_FromLong(clipped ? 2 : 1);
}

static PyObject *
Kernel_euler(Kernel *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "euler(a, dt)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    const int n = self->n;
    double *a;
    Py_ssize_t st;
    if (get(args[0], n, 0, &a, &st, "a") < 0)
        return NULL;
    double dt = PyFloat_AsDouble(args[1]);
    if (dt == -1.0 && PyErr_Occurred())
        return NULL;
    double *q = self->q, *v = self->v, *tmp = self->tmp;
    for (int i = 0; i < n; i++) { /* a *= dt; v += a; tmp = v dt; q += tmp */
        double ai = a[i * st] * dt;
        a[i * st] = ai;
        v[i] = v[i] + ai;
        tmp[i] = v[i] * dt;
        q[i] = q[i] + tmp[i];
    }
    int ok = 1;
    for (int i = 0; i < 2 * n; i++) { /* w = |z - z_mid| - z_half; w.max() <= 0 */
        double w = fabs(self->z[i] - self->z_mid[i]) - self->z_half[i];
        self->z_tmp[i] = w;
        ok &= w <= 0.0; /* false for NaN */
    }
    return PyBool_FromLong(ok);
}

static PyMethodDef Kernel_methods[] = {
    {"command", (PyCFunction)(void (*)(void))Kernel_command, METH_FASTCALL,
     "command(tau) -> 0 (not finite), 1 (held as given) or 2 (clipped)"},
    {"euler", (PyCFunction)(void (*)(void))Kernel_euler, METH_FASTCALL,
     "euler(a, dt) -> within limits: one semi-implicit Euler step from the acceleration a"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "wbc_dmp.robot._plant.Kernel",
    .tp_basicsize = sizeof(Kernel),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The plant's per-step arithmetic on its bound buffers (see plant.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernel_init,
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_methods = Kernel_methods,
};

static struct PyModuleDef plant_module = {PyModuleDef_HEAD_INIT, "_plant",
                                          "Compiled per-step arithmetic of the simulated arm.", -1, NULL,
                                          NULL, NULL, NULL, NULL};

PyMODINIT_FUNC
PyInit__plant(void)
{
    DETECT_AVX();
    if (PyType_Ready(&KernelType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&plant_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&KernelType);
    if (PyModule_AddObject(m, "Kernel", (PyObject *)&KernelType) < 0) {
        Py_DECREF(&KernelType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
