/*
 * Shared by the compiled modules (control/_glue.c, dmp/_step.c, dmp/_goal.c, robot/_plant.c):
 * reading numpy float64 buffers, numpy's NaN-propagating minimum / maximum, and math.hypot's
 * scaling. Include after Python.h. Every function is static inline: a module that does not use
 * one compiles no copy of it (and no unused-function warning).
 */
#ifndef WBC_DMP_FLOAT64_H
#define WBC_DMP_FLOAT64_H

#include <math.h>
#include <string.h>

/* Whether a buffer holds native float64 ("d", "@d", "=d", or the native one of "<d" / ">d") at
   strides that are whole elements. */
static inline int
native_float64(const Py_buffer *b)
{
    const int one = 1;
    const char native = *(const char *)&one ? '<' : '>';
    const char *f = b->format;
    if (b->itemsize != 8 || f == NULL)
        return 0;
    if (*f == '@' || *f == '=' || *f == native)
        f++;
    if (strcmp(f, "d") != 0)
        return 0;
    if (b->strides != NULL)
        for (int i = 0; i < b->ndim; i++)
            if (b->strides[i] % 8 != 0)
                return 0;
    return 1;
}

/* A writable C-contiguous native float64 buffer of exactly n elements, acquired into b (the caller
   releases it); NULL with a ValueError naming the argument otherwise (numpy's own message, about
   contiguity or writability, names none). */
static inline double *
float64_buffer(PyObject *o, Py_ssize_t n, Py_buffer *b, const char *name)
{
    const int got = PyObject_GetBuffer(o, b, PyBUF_FORMAT | PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) == 0;
    if (got && native_float64(b) && b->len == n * 8)
        return (double *)b->buf;
    if (got)
        PyBuffer_Release(b);
    PyErr_Clear();
    PyErr_Format(PyExc_ValueError, "%s: expected a writable C-contiguous native float64 array of %zd elements", name,
                 n);
    return NULL;
}

/* float64_buffer's data pointer, the buffer released: for arrays the caller keeps alive (numpy
   buffers do not move). */
static inline double *
bind_array(PyObject *o, Py_ssize_t n, const char *name)
{
    Py_buffer b;
    double *p = float64_buffer(o, n, &b, name);
    if (p != NULL)
        PyBuffer_Release(&b);
    return p;
}

/* np.minimum / np.maximum: NaN propagates from either operand */
static inline double
dmin(double a, double b)
{
    return (b < a || isnan(b)) ? b : a;
}

static inline double
dmax(double a, double b)
{
    return (b > a || isnan(b)) ? b : a;
}

/* hypot of n values the way math.hypot(*x) scales them: by the largest magnitude (inf wins over
   NaN). Agrees with math.hypot to an ulp or two (CPython also compensates the sum; a test checks
   1e-15). */
static inline double
scaled_hypot(const double *x, Py_ssize_t n)
{
    double m = 0.0;
    int nan = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double a = fabs(x[i]);
        if (a > m)
            m = a;
        nan |= isnan(a);
    }
    if (isinf(m))
        return m;
    if (nan)
        return NAN;
    if (m == 0.0)
        return m;
    double s = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double y = x[i] / m;
        s += y * y;
    }
    return m * sqrt(s);
}

#endif
