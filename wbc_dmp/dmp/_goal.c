/*
 * The goal path of a control tick, compiled: the common cases of the tracker front-end
 * (wbc_dmp/tracking/frontend.py: a tracked sample, a governed tick), which run in Python on every tick (the governor)
 * or on every new sample (Kalman update, (22)). (The goal frame (8) of the position system is in the
 * DMP step, wbc_dmp/dmp/core.py.)
 *
 * The Python code is the reference: each function here computes the same quantities with the same
 * formulas in the same order of operations (scalar code, no contraction into fused multiply-adds:
 * -std=c99) on the objects' own attributes and arrays, which it reads and writes as the Python path
 * leaves them, so either path can take the next tick; tests/test_goal_compiled.py holds the two
 * against each other, tick by tick. Each fast path handles one common case and returns -1, having
 * written nothing, for everything else (the fault ladder, jumps, re-acquisition, a lost tracker, the
 * workspace boundary, inputs of another type), which the Python path then runs.
 *
 *   tracked_sample(fe, consts, t, x) -> 1 / -1
 *        TrackerFrontEnd.sample's common case (a valid, unlost Kalman track, a finite float64 sample
 *        in time, no jump): the jump gate, _SharedKalman._q, _step_cov and update, written into fe and
 *        its filter.
 *   governed_tick(fe, consts, t, dt, deadline, tau, taudot) -> 1 / 0 / -1
 *        TrackerFrontEnd.tick's common case (a valid, unlost track, no deadline jump, the governor
 *        on, inside the workspace's inner ball): _estimate_goal and _gain for a fresh estimate,
 *        _govern (the goal's acceleration over the tick included) and the hand-over (goal, goal
 *        velocity and the velocity fed to (21)).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "../_avx.h" /* CLEAR_UPPER(), DETECT_AVX(): see there */
#include "../_float64.h" /* float64 buffers, scaled_hypot: see there */

#define MAXD 16

/* A list or tuple of exactly n floats (n <= MAXD) into out; -1 with a ValueError otherwise. */
static int
read_vec(PyObject *o, Py_ssize_t n, double *out, const char *name)
{
    if (!(PyList_Check(o) || PyTuple_Check(o)) || PySequence_Fast_GET_SIZE(o) != n) {
        PyErr_Format(PyExc_ValueError, "%s: expected a list or tuple of %zd floats", name, n);
        return -1;
    }
    PyObject **it = PySequence_Fast_ITEMS(o);
    for (Py_ssize_t i = 0; i < n; i++) {
        double x = PyFloat_AsDouble(it[i]);
        if (x == -1.0 && PyErr_Occurred())
            return -1;
        out[i] = x;
    }
    return 0;
}

static PyObject *
new_list(const double *x, Py_ssize_t n)
{
    PyObject *l = PyList_New(n);
    if (l == NULL)
        return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(x[i]);
        if (f == NULL) {
            Py_DECREF(l);
            return NULL;
        }
        PyList_SET_ITEM(l, i, f);
    }
    return l;
}

