/*
 * The per-tick arithmetic of the TSID controller around Pinocchio and ProxQP, compiled.
 *
 * The numpy implementation in tsid.py / limits.py / pid.py is the reference: this file
 * computes exactly the same quantities (same formulas, same order of the min/max/clip
 * operations, sums in a different order) on the same preallocated buffers, so that one
 * control tick is a handful of calls instead of about thirty small numpy calls, whose
 * per-call overhead (0.3-0.8 us each) dominated the tick. tests/test_control_glue.py holds
 * the two paths against each other.
 *
 *   Glue(n, buffers...)      binds the controller's buffers once (pointers kept, arrays kept alive)
 *   .state(q, v) -> int      z = [q; v; 1]; 4 (HOLD) if not finite; joint acceleration bounds
 *                            (limits.JointAccelerationBounds.compute_stacked); 1 if lo > hi somewhere
 *   .task(J, jdv, p, ref)    tool velocity, Cartesian PID (pid.CartesianPid.update_stacked) and the
 *                 -> int     stacked residual; 3 (BRAKE) if the reference or the residual is not finite
 *   .qp_data(J)              A = [W^1/2 J; w_q^1/2 I], H = A^T A, g = A^T r, l/u = -+tau_max - h
 *   .task_qp(J, jdv, p, ref, R, dt, ori)   orientation (ori >= 0: hold_only + 2 tracking), task, then
 *                            qp_data when it returned 0: one call (no stage timers); 5 near a half turn
 *   .decode(tau) -> bool     tau = M x + h, clipped to +-tau_max; False (tau untouched by the clip)
 *                            if not finite
 *   .bind_orientation(...)   binds the orientation task's buffers (tsid.TsidController._orientation_task)
 *   command(ref, nxt, inv_dt, cmd, safe, tick_ff[, ori_cmd, ori_nxt]) -> int    (module function)
 *                            the closed loop's command from two DMP references (sim/runner.py)
 *   .orientation_target(ref) -> int   TsidController.set_orientation_target's arithmetic
 *   .orientation(J, R, dt, hold_only, tracking) -> int
 *                            tool twist J v, R_err = R_ref R^T, e = log3(R_err) (Pinocchio's log3,
 *                            nominal branch) and the orientation PID into a_task[3:]; 1 (nothing
 *                            written but the twist and R_err) when cos of R_err's angle is within
 *                            6e-6 of -1 (~3.5e-3 rad of a half turn), where the caller's numpy path
 *                            (Pinocchio's singular branch) runs
 *
 * Per-tick arguments may be strided (Pinocchio returns column-major matrices); the bound
 * buffers are the controller's own C-contiguous float64 arrays, except M, h (Pinocchio's
 * data.M, data.nle) and x (ProxQP's results.x), which are read through their strides.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define MAXN 32
/* the reference bound: |x_ref - x| (m), |xd_ref - xd| (m/s), |xdd_ref| (m/s^2) beyond these is a
 * fault (BRAKE), as a non-finite reference is; = wbc_dmp.control.pid.REF_BOUND (a test keeps them equal).
 * Within them ProxQP solves in a few iterations; far beyond (1e6 and up) it spends its whole budget. */
static const double REF_BOUND[3] = {10.0, 100.0, 1000.0};

#include "../_avx.h" /* CLEAR_UPPER(), DETECT_AVX(): see there */
#include "../_float64.h" /* float64 buffers, dmin / dmax, scaled_hypot: see there */

typedef struct {
    double *p;
    Py_ssize_t s0, s1; /* strides in elements */
} View;

typedef struct {
    PyObject_HEAD
    int n;
    PyObject *keep;
    /* limits */
    double *z, *A_lim, *Y, *neg_b2, *hb, *lo;
    /* pid */
    double *zz, *G, *lim_s, *neg_lim_s, *meas;
    /* qp data */
    double *P_post, *SW, *sw, *A, *r, *a_task, *H, *g, *l, *u, *tau_max, *neg_tau_max;
    /* external workspaces, read through strides */
    View M, nle, x;
    /* orientation task (bind_orientation): NULL until bound */
    PyObject *keep_ori;
    double *twist, *R_ref, *R_err, *kp_o, *kd_o, *ki_o, *lim_o, *neg_lim_o, *ori_ref, *I_o;
} Glue;

