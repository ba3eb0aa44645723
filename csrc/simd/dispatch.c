/* Picks a path of cross.h's sums and normalisation for this CPU, once, at
 * import: the first of ft_paths the CPU runs. AVX2 comes before AVX-512: in
 * float64 without fused multiply-adds (they would change the bits) a 512-bit
 * vector does no more work per cycle than two 256-bit ones on the Xeons
 * measured (one 512-bit multiply-add unit), and its masked tails cover more
 * empty lanes (README, "Speed", has the figures). */
#include <string.h>
#include "cross.h"
#include "../luma.h"

typedef void (*ft_luma_fn)(const unsigned char *, unsigned char *, ptrdiff_t);

/* The baseline stretch: luma.h's row (SSE2 on x86-64). */
static void ft_full_range_base(const unsigned char *src, unsigned char *dst, ptrdiff_t n)
{
    ft_full_range_row(src, dst, n);
}

#define FT_PATH_FUNCTIONS(SUFFIX)                                                       \
    void ft_cross_##SUFFIX(const double *, ptrdiff_t, ptrdiff_t, const double *, ptrdiff_t, \
                           ptrdiff_t, double *);                                            \
    void ft_normalise_##SUFFIX(const double *, const double *, const double *,              \
                               const double *, const double *, ptrdiff_t, ptrdiff_t,        \
                               const struct ft_norm *, double *, double *, double *);
FT_PATH_FUNCTIONS(base)
#ifdef FT_X86
FT_PATH_FUNCTIONS(avx2)
FT_PATH_FUNCTIONS(avx512)
void ft_full_range_avx2(const unsigned char *, unsigned char *, ptrdiff_t);
#endif

struct ft_path {
    const char *name;
    ft_cross_fn fn;
    ft_norm_fn normalise;
    ft_luma_fn luma;
};

/* In order of preference; the baseline last. */
static const struct ft_path ft_paths[] = {
#ifdef FT_X86
    {"avx2", ft_cross_avx2, ft_normalise_avx2, ft_full_range_avx2},
    /* (An AVX-512 CPU runs AVX2: the stretch gains nothing from wider lanes.) */
    {"avx512", ft_cross_avx512, ft_normalise_avx512, ft_full_range_avx2},
    {"sse2", ft_cross_base, ft_normalise_base, ft_full_range_base},
#else
    {"baseline", ft_cross_base, ft_normalise_base, ft_full_range_base},
#endif
};
#define FT_N_PATHS ((int)(sizeof ft_paths / sizeof ft_paths[0]))

static const struct ft_path *ft_current = &ft_paths[FT_N_PATHS - 1];

static int ft_supported(const struct ft_path *p)
{
#ifdef FT_X86
    /* libgcc's checks include the OS saving the wider registers (XCR0). */
    __builtin_cpu_init();
    if (p->fn == ft_cross_avx512)
        return __builtin_cpu_supports("avx512f");
    if (p->fn == ft_cross_avx2)
        return __builtin_cpu_supports("avx2");
#endif
    (void)p;
    return 1;
}

void ft_cross_init(void)
{
    for (int k = 0; k < FT_N_PATHS; k++)
        if (ft_supported(&ft_paths[k])) {
            ft_current = &ft_paths[k];
            return;
        }
}

void ft_cross_rows(const double *tmpl, ptrdiff_t wu, ptrdiff_t wv, const double *vals,
                   ptrdiff_t stride, ptrdiff_t count, double *out)
{
    ft_current->fn(tmpl, wu, wv, vals, stride, count, out);
}

void ft_normalise_rows(const double *cross, const double *sum_top, const double *sum_bottom,
                       const double *sq_top, const double *sq_bottom, ptrdiff_t wu,
                       ptrdiff_t count, const struct ft_norm *k, double *t, double *var,
                       double *mean)
{
    ft_current->normalise(cross, sum_top, sum_bottom, sq_top, sq_bottom, wu, count, k, t, var,
                          mean);
}

void ft_full_range_rows(const unsigned char *src, unsigned char *dst, ptrdiff_t n)
{
    ft_current->luma(src, dst, n);
}

const char *ft_cross_isa(void)
{
    return ft_current->name;
}

/* The k-th path this CPU can run (in order of preference), NULL past the last. */
const char *ft_cross_available(int k)
{
    for (int p = 0; p < FT_N_PATHS; p++)
        if (ft_supported(&ft_paths[p]) && k-- == 0)
            return ft_paths[p].name;
    return NULL;
}

/* Use the named path (for tests and comparisons; not while a step runs): 0
 * when this CPU cannot. */
int ft_cross_select(const char *name)
{
    for (int p = 0; p < FT_N_PATHS; p++)
        if (strcmp(ft_paths[p].name, name) == 0 && ft_supported(&ft_paths[p])) {
            ft_current = &ft_paths[p];
            return 1;
        }
    return 0;
}