static int
get_double(PyObject *o, double *x)
{
    *x = PyFloat_AsDouble(o);
    return (*x == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

/* ------------------------------------------------------------------ the governed tick */
static PyObject *F_valid, *F_lost, *F_fresh, *F_t_seen, *F_T_prev, *F_settled, *F_gc, *F_gcd, *F_gh, *F_gdh, *F_t_gh,
    *F_g, *F_gd, *F_t_push, *F_t_tick, *F_Tdot, *F_events, *F_governor_ticks, *F_goal, *F_goal_velocity, *F_t_last,
    *F_p, *F_v, *F_a, *F_position, *F_velocity, *F_gacc, *F_feed_velocity;

/* wbc_dmp.dmp.goal._bend: y = x up to c, then c + b (1 - exp(-(x - c) / b)); b = 0: min(x, c) */
static double
bend(double x, double c, double b, double *dy)
{
    if (!(x > c)) {
        *dy = 1.0;
        return x;
    }
    if (!(b > 0.0)) {
        *dy = 0.0;
        return c;
    }
    const double e = exp(-(x - c) / b);
    *dy = e;
    return c + b * (1.0 - e);
}

/* wbc_dmp.dmp.goal.prediction_gain: (22)'s gain k and its partial derivatives (prediction 0: none,
   1: eq22, 2: eq22_smooth with t_b = tb), the horizon bounded by H (inf: as printed) */
static void
gain22(double t, double T, int prediction, double tb, double H, double *k, double *k_t, double *k_T)
{
    const double r = T - t;
    if (!(0.0 < T && T < INFINITY) || !(r > 0.0) || prediction == 0) {
        *k = *k_t = *k_T = 0.0;
        return;
    }
    const double w = t / T;
    double h, dh, b;
    if (prediction == 1) {
        if (!(r > 4.0 * H || r * w > H)) { /* as printed */
            *k = r * w;
            *k_t = 1.0 - 2.0 * w;
            *k_T = w * w;
            return;
        }
        h = r, dh = 1.0, b = 0.0;
    } else {
        const double e = exp(-r / tb);
        h = r * (1.0 - e);
        dh = 1.0 - e + (r / tb) * e;
        b = tb;
    }
    double d_rho, dk;
    const double rho = bend(h, 4.0 * H, b, &d_rho);
    d_rho *= dh;
    *k = bend(rho * w, H, b, &dk);
    *k_t = dk * (rho / T - d_rho * w);
    *k_T = dk * (d_rho * w - rho * w / T);
}

/* attribute of o as a double: 1, or 0 if it is not a float (-1: error) */
static int
fattr(PyObject *o, PyObject *name, double *x)
{
    PyObject *a = PyObject_GetAttr(o, name);
    if (a == NULL)
        return -1;
    int ok = PyFloat_CheckExact(a);
    if (ok)
        *x = PyFloat_AS_DOUBLE(a);
    Py_DECREF(a);
    return ok;
}

/* attribute of o: 1 (True), 0 (False), -2 (anything else), -1 (error) */
static int
battr(PyObject *o, PyObject *name)
{
    PyObject *a = PyObject_GetAttr(o, name);
    if (a == NULL)
        return -1;
    int r = a == Py_True ? 1 : (a == Py_False ? 0 : -2);
    Py_DECREF(a);
    return r;
}

/* attribute of o, a list of d floats, into x: 1, or 0 if it is not such a list (-1: error) */
static int
lattr(PyObject *o, PyObject *name, Py_ssize_t d, double *x)
{
    PyObject *l = PyObject_GetAttr(o, name);
    if (l == NULL)
        return -1;
    int ok = PyList_Check(l) && PyList_GET_SIZE(l) == d;
    for (Py_ssize_t i = 0; ok && i < d; i++) {
        PyObject *f = PyList_GET_ITEM(l, i);
        ok = PyFloat_CheckExact(f);
        if (ok)
            x[i] = PyFloat_AS_DOUBLE(f);
    }
    Py_DECREF(l);
    return ok;
}

static int
set_float(PyObject *o, PyObject *name, double x)
{
    PyObject *f = PyFloat_FromDouble(x);
    if (f == NULL)
        return -1;
    int r = PyObject_SetAttr(o, name, f);
    Py_DECREF(f);
    return r;
}

static int
set_list(PyObject *o, PyObject *name, const double *x, Py_ssize_t d, PyObject **keep)
{
    PyObject *l = new_list(x, d);
    if (l == NULL)
        return -1;
    int r = PyObject_SetAttr(o, name, l);
    if (keep != NULL && r == 0)
        *keep = l;
    else
        Py_DECREF(l);
    return r;
}

/* a writable float64 array attribute of o, of d elements: x written into it */
static int
write_array(PyObject *o, PyObject *name, const double *x, Py_ssize_t d)
{
    PyObject *a = PyObject_GetAttr(o, name);
    if (a == NULL)
        return -1;
    Py_buffer b;
    double *p = float64_buffer(a, d, &b, "goal");
    Py_DECREF(a);
    if (p == NULL)
        return -1;
    memcpy(p, x, d * sizeof(double));
    PyBuffer_Release(&b);
    return 0;
}

static double
dist(const double *a, const double *b, Py_ssize_t d)
{
    double e[MAXD];
    for (Py_ssize_t i = 0; i < d; i++)
        e[i] = a[i] - b[i];
    return scaled_hypot(e, d);
}

static int
same(const double *a, const double *b, Py_ssize_t d)
{
    for (Py_ssize_t i = 0; i < d; i++)
        if (!(a[i] == b[i]))
            return 0;
    return 1;
}

#define NCONST 22
/* governed_tick(fe, consts, t, dt, deadline, tau, taudot) -> 1 or 0 (what TrackerFrontEnd.tick returns),
   or -1 with nothing read into or written to fe beyond its attributes' values: the Python path. */
static PyObject *
governed_tick(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "governed_tick(fe, consts, t, dt, deadline, tau, taudot)");
        return NULL;
    }
    PyObject *fe = args[0];
    double c[NCONST], t, dt, T;
    if (read_vec(args[1], NCONST, c, "consts") < 0 || get_double(args[2], &t) < 0 || get_double(args[3], &dt) < 0 ||
        get_double(args[4], &T) < 0)
        return NULL;
    const Py_ssize_t d = (Py_ssize_t)c[0];
    const double lost_timeout = c[1], w2 = c[2], w1 = c[3], a_max = c[4], v_max = c[5], K = c[6], D = c[7],
                 push_accel = c[8], push_period = c[9], jump_rate = c[11], inner2 = c[12];
    const int feed = c[10] != 0.0;
    const double *centre = c + 13;
    const int feedback = (int)c[16], prediction = (int)c[17], has_kf = c[19] != 0.0; /* (modes of _goal.estimate) */
    const double tb = c[18], horizon = c[21];
    const int accel_fb = c[20] != 0.0; /* goal_accel_feedback: (21) fed the goal's acceleration too */
    double tau_h = 1e-3, tau = NAN, taudot; /* (NaN: no tau given) */
    if (get_double(args[6], &taudot) < 0)
        return NULL;
    if (args[5] != Py_None) {
        tau = PyFloat_AsDouble(args[5]);
        if (tau == -1.0 && PyErr_Occurred())
            return NULL;
        if (tau > 0.0)
            tau_h = tau;
    }
    if (d < 1 || d > MAXD || (inner2 >= 0.0 && d != 3))
        return PyLong_FromLong(-1);
    CLEAR_UPPER();
    int r;
#define NEED(expr)                                             \
    do {                                                       \
        if ((r = (expr)) <= 0)                                 \
            return r == -1 ? NULL : PyLong_FromLong(-1);       \
    } while (0)
    /* the cases the Python path takes: a bad clock, no track, lost, a new estimate, a deadline jump */
    if (!(dt > 0.0 && isfinite(dt) && isfinite(t) && T > 0.0 && isfinite(T)))
        return PyLong_FromLong(-1);
    if ((r = battr(fe, F_valid)) != 1 || (r = battr(fe, F_lost)) != 0)
        return r == -1 ? NULL : PyLong_FromLong(-1);
    const int fresh = battr(fe, F_fresh); /* a new estimate: (22) and the projection first */
    if (fresh < 0)
        return fresh == -1 ? NULL : PyLong_FromLong(-1);
    double t_seen, T_prev, t_gh, t_push;
    NEED(fattr(fe, F_t_seen, &t_seen));
    if (fresh)
        t_seen = t; /* silence is measured on the control clock */
    if (t - t_seen > lost_timeout)
        return PyLong_FromLong(-1); /* lost now */
    NEED(fattr(fe, F_T_prev, &T_prev));
    const double step = T - T_prev;
    if (!(fabs(step) <= jump_rate * dt))
        return PyLong_FromLong(-1); /* a deadline jump re-evaluates (22) */
    const int settled = fresh ? 0 : battr(fe, F_settled);
    if (settled < 0)
        return settled == -1 ? NULL : PyLong_FromLong(-1);
    if (settled) { /* nothing to integrate until the next estimate */
        if (set_float(fe, F_t_tick, t) < 0 || set_float(fe, F_Tdot, step / dt) < 0 || set_float(fe, F_T_prev, T) < 0)
            return NULL;
        return PyLong_FromLong(0);
    }
    double g[MAXD], gd[MAXD], gh[MAXD], tv[MAXD], acc[MAXD] = {0.0}, gl[MAXD], gdl[MAXD];
    double p[MAXD], v[MAXD], a[MAXD];
    NEED(lattr(fe, F_gc, d, g));
    NEED(lattr(fe, F_gcd, d, gd));
    NEED(lattr(fe, F_g, d, gl));
    NEED(lattr(fe, F_gd, d, gdl));
    NEED(fattr(fe, F_t_push, &t_push));
    if (fresh) { /* TrackerFrontEnd._estimate_goal: the same arithmetic as estimate() */
        double t_last;
        NEED(lattr(fe, F_p, d, p));
        NEED(lattr(fe, F_v, d, v));
        NEED(lattr(fe, F_a, d, a));
        NEED(fattr(fe, F_t_last, &t_last));
        const double hh = t - t_last;
        int moving = 0;
        for (Py_ssize_t i = 0; i < d; i++)
            moving |= v[i] != 0.0;
        const int forward = has_kf && 0.0 < hh && hh < lost_timeout && moving; /* (not lost here) */
        double k = 0.0, kdot = 0.0;
        if (feedback != 0) {
            double k_t, k_T;
            gain22(t, T, prediction, tb, horizon, &k, &k_t, &k_T);
            kdot = k_t + k_T * (step / dt);
        }
        for (Py_ssize_t i = 0; i < d; i++) {
            if (forward)
                p[i] = p[i] + hh * (v[i] + 0.5 * hh * a[i]);
            if (feedback == 0) {
                gh[i] = p[i];
                tv[i] = 0.0;
            } else {
                gh[i] = p[i] + k * v[i];
                tv[i] = feedback == 1 ? (1.0 + kdot) * v[i] + k * a[i] : v[i];
            }
        }
        if (inner2 >= 0.0) { /* the estimate inside the inner ball, else the Python path projects it */
            const double e0 = gh[0] - centre[0], e1 = gh[1] - centre[1], e2 = gh[2] - centre[2];
            if (!(e0 * e0 + e1 * e1 + e2 * e2 <= inner2))
                return PyLong_FromLong(-1);
        }
        t_gh = t;
    } else {
        NEED(lattr(fe, F_gh, d, gh));
        NEED(lattr(fe, F_gdh, d, tv));
        NEED(fattr(fe, F_t_gh, &t_gh));
    }
#undef NEED
    double gdh[MAXD]; /* the estimate's velocity, as stored (_gdh); the governor's target velocity: */
    memcpy(gdh, tv, d * sizeof(double));
    for (Py_ssize_t i = 0; i < d; i++) {
        if (!isfinite(g[i]))
            return PyLong_FromLong(-1); /* the first goal */
        if (!feed)
            tv[i] = 0.0;
    }
    /* TrackerFrontEnd._govern */
    double gd0[MAXD], gacc[MAXD];
    memcpy(gd0, gd, d * sizeof(double));
    const double h = t - t_gh;
    for (Py_ssize_t i = 0; i < d; i++)
        acc[i] = feed ? w2 * (gh[i] + h * tv[i] - g[i]) + w1 * (tv[i] - gd[i]) : w2 * (gh[i] - g[i]) - w1 * gd[i];
    const double an = scaled_hypot(acc, d);
    int limited = an > a_max;
    const double rr = limited ? dt * (a_max / an) : dt;
    for (Py_ssize_t i = 0; i < d; i++)
        gd[i] = gd[i] + rr * acc[i];
    const double vn = scaled_hypot(gd, d);
    if (vn > v_max) {
        for (Py_ssize_t i = 0; i < d; i++)
            gd[i] = gd[i] * (v_max / vn);
        limited = 1;
    }
    for (Py_ssize_t i = 0; i < d; i++) {
        g[i] = g[i] + dt * gd[i];
        gacc[i] = (gd[i] - gd0[i]) / dt; /* the acceleration the goal had over the tick */
    }
    if (inner2 >= 0.0) { /* ReachShell.project: inside its inner ball, else the Python path projects */
        const double e0 = g[0] - centre[0], e1 = g[1] - centre[1], e2 = g[2] - centre[2];
        if (!(e0 * e0 + e1 * e1 + e2 * e2 <= inner2))
            return PyLong_FromLong(-1);
    }
    int still = 1;
    for (Py_ssize_t i = 0; i < d; i++)
        still &= tv[i] == 0.0;
    const int settle = still && vn < 1e-9 && dist(g, gh, d) < 1e-9;
    /* the hand-over: K |dg| / tau^2 + D |dgd| / tau (the DMP's response to a held goal), or the period */
    const double hold = K * dist(g, gl, d) / (tau_h * tau_h) + D * dist(gd, gdl, d) / tau_h;
    const int push = fresh || !(hold < push_accel &&
                                (t - t_push < push_period - 1e-9 || (same(g, gl, d) && same(gd, gdl, d))));
    /* write the state as the Python path leaves it */
    PyObject *lg = NULL, *lgd = NULL;
    if (fresh) {
        if (PyObject_SetAttr(fe, F_fresh, Py_False) < 0 || set_float(fe, F_t_seen, t) < 0 ||
            set_list(fe, F_gh, gh, d, NULL) < 0 || set_list(fe, F_gdh, gdh, d, NULL) < 0 ||
            set_float(fe, F_t_gh, t) < 0 || write_array(fe, F_position, p, d) < 0 ||
            write_array(fe, F_velocity, v, d) < 0)
            return NULL;
    }
    if (set_float(fe, F_t_tick, t) < 0 || set_float(fe, F_Tdot, step / dt) < 0 || set_float(fe, F_T_prev, T) < 0 ||
        set_list(fe, F_gc, g, d, &lg) < 0)
        return NULL;
    if (set_list(fe, F_gcd, gd, d, &lgd) < 0 || PyObject_SetAttr(fe, F_settled, settle ? Py_True : Py_False) < 0 ||
        set_list(fe, F_gacc, gacc, d, NULL) < 0)
        goto fail;
    if (limited) {
        PyObject *ev = PyObject_GetAttr(fe, F_events);
        if (ev == NULL)
            goto fail;
        PyObject *n = PyObject_GetAttr(ev, F_governor_ticks), *one = PyLong_FromLong(1);
        PyObject *n1 = n == NULL || one == NULL ? NULL : PyNumber_Add(n, one); /* events.governor_ticks += 1 */
        int err = n1 == NULL || PyObject_SetAttr(ev, F_governor_ticks, n1) < 0;
        Py_XDECREF(n);
        Py_XDECREF(one);
        Py_XDECREF(n1);
        Py_DECREF(ev);
        if (err)
            goto fail;
    }
    if (push) { /* the same lists as the governor's state, as in Python */
        if (set_float(fe, F_t_push, t) < 0 || PyObject_SetAttr(fe, F_g, lg) < 0 || PyObject_SetAttr(fe, F_gd, lgd) < 0 ||
            write_array(fe, F_goal, g, d) < 0 || write_array(fe, F_goal_velocity, gd, d) < 0)
            goto fail;
        double feedv[MAXD]; /* the velocity fed to (21): + (tau / D) g'' with the acceleration feedback */
        const int with_acc = accel_fb && feedback != 0 && tau > 0.0;
        const double kf = with_acc ? tau / D : 0.0, kv = 1.0 + taudot / D;
        for (Py_ssize_t i = 0; i < d; i++)
            feedv[i] = with_acc ? kv * gd[i] + kf * gacc[i] : gd[i];
        if (write_array(fe, F_feed_velocity, feedv, d) < 0)
            goto fail;
    }
    Py_DECREF(lg);
    Py_DECREF(lgd);
    return PyLong_FromLong(push);
fail:
    Py_XDECREF(lg);
    Py_XDECREF(lgd);
    return NULL;
}