/* A float64 buffer of `rows` elements (ndim 1) or `rows` x `cols` (ndim 2): pointer and strides. */
static int
bind(PyObject *obj, Py_ssize_t rows, Py_ssize_t cols, int contiguous, View *out, const char *name)
{
    Py_buffer b;
    int flags = PyBUF_FORMAT | (contiguous ? (PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) : PyBUF_STRIDES);
    if (PyObject_GetBuffer(obj, &b, flags) < 0)
        return -1;
    int ok = native_float64(&b);
    if (ok) {
        if (cols == 0)
            ok = b.ndim == 1 && b.shape[0] == rows;
        else
            ok = b.ndim == 2 && b.shape[0] == rows && b.shape[1] == cols;
    }
    if (!ok) {
        if (cols == 0)
            PyErr_Format(PyExc_ValueError, "%s: expected a native float64 array of shape (%zd,)", name, rows);
        else
            PyErr_Format(PyExc_ValueError, "%s: expected a native float64 array of shape (%zd, %zd)", name, rows,
                         cols);
        PyBuffer_Release(&b);
        return -1;
    }
    out->p = (double *)b.buf;
    out->s0 = b.strides[0] / 8;
    out->s1 = b.ndim == 2 ? b.strides[1] / 8 : 0;
    PyBuffer_Release(&b); /* the object is kept alive by Glue.keep; numpy buffers do not move */
    return 0;
}

static void
Glue_dealloc(Glue *self)
{
    Py_XDECREF(self->keep);
    Py_XDECREF(self->keep_ori);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int
Glue_init(Glue *self, PyObject *args, PyObject *kwds)
{
    int n;
    PyObject *o[24];
    (void)kwds;
    if (self->keep != NULL) {
        PyErr_SetString(PyExc_TypeError, "Glue is already bound to its buffers");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "iOOOOOOOOOOOOOOOOOOOOOOOO", &n, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15], &o[16],
                          &o[17], &o[18], &o[19], &o[20], &o[21], &o[22], &o[23]))
        return -1;
    if (n < 1 || n > MAXN) {
        PyErr_Format(PyExc_ValueError, "n must be in [1, %d], got %d", MAXN, n);
        return -1;
    }
    self->n = n;
    Py_ssize_t N2 = 2 * n, nz = 2 * n + 1, m = 6 + n;
    View v;
#define BIND(i, field, rows, cols, name)                 \
    if (bind(o[i], rows, cols, 1, &v, name) < 0)         \
        return -1;                                       \
    self->field = v.p;
    BIND(0, z, nz, 0, "z")
    BIND(1, A_lim, 4 * N2, nz, "A_lim")
    BIND(2, Y, 4 * N2, 0, "Y")
    BIND(3, neg_b2, N2, 0, "neg_b2")
    BIND(4, hb, N2, 0, "h")
    BIND(5, lo, n, 0, "lo")
    BIND(6, zz, 12, 0, "pid_z")
    BIND(7, G, 3, 12, "pid_G")
    BIND(8, lim_s, 3, 0, "lim_s")
    BIND(9, neg_lim_s, 3, 0, "neg_lim_s")
    BIND(10, meas, 9, 0, "measured")
    BIND(11, P_post, n, nz, "P_post")
    BIND(12, SW, 6, n, "SW")
    BIND(13, sw, 6, 0, "sw")
    BIND(14, A, m, n, "A")
    BIND(15, r, m, 0, "r")
    BIND(16, a_task, 6, 0, "a_task")
    BIND(17, H, n, n, "H")
    BIND(18, g, n, 0, "g")
    BIND(19, l, n, 0, "l")
    BIND(20, u, n, 0, "u")
    BIND(21, tau_max, n, 0, "tau_max")
#undef BIND
    if (bind(o[22], n, 0, 1, &v, "neg_tau_max") < 0)
        return -1;
    self->neg_tau_max = v.p;
    /* o[23] = (M, nle, x): external, strided, read-only */
    if (!PyTuple_Check(o[23]) || PyTuple_GET_SIZE(o[23]) != 3) {
        PyErr_SetString(PyExc_ValueError, "external: expected a tuple (M, nle, x)");
        return -1;
    }
    if (bind(PyTuple_GET_ITEM(o[23], 0), n, n, 0, &self->M, "M") < 0 ||
        bind(PyTuple_GET_ITEM(o[23], 1), n, 0, 0, &self->nle, "nle") < 0 ||
        bind(PyTuple_GET_ITEM(o[23], 2), n, 0, 0, &self->x, "x") < 0)
        return -1;
    PyObject *keep = PyTuple_GetSlice(args, 1, 25);
    if (keep == NULL)
        return -1;
    Py_XSETREF(self->keep, keep);
    return 0;
}

