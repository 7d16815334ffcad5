/*
 * One DMP control step, compiled: the clock (tau law, sub-step grid, phase), the position system
 * and the quaternion system of an Execution, on their own preallocated state.
 *
 * The numpy implementation in clock.py / position.py / orientation.py is the reference of the
 * equations: this file computes exactly the same quantities with the same formulas, in the same
 * order of operations where a scalar formula is written out (sums of products may be accumulated
 * in another order than numpy's BLAS calls), on the same state: the numpy arrays of the systems are
 * bound once and written in place, and the scalar state the numpy path keeps in plain attributes
 * (clock.t, clock.s, clock.tau, position._Fa_valid, orientation._z, ...) is read from and written
 * back to the objects' own __dict__ every step, so the Python-side objects always show the state of
 * the last step and either path can take the next one. tests/test_dmp_compiled.py holds the two
 * against each other.
 *
 *   Stepper(clock, position, orientation or None, params)   binds one execution's parts
 *   .step(dt, deadline, out, orientation_out) -> None       Clock.advance, PositionSystem.advance,
 *                                                            QuaternionSystem.advance, Clock.finish
 *
 * Laws: polynomial (16), constant, exponential_exact, adaptive (10)-(14). The forward-simulation
 * baseline (9) stays on the numpy path (its predictor is a numpy forward simulation ~100x the step).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "../_avx.h" /* CLEAR_UPPER(), DETECT_AVX(): see there */
#include "../_float64.h" /* float64 buffers: see there */

#define LAW_POLYNOMIAL 0
#define LAW_CONSTANT 1
#define LAW_EXPONENTIAL_EXACT 2
#define LAW_ADAPTIVE 3

#define MAXD 16

/* interned attribute names */
static PyObject *K_t, *K_s, *K_tau, *K_s_start, *K_tau_start, *K_taudot, *K_n_sub, *K_h, *K_last_deadline,
    *K_deadline_missed, *K_s_hat, *K_substeps_taken, *K_converged, *K_final_time, *K_Fa_valid, *K_y_phase,
    *K_c_last, *K_has_gd, *K_k_gd, *K_M3_h, *K_O_key, *K_tol2, *K_axes_valid, *K_any_axis, *K_mu2, *K_z,
    *K_zeta, *K_Fa, *K_goal, *K_e0, *K_m_h, *K_block, *K_update_axes;

typedef struct {
    PyObject_HEAD
    PyObject *keep; /* list: the bound objects and arrays, kept alive */
    PyObject *cd, *pd, *od, *dd; /* __dict__ of clock, position, orientation (or NULL), discretisation */
    PyObject *pos;
    PyObject *s_sub, *tau_sub; /* the clock's preallocated lists */
    Py_ssize_t max_sub;
    int law, poly, literal, every_step, fast_poly, analytic, first_order, scaled_fb, d, nk, nt;
    double alpha, delta, alpha_prime, tau_min, tau_max, theta_max, max_rate, k_tau, tau_demo, duration, K, D;
    /* position buffers */
    double *zf, *SBT, *psi, *y, *dl, *kgd, *gd, *M3, *O, *x, *goal, *discM, *expo, *inv_delta, *S_aug, *s_table,
        *r_table;
    /* orientation buffers */
    double *oB, *opsi, *oy, *oblock;
    /* the last output block seen (kept alive) and its data */
    PyObject *last_block;
    double *blockp;
} Stepper;

/* ------------------------------------------------------------------ buffers and attributes */
static double *
bind_attr(Stepper *self, PyObject *owner, const char *attr, Py_ssize_t n)
{
    PyObject *a = PyObject_GetAttrString(owner, attr);
    if (a == NULL)
        return NULL;
    int r = PyList_Append(self->keep, a);
    Py_DECREF(a);
    if (r < 0)
        return NULL;
    return bind_array(a, n, attr);
}

static PyObject *
item(PyObject *dict, PyObject *key)
{
    PyObject *o = PyDict_GetItemWithError(dict, key);
    if (o == NULL && !PyErr_Occurred())
        PyErr_Format(PyExc_RuntimeError, "compiled DMP step: attribute %R is missing", key);
    return o;
}