/* ------------------------------------------------------------------ a tracked sample */
static PyObject *S_cand, *S_kf, *S_P6, *S_dt, *S_Q, *S_raw;

/* tracked_sample(fe, consts, t, x) -> 1 (accepted: TrackerFrontEnd.sample's common case done) or -1
   (nothing written: the Python path). consts: d, lost_timeout, max_speed, jump_floor,
   velocity_trust^2, constant-acceleration model (1/0), q, R. */
static PyObject *
tracked_sample(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "tracked_sample(fe, consts, t, x)");
        return NULL;
    }
    PyObject *fe = args[0];
    double c[8];
    if (read_vec(args[1], 8, c, "consts") < 0)
        return NULL;
    const Py_ssize_t d = (Py_ssize_t)c[0];
    const double lost_timeout = c[1], max_speed = c[2], jump_floor = c[3], trust2 = c[4], q = c[6], R = c[7];
    const int ca = c[5] != 0.0;
    if (d < 1 || d > MAXD || !PyFloat_Check(args[2]))
        return PyLong_FromLong(-1);
    const double t = PyFloat_AS_DOUBLE(args[2]);
    double x[MAXD];
    { /* read_sample: a float64 array of shape (d,), finite, with a finite squared norm */
        Py_buffer b;
        if (PyObject_GetBuffer(args[3], &b, PyBUF_FORMAT | PyBUF_STRIDES) < 0) {
            PyErr_Clear();
            return PyLong_FromLong(-1);
        }
        int ok = native_float64(&b) && b.ndim == 1 && b.shape[0] == d;
        for (Py_ssize_t i = 0; ok && i < d; i++) {
            x[i] = *(const double *)((const char *)b.buf + i * b.strides[0]);
            ok = isfinite(x[i]);
        }
        PyBuffer_Release(&b);
        if (!ok || !isfinite(t))
            return PyLong_FromLong(-1);
        double n = scaled_hypot(x, d);
        if (!isfinite(n * n)) /* (read_sample tests math.hypot(*x); its square is _usable's test) */
            return PyLong_FromLong(-1);
        if (!isfinite(n))
            return PyLong_FromLong(-1);
    }
    CLEAR_UPPER();
    int r;