/* A per-tick argument: float64, `rows` (x `cols`) elements, any strides. */
static int
arg(PyObject *obj, Py_ssize_t rows, Py_ssize_t cols, View *out, const char *name)
{
    return bind(obj, rows, cols, 0, out, name);
}

/* Methods refuse an object whose __init__ did not complete (its pointers are not all bound). */
static int
ready(const Glue *self)
{
    CLEAR_UPPER();
    if (self->keep == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Glue is not bound to its buffers (__init__ did not complete)");
        return 0;
    }
    return 1;
}

static PyObject *
Glue_state(Glue *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "state(q, v)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    const int n = self->n, N2 = 2 * n, nz = 2 * n + 1;
    View q, v;
    if (arg(args[0], n, 0, &q, "q") < 0 || arg(args[1], n, 0, &v, "v") < 0)
        return NULL;
    double *z = self->z;
    int finite = 1;
    for (int i = 0; i < n; i++) {
        z[i] = q.p[i * q.s0];
        z[n + i] = v.p[i * v.s0];
        finite &= isfinite(z[i]) && isfinite(z[n + i]);
    }
    if (!finite)
        return PyLong_FromLong(4);
    /* Y = A_lim [q; v; 1]; rows: velocity, position, discriminant, -v/dt - b/2 (each 2n) */
    double *Y = self->Y;
    const double *A = self->A_lim;
    for (int i = 0; i < 4 * N2; i++) {
        const double *row = A + (Py_ssize_t)i * nz;
        double acc = 0.0;
        for (int j = 0; j < nz; j++)
            acc += row[j] * z[j];
        Y[i] = acc;
    }
    double *Y0 = Y, *Y1 = Y + N2, *Y2 = Y + 2 * N2, *Y3 = Y + 3 * N2, *h = self->hb;
    for (int i = 0; i < N2; i++) {
        double d = sqrt(dmax(Y2[i], 0.0)) + Y3[i];
        Y2[i] = d;
        h[i] = dmax(dmin(dmin(Y0[i], Y1[i]), d), self->neg_b2[i]);
    }
    int crossed = 0;
    for (int i = 0; i < n; i++) {
        self->lo[i] = -h[n + i];
        crossed |= h[i] + h[n + i] < 0.0;
    }
    return PyLong_FromLong(crossed);
}

static int task(Glue *self, const View *J, const View *jdv, const View *p, const View *ref);
static void qp_data(Glue *self, const View *J);

static PyObject *
Glue_task(Glue *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "task(J, jdv, p, ref)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    const int n = self->n;
    View J, jdv, p, ref;
    if (arg(args[0], 6, n, &J, "J") < 0 || arg(args[1], 6, 0, &jdv, "jdv") < 0 ||
        arg(args[2], 3, 0, &p, "p") < 0 || arg(args[3], 9, 0, &ref, "ref") < 0)
        return NULL;
    return PyLong_FromLong(task(self, &J, &jdv, &p, &ref));
}

