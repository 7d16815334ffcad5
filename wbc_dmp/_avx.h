/*
 * Shared by the compiled modules (control/_glue.c, dmp/_step.c, dmp/_goal.c, robot/_plant.c).
 *
 * CLEAR_UPPER() clears the upper halves of the AVX registers. Code compiled for SSE (these files)
 * that runs right after AVX code which left them dirty (BLAS, Eigen, numpy's SIMD loops do) pays a
 * state-transition penalty on every SSE instruction on many x86 cores: measured here, the DMP step
 * took 10x longer inside the control loop than in a tight loop. Only called when the CPU has AVX;
 * DETECT_AVX() (once, in the module's init) finds out.
 */
#ifndef WBC_DMP_AVX_H
#define WBC_DMP_AVX_H

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
__attribute__((target("avx"))) static void
clear_upper(void)
{
    _mm256_zeroupper();
}
static int have_avx;
#define CLEAR_UPPER()      \
    do {                   \
        if (have_avx)      \
            clear_upper(); \
    } while (0)
#define DETECT_AVX() (have_avx = __builtin_cpu_supports("avx"))
#else
#define CLEAR_UPPER() ((void)0)
#define DETECT_AVX() ((void)0)
#endif

#endif
