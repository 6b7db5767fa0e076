/* AVX2 + FMA batch kernels (compiled with -mavx2 -mfma; entered only after
   the run-time check in cpu_features.c). The kernels themselves are
   batch_simd_impl.h; this file supplies the vector primitives. */
#include "batch/batch_internal.h"

#if AE_HAVE_X86_KERNELS
#include <immintrin.h>

#define AE_SIMD_FN(name) name##_avx2
#define AE_SIMD_VECTORS 4

/* ---- 32-bit unsigned integers, 8 lanes ---- */
#define AE_NLV 8
typedef __m256i VI;
typedef __m256i MI;

static inline VI vi_set1(uint32_t x) { return _mm256_set1_epi32((int)x); }
static inline VI vi_load(const uint32_t *p) { return _mm256_loadu_si256((const __m256i *)(const void *)p); }
static inline void vi_store(uint32_t *p, VI v) { _mm256_storeu_si256((__m256i *)(void *)p, v); }
static inline VI vi_add(VI a, VI b) { return _mm256_add_epi32(a, b); }
static inline VI vi_sub(VI a, VI b) { return _mm256_sub_epi32(a, b); }
static inline VI vi_mullo(VI a, VI b) { return _mm256_mullo_epi32(a, b); }
static inline VI vi_mulhi(VI a, VI b) {
  const VI even = _mm256_srli_epi64(_mm256_mul_epu32(a, b), 32);
  const VI odd = _mm256_mul_epu32(_mm256_srli_epi64(a, 32), _mm256_srli_epi64(b, 32));
  return _mm256_blend_epi32(even, odd, 0xAA);
}
static inline VI vi_srl1(VI a) { return _mm256_srli_epi32(a, 1); }
static inline VI vi_srl4(VI a) { return _mm256_srli_epi32(a, 4); }
static inline VI vi_andv(VI a, VI b) { return _mm256_and_si256(a, b); }
static inline MI vi_le(VI a, VI b) { return _mm256_cmpeq_epi32(_mm256_min_epu32(a, b), a); }
static inline MI vi_gt(VI a, VI b) { return _mm256_xor_si256(vi_le(a, b), _mm256_set1_epi32(-1)); }
static inline MI vi_and_m(MI a, MI b) { return _mm256_and_si256(a, b); }
static inline VI vi_sel(MI m, VI a, VI b) { return _mm256_blendv_epi8(b, a, m); }
static inline VI vi_max(VI a, VI b) { return _mm256_max_epu32(a, b); }
static inline VI vi_gather(const uint32_t *base, VI idx) {
  return _mm256_i32gather_epi32((const int *)(const void *)base, idx, 4);
}

static inline __m256d u2d(__m128i x) {
  return _mm256_add_pd(_mm256_cvtepi32_pd(_mm_xor_si128(x, _mm_set1_epi32(INT32_MIN))),
                       _mm256_set1_pd(2147483648.0));
}
/* floor'd, clamped double in [0, 2^32) -> u32 */
static inline __m128i d2u(__m256d d) {
  return _mm_xor_si128(_mm256_cvttpd_epi32(_mm256_sub_pd(d, _mm256_set1_pd(2147483648.0))),
                       _mm_set1_epi32(INT32_MIN));
}
/* floor((hi * 2^32 + lo) / d), exact, for hi < d: a double estimate off by
   at most one, corrected with the exact 64-bit remainder. */