static PyObject *
Glue_qp_data(Glue *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 1) {
        PyErr_SetString(PyExc_TypeError, "qp_data(J)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    View J;
    if (arg(args[0], 6, self->n, &J, "J") < 0)
        return NULL;
    qp_data(self, &J);
    Py_RETURN_NONE;
}

/* [orientation(J, R, dt, ...),] task(J, jdv, p, ref) and, when it returns 0, qp_data(J): one call.
   ori: -1 no orientation task, else hold_only + 2 tracking. 5: the orientation is near a half turn
   (nothing done but the twist and R_err): the caller runs its numpy orientation task, then this
   with ori = -1. */
static int orientation(Glue *self, const View *J, const View *R, double dt, int hold_only, int tracking);

static PyObject *
Glue_task_qp(Glue *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "task_qp(J, jdv, p, ref, R, dt, ori)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    const int n = self->n;
    View J, jdv, p, ref, R;
    if (arg(args[0], 6, n, &J, "J") < 0 || arg(args[1], 6, 0, &jdv, "jdv") < 0 ||
        arg(args[2], 3, 0, &p, "p") < 0 || arg(args[3], 9, 0, &ref, "ref") < 0)
        return NULL;
    long ori = PyLong_AsLong(args[6]);
    if (ori == -1 && PyErr_Occurred())
        return NULL;
    if (ori >= 0) {
        if (self->keep_ori == NULL) {
            PyErr_SetString(PyExc_RuntimeError, "task_qp: bind_orientation was not called");
            return NULL;
        }
        double dt = PyFloat_AsDouble(args[5]);
        if ((dt == -1.0 && PyErr_Occurred()) || arg(args[4], 3, 3, &R, "R") < 0)
            return NULL;
        if (orientation(self, &J, &R, dt, (int)(ori & 1), (int)((ori >> 1) & 1)))
            return PyLong_FromLong(5);
    }
    int code = task(self, &J, &jdv, &p, &ref);
    if (code == 0)
        qp_data(self, &J);
    return PyLong_FromLong(code);
}

/* the arithmetic of task(): 0, or 3 (BRAKE) */
static int
task(Glue *self, const View *Jv, const View *jdvv, const View *pv, const View *refv)
{
    const int n = self->n;
    const View J = *Jv, jdv = *jdvv, p = *pv, ref = *refv;
    const double *vel = self->z + n;
    double *meas = self->meas, *zz = self->zz, *a = self->a_task;
    int finite = 1;
    for (int i = 0; i < 3; i++) {
        double acc = 0.0;
        for (int j = 0; j < n; j++)
            acc += J.p[i * J.s0 + j * J.s1] * vel[j];
        meas[i] = p.p[i * p.s0];
        meas[3 + i] = acc;
    }
    for (int k = 0; k < 9; k++) {
        zz[k] = ref.p[k * ref.s0] - meas[k]; /* [e; e_dot; xdd_ref] */
        finite &= fabs(zz[k]) <= REF_BOUND[k / 3]; /* false for NaN too */
    }
    if (!finite) {
        a[0] = a[1] = a[2] = NAN; /* as the PID: NaN out, integral untouched (non-finite or out of bounds) */
        return 3;
    }
    for (int i = 0; i < 3; i++) { /* S += e, clamped (anti-windup) */
        double S = zz[9 + i] + zz[i];
        zz[9 + i] = dmin(dmax(S, self->neg_lim_s[i]), self->lim_s[i]);
    }
    for (int i = 0; i < 3; i++) {
        const double *row = self->G + 12 * i;
        double acc = 0.0;
        for (int k = 0; k < 12; k++)
            acc += row[k] * zz[k];
        a[i] = acc;
    }
    double *r = self->r;
    for (int i = 0; i < 6; i++) {
        r[i] = (jdv.p[i * jdv.s0] - a[i]) * self->sw[i];
        finite &= isfinite(r[i]);
    }
    if (!finite)
        return 3;
    return 0;
}

/* the arithmetic of qp_data() */
static void
qp_data(Glue *self, const View *Jv)
{
    const int n = self->n, nz = 2 * n + 1, m = 6 + n;
    const View J = *Jv;
    double *r = self->r, *A = self->A, *H = self->H, *g = self->g;
    for (int i = 0; i < n; i++) { /* r_post = P_post [q; v; 1] */
        const double *row = self->P_post + (Py_ssize_t)i * nz;
        double acc = 0.0;
        for (int j = 0; j < nz; j++)
            acc += row[j] * self->z[j];
        r[6 + i] = acc;
    }
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < n; j++)
            A[i * n + j] = J.p[i * J.s0 + j * J.s1] * self->SW[i * n + j];
    for (int a = 0; a < n; a++) {
        double acc = 0.0;
        for (int i = 0; i < m; i++)
            acc += r[i] * A[i * n + a];
        g[a] = acc;
        for (int b = a; b < n; b++) {
            double hab = 0.0;
            for (int i = 0; i < m; i++)
                hab += A[i * n + a] * A[i * n + b];
            H[a * n + b] = H[b * n + a] = hab;
        }
    }
    for (int i = 0; i < n; i++) {
        double h = self->nle.p[i * self->nle.s0];
        self->l[i] = self->neg_tau_max[i] - h;
        self->u[i] = self->tau_max[i] - h;
    }
    return;
}