#define NEED(expr)                                       \
    do {                                                 \
        if ((r = (expr)) <= 0)                           \
            return r == -1 ? NULL : PyLong_FromLong(-1); \
    } while (0)
    if ((r = battr(fe, F_valid)) != 1 || (r = battr(fe, F_lost)) != 0)
        return r == -1 ? NULL : PyLong_FromLong(-1);
    double t_tick, t_last;
    NEED(fattr(fe, F_t_tick, &t_tick));
    NEED(fattr(fe, F_t_last, &t_last));
    const double dt = t - t_last;
    if (t > t_tick + lost_timeout || !(dt > 0.0) || dt > lost_timeout)
        return PyLong_FromLong(-1); /* a clock fault, or a fresh track */
    double p[MAXD], v[MAXD], a[MAXD], e[MAXD];
    NEED(lattr(fe, F_p, d, p));
    NEED(lattr(fe, F_v, d, v));
    NEED(lattr(fe, F_a, d, a));
    for (Py_ssize_t i = 0; i < d; i++)
        e[i] = x[i] - (p[i] + (v[i] + 0.5 * a[i] * dt) * dt);
    if (scaled_hypot(e, d) > max_speed * dt + jump_floor)
        return PyLong_FromLong(-1); /* a jump */
    PyObject *cand = PyObject_GetAttr(fe, S_cand);
    if (cand == NULL)
        return NULL;
    int empty = PyList_Check(cand) && PyList_GET_SIZE(cand) == 0;
    Py_DECREF(cand);
    if (!empty)
        return PyLong_FromLong(-1); /* candidates of a new track to clear */
    PyObject *kf = PyObject_GetAttr(fe, S_kf);
    if (kf == NULL)
        return NULL;
    double P[6], kp[MAXD], kv[MAXD], ka[MAXD], Q[6], kdt;
    if (kf == Py_None || (r = lattr(kf, S_P6, 6, P)) <= 0 || (r = lattr(kf, F_p, d, kp)) <= 0 ||
        (r = lattr(kf, F_v, d, kv)) <= 0 || (r = lattr(kf, F_a, d, ka)) <= 0 || (r = fattr(kf, S_dt, &kdt)) < 0) {
        Py_DECREF(kf);
        return (kf != Py_None && r == -1) ? NULL : PyLong_FromLong(-1);
    }