static inline VI vi_div_hilo(VI hi, VI lo, VI d) {
  __m128i qh[2];
  for (int h = 0; h < 2; ++h) {
    __m128i H = h ? _mm256_extracti128_si256(hi, 1) : _mm256_castsi256_si128(hi);
    __m128i L = h ? _mm256_extracti128_si256(lo, 1) : _mm256_castsi256_si128(lo);
    __m128i D = h ? _mm256_extracti128_si256(d, 1) : _mm256_castsi256_si128(d);
    __m256d num = _mm256_add_pd(_mm256_mul_pd(u2d(H), _mm256_set1_pd(4294967296.0)), u2d(L));
    __m256d q = _mm256_floor_pd(_mm256_div_pd(num, u2d(D)));
    q = _mm256_min_pd(q, _mm256_set1_pd(4294967295.0));
    qh[h] = d2u(q);
  }
  VI q = _mm256_set_m128i(qh[1], qh[0]);
  const VI ph = vi_mulhi(q, d), pl = vi_mullo(q, d);
  const VI rl = vi_sub(lo, pl);
  const VI borrow = vi_gt(pl, lo); /* -1 where lo < pl */
  const VI rh = vi_add(vi_sub(hi, ph), borrow);
  const VI neg = _mm256_cmpeq_epi32(rh, _mm256_set1_epi32(-1));
  const VI ge = _mm256_or_si256(_mm256_cmpeq_epi32(rh, _mm256_set1_epi32(1)),
                                _mm256_and_si256(_mm256_cmpeq_epi32(rh, _mm256_setzero_si256()),
                                                 vi_le(d, rl)));
  return vi_add(vi_sub(q, ge), neg);
}

/* ---- doubles, 4 lanes ---- */
#define AE_DLV 4
typedef __m256d VD;
typedef __m256d MD;

static inline VD vd_set1(double x) { return _mm256_set1_pd(x); }
static inline VD vd_load(const double *p) { return _mm256_loadu_pd(p); }
static inline VD vd_load_f(const float *p) { return _mm256_cvtps_pd(_mm_loadu_ps(p)); }
static inline VD vd_from_u32(const uint32_t *p) {
  return u2d(_mm_loadu_si128((const __m128i *)(const void *)p));
}
static inline VD vd_gather(const double *base, const uint32_t *idx) {
  return _mm256_i32gather_pd(base, _mm_loadu_si128((const __m128i *)(const void *)idx), 8);
}
static inline VD vd_add(VD a, VD b) { return _mm256_add_pd(a, b); }
static inline VD vd_sub(VD a, VD b) { return _mm256_sub_pd(a, b); }
static inline VD vd_mul(VD a, VD b) { return _mm256_mul_pd(a, b); }
static inline VD vd_div(VD a, VD b) { return _mm256_div_pd(a, b); }
static inline VD vd_sqrt(VD a) { return _mm256_sqrt_pd(a); }
/* Approximations for the pixel lookup only (its edge margin guards them):
   1/a and 1/sqrt(a) from the float estimates (12 bits) and three Newton
   steps (about 2^-50 relative). Outside the float range the estimate is 0 or
   inf and the result NaN or 0, which fails the margin tests. */
