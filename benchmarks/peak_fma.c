/* The peak float32 multiply-add rate of one core, the yardstick of README's
 * kernel-rate figure: independent chains of fused multiply-adds, 8 lanes
 * each (AVX2 + FMA), enough chains to hide their latency on current x86
 * cores. Not part of the package.
 *
 *   gcc -O2 -mavx2 -mfma benchmarks/peak_fma.c -o /tmp/peak_fma && /tmp/peak_fma
 */
#include <immintrin.h>
#include <stdio.h>
#include <time.h>

#define CHAINS 12
/* Each chain one step, written out so that the chains stay in registers. */
#define STEP(k) acc##k = _mm256_fmadd_ps(acc##k, a, b)

static double seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

int main(void)
{
    const long steps = 50000000;
    const __m256 a = _mm256_set1_ps(0.999999f), b = _mm256_set1_ps(1e-7f);
    double best = 1e9;
    float sink = 0.0f;
    for (int round = 0; round < 5; round++) {
        __m256 acc0 = _mm256_set1_ps(0.0f), acc1 = _mm256_set1_ps(1.0f);
        __m256 acc2 = _mm256_set1_ps(2.0f), acc3 = _mm256_set1_ps(3.0f);
        __m256 acc4 = _mm256_set1_ps(4.0f), acc5 = _mm256_set1_ps(5.0f);
        __m256 acc6 = _mm256_set1_ps(6.0f), acc7 = _mm256_set1_ps(7.0f);
        __m256 acc8 = _mm256_set1_ps(8.0f), acc9 = _mm256_set1_ps(9.0f);
        __m256 acc10 = _mm256_set1_ps(10.0f), acc11 = _mm256_set1_ps(11.0f);
        double start = seconds();
        for (long i = 0; i < steps; i++) {
            STEP(0); STEP(1); STEP(2); STEP(3); STEP(4); STEP(5);
            STEP(6); STEP(7); STEP(8); STEP(9); STEP(10); STEP(11);
        }
        double took = seconds() - start;
        if (took < best)
            best = took;
        /* (Read back: the chains are not dead code.) */
        __m256 all = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(acc0, acc1), _mm256_add_ps(acc2, acc3)),
                                   _mm256_add_ps(_mm256_add_ps(acc4, acc5), _mm256_add_ps(acc6, acc7)));
        all = _mm256_add_ps(all, _mm256_add_ps(_mm256_add_ps(acc8, acc9), _mm256_add_ps(acc10, acc11)));
        sink += all[0];
    }
    printf("peak: %.1f G float32 multiply-adds a second on one core (best of 5; checksum %g)\n",
           steps * (double)CHAINS * 8 / best / 1e9, sink);
    return 0;
}