static PyObject *
Glue_decode(Glue *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 1) {
        PyErr_SetString(PyExc_TypeError, "decode(tau)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    const int n = self->n;
    Py_buffer b;
    if (PyObject_GetBuffer(args[0], &b, PyBUF_FORMAT | PyBUF_STRIDES | PyBUF_WRITABLE) < 0)
        return NULL;
    if (!native_float64(&b) || b.ndim != 1 || b.shape[0] != n) {
        PyBuffer_Release(&b);
        PyErr_Format(PyExc_ValueError, "tau: expected a writable float64 array of shape (%d,)", n);
        return NULL;
    }
    double tau[MAXN];
    int finite = 1;
    const View M = self->M, x = self->x, h = self->nle;
    for (int i = 0; i < n; i++) {
        double acc = 0.0;
        for (int j = 0; j < n; j++)
            acc += M.p[i * M.s0 + j * M.s1] * x.p[j * x.s0];
        tau[i] = acc + h.p[i * h.s0];
        finite &= isfinite(tau[i]);
    }
    char *out = (char *)b.buf;
    for (int i = 0; i < n; i++) {
        double t = finite ? dmin(dmax(tau[i], self->neg_tau_max[i]), self->tau_max[i]) : tau[i];
        *(double *)(out + i * b.strides[0]) = t;
    }
    PyBuffer_Release(&b);
    return PyBool_FromLong(finite);
}

static PyObject *
Glue_bind_orientation(Glue *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 10) {
        PyErr_SetString(PyExc_TypeError, "bind_orientation(twist, R_ref, R_err, kp, kd, ki, lim, neg_lim, ori_ref, I)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    static const Py_ssize_t rows[10] = {6, 3, 3, 3, 3, 3, 3, 3, 10, 3}, cols[10] = {0, 3, 3, 0, 0, 0, 0, 0, 0, 0};
    static const char *names[10] = {"twist", "R_ref", "R_err", "kp", "kd", "ki", "lim", "neg_lim", "ori_ref", "I"};
    double *p[10];
    View v;
    for (int i = 0; i < 10; i++) {
        if (bind(args[i], rows[i], cols[i], 1, &v, names[i]) < 0)
            return NULL;
        p[i] = v.p;
    }
    PyObject *keep = PyTuple_New(10);
    if (keep == NULL)
        return NULL;
    for (int i = 0; i < 10; i++) {
        Py_INCREF(args[i]);
        PyTuple_SET_ITEM(keep, i, args[i]);
    }
    Py_XSETREF(self->keep_ori, keep);
    self->twist = p[0];
    self->R_ref = p[1];
    self->R_err = p[2];
    self->kp_o = p[3];
    self->kd_o = p[4];
    self->ki_o = p[5];
    self->lim_o = p[6];
    self->neg_lim_o = p[7];
    self->ori_ref = p[8];
    self->I_o = p[9];
    Py_RETURN_NONE;
}

/* orientation_target(ref) -> 1 (taken), 0 (kept out: not finite, or a zero quaternion).
   TsidController.set_orientation_target's arithmetic (the Python there is the reference, the same
   operations in the same order): ref = [q_r (w, x, y, z); w_r; wd_r] (10), R_ref from q_r normalised,
   ori_ref = ref. The caller sets _tracking when 1. */
static PyObject *
Glue_orientation_target(Glue *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 1) {
        PyErr_SetString(PyExc_TypeError, "orientation_target(ref)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    if (self->keep_ori == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "orientation_target: bind_orientation was not called");
        return NULL;
    }
    View r;
    if (arg(args[0], 10, 0, &r, "ref") < 0)
        return NULL;
    double v[10], sum = 0.0;
    for (int i = 0; i < 10; i++) {
        v[i] = r.p[i * r.s0];
        sum += v[i]; /* math.isfinite(sum(vals)): the builtin's left-to-right double sum */
    }
    if (!isfinite(sum))
        return PyLong_FromLong(0);
    const double w = v[0], x = v[1], y = v[2], z = v[3];
    const double n2 = w * w + x * x + y * y + z * z;
    if (!(n2 > 0.0))
        return PyLong_FromLong(0);
    const double k = 2.0 / n2;
    double *R = self->R_ref;
    R[0] = 1.0 - k * (y * y + z * z);
    R[1] = k * (x * y - z * w);
    R[2] = k * (x * z + y * w);
    R[3] = k * (x * y + z * w);
    R[4] = 1.0 - k * (x * x + z * z);
    R[5] = k * (y * z - x * w);
    R[6] = k * (x * z - y * w);
    R[7] = k * (y * z + x * w);
    R[8] = 1.0 - k * (x * x + y * y);
    memcpy(self->ori_ref, v, sizeof v);
    return PyLong_FromLong(1);
}

/* Pinocchio's log3 (src/spatial/log.hxx, log3_impl) on its nominal branch, the same operations:
   R renormalised (columns 0, 1 normalised, 2 = 0 x 1, 0 = 1 x 2), theta from the trace (acos, or
   its expansion near 0), e = t unSkew(R), t = theta / sin(theta) (a series below prec). Returns 0,
   or 1 without writing e when cos(theta) < -1 + prec (the singular branch near a half turn). */
static int
log3_nominal(const double *Rm, double *e)
{
    static double prec = 0.0;
    const double eps = 2.220446049250313e-16;
    if (prec == 0.0)
        prec = pow(eps, 1.0 / 3.0); /* TaylorSeriesExpansion<double>::precision<2>() */
#define RM(i, j) Rm[3 * (i) + (j)]
    double c0[3] = {RM(0, 0), RM(1, 0), RM(2, 0)}, c1[3] = {RM(0, 1), RM(1, 1), RM(2, 1)}, c2[3];
    double n0 = sqrt(c0[0] * c0[0] + c0[1] * c0[1] + c0[2] * c0[2]);
    double n1 = sqrt(c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2]);
    for (int i = 0; i < 3; i++) {
        c0[i] /= n0;
        c1[i] /= n1;
    }
    c2[0] = c0[1] * c1[2] - c0[2] * c1[1];
    c2[1] = c0[2] * c1[0] - c0[0] * c1[2];
    c2[2] = c0[0] * c1[1] - c0[1] * c1[0];
    c0[0] = c1[1] * c2[2] - c1[2] * c2[1];
    c0[1] = c1[2] * c2[0] - c1[0] * c2[2];
    c0[2] = c1[0] * c2[1] - c1[1] * c2[0];
#undef RM
    /* Rn(i, j) = column j, row i */
    const double tr = c0[0] + c1[1] + c2[2];
    const double cos_value = (tr - 1.0) / 2.0;
    if (!(cos_value >= -1.0 + prec))
        return 1;
    const double acos_expansion = sqrt(2.0 * (1.0 - cos_value) + eps * eps);
    const double theta = tr <= 3.0 - prec ? acos(cos_value) : acos_expansion; /* tr >= -1 + prec here */
    double a[3] = {0.5 * (c1[2] - c2[1]), 0.5 * (c2[0] - c0[2]), 0.5 * (c0[1] - c1[0])};
    const double n2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
    const double t = theta >= prec ? theta / sin(theta) : 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0;
    for (int i = 0; i < 3; i++)
        e[i] = t * a[i];
    return 0;
}

static int orientation(Glue *self, const View *J, const View *R, double dt, int hold_only, int tracking);

static PyObject *
Glue_orientation(Glue *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 5) {
        PyErr_SetString(PyExc_TypeError, "orientation(J, R, dt, hold_only, tracking)");
        return NULL;
    }
    if (!ready(self))
        return NULL;
    if (self->keep_ori == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "orientation: bind_orientation was not called");
        return NULL;
    }
    const int n = self->n;
    View J, R;
    if (arg(args[0], 6, n, &J, "J") < 0 || arg(args[1], 3, 3, &R, "R") < 0)
        return NULL;
    double dt = PyFloat_AsDouble(args[2]);
    if (dt == -1.0 && PyErr_Occurred())
        return NULL;
    int hold_only = PyObject_IsTrue(args[3]), tracking = PyObject_IsTrue(args[4]);
    if (hold_only < 0 || tracking < 0)
        return NULL;
    return PyLong_FromLong(orientation(self, &J, &R, dt, hold_only, tracking));
}