static inline VD vd_rcp(VD a) {
  const VD one = _mm256_set1_pd(1.0);
  VD r = _mm256_cvtps_pd(_mm_rcp_ps(_mm256_cvtpd_ps(a)));
  for (int k = 0; k < 3; ++k)
    r = _mm256_fmadd_pd(r, _mm256_fnmadd_pd(a, r, one), r);
  return r;
}
static inline VD vd_rsqrt(VD a) {
  VD r = _mm256_cvtps_pd(_mm_rsqrt_ps(_mm256_cvtpd_ps(a)));
  const VD h = _mm256_mul_pd(_mm256_set1_pd(0.5), a), th = _mm256_set1_pd(1.5);
  for (int k = 0; k < 3; ++k)
    r = _mm256_mul_pd(r, _mm256_fnmadd_pd(h, _mm256_mul_pd(r, r), th));
  return r;
}
static inline VD vd_fma(VD a, VD b, VD c) { return _mm256_fmadd_pd(a, b, c); }
static inline VD vd_floor(VD a) { return _mm256_floor_pd(a); }
static inline VD vd_nearest(VD a) { return _mm256_round_pd(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
static inline VD vd_min(VD a, VD b) { return _mm256_min_pd(a, b); }
static inline VD vd_max(VD a, VD b) { return _mm256_max_pd(a, b); }
static inline VD vd_abs(VD a) { return _mm256_andnot_pd(_mm256_set1_pd(-0.0), a); }
static inline VD vd_neg(VD a) { return _mm256_xor_pd(_mm256_set1_pd(-0.0), a); }
static inline MD vd_gt(VD a, VD b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
static inline MD vd_lt(VD a, VD b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
static inline VD vd_sel(MD m, VD a, VD b) { return _mm256_blendv_pd(b, a, m); }
/* a where m's sign bit is set, else b (blendv reads only the sign bits) */
static inline VD vd_sel_sign(VD m, VD a, VD b) { return _mm256_blendv_pd(b, a, m); }
/* a where m, +0 elsewhere */
static inline VD vd_keep(MD m, VD a) { return _mm256_and_pd(m, a); }
/* a (sign bit clear) with the sign of s */
static inline VD vd_or_sign(VD a, VD s) { return _mm256_or_pd(a, _mm256_and_pd(s, _mm256_set1_pd(-0.0))); }
static inline MD md_and(MD a, MD b) { return _mm256_and_pd(a, b); }
static inline MD md_or(MD a, MD b) { return _mm256_or_pd(a, b); }
static inline unsigned md_bits(MD m) { return (unsigned)_mm256_movemask_pd(m); }
static inline void vd_store_f(float *p, VD v) { _mm_storeu_ps(p, _mm256_cvtpd_ps(v)); }
static inline void vd_store_u32(uint32_t *p, VD v) {
  _mm_storeu_si128((__m128i *)(void *)p, _mm256_cvttpd_epi32(v));
}

/* ---- floats, 8 lanes (the classical pdf's direction -> pixel stage) ---- */
#define AE_SIMD_FLOAT 1
typedef __m256 VF;
typedef __m256 MF;

static inline VF vf_set1(float x) { return _mm256_set1_ps(x); }
static inline VF vf_load(const float *p) { return _mm256_loadu_ps(p); }
static inline VF vf_add(VF a, VF b) { return _mm256_add_ps(a, b); }
static inline VF vf_sub(VF a, VF b) { return _mm256_sub_ps(a, b); }
static inline VF vf_mul(VF a, VF b) { return _mm256_mul_ps(a, b); }
static inline VF vf_div(VF a, VF b) { return _mm256_div_ps(a, b); }
static inline VF vf_fma(VF a, VF b, VF c) { return _mm256_fmadd_ps(a, b, c); }
static inline VF vf_sqrt(VF a) { return _mm256_sqrt_ps(a); }
static inline VF vf_min(VF a, VF b) { return _mm256_min_ps(a, b); }
static inline VF vf_max(VF a, VF b) { return _mm256_max_ps(a, b); }
static inline VF vf_abs(VF a) { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a); }
static inline VF vf_floor(VF a) { return _mm256_floor_ps(a); }
/* ordered comparisons: false where either side is NaN */
static inline MF vf_gt(VF a, VF b) { return _mm256_cmp_ps(a, b, _CMP_GT_OQ); }
static inline MF vf_lt(VF a, VF b) { return _mm256_cmp_ps(a, b, _CMP_LT_OQ); }
static inline MF mf_and(MF a, MF b) { return _mm256_and_ps(a, b); }
static inline MF mf_xor(MF a, MF b) { return _mm256_xor_ps(a, b); }
static inline VF vf_sel(MF m, VF a, VF b) { return _mm256_blendv_ps(b, a, m); }
/* a where m, +0 elsewhere */
static inline VF vf_keep(MF m, VF a) { return _mm256_and_ps(m, a); }
static inline unsigned mf_bits(MF m) { return (unsigned)_mm256_movemask_ps(m); }
static inline VF vf_gather(const float *base, VI idx) { return _mm256_i32gather_ps(base, idx, 4); }
/* integral floats in [0, 2^31) <-> 32-bit integers */
static inline VI vi_from_vf(VF a) { return _mm256_cvttps_epi32(a); }
static inline VI vi_bits(VF a) { return _mm256_castps_si256(a); }
/* the lanes of m, 0 (and no read) elsewhere */
static inline VI vi_gather_m(const uint32_t *base, VI idx, MI m) {
  return _mm256_mask_i32gather_epi32(_mm256_setzero_si256(), (const int *)(const void *)base, idx,
                                     m, 4);
}
static inline VI vi_or(VI a, VI b) { return _mm256_or_si256(a, b); }
static inline MI vi_eq(VI a, VI b) { return _mm256_cmpeq_epi32(a, b); }
static inline int mi_any(MI m) { return !_mm256_testz_si256(m, m); }
/* x, y, z of 8 directions stored as xyz triples from p */
static inline void vf_load3(const float *p, VF *x, VF *y, VF *z) {
  const VF a = _mm256_loadu_ps(p), b = _mm256_loadu_ps(p + 8), c = _mm256_loadu_ps(p + 16);
  /* lane k of a/b/c holds element 3j + c of the triples: blend the lanes of
     one component together, then put them in order */
  const VF xs = _mm256_blend_ps(_mm256_blend_ps(a, b, 0x92), c, 0x24);
  const VF ys = _mm256_blend_ps(_mm256_blend_ps(a, b, 0x24), c, 0x49);
  const VF zs = _mm256_blend_ps(_mm256_blend_ps(a, b, 0x49), c, 0x92);
  *x = _mm256_permutevar8x32_ps(xs, _mm256_setr_epi32(0, 3, 6, 1, 4, 7, 2, 5));
  *y = _mm256_permutevar8x32_ps(ys, _mm256_setr_epi32(1, 4, 7, 2, 5, 0, 3, 6));
  *z = _mm256_permutevar8x32_ps(zs, _mm256_setr_epi32(2, 5, 0, 3, 6, 1, 4, 7));
}

/* Lanes of a positive double (or +0) whose rounding to float a few ulps
   of error could change: within 16 ulps of a float rounding boundary (the
   low 29 significand bits near 2^28), or outside [2^-125, 2^127) and not 0
   (subnormal or infinite floats). */
static inline MD vd_round_unsure(VD r) {
  const __m256i b = _mm256_castpd_si256(r);
  const __m256i t = _mm256_sub_epi64(_mm256_and_si256(b, _mm256_set1_epi64x(0x1FFFFFFF)),
                                     _mm256_set1_epi64x(0x10000000 - 16));
  const __m256i near = _mm256_and_si256(_mm256_cmpgt_epi64(t, _mm256_set1_epi64x(-1)),
                                        _mm256_cmpgt_epi64(_mm256_set1_epi64x(33), t));
  const VD range = _mm256_and_pd(
      _mm256_or_pd(_mm256_cmp_pd(r, _mm256_set1_pd(0x1p-125), _CMP_LT_OQ),
                   _mm256_cmp_pd(r, _mm256_set1_pd(0x1p127), _CMP_GE_OQ)),
      _mm256_cmp_pd(r, _mm256_setzero_pd(), _CMP_NEQ_OQ));
  return _mm256_or_pd(_mm256_castsi256_pd(near), range);
}

/* x, y, z of 8 directions whose components lie together (y = x + 1,
   z = x + 2) at a stride of ds floats from p: masked loads (nothing past z
   is read) and a transpose, cheaper here than three gathers */
static inline void vf_load3_rows(const float *p, size_t ds, VF *x, VF *y, VF *z) {
  const __m128i m = _mm_setr_epi32(-1, -1, -1, 0);
  __m256 t[4];
  for (int k = 0; k < 4; ++k)
    t[k] = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_maskload_ps(p + k * ds, m)),
                                _mm_maskload_ps(p + (k + 4) * ds, m), 1);
  const __m256 u0 = _mm256_unpacklo_ps(t[0], t[1]), u1 = _mm256_unpackhi_ps(t[0], t[1]);
  const __m256 u2 = _mm256_unpacklo_ps(t[2], t[3]), u3 = _mm256_unpackhi_ps(t[2], t[3]);
  *x = _mm256_shuffle_ps(u0, u2, 0x44);
  *y = _mm256_shuffle_ps(u0, u2, 0xEE);
  *z = _mm256_shuffle_ps(u1, u3, 0x44);
}

#include "batch/batch_simd_impl.h"

#endif
