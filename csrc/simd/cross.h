/* Cross sums of a zero-mean template against runs of horizontally adjacent
 * windows: the NCC kernel's inner product (fantrack._ncc, private).
 *
 * Every candidate's sum is formed in exactly one order, whatever the lane
 * width: four running sums over consecutive columns (column i goes to sum
 * i % 4 while a group of four fits the row, the rest of the row to sum 0),
 * rows one after the other, then (s0 + s1) + (s2 + s3). A vector lane holds
 * one candidate, so the vector paths, the scalar tail and the scalar single
 * window give the same bits for the same window (provided a * b + c is not
 * fused: every file is compiled with floating-point contraction off).
 *
 * Layout: tmpl is wv rows of wu doubles, contiguous; vals points at the
 * first window's corner, rows `stride` doubles apart; window c has its corner
 * at vals + c. The caller guarantees that every window read lies inside its
 * buffer (the vector paths read no column past the last window's).
 */
#ifndef FANTRACK_CROSS_H
#define FANTRACK_CROSS_H

#include <stddef.h>

/* The x86-64 paths need GCC's per-file target pragma (clang would ignore it
 * and then refuse the intrinsics): elsewhere only the baseline is built. */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define FT_X86 1
#endif

typedef void (*ft_cross_fn)(const double *tmpl, ptrdiff_t wu, ptrdiff_t wv,
                            const double *vals, ptrdiff_t stride, ptrdiff_t count,
                            double *out);

/* One window (scalar; the order every path keeps). */
static inline double ft_cross_one(const double *tmpl, ptrdiff_t wu, ptrdiff_t wv,
                                  const double *vals, ptrdiff_t stride)
{
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    for (ptrdiff_t j = 0; j < wv; j++) {
        const double *t = tmpl + j * wu, *b = vals + j * stride;
        ptrdiff_t i = 0;
        for (; i + 3 < wu; i += 4) {
            s0 = s0 + t[i] * b[i];
            s1 = s1 + t[i + 1] * b[i + 1];
            s2 = s2 + t[i + 2] * b[i + 2];
            s3 = s3 + t[i + 3] * b[i + 3];
        }
        for (; i < wu; i++)
            s0 = s0 + t[i] * b[i];
    }
    return (s0 + s1) + (s2 + s3);
}

/* What normalising a window's cross sum takes besides the window's own sums:
 * its pixel count, the template's mean (the shift of the box's values), the
 * rounding residue of the zero-mean template's sum and its centred sum of
 * squares (fantrack._ncc's Template). */
struct ft_norm {
    double n, shift, residue, ssq;
};

typedef void (*ft_norm_fn)(const double *cross, const double *sum_top,
                           const double *sum_bottom, const double *sq_top,
                           const double *sq_bottom, ptrdiff_t wu, ptrdiff_t count,
                           const struct ft_norm *k, double *t, double *var, double *mean);

/* The run-time choice (dispatch.c). */
void ft_cross_init(void);
/* For windows c = 0..count-1 with corners in one row of the integral images
 * (sum_top/sq_top at the window's top row, sum_bottom/sq_bottom wv rows
 * below, both at the first window's left column; window c reads columns c
 * and c + wu): t[c] = the unclamped NCC of the cross sum cross[c], var[c] =
 * the centred square sum and mean[c] = the mean of window c, exactly as
 * ft_norm_one gives them (IEEE division and square root are correctly
 * rounded in every lane). The caller decides which of them stand (a
 * variance too near the images' rounding, a flat window). */
void ft_normalise_rows(const double *cross, const double *sum_top, const double *sum_bottom,
                       const double *sq_top, const double *sq_bottom, ptrdiff_t wu,
                       ptrdiff_t count, const struct ft_norm *k, double *t, double *var,
                       double *mean);
void ft_cross_rows(const double *tmpl, ptrdiff_t wu, ptrdiff_t wv, const double *vals,
                   ptrdiff_t stride, ptrdiff_t count, double *out);
/* Limited-range ("TV") 8-bit luma to full range over n pixels (luma.h's
 * arithmetic), on the current path: AVX2 does 32 pixels at once, the
 * baseline 16 (SSE2) or one. */
void ft_full_range_rows(const unsigned char *src, unsigned char *dst, ptrdiff_t n);
const char *ft_cross_isa(void);
int ft_cross_select(const char *name);
const char *ft_cross_available(int k);

/* One window's part of ft_normalise_rows (scalar; the order every path keeps,
 * and fantrack._ncc's _ncc_given's): the window sum and square sum from the
 * integral images' four corners, the variance term, the mean and the
 * unclamped NCC. */
static inline void ft_norm_one(double cross, const double *sum_top, const double *sum_bottom,
                               const double *sq_top, const double *sq_bottom, ptrdiff_t wu,
                               const struct ft_norm *k, double *t, double *var, double *mean)
{
    double s = ((sum_bottom[wu] - sum_top[wu]) - sum_bottom[0]) + sum_top[0];
    double s2 = ((sq_bottom[wu] - sq_top[wu]) - sq_bottom[0]) + sq_top[0];
    double v = s2 - (s * s) / k->n, m = s / k->n;
    *var = v;
    *mean = m + k->shift;
    *t = (cross - m * k->residue) / __builtin_sqrt(k->ssq * v);
}

#endif
