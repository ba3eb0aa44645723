/* The baseline path: two lanes (SSE2 on x86-64, NEON on aarch64, plain code
 * elsewhere); always built. */
#define LANES 2
#define CROSS_NAME ft_cross_base
#define NORM_NAME ft_normalise_base
#if defined(__x86_64__) || defined(__SSE2__)
#include <emmintrin.h>
#define FT_SQRT(v) ((ft_vec)_mm_sqrt_pd((__m128d)(v)))
#else
/* Lane by lane: the same correctly rounded root. */
#define FT_SQRT(v) ft_sqrt_lanes(v)
#endif
#include "cross_body.h"