#undef NEED
    const int cached = r == 1 && kdt == dt; /* _SharedKalman._q's cache */
    if (cached) {
        PyObject *qt = PyObject_GetAttr(kf, S_Q);
        if (qt == NULL || read_vec(qt, 6, Q, "_Q") < 0) {
            Py_XDECREF(qt);
            Py_DECREF(kf);
            return NULL;
        }
        Py_DECREF(qt);
    } else if (ca) { /* the same operations as _q: h**n is pow(h, n) */
        Q[0] = q * pow(dt, 5.0) / 20;
        Q[1] = q * pow(dt, 4.0) / 8;
        Q[2] = q * pow(dt, 3.0) / 6;
        Q[3] = q * pow(dt, 3.0) / 3;
        Q[4] = q * dt * dt / 2;
        Q[5] = q * dt;
    } else {
        Q[0] = q * pow(dt, 3.0) / 3;
        Q[1] = q * dt * dt / 2;
        Q[2] = 0.0;
        Q[3] = q * dt;
        Q[4] = 0.0;
        Q[5] = 0.0;
    }
    /* _SharedKalman._step_cov and update, as kalman() */
    const double h = dt, h2 = 0.5 * h * h;
    const double p00 = P[0], p01 = P[1], p02 = P[2], p11 = P[3], p12 = P[4], p22 = P[5];
    const double a00 = p00 + h * p01 + h2 * p02, a01 = p01 + h * p11 + h2 * p12, a02 = p02 + h * p12 + h2 * p22;
    const double a11 = p11 + h * p12, a12 = p12 + h * p22;
    const double n00 = a00 + h * a01 + h2 * a02 + Q[0], n01 = a01 + h * a02 + Q[1], n02 = a02 + Q[2];
    const double n11 = a11 + h * a12 + Q[3], n12 = a12 + Q[4], n22 = p22 + Q[5];
    const double sv = n00 + R, k0 = n00 / sv, k1 = n01 / sv, k2 = n02 / sv;
    const double Pn[6] = {n00 - k0 * n00, n01 - k0 * n01, n02 - k0 * n02,
                          n11 - k1 * n01, n12 - k1 * n02, n22 - k2 * n02};
    for (Py_ssize_t i = 0; i < d; i++) {
        const double pp = kp[i] + h * kv[i] + h2 * ka[i], vp = kv[i] + h * ka[i], y = x[i] - pp;
        kp[i] = pp + k0 * y;
        kv[i] = vp + k1 * y;
        ka[i] = ka[i] + k2 * y;
    }
    /* write: the filter's state, then the front-end's (the same lists, as in Python) */
    PyObject *lp = NULL, *lv = NULL, *la = NULL;
    int err = 0;
    if (!cached) {
        PyObject *qt = Py_BuildValue("(dddddd)", Q[0], Q[1], Q[2], Q[3], Q[4], Q[5]);
        err = qt == NULL || PyObject_SetAttr(kf, S_Q, qt) < 0 || set_float(kf, S_dt, dt) < 0;
        Py_XDECREF(qt);
    }
    err = err || set_list(kf, S_P6, Pn, 6, NULL) < 0 || set_list(kf, F_p, kp, d, &lp) < 0 ||
          set_list(kf, F_v, kv, d, &lv) < 0 || set_list(kf, F_a, ka, d, &la) < 0;
    Py_DECREF(kf);
    err = err || PyObject_SetAttr(fe, F_p, lp) < 0;
    if (!err && Pn[3] <= trust2) /* a fresh track's velocity, once the filter trusts it */
        err = PyObject_SetAttr(fe, F_v, lv) < 0 || PyObject_SetAttr(fe, F_a, la) < 0;
    err = err || set_list(fe, S_raw, x, d, NULL) < 0 || set_float(fe, F_t_last, t) < 0 ||
          PyObject_SetAttr(fe, F_fresh, Py_True) < 0;
    Py_XDECREF(lp);
    Py_XDECREF(lv);
    Py_XDECREF(la);
    return err ? NULL : PyLong_FromLong(1);
}