static int
get_f(PyObject *dict, PyObject *key, double *out)
{
    PyObject *o = item(dict, key);
    if (o == NULL)
        return -1;
    *out = PyFloat_CheckExact(o) ? PyFloat_AS_DOUBLE(o) : PyFloat_AsDouble(o);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int
get_b(PyObject *dict, PyObject *key, int *out)
{
    PyObject *o = item(dict, key);
    if (o == NULL)
        return -1;
    *out = PyObject_IsTrue(o);
    return *out < 0 ? -1 : 0;
}

/* dict[key] = obj, stealing the reference to obj */
static int
put(PyObject *dict, PyObject *key, PyObject *obj)
{
    if (obj == NULL)
        return -1;
    int r = PyDict_SetItem(dict, key, obj);
    Py_DECREF(obj);
    return r;
}

static int
put_f(PyObject *dict, PyObject *key, double v)
{
    return put(dict, key, PyFloat_FromDouble(v));
}

static int
put_b(PyObject *dict, PyObject *key, int v)
{
    return PyDict_SetItem(dict, key, v ? Py_True : Py_False);
}

/* n floats of a tuple or list */
static int
get_vec(PyObject *dict, PyObject *key, double *out, Py_ssize_t n)
{
    PyObject *o = item(dict, key);
    if (o == NULL)
        return -1;
    if (!(PyTuple_Check(o) || PyList_Check(o)) || PySequence_Fast_GET_SIZE(o) != n) {
        PyErr_Format(PyExc_RuntimeError, "compiled DMP step: %R must be a sequence of %zd floats", key, n);
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(o);
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(items[i]);
        if (out[i] == -1.0 && PyErr_Occurred())
            return -1;
    }
    return 0;
}

static int
put_vec3(PyObject *dict, PyObject *key, const double *v)
{
    return put(dict, key, Py_BuildValue("(ddd)", v[0], v[1], v[2]));
}

/* ------------------------------------------------------------------ phase (phase.py) */
static inline double
integrate(const Stepper *S, double s, double dtheta)
{
    if (!S->poly)
        return s * exp(-S->alpha * dtheta);
    const double d = S->delta;
    if (s > d) {
        double s2 = s * s - 2.0 * dtheta / S->alpha;
        if (s2 >= d * d)
            return sqrt(s2);
        dtheta -= S->alpha * (s * s - d * d) / 2.0;
        s = d;
    }
    return s * exp(-S->alpha_prime * dtheta);
}

/* Python's min(max(x, lo), hi) */
static inline double
clamp(double x, double lo, double hi)
{
    double a = lo > x ? lo : x;
    return hi < a ? hi : a;
}

static inline double
pymax(double a, double b)
{
    return b > a ? b : a;
}

/* ------------------------------------------------------------------ the clock (clock.py) */
typedef struct {
    double t, s, tau, last, s_hat, taudot, h;
    int missed, n_sub, s_hat_changed;
    long substeps;
} ClockState;

static double position_ratio(Stepper *S, double s);

/* Clock._advance_tau: tau over one step; returns dtheta, sets c->taudot (NAN + error: failure) */
static int
advance_tau(Stepper *S, ClockState *c, double dt, double deadline, double *dtheta)
{
    double tau = c->tau;
    const double s = c->s, t = c->t;
    if (S->law == LAW_POLYNOMIAL) {
        int changed = deadline != c->last;
        int jump = fabs(deadline - c->last) > S->max_rate * dt;
        double rate = jump ? 0.0 : (deadline - c->last) / dt;
        double taudot = 0.0;
        if (s > S->delta && (changed || t == 0.0 || c->missed || S->literal || S->every_step)) {
            double remaining = deadline - t;
            int missed = remaining < dt;
            double r = pymax(remaining, dt);
            tau = S->literal ? 2.0 * S->alpha * r / (s * s) : 2.0 * r / (S->alpha * s * s);
            tau = clamp(tau, S->tau_min, S->tau_max);
            if (missed)
                c->missed = 1;
            int clamped = tau <= S->tau_min || tau >= S->tau_max;
            if (!(missed || clamped))
                taudot = S->literal ? (2.0 * S->alpha * (rate - 1.0) + 2.0 / S->alpha) / (s * s)
                                    : 2.0 * rate / (S->alpha * s * s);
        }
        c->tau = tau;
        c->taudot = taudot;
        *dtheta = dt / tau;
        return 0;
    }
    if (S->law == LAW_CONSTANT) {
        c->taudot = 0.0;
        *dtheta = dt / tau;
        return 0;
    }
    if (S->law == LAW_EXPONENTIAL_EXACT) {
        double s_end = exp(-S->alpha);
        if (s > s_end && (deadline != c->last || t == 0.0 || c->missed)) {
            double remaining = deadline - t;
            int missed = remaining < dt;
            tau = clamp(S->alpha * pymax(remaining, dt) / log(s / s_end), S->tau_min, S->tau_max);
            if (missed)
                c->missed = 1;
            int jump = fabs(deadline - c->last) > S->max_rate * dt;
            int clamped = tau <= S->tau_min || tau >= S->tau_max;
            double rate = (jump || missed || clamped) ? 0.0 : (deadline - c->last) / dt;
            c->tau = tau;
            c->taudot = S->alpha * rate / log(s / s_end);
            *dtheta = dt / tau;
            return 0;
        }
        c->taudot = 0.0;
        *dtheta = dt / tau;
        return 0;
    }
    /* adaptive (10)-(14) */
    double tau_hat = S->tau_demo * deadline / S->duration; /* eq. (14) */
    double s_hat;
    if (S->analytic) {
        s_hat = exp(-S->alpha * t / tau_hat);
    }
    else {
        s_hat = c->s_hat;
        c->s_hat = s_hat * exp(-S->alpha * dt / tau_hat);
        c->s_hat_changed = 1;
    }
    double ratio = 1.0;
    if (s > S->delta) {
        ratio = position_ratio(S, s);
        if (isnan(ratio) && PyErr_Occurred())
            return -1;
    }
    double u = clamp(s > S->delta ? (s_hat / s) * ratio * tau_hat : tau_hat, S->tau_min, S->tau_max);
    if (S->first_order) {
        double tau_end = u + (tau - u) * exp(-S->k_tau * dt);
        *dtheta = dt / u + log(tau_end / tau) / (u * S->k_tau);
        c->taudot = -S->k_tau * (tau_end - u);
        c->tau = tau_end;
    }
    else {
        int big = fabs(u - tau) > S->max_rate * dt * S->tau_demo / S->duration;
        *dtheta = dt / u;
        c->taudot = big ? 0.0 : (u - tau) / dt;
        c->tau = u;
    }
    return 0;
}

/* ------------------------------------------------------------------ position (position.py) */
typedef struct {
    double y_phase, c_last, k_gd;
    int has_gd, k_gd_changed;
    double tau_fb;
} PosState;

/* PositionSystem.kernels: psi_i = exp(-h (s - c)^2 - max), the largest exactly 1 */
static void
kernels(const Stepper *S, double s, double *out)
{
    const int nk = S->nk;
    const double s2 = s * s, *e0 = S->expo, *e1 = S->expo + nk, *e2 = S->expo + 2 * nk;
    double mx = -INFINITY;
    for (int i = 0; i < nk; i++) {
        /* -h (s - c)^2 expanded, summed in the order (and with the fused multiply-add) of the
           BLAS product np.dot([s^2, s, 1], expo) of the numpy path, so that both round alike:
           the expanded exponent cancels ~1e4-sized terms, and a different rounding of it moves
           psi by ~1e-12 */
        double v = fma(s2, e0[i], s * e1[i]) + e2[i];
        out[i] = v;
        if (v > mx)
            mx = v;
    }
    for (int i = 0; i < nk; i++) {
        double v = out[i] - mx;
        out[i] = v < -746.0 ? 0.0 : exp(v); /* exp rounds to 0 there anyway; libm is slow near it */
    }
}

/* rows x n_k matrix times psi -> out (rows) */
static void
matvec(const double *A, const double *psi, int rows, int nk, double *out)
{
    for (int r = 0; r < rows; r++) {
        const double *a = A + (Py_ssize_t)r * nk;
        double acc = 0.0;
        for (int i = 0; i < nk; i++)
            acc += a[i] * psi[i];
        out[r] = acc;
    }
}

/* PositionSystem._add_feedback */
static void
add_feedback(Stepper *S, PosState *p, double tau, double *out)
{
    double k = S->D * (S->scaled_fb ? tau : 1.0);
    if (k != p->k_gd) {
        for (int i = 0; i < S->d; i++)
            S->kgd[i] = S->gd[i] * k;
        p->k_gd = k;
        p->k_gd_changed = 1;
    }
    for (int i = 0; i < S->d; i++)
        out[i] += S->kgd[i];
}

/* PositionSystem._input: F at phase s into out (d,) */
static void
pos_input(Stepper *S, PosState *p, double s, double tau, double *out)
{
    const int d = S->d;
    kernels(S, s, S->psi);
    matvec(S->SBT, S->psi, d + 1, S->nk, S->y);
    p->y_phase = s;
    double total = S->y[d];
    if (total > 0.0) {
        double c = p->c_last = S->K * s / total;
        for (int i = 0; i < d; i++)
            out[i] = S->y[i] * c;
    }
    else {
        p->c_last = 0.0;
        double k = -S->K * s;
        for (int i = 0; i < d; i++)
            out[i] = S->dl[i] * k;
    }
    if (p->has_gd)
        add_feedback(S, p, tau, out);
}

/* PositionSystem._input_again */
static void
pos_input_again(Stepper *S, PosState *p, double s, double tau, double *out)
{
    const int d = S->d;
    if (p->c_last > 0.0) {
        matvec(S->SBT, S->psi, d + 1, S->nk, S->y);
        for (int i = 0; i < d; i++)
            out[i] = S->y[i] * p->c_last;
    }
    else {
        double k = -S->K * s;
        for (int i = 0; i < d; i++)
            out[i] = S->dl[i] * k;
    }
    if (p->has_gd)
        add_feedback(S, p, tau, out);
}

/* PositionSystem._ratio: |x_bar| / |x_bar_d| of (12) at phase s (1 when ill-defined) */
static double
position_ratio(Stepper *S, double s)
{
    int valid, any;
    if (get_b(S->pd, K_axes_valid, &valid) < 0)
        return NAN;
    if (!valid) {
        PyObject *r = PyObject_CallMethodNoArgs(S->pos, K_update_axes);
        if (r == NULL)
            return NAN;
        Py_DECREF(r);
    }
    if (get_b(S->pd, K_any_axis, &any) < 0)
        return NAN;
    if (!any)
        return 1.0;
    double mu2;
    if (get_f(S->pd, K_mu2, &mu2) < 0)
        return NAN;
    const int d = S->d, nt = S->nt;
    const double *st = S->s_table;
    /* bisect_left */
    int lo = 0, hi = nt;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (st[mid] < s)
            lo = mid + 1;
        else
            hi = mid;
    }
    double rd[MAXD];
    if (lo <= 0)
        memcpy(rd, S->r_table, d * sizeof(double));
    else if (lo >= nt)
        memcpy(rd, S->r_table + (Py_ssize_t)(nt - 1) * d, d * sizeof(double));
    else {
        const double *a = S->r_table + (Py_ssize_t)(lo - 1) * d, *b = a + d;
        double w = (s - st[lo - 1]) / (st[lo] - st[lo - 1]);
        for (int k = 0; k < d; k++)
            rd[k] = a[k] + w * (b[k] - a[k]);
    }
    double xbar_d2 = 0.0;
    for (int i = 0; i < d; i++) {
        double inv = S->inv_delta[i];
        if (inv == 0.0)
            continue; /* an axis left out of (12) */
        const double *row = S->S_aug + (Py_ssize_t)i * (d + 1);
        double y = 0.0;
        for (int k = 0; k < d; k++)
            y += (row[k] * inv) * rd[k];
        xbar_d2 += y * y;
    }
    if (xbar_d2 <= mu2)
        return 1.0;
    double xbar2 = 0.0;
    for (int i = 0; i < d; i++) {
        double y = S->zf[i] * S->inv_delta[i];
        xbar2 += y * y;
    }
    return sqrt(xbar2 / xbar_d2);
}

