/* Limited-range ("TV", 16-235) 8-bit luma to full range (0-255): the video
 * reader's stretch (fantrack.sources), clip(rint((x - 16) * 255 / 219), 0, 255)
 * in 16-bit integers: the high half of (x - 16) * 4 * 38155, halved with
 * rounding, equals that for every one of the 256 inputs (tested; none lies at
 * a half). SSE2 (every x86-64) does sixteen pixels at once; elsewhere one at
 * a time, the same arithmetic. The AVX2 path (simd/cross_avx2.c, chosen with
 * the cross sums' path by simd/dispatch.c) does 32 and leaves the rest here. */
#ifndef FANTRACK_LUMA_H
#define FANTRACK_LUMA_H

#include <stddef.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

static inline unsigned char ft_full_range_one(unsigned char x)
{
    unsigned int d = x > 16 ? (unsigned int)(x - 16) : 0u;
    unsigned int y = (((d << 2) * 38155u) >> 16) + 1u;
    y >>= 1;
    return (unsigned char)(y < 255u ? y : 255u);
}

static inline void ft_full_range_row(const unsigned char *src, unsigned char *dst, ptrdiff_t n)
{
    ptrdiff_t i = 0;
#if defined(__SSE2__)
    const __m128i zero = _mm_setzero_si128(), sixteen = _mm_set1_epi16(16);
    const __m128i scale = _mm_set1_epi16((short)38155), one = _mm_set1_epi16(1);
    for (; i + 16 <= n; i += 16) {
        __m128i x = _mm_loadu_si128((const __m128i *)(src + i));
        __m128i lo = _mm_subs_epu16(_mm_unpacklo_epi8(x, zero), sixteen);
        __m128i hi = _mm_subs_epu16(_mm_unpackhi_epi8(x, zero), sixteen);
        lo = _mm_srli_epi16(_mm_add_epi16(_mm_mulhi_epu16(_mm_slli_epi16(lo, 2), scale), one), 1);
        hi = _mm_srli_epi16(_mm_add_epi16(_mm_mulhi_epu16(_mm_slli_epi16(hi, 2), scale), one), 1);
        /* (unsigned saturation: above 255 becomes 255, the clip) */
        _mm_storeu_si128((__m128i *)(dst + i), _mm_packus_epi16(lo, hi));
    }
#endif
    for (; i < n; i++)
        dst[i] = ft_full_range_one(src[i]);
}

#endif
