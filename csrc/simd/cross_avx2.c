/* The AVX2 path (four lanes), compiled for AVX2 by this file's own target
 * pragma, so the rest of the extension stays baseline; chosen at run time only
 * on a CPU that has it (dispatch.c). */
#include "cross.h"
#ifdef FT_X86
#pragma GCC target("avx2")
#include <immintrin.h>
#define LANES 4
#define CROSS_NAME ft_cross_avx2
#define NORM_NAME ft_normalise_avx2
#define FT_SQRT(v) ((ft_vec)_mm256_sqrt_pd((__m256d)(v)))

/* Lanes k < n of p; a masked-off lane is not read. */
static inline __m256d ft_load_part(const double *p, ptrdiff_t n)
{
    const __m256i lane = _mm256_set_epi64x(3, 2, 1, 0);
    return _mm256_maskload_pd(p, _mm256_cmpgt_epi64(_mm256_set1_epi64x(n), lane));
}
#define FT_LOAD_PART(p, n) ((ft_vec)ft_load_part((p), (n)))
#include "cross_body.h"
#endif