/* Discretisation.update (transform.py): M = [P | G] for a phase-time step h, 8 values */
static void
discretise(double K, double D, double h, double *m)
{
    double mu = -0.5 * D;
    double disc = 0.25 * D * D - K;
    double z = disc * h * h;
    double C, Sn;
    if (fabs(z) < 1e-6) {
        C = 1.0 + z / 2.0 + z * z / 24.0;
        Sn = h * (1.0 + z / 6.0 + z * z / 120.0);
    }
    else if (disc > 0.0) {
        double w = sqrt(disc);
        C = cosh(w * h);
        Sn = sinh(w * h) / w;
    }
    else {
        double w = sqrt(-disc);
        C = cos(w * h);
        Sn = sin(w * h) / w;
    }
    double ex = exp(mu * h);
    double p01 = ex * Sn;
    double p11 = ex * (C - mu * Sn - D * Sn);
    double g0e, g0v, g1e, g1v;
    if (h * (D + sqrt(K)) < 0.02) {
        double a1e = 1.0, a1v = -D, a2e = -D, a2v = D * D - K, a3e = D * D - K, a3v = 2.0 * K * D - pow(D, 3);
        double h2 = h * h, h3 = pow(h, 3), h4 = pow(h, 4);
        g0e = a1e * h2 / 2 + a2e * h3 / 6 + a3e * h4 / 24;
        g0v = h + a1v * h2 / 2 + a2v * h3 / 6 + a3v * h4 / 24;
        g1e = a1e * h2 / 6 + a2e * h3 / 24 + a3e * h4 / 120;
        g1v = h / 2 + a1v * h2 / 6 + a2v * h3 / 24 + a3v * h4 / 120;
    }
    else {
        g0e = (-D * p01 - (p11 - 1.0)) / K;
        g0v = p01;
        double ye = g0e, yv = g0v - h;
        g1e = (-D * ye - yv) / (K * h);
        g1v = ye / h;
    }
    m[0] = ex * (C - mu * Sn);
    m[1] = p01;
    m[2] = g0e - g1e;
    m[3] = g1e;
    m[4] = -K * p01;
    m[5] = p11;
    m[6] = g0v - g1v;
    m[7] = g1v;
}