/* the arithmetic of orientation(): 0, or 1 near a half turn (nothing written but the twist and R_err) */
static int
orientation(Glue *self, const View *Jv, const View *Rv, double dt, int hold_only, int tracking)
{
    const int n = self->n;
    const View J = *Jv, R = *Rv;
    const double *vel = self->z + n;
    double *tw = self->twist;
    for (int i = 0; i < 6; i++) {
        double acc = 0.0;
        for (int j = 0; j < n; j++)
            acc += J.p[i * J.s0 + j * J.s1] * vel[j];
        tw[i] = acc;
    }
    double *Re = self->R_err;
    const double *Rr = self->R_ref;
    for (int i = 0; i < 3; i++) /* R_err = R_ref R^T */
        for (int j = 0; j < 3; j++) {
            double acc = 0.0;
            for (int k = 0; k < 3; k++)
                acc += Rr[3 * i + k] * R.p[j * R.s0 + k * R.s1];
            Re[3 * i + j] = acc;
        }
    double e[3];
    if (log3_nominal(Re, e))
        return 1;
    double *a = self->a_task + 3;
    const double *om = tw + 3, *w_ref = self->ori_ref + 4, *wd_ref = self->ori_ref + 7;
    if (hold_only && !tracking) {
        for (int i = 0; i < 3; i++)
            a[i] = e[i] * self->kp_o[i] - om[i] * self->kd_o[i];
        return 0;
    }
    for (int i = 0; i < 3; i++) {
        double ai = e[i] * self->kp_o[i];
        ai = ai + (w_ref[i] - om[i]) * self->kd_o[i];
        ai = ai + wd_ref[i];
        if (!hold_only) {
            double I = self->I_o[i] + e[i] * dt;
            I = dmin(dmax(I, self->neg_lim_o[i]), self->lim_o[i]);
            self->I_o[i] = I;
            ai = ai + I * self->ki_o[i];
        }
        a[i] = ai;
    }
    return 0;
}

