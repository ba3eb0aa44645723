/* The baseline path: two lanes (SSE2 on x86-64, NEON on aarch64, plain code
 * elsewhere); always built. */
#define LANES 2
#define CROSS_NAME ft_cross_base
#include "cross_body.h"
