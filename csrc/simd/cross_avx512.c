/* The AVX-512 path (eight lanes), as cross_avx2.c. */
#include "cross.h"
#ifdef FT_X86
#pragma GCC target("avx512f")
#include <immintrin.h>
#define LANES 8
#define CROSS_NAME ft_cross_avx512
#define NORM_NAME ft_normalise_avx512
#define FT_SQRT(v) ((ft_vec)_mm512_sqrt_pd((__m512d)(v)))

/* Lanes k < n of p; a masked-off lane is not read (and cannot fault). */
#define FT_LOAD_PART(p, n) ((ft_vec)_mm512_maskz_loadu_pd((__mmask8)((1u << (n)) - 1u), (p)))
#include "cross_body.h"
#endif