static PyMethodDef Glue_methods[] = {
    {"state", (PyCFunction)(void (*)(void))Glue_state, METH_FASTCALL,
     "state(q, v) -> 0, 1 (bounds crossed) or 4 (non-finite state)"},
    {"task", (PyCFunction)(void (*)(void))Glue_task, METH_FASTCALL,
     "task(J, jdv, p, ref) -> 0 or 3 (non-finite reference or residual)"},
    {"qp_data", (PyCFunction)(void (*)(void))Glue_qp_data, METH_FASTCALL, "qp_data(J): H, g, l, u"},
    {"task_qp", (PyCFunction)(void (*)(void))Glue_task_qp, METH_FASTCALL,
     "task_qp(J, jdv, p, ref, R, dt, ori) -> [orientation,] task, then qp_data when it returned 0 (one call); "
     "5: near a half turn, the caller's numpy orientation task then ori = -1"},
    {"decode", (PyCFunction)(void (*)(void))Glue_decode, METH_FASTCALL,
     "decode(tau) -> finite: tau = clip(M x + h)"},
    {"bind_orientation", (PyCFunction)(void (*)(void))Glue_bind_orientation, METH_FASTCALL,
     "bind_orientation(twist, R_ref, R_err, kp, kd, ki, lim, neg_lim, ori_ref, I): the orientation task's buffers"},
    {"orientation_target", (PyCFunction)(void (*)(void))Glue_orientation_target, METH_FASTCALL,
     "orientation_target(ref) -> 1 (R_ref, ori_ref set from [q; w; wd]) or 0 (kept out: not finite, zero q)"},
    {"orientation", (PyCFunction)(void (*)(void))Glue_orientation, METH_FASTCALL,
     "orientation(J, R, dt, hold_only, tracking) -> 0, or 1 near a half turn (use the numpy path)"},
    {NULL, NULL, 0, NULL}};

/* ------------------------------------------------------------------ the loop's command */
/* command(ref, nxt, inv_dt, cmd, safe, tick_ff[, ori_cmd, ori_nxt]) -> 1, or 0 when nxt was not finite.

   The closed loop's glue between the DMP and this controller (sim.runner.ClosedLoop.run, whose
   Python lines are the reference): ref and nxt (9 values each: x, xd, xdd) are this tick's and the
   next tick's DMP references, cmd (9) the command [x; xd; a_ff] handed to compute_stacked, safe (3)
   the last valid reference position. nxt finite (and its squared norm, as math.hypot(*nxt)**2):
   safe = nxt's x, return 1; else nxt = [safe; 0; 0] (at rest there) and return 0. Then cmd = ref with
   a_ff = (xd_next - xd) * inv_dt (the tick-mean acceleration) when tick_ff, ref's xdd otherwise.
   With the orientation pair (10 values each, [q; w; wd]: this tick's orientation command and the
   next reference) and tick_ff, also ori_cmd's wd = (w_next - w) * inv_dt (runner.tick_mean_acceleration). */