/* [e; v; F_a] <- M3 [e; v; F_a; F_b; g] (Discretisation.step with F_a <- F_b) */
static void
spring_step(const Stepper *S)
{
    const int d = S->d;
    double *e = S->zf, *v = e + d, *fa = v + d, *fb = fa + d;
    const double *m = S->M3;
    for (int i = 0; i < d; i++) {
        double e1 = m[0] * e[i] + m[1] * v[i] + m[2] * fa[i] + m[3] * fb[i];
        double v1 = m[5] * e[i] + m[6] * v[i] + m[7] * fa[i] + m[8] * fb[i];
        e[i] = e1;
        v[i] = v1;
        fa[i] = fb[i];
    }
}

/* ------------------------------------------------------------------ orientation (orientation.py) */
/* QuaternionSystem._input: F at phase s (3), given the position's kernel phase y_phase */
static void
ori_input(Stepper *S, double y_phase, const double *e0, double s, double *out)
{
    const double *psi = S->psi;
    if (y_phase != s) {
        kernels(S, s, S->opsi);
        psi = S->opsi;
    }
    double *y = S->oy;
    matvec(S->oB, psi, 4, S->nk, y);
    double Ks = S->K * s;
    if (y[3] > 0.0) {
        double c = Ks / y[3];
        for (int i = 0; i < 3; i++)
            out[i] = c * y[i] - Ks * e0[i];
    }
    else {
        for (int i = 0; i < 3; i++)
            out[i] = -Ks * e0[i];
    }
}

/* QuaternionSystem._write: q, omega, omega' into the 10-block */
static void
ori_write(const double *z, const double *n, const double *g, double tau, double taudot, const double *zdd,
          double *out)
{
    const double z0 = z[0], z1 = z[1], z2 = z[2], n0 = n[0], n1 = n[1], n2 = n[2];
    double th2 = z0 * z0 + z1 * z1 + z2 * z2;
    double hth = 0.5 * sqrt(th2);
    double ew = cos(hth);
    double k = hth > 1e-8 ? 0.5 * sin(hth) / hth : 0.5 - th2 / 48.0;
    double ex = k * z0, ey = k * z1, ez = k * z2;
    double gw = g[0], gx = g[1], gy = g[2], gz = g[3];
    double w = ew * gw - ex * gx - ey * gy - ez * gz;
    double x = ew * gx + ex * gw + ey * gz - ez * gy;
    double y = ew * gy - ex * gz + ey * gw + ez * gx;
    double zz = ew * gz + ex * gy - ey * gx + ez * gw;
    double r = 1.0 / sqrt(w * w + x * x + y * y + zz * zz);
    double c2, c3, k2, k3;
    if (th2 < 1e-8) {
        c2 = 0.5 - th2 / 24.0;
        c3 = 1.0 / 6.0 - th2 / 120.0;
        k2 = -1.0 / 12.0 + th2 / 180.0;
        k3 = -1.0 / 60.0 + th2 / 1260.0;
    }
    else {
        double th = sqrt(th2), sn = sin(th), cs = cos(th);
        c2 = (1.0 - cs) / th2;
        c3 = (th - sn) / (th2 * th);
        k2 = (sn / th - 2.0 * c2) / th2;
        k3 = (c2 - 3.0 * c3) / th2;
    }
    double b0 = z1 * n2 - z2 * n1, b1 = z2 * n0 - z0 * n2, b2 = z0 * n1 - z1 * n0;
    double d0 = z1 * b2 - z2 * b1, d1 = z2 * b0 - z0 * b2, d2 = z0 * b1 - z1 * b0;
    double f0 = n1 * b2 - n2 * b1, f1 = n2 * b0 - n0 * b2, f2 = n0 * b1 - n1 * b0;
    double a0 = zdd[0] - n0 * taudot, a1 = zdd[1] - n1 * taudot, a2 = zdd[2] - n2 * taudot;
    double g0 = z1 * a2 - z2 * a1, g1 = z2 * a0 - z0 * a2, g2 = z0 * a1 - z1 * a0;
    double h0 = z1 * g2 - z2 * g1, h1 = z2 * g0 - z0 * g2, h2 = z0 * g1 - z1 * g0;
    double dot = z0 * n0 + z1 * n1 + z2 * n2;
    double it = 1.0 / tau;
    double it2 = it * it;
    out[0] = w * r;
    out[1] = x * r;
    out[2] = y * r;
    out[3] = zz * r;
    out[4] = (n0 + c2 * b0 + c3 * d0) * it;
    out[5] = (n1 + c2 * b1 + c3 * d1) * it;
    out[6] = (n2 + c2 * b2 + c3 * d2) * it;
    out[7] = (a0 + c2 * g0 + c3 * h0 + dot * (k2 * b0 + k3 * d0) + c3 * f0) * it2;
    out[8] = (a1 + c2 * g1 + c3 * h1 + dot * (k2 * b1 + k3 * d1) + c3 * f1) * it2;
    out[9] = (a2 + c2 * g2 + c3 * h2 + dot * (k2 * b2 + k3 * d2) + c3 * f2) * it2;
}