static PyMethodDef goal_methods[] = {
    {"tracked_sample", (PyCFunction)(void (*)(void))tracked_sample, METH_FASTCALL,
     "tracked_sample(fe, consts, t, x) -> 1 (TrackerFrontEnd.sample's common case done) or -1 (the Python path)"},
    {"governed_tick", (PyCFunction)(void (*)(void))governed_tick, METH_FASTCALL,
     "governed_tick(fe, consts, t, dt, deadline, tau, taudot) -> 1 / 0 (TrackerFrontEnd.tick's common case) or -1 "
     "(nothing done: the Python path)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef goal_module = {PyModuleDef_HEAD_INIT, "_goal", "Compiled goal path (the tracker front-end).",
                                         -1, goal_methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC
PyInit__goal(void)
{
    DETECT_AVX();
    struct {
        PyObject **p;
        const char *s;
    } fnames[] = {{&F_valid, "_valid"},     {&F_lost, "_lost"},     {&F_fresh, "_fresh"},
                  {&F_t_seen, "_t_seen"},   {&F_T_prev, "_T_prev"}, {&F_settled, "_settled"},
                  {&F_gc, "_gc"},           {&F_gcd, "_gcd"},       {&F_gh, "_gh"},
                  {&F_gdh, "_gdh"},         {&F_t_gh, "_t_gh"},     {&F_g, "_g"},
                  {&F_gd, "_gd"},           {&F_t_push, "_t_push"}, {&F_t_tick, "_t_tick"},
                  {&F_Tdot, "_Tdot"},       {&F_events, "events"},  {&F_governor_ticks, "governor_ticks"},
                  {&F_goal, "goal"},        {&F_goal_velocity, "goal_velocity"},
                  {&F_t_last, "_t_last"},   {&F_p, "_p"},           {&F_v, "_v"},
                  {&F_a, "_a"},             {&F_position, "position"}, {&F_velocity, "velocity"},
                  {&F_gacc, "_gacc"},       {&F_feed_velocity, "feed_velocity"}};
    for (size_t i = 0; i < sizeof fnames / sizeof fnames[0]; i++)
        if ((*fnames[i].p = PyUnicode_InternFromString(fnames[i].s)) == NULL)
            return NULL;
    if ((S_cand = PyUnicode_InternFromString("_cand")) == NULL || (S_kf = PyUnicode_InternFromString("_kf")) == NULL ||
        (S_P6 = PyUnicode_InternFromString("P6")) == NULL || (S_dt = PyUnicode_InternFromString("_dt")) == NULL ||
        (S_Q = PyUnicode_InternFromString("_Q")) == NULL || (S_raw = PyUnicode_InternFromString("_raw")) == NULL)
        return NULL;
    PyObject *m = PyModule_Create(&goal_module);
    if (m == NULL)
        return NULL;
    if (PyModule_AddIntConstant(m, "MAXD", MAXD) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
