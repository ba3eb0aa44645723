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

/* The run-time choice (dispatch.c). */
void ft_cross_init(void);
void ft_cross_rows(const double *tmpl, ptrdiff_t wu, ptrdiff_t wv, const double *vals,
                   ptrdiff_t stride, ptrdiff_t count, double *out);
const char *ft_cross_isa(void);
int ft_cross_select(const char *name);
const char *ft_cross_available(int k);

#endif