/* QuaternionSystem.advance; returns done (0/1) or -1 on error */
static int
ori_advance(Stepper *S, const ClockState *c, double s_start, double y_phase, double disc_h)
{
    PyObject *od = S->od;
    int fa_valid;
    double m_h, fa[3], z[3], n[3], g[4], e0[3], tol2;
    if (get_b(od, K_Fa_valid, &fa_valid) < 0 || get_f(od, K_m_h, &m_h) < 0 || get_vec(od, K_z, z, 3) < 0 ||
        get_vec(od, K_zeta, n, 3) < 0 || get_vec(od, K_goal, g, 4) < 0 || get_vec(od, K_e0, e0, 3) < 0 ||
        get_f(od, K_tol2, &tol2) < 0)
        return -1;
    if (m_h != disc_h && !isnan(m_h) && put_f(od, K_m_h, NAN) < 0) /* its cached (2, 4) list is stale */
        return -1;
    const double *m = S->discM;
    const double p00 = m[0], p01 = m[1], ga0 = m[2], gb0 = m[3], p10 = m[4], p11 = m[5], ga1 = m[6], gb1 = m[7];
    if (!fa_valid)
        ori_input(S, y_phase, e0, s_start, fa);
    else if (get_vec(od, K_Fa, fa, 3) < 0)
        return -1;
    double fb[3];
    for (int j = 0; j < c->n_sub; j++) {
        double sj = PyFloat_AS_DOUBLE(PyList_GET_ITEM(S->s_sub, j));
        ori_input(S, y_phase, e0, sj, fb);
        double zn[3], nn[3];
        for (int i = 0; i < 3; i++) {
            zn[i] = p00 * z[i] + p01 * n[i] + ga0 * fa[i] + gb0 * fb[i];
            nn[i] = p10 * z[i] + p11 * n[i] + ga1 * fa[i] + gb1 * fb[i];
        }
        for (int i = 0; i < 3; i++) {
            z[i] = zn[i];
            n[i] = nn[i];
            fa[i] = fb[i];
        }
    }
    if (put_vec3(od, K_z, z) < 0 || put_vec3(od, K_zeta, n) < 0 || put_vec3(od, K_Fa, fa) < 0 ||
        put_b(od, K_Fa_valid, 1) < 0)
        return -1;
    double zdd[3];
    for (int i = 0; i < 3; i++)
        zdd[i] = -S->K * z[i] - S->D * n[i] + fa[i];
    ori_write(z, n, g, c->tau, c->taudot, zdd, S->oblock);
    return z[0] * z[0] + z[1] * z[1] + z[2] * z[2] < tol2;
}

/* ------------------------------------------------------------------ the step */
static int
write_outputs(Stepper *S, PyObject *out, double tau_b, double taudot)
{
    const int d = S->d;
    double *e = S->zf, *v = e + d, *fb = e + 3 * d, *g = e + 4 * d;
    const double *O = S->O;
    const double o11 = O[6], o20 = O[10], o21 = O[11], o23 = O[13];
    (void)tau_b;
    (void)taudot;
    PyObject *block = PyObject_GetAttr(out, K_block);
    if (block == NULL)
        return -1;
    if (block != Py_None) {
        if (block != S->last_block) {
            double *p = bind_array(block, 3 * d, "out.block");
            if (p == NULL) {
                Py_DECREF(block);
                return -1;
            }
            Py_XSETREF(S->last_block, block); /* keeps the reference */
            S->blockp = p;
        }
        else
            Py_DECREF(block);
        double *B = S->blockp;
        for (int i = 0; i < d; i++) {
            B[i] = e[i] + g[i];
            B[d + i] = o11 * v[i];
            B[2 * d + i] = o20 * e[i] + o21 * v[i] + o23 * fb[i];
            S->x[i] = B[i];
        }
        return 0;
    }
    Py_DECREF(block);
    /* no block: the three arrays, as the numpy path writes them */
    static const char *names[3] = {"x", "xd", "xdd"};
    for (int i = 0; i < d; i++)
        S->x[i] = S->goal[i] + e[i];
    for (int r = 0; r < 3; r++) {
        PyObject *a = PyObject_GetAttrString(out, names[r]);
        if (a == NULL)
            return -1;
        Py_buffer b;
        if (PyObject_GetBuffer(a, &b, PyBUF_FORMAT | PyBUF_STRIDES | PyBUF_WRITABLE) < 0) {
            Py_DECREF(a);
            return -1;
        }
        if (!native_float64(&b) || b.ndim != 1 || b.shape[0] != d) {
            PyBuffer_Release(&b);
            Py_DECREF(a);
            PyErr_Format(PyExc_ValueError, "out.%s: expected a writable float64 array of shape (%d,)", names[r], d);
            return -1;
        }
        for (int i = 0; i < d; i++) {
            double val = r == 0 ? S->x[i] : r == 1 ? o11 * v[i] : o20 * e[i] + o21 * v[i] + o23 * fb[i];
            *(double *)((char *)b.buf + i * b.strides[0]) = val;
        }
        PyBuffer_Release(&b);
        Py_DECREF(a);
    }
    return 0;
}

