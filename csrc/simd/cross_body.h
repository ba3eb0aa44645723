/* The body of one vector path of cross.h's sums and normalisation, for a lane
 * count LANES and function names CROSS_NAME and NORM_NAME defined by the
 * including file; FT_LOAD_PART(p, n),
 * when defined, loads the first n < LANES lanes from p and zeros the others
 * without reading past p + n (a masked load), else a short last block is
 * summed one window at a time. */
#include <string.h>
#include "cross.h"

typedef double ft_vec __attribute__((vector_size(LANES * sizeof(double))));

static inline ft_vec ft_load(const double *p)
{
    ft_vec v;
    memcpy(&v, p, sizeof v);    /* unaligned */
    return v;
}

static inline ft_vec ft_splat(double x)
{
    ft_vec v;
    for (int k = 0; k < LANES; k++)
        v[k] = x;
    return v;
}

static inline ft_vec ft_sqrt_lanes(ft_vec v)
{
    for (int k = 0; k < LANES; k++)
        v[k] = __builtin_sqrt(v[k]);
    return v;
}

/* BLOCKS vectors of adjacent candidates from c at once, each template value
 * broadcast once for all of them; LOAD(p) reads one vector of them. */
#define FT_CROSS_BLOCK(BLOCKS, LOAD)                                                  \
    do {                                                                              \
        ft_vec s0[BLOCKS], s1[BLOCKS], s2[BLOCKS], s3[BLOCKS];                        \
        for (int q = 0; q < BLOCKS; q++)                                              \
            s0[q] = s1[q] = s2[q] = s3[q] = ft_splat(0.0);                            \
        for (ptrdiff_t j = 0; j < wv; j++) {                                          \
            const double *t = tmpl + j * wu, *b = vals + c + j * stride;              \
            ptrdiff_t i = 0;                                                          \
            for (; i + 3 < wu; i += 4) {                                              \
                ft_vec t0 = ft_splat(t[i]), t1 = ft_splat(t[i + 1]);                  \
                ft_vec t2 = ft_splat(t[i + 2]), t3 = ft_splat(t[i + 3]);              \
                for (int q = 0; q < BLOCKS; q++) {                                    \
                    const double *bq = b + q * LANES + i;                             \
                    s0[q] = s0[q] + t0 * LOAD(bq);                                    \
                    s1[q] = s1[q] + t1 * LOAD(bq + 1);                                \
                    s2[q] = s2[q] + t2 * LOAD(bq + 2);                                \
                    s3[q] = s3[q] + t3 * LOAD(bq + 3);                                \
                }                                                                     \
            }                                                                         \
            for (; i < wu; i++) {                                                     \
                ft_vec ti = ft_splat(t[i]);                                           \
                for (int q = 0; q < BLOCKS; q++)                                      \
                    s0[q] = s0[q] + ti * LOAD(b + q * LANES + i);                     \
            }                                                                         \
        }                                                                             \
        for (int q = 0; q < BLOCKS; q++)                                              \
            sums[q] = (s0[q] + s1[q]) + (s2[q] + s3[q]);                              \
    } while (0)

void CROSS_NAME(const double *tmpl, ptrdiff_t wu, ptrdiff_t wv, const double *vals,
                ptrdiff_t stride, ptrdiff_t count, double *out)
{
    ptrdiff_t c = 0;
    ft_vec sums[2];
    for (; c + 2 * LANES <= count; c += 2 * LANES) {
        FT_CROSS_BLOCK(2, ft_load);
        memcpy(out + c, sums, sizeof sums);
    }
    for (; c + LANES <= count; c += LANES) {
        FT_CROSS_BLOCK(1, ft_load);
        memcpy(out + c, sums, sizeof sums[0]);
    }
    if (c == count)
        return;
#ifdef FT_LOAD_PART
    {
        /* The last count - c windows: lanes past them are loaded as 0 and
         * dropped. */
        const ptrdiff_t part = count - c;
#define FT_LOAD_TAIL(p) FT_LOAD_PART(p, part)
        FT_CROSS_BLOCK(1, FT_LOAD_TAIL);
#undef FT_LOAD_TAIL
        memcpy(out + c, sums, (size_t)part * sizeof(double));
    }
#else
    for (; c < count; c++)
        out[c] = ft_cross_one(tmpl, wu, wv, vals + c, stride);
#endif
}

/* ft_normalise_rows' body (cross.h): LANES windows at a time, the rest one by
 * one; FT_SQRT(v) is the vector square root. */
void NORM_NAME(const double *cross, const double *sum_top, const double *sum_bottom,
               const double *sq_top, const double *sq_bottom, ptrdiff_t wu, ptrdiff_t count,
               const struct ft_norm *k, double *t, double *var, double *mean)
{
    const ft_vec n = ft_splat(k->n), shift = ft_splat(k->shift);
    const ft_vec residue = ft_splat(k->residue), ssq = ft_splat(k->ssq);
    ptrdiff_t c = 0;
    for (; c + LANES <= count; c += LANES) {
        ft_vec s = ((ft_load(sum_bottom + c + wu) - ft_load(sum_top + c + wu))
                    - ft_load(sum_bottom + c)) + ft_load(sum_top + c);
        ft_vec s2 = ((ft_load(sq_bottom + c + wu) - ft_load(sq_top + c + wu))
                     - ft_load(sq_bottom + c)) + ft_load(sq_top + c);
        ft_vec v = s2 - (s * s) / n, m = s / n;
        ft_vec r = (ft_load(cross + c) - m * residue) / FT_SQRT(ssq * v);
        m = m + shift;
        memcpy(var + c, &v, sizeof v);
        memcpy(mean + c, &m, sizeof m);
        memcpy(t + c, &r, sizeof r);
    }
    for (; c < count; c++)
        ft_norm_one(cross[c], sum_top + c, sum_bottom + c, sq_top + c, sq_bottom + c, wu, k,
                    t + c, var + c, mean + c);
}
