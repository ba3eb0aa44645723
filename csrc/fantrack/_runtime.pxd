# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The kernel's runtime (private): the instruction-set paths of the NCC cross
sums (csrc/simd, one C file per instruction set, chosen at import), OpenMP's
threads, and the luma stretch. Other kernel units reach the cross sums
through the functions declared here."""

cdef extern from "simd/cross.h" nogil:
    # The template-window cross sums and the NCC's last step over a row of
    # windows, one C file per instruction set, chosen at import for this CPU
    # (csrc/simd).
    double ft_cross_one(const double* tmpl, Py_ssize_t wu, Py_ssize_t wv, const double* vals,
                        Py_ssize_t stride)
    void ft_cross_rows(const double* tmpl, Py_ssize_t wu, Py_ssize_t wv, const double* vals,
                       Py_ssize_t stride, Py_ssize_t count, double* out)
    struct ft_norm:
        double n, shift, residue, ssq
    void ft_normalise_rows(const double* cross, const double* sum_top, const double* sum_bottom,
                           const double* sq_top, const double* sq_bottom, Py_ssize_t wu,
                           Py_ssize_t count, const ft_norm* k, double* t, double* var,
                           double* mean)
    void ft_full_range_rows(const unsigned char* src, unsigned char* dst, Py_ssize_t n)
    void ft_cross_init()
    const char* ft_cross_isa()
    int ft_cross_select(const char* name)
    const char* ft_cross_available(int k)



cdef double cross_one(const double* tmpl, Py_ssize_t wu, Py_ssize_t wv, const double* vals,
                      Py_ssize_t stride) noexcept nogil
cdef void cross_rows(const double* tmpl, Py_ssize_t wu, Py_ssize_t wv, const double* vals,
                     Py_ssize_t stride, Py_ssize_t count, double* out) noexcept nogil
cdef void normalise_rows(const double* cross, const double* sum_top, const double* sum_bottom,
                         const double* sq_top, const double* sq_bottom, Py_ssize_t wu,
                         Py_ssize_t count, const ft_norm* k, double* t, double* var,
                         double* mean) noexcept nogil