static PyObject *
Stepper_step(Stepper *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "step(dt, deadline, out, orientation_out)");
        return NULL;
    }
    if (self->keep == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper is not bound (__init__ did not complete)");
        return NULL;
    }
    CLEAR_UPPER();
    Stepper *S = self;
    double dt = PyFloat_AsDouble(args[0]);
    double deadline = PyFloat_AsDouble(args[1]);
    if (PyErr_Occurred())
        return NULL;
    PyObject *cd = S->cd, *pd = S->pd;
    const int d = S->d;
    /* ---- the clock's state */
    ClockState c;
    PyObject *s_obj = item(cd, K_s), *tau_obj = item(cd, K_tau);
    if (s_obj == NULL || tau_obj == NULL)
        return NULL;
    Py_INCREF(s_obj);
    Py_INCREF(tau_obj);
    PyObject *ret = NULL;
    long substeps0;
    {
        PyObject *o = item(cd, K_substeps_taken);
        if (o == NULL)
            goto done;
        substeps0 = PyLong_AsLong(o);
        if (substeps0 == -1 && PyErr_Occurred())
            goto done;
    }
    c.s = PyFloat_AsDouble(s_obj);
    c.tau = PyFloat_AsDouble(tau_obj);
    if (PyErr_Occurred() || get_f(cd, K_t, &c.t) < 0 || get_f(cd, K_last_deadline, &c.last) < 0 ||
        get_b(cd, K_deadline_missed, &c.missed) < 0 || get_f(cd, K_s_hat, &c.s_hat) < 0)
        goto done;
    c.s_hat_changed = 0;
    c.substeps = substeps0;
    int missed0 = c.missed;
    /* ---- Clock.advance */
    const double s_a = c.s, tau_a = c.tau;
    double dtheta;
    if (S->fast_poly && deadline == c.last && c.t != 0.0 && !c.missed) {
        dtheta = dt / tau_a;
        c.taudot = 0.0;
    }
    else if (advance_tau(S, &c, dt, deadline, &dtheta) < 0)
        goto done;
    const double tau_b = c.tau;
    int n_sub;
    if (dtheta <= S->theta_max)
        n_sub = 1;
    else {
        double q = ceil(dtheta / S->theta_max);
        n_sub = q < (double)S->max_sub ? (int)q : (int)S->max_sub;
        c.substeps += n_sub - 1;
    }
    c.n_sub = n_sub;
    const double h = dtheta / n_sub;
    c.h = h;
    double s = s_a;
    for (int j = 1; j <= n_sub; j++) {
        s = integrate(S, s, h);
        double tj = j == n_sub ? tau_b : tau_a + (tau_b - tau_a) * ((double)j / n_sub);
        if (PyList_SetItem(S->s_sub, j - 1, PyFloat_FromDouble(s)) < 0 ||
            PyList_SetItem(S->tau_sub, j - 1, PyFloat_FromDouble(tj)) < 0)
            goto done;
    }
    c.s = s;
    c.t += dt;
    /* ---- PositionSystem.advance */
    PosState p;
    int fa_valid;
    double M3_h, disc_h, tol2;
    if (get_b(pd, K_Fa_valid, &fa_valid) < 0 || get_f(pd, K_y_phase, &p.y_phase) < 0 ||
        get_f(pd, K_c_last, &p.c_last) < 0 || get_b(pd, K_has_gd, &p.has_gd) < 0 ||
        get_f(pd, K_k_gd, &p.k_gd) < 0 || get_f(pd, K_M3_h, &M3_h) < 0 || get_f(pd, K_tol2, &tol2) < 0 ||
        get_f(S->dd, K_h, &disc_h) < 0)
        goto done;
    p.k_gd_changed = 0;
    if (h != M3_h) {
        if (h != disc_h) {
            discretise(S->K, S->D, h, S->discM);
            disc_h = h;
            if (put_f(S->dd, K_h, h) < 0)
                goto done;
        }
        for (int k = 0; k < 4; k++) {
            S->M3[k] = S->discM[k];
            S->M3[5 + k] = S->discM[4 + k];
        }
        if (put_f(pd, K_M3_h, h) < 0)
            goto done;
    }
    double *Fa = S->zf + 2 * d, *Fb = S->zf + 3 * d;
    if (!fa_valid) {
        if (p.y_phase == s_a)
            pos_input_again(S, &p, s_a, tau_a, Fa);
        else
            pos_input(S, &p, s_a, tau_a, Fa);
    }
    for (int j = 0; j < n_sub; j++) {
        double sj = PyFloat_AS_DOUBLE(PyList_GET_ITEM(S->s_sub, j));
        double tj = PyFloat_AS_DOUBLE(PyList_GET_ITEM(S->tau_sub, j));
        pos_input(S, &p, sj, tj, Fb);
        spring_step(S);
    }
    /* outputs: O depends on tau and taudot only (cached under _O_key) */
    {
        PyObject *key = item(pd, K_O_key);
        if (key == NULL)
            goto done;
        int same = PyTuple_Check(key) && PyTuple_GET_SIZE(key) == 2 &&
                   PyFloat_AsDouble(PyTuple_GET_ITEM(key, 0)) == tau_b &&
                   PyFloat_AsDouble(PyTuple_GET_ITEM(key, 1)) == c.taudot;
        if (PyErr_Occurred())
            goto done;
        if (!same) {
            double itau2 = 1.0 / (tau_b * tau_b);
            double *O = S->O;
            O[6] = 1.0 / tau_b;
            O[10] = -S->K * itau2;
            O[11] = -(S->D + c.taudot) * itau2;
            O[12] = 0.0;
            O[13] = itau2;
            O[14] = 0.0;
            if (put(pd, K_O_key, Py_BuildValue("(dd)", tau_b, c.taudot)) < 0)
                goto done;
        }
    }
    if (write_outputs(S, args[2], tau_b, c.taudot) < 0)
        goto done;
    double ee = 0.0;
    for (int i = 0; i < d; i++)
        ee += S->zf[i] * S->zf[i];
    int done_flag = ee < tol2;
    if ((!fa_valid && put_b(pd, K_Fa_valid, 1) < 0) || put_f(pd, K_y_phase, p.y_phase) < 0 ||
        put_f(pd, K_c_last, p.c_last) < 0 || (p.k_gd_changed && put_f(pd, K_k_gd, p.k_gd) < 0))
        goto done;
    /* ---- QuaternionSystem.advance */
    if (S->od != NULL) {
        int r = ori_advance(S, &c, s_a, p.y_phase, disc_h);
        if (r < 0)
            goto done;
        done_flag = r && done_flag;
        if (args[3] != Py_None) {
            PyObject *blk = PyObject_GetAttr(args[3], K_block);
            if (blk == NULL)
                goto done;
            double *ob = bind_array(blk, 10, "orientation_out.block");
            Py_DECREF(blk);
            if (ob == NULL)
                goto done;
            memcpy(ob, S->oblock, 10 * sizeof(double));
        }
    }
    /* ---- the clock's state back, then Clock.finish */
    int converged;
    if (get_b(cd, K_converged, &converged) < 0)
        goto done;
    if (!converged) {
        if (done_flag) {
            if (put_b(cd, K_converged, 1) < 0 || put_f(cd, K_final_time, c.t) < 0)
                goto done;
        }
        else if (c.t > deadline + 1e-9)
            c.missed = 1;
    }
    if (PyDict_SetItem(cd, K_s_start, s_obj) < 0 || PyDict_SetItem(cd, K_tau_start, tau_obj) < 0 ||
        PyDict_SetItem(cd, K_last_deadline, args[1]) < 0 || put_f(cd, K_t, c.t) < 0 || put_f(cd, K_s, c.s) < 0 ||
        put_f(cd, K_tau, c.tau) < 0 || put_f(cd, K_taudot, c.taudot) < 0 || put_f(cd, K_h, h) < 0 ||
        put(cd, K_n_sub, PyLong_FromLong(n_sub)) < 0 ||
        (c.substeps != substeps0 && put(cd, K_substeps_taken, PyLong_FromLong(c.substeps)) < 0) ||
        (c.missed != missed0 && put_b(cd, K_deadline_missed, c.missed) < 0) ||
        (c.s_hat_changed && put_f(cd, K_s_hat, c.s_hat) < 0))
        goto done;
    ret = Py_None;
    Py_INCREF(ret);