static PyObject *
glue_command(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 6 && nargs != 8) {
        PyErr_SetString(PyExc_TypeError, "command(ref, nxt, inv_dt, cmd, safe, tick_ff[, ori_cmd, ori_nxt])");
        return NULL;
    }
    CLEAR_UPPER();
    const double inv_dt = PyFloat_AsDouble(args[2]);
    if (inv_dt == -1.0 && PyErr_Occurred())
        return NULL;
    const int tick_ff = PyObject_IsTrue(args[5]);
    if (tick_ff < 0)
        return NULL;
    Py_buffer b[6];
    const char *names[6] = {"ref", "nxt", "cmd", "safe", "ori_cmd", "ori_nxt"};
    const Py_ssize_t sizes[6] = {9, 9, 9, 3, 10, 10};
    PyObject *objs[6] = {args[0], args[1], args[3], args[4], nargs == 8 ? args[6] : NULL, nargs == 8 ? args[7] : NULL};
    double *p[6];
    const int nb = nargs == 8 ? 6 : 4;
    for (int i = 0; i < nb; i++) {
        p[i] = float64_buffer(objs[i], sizes[i], &b[i], names[i]);
        if (p[i] == NULL) {
            while (i--)
                PyBuffer_Release(&b[i]);
            return NULL;
        }
    }
    double *ref = p[0], *nxt = p[1], *cmd = p[2], *safe = p[3];
    const double h = scaled_hypot(nxt, 9); /* math.hypot(*nxt): NaN or inf when not finite */
    const int finite = isfinite(h * h);
    if (finite)
        memcpy(safe, nxt, 3 * sizeof(double));
    else {
        memcpy(nxt, safe, 3 * sizeof(double));
        memset(nxt + 3, 0, 6 * sizeof(double));
    }
    memcpy(cmd, ref, (tick_ff ? 6 : 9) * sizeof(double));
    if (tick_ff)
        for (int i = 3; i < 6; i++)
            cmd[i + 3] = (nxt[i] - ref[i]) * inv_dt;
    if (nb == 6 && tick_ff) /* the orientation's: w_dot_ff = (w_next - w) * inv_dt, into ori_cmd[7:10] */
        for (int i = 4; i < 7; i++)
            p[4][i + 3] = (p[5][i] - p[4][i]) * inv_dt;
    for (int i = 0; i < nb; i++)
        PyBuffer_Release(&b[i]);
    return PyLong_FromLong(finite);
}

static PyMethodDef glue_functions[] = {
    {"command", (PyCFunction)(void (*)(void))glue_command, METH_FASTCALL,
     "command(ref, nxt, inv_dt, cmd, safe, tick_ff[, ori_cmd, ori_nxt]) -> 1, or 0 (nxt not finite: replaced by "
     "safe at rest); cmd = [x; xd; a_ff] of ref, a_ff = (xd_next - xd) * inv_dt when tick_ff (and ori_cmd's "
     "angular one)"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject GlueType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "wbc_dmp.control._glue.Glue",
    .tp_basicsize = sizeof(Glue),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The TSID controller's per-tick arithmetic on its bound buffers (see tsid.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Glue_init,
    .tp_dealloc = (destructor)Glue_dealloc,
    .tp_methods = Glue_methods,
};

static struct PyModuleDef glue_module = {PyModuleDef_HEAD_INIT, "_glue",
                                         "Compiled per-tick arithmetic of the TSID controller.", -1, glue_functions,
                                         NULL, NULL, NULL, NULL};

PyMODINIT_FUNC
PyInit__glue(void)
{
    DETECT_AVX();
    if (PyType_Ready(&GlueType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&glue_module);
    if (m == NULL)
        return NULL;
    if (PyModule_AddIntConstant(m, "MAXN", MAXN) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&GlueType);
    if (PyModule_AddObject(m, "Glue", (PyObject *)&GlueType) < 0) {
        Py_DECREF(&GlueType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
