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

#include "../luma.h"

/* luma.h's stretch, 32 pixels at once (the same 16-bit arithmetic; the rest
 * by luma.h's own row). */
void ft_full_range_avx2(const unsigned char *src, unsigned char *dst, ptrdiff_t n)
{
    const __m256i sixteen = _mm256_set1_epi16(16), one = _mm256_set1_epi16(1);
    const __m256i scale = _mm256_set1_epi16((short)38155);
    ptrdiff_t i = 0;
    for (; i + 32 <= n; i += 32) {
        __m256i lo = _mm256_cvtepu8_epi16(_mm_loadu_si128((const __m128i *)(src + i)));
        __m256i hi = _mm256_cvtepu8_epi16(_mm_loadu_si128((const __m128i *)(src + i + 16)));
        lo = _mm256_subs_epu16(lo, sixteen);
        hi = _mm256_subs_epu16(hi, sixteen);
        lo = _mm256_srli_epi16(
            _mm256_add_epi16(_mm256_mulhi_epu16(_mm256_slli_epi16(lo, 2), scale), one), 1);
        hi = _mm256_srli_epi16(
            _mm256_add_epi16(_mm256_mulhi_epu16(_mm256_slli_epi16(hi, 2), scale), one), 1);
        /* The pack works within 128-bit halves (lo 0-7, hi 0-7 | lo 8-15,
         * hi 8-15); the permute puts the quarters back in order. Unsigned
         * saturation: above 255 becomes 255, the clip. */
        __m256i packed = _mm256_permute4x64_epi64(_mm256_packus_epi16(lo, hi), 0xD8);
        _mm256_storeu_si256((__m256i *)(dst + i), packed);
    }
    ft_full_range_row(src + i, dst + i, n - i);
}
#endif