done:
    Py_DECREF(s_obj);
    Py_DECREF(tau_obj);
    return ret;
}

/* ------------------------------------------------------------------ binding */
static int
param_f(PyObject *params, const char *name, double *out)
{
    PyObject *o = PyDict_GetItemString(params, name);
    if (o == NULL) {
        PyErr_Format(PyExc_KeyError, "params: %s is missing", name);
        return -1;
    }
    *out = PyFloat_AsDouble(o);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int
param_i(PyObject *params, const char *name, int *out)
{
    double v;
    if (param_f(params, name, &v) < 0)
        return -1;
    *out = (int)v;
    return 0;
}

static PyObject *
instance_dict(Stepper *self, PyObject *obj)
{
    PyObject *dict = PyObject_GenericGetDict(obj, NULL);
    if (dict == NULL)
        return NULL;
    if (PyList_Append(self->keep, dict) < 0) {
        Py_DECREF(dict);
        return NULL;
    }
    Py_DECREF(dict);
    return dict; /* borrowed; owned by keep */
}

static int
Stepper_init(Stepper *self, PyObject *args, PyObject *kwds)
{
    PyObject *clock, *pos, *ori, *params;
    (void)kwds;
    if (self->keep != NULL) {
        PyErr_SetString(PyExc_TypeError, "Stepper is already bound");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "OOOO!", &clock, &pos, &ori, &PyDict_Type, &params))
        return -1;
    PyObject *keep = PyList_New(0);
    if (keep == NULL)
        return -1;
    self->keep = keep;
    Stepper *S = self;
#define P_F(name) \
    if (param_f(params, #name, &S->name) < 0) \
        goto fail;
#define P_I(name) \
    if (param_i(params, #name, &S->name) < 0) \
        goto fail;
    P_I(law) P_I(poly) P_I(literal) P_I(every_step) P_I(fast_poly) P_I(analytic) P_I(first_order) P_I(scaled_fb)
    P_I(d) P_I(nk) P_I(nt) P_F(alpha) P_F(delta) P_F(alpha_prime) P_F(tau_min) P_F(tau_max) P_F(theta_max)
    P_F(max_rate) P_F(k_tau) P_F(tau_demo) P_F(duration) P_F(K) P_F(D)
#undef P_F
#undef P_I
    if (S->d < 1 || S->d > MAXD || S->nk < 1 || S->nt < 1 || S->law < 0 || S->law > 3) {
        PyErr_Format(PyExc_ValueError, "Stepper: unsupported sizes or law (d=%d, n_kernels=%d, law=%d)", S->d,
                     S->nk, S->law);
        goto fail;
    }
    const int d = S->d, nk = S->nk;
    if ((S->cd = instance_dict(S, clock)) == NULL || (S->pd = instance_dict(S, pos)) == NULL)
        goto fail;
    PyObject *disc = PyObject_GetAttrString(pos, "_disc");
    if (disc == NULL || PyList_Append(keep, disc) < 0) {
        Py_XDECREF(disc);
        goto fail;
    }
    Py_DECREF(disc);
    if ((S->dd = instance_dict(S, disc)) == NULL)
        goto fail;
    S->pos = pos;
    if (PyList_Append(keep, pos) < 0)
        goto fail;
    S->s_sub = PyObject_GetAttrString(clock, "s_sub");
    S->tau_sub = PyObject_GetAttrString(clock, "tau_sub");
    if (S->s_sub == NULL || S->tau_sub == NULL || PyList_Append(keep, S->s_sub) < 0 ||
        PyList_Append(keep, S->tau_sub) < 0)
        goto fail;
    Py_DECREF(S->s_sub);
    Py_DECREF(S->tau_sub);
    if (!PyList_CheckExact(S->s_sub) || !PyList_CheckExact(S->tau_sub) ||
        PyList_GET_SIZE(S->s_sub) != PyList_GET_SIZE(S->tau_sub) || PyList_GET_SIZE(S->s_sub) < 1) {
        PyErr_SetString(PyExc_ValueError, "clock.s_sub, clock.tau_sub: expected two lists of the same length");
        goto fail;
    }
    S->max_sub = PyList_GET_SIZE(S->s_sub);
#define B(field, owner, attr, n) \
    if ((S->field = bind_attr(S, owner, attr, n)) == NULL) \
        goto fail;
    B(zf, pos, "_zf", 5 * d)
    B(SBT, pos, "_SBT", (d + 1) * nk)
    B(psi, pos, "_psi", nk)
    B(y, pos, "_y", d + 1)
    B(dl, pos, "_delta", d)
    B(kgd, pos, "_kgd", d)
    B(gd, pos, "_gd", d)
    B(M3, pos, "_M3", 15)
    B(O, pos, "_O", 15)
    B(x, pos, "x", d)
    B(goal, pos, "goal", d)
    B(expo, pos, "_expo", 3 * nk)
    B(inv_delta, pos, "_inv_delta", d)
    B(S_aug, pos, "_S_aug", d * (d + 1))
    B(discM, disc, "M", 8)
    PyObject *dmp = PyObject_GetAttrString(pos, "dmp");
    if (dmp == NULL || PyList_Append(keep, dmp) < 0) {
        Py_XDECREF(dmp);
        goto fail;
    }
    Py_DECREF(dmp);
    B(s_table, dmp, "_s_table", S->nt)
    B(r_table, dmp, "_r_table", S->nt * d)
    if (ori != Py_None) {
        if ((S->od = instance_dict(S, ori)) == NULL)
            goto fail;
        B(oB, ori, "_B", 4 * nk)
        B(opsi, ori, "_psi", nk)
        B(oy, ori, "_y", 4)
        PyObject *out = PyObject_GetAttrString(ori, "out");
        if (out == NULL || PyList_Append(keep, out) < 0) {
            Py_XDECREF(out);
            goto fail;
        }
        Py_DECREF(out);
        B(oblock, out, "block", 10)
    }
#undef B
    return 0;
fail:
    Py_CLEAR(self->keep);
    return -1;
}

static void
Stepper_dealloc(Stepper *self)
{
    Py_XDECREF(self->keep);
    Py_XDECREF(self->last_block);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Stepper_methods[] = {
    {"step", (PyCFunction)(void (*)(void))Stepper_step, METH_FASTCALL,
     "step(dt, deadline, out, orientation_out): Clock.advance, the systems' advance, Clock.finish"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject StepperType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "wbc_dmp.dmp._step.Stepper",
    .tp_basicsize = sizeof(Stepper),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "One execution's DMP step on its bound state (see wbc_dmp/dmp/compiled.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Stepper_init,
    .tp_dealloc = (destructor)Stepper_dealloc,
    .tp_methods = Stepper_methods,
};

static struct PyModuleDef step_module = {PyModuleDef_HEAD_INIT, "_step", "Compiled DMP control step.", -1, NULL,
                                         NULL, NULL, NULL, NULL};

PyMODINIT_FUNC
PyInit__step(void)
{
    struct {
        PyObject **key;
        const char *name;
    } names[] = {{&K_t, "t"},
                 {&K_s, "s"},
                 {&K_tau, "tau"},
                 {&K_s_start, "s_start"},
                 {&K_tau_start, "tau_start"},
                 {&K_taudot, "taudot"},
                 {&K_n_sub, "n_sub"},
                 {&K_h, "h"},
                 {&K_last_deadline, "_last_deadline"},
                 {&K_deadline_missed, "deadline_missed"},
                 {&K_s_hat, "_s_hat"},
                 {&K_substeps_taken, "substeps_taken"},
                 {&K_converged, "converged"},
                 {&K_final_time, "final_time"},
                 {&K_Fa_valid, "_Fa_valid"},
                 {&K_y_phase, "_y_phase"},
                 {&K_c_last, "_c_last"},
                 {&K_has_gd, "_has_gd"},
                 {&K_k_gd, "_k_gd"},
                 {&K_M3_h, "_M3_h"},
                 {&K_O_key, "_O_key"},
                 {&K_tol2, "_tol2"},
                 {&K_axes_valid, "_axes_valid"},
                 {&K_any_axis, "_any_axis"},
                 {&K_mu2, "_mu2"},
                 {&K_z, "_z"},
                 {&K_zeta, "zeta"},
                 {&K_Fa, "_Fa"},
                 {&K_goal, "goal"},
                 {&K_e0, "_e0"},
                 {&K_m_h, "_m_h"},
                 {&K_block, "block"},
                 {&K_update_axes, "_update_axes"}};
    DETECT_AVX();
    for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++)
        if ((*names[i].key = PyUnicode_InternFromString(names[i].name)) == NULL)
            return NULL;
    if (PyType_Ready(&StepperType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&step_module);
    if (m == NULL)
        return NULL;
    if (PyModule_AddIntConstant(m, "MAXD", MAXD) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&StepperType);
    if (PyModule_AddObject(m, "Stepper", (PyObject *)&StepperType) < 0) {
        Py_DECREF(&StepperType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
