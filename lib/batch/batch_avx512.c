/* AVX-512 (F, DQ, BW, VL) batch kernels (compiled with -mavx512f -mavx512dq
   -mavx512bw -mavx512vl -mavx2 -mfma; entered only after the run-time check
   in cpu_features.c). The kernels are batch_simd_impl.h; this file supplies
   the vector primitives. */
#include "batch/batch_internal.h"

#if AE_HAVE_X86_KERNELS
#include <immintrin.h>

#define AE_SIMD_FN(name) name##_avx512
#define AE_SIMD_VECTORS 2

/* ---- 32-bit unsigned integers, 16 lanes ---- */
#define AE_NLV 16
typedef __m512i VI;
typedef __mmask16 MI;

static inline VI vi_set1(uint32_t x) { return _mm512_set1_epi32((int)x); }
static inline VI vi_load(const uint32_t *p) { return _mm512_loadu_si512((const void *)p); }
static inline void vi_store(uint32_t *p, VI v) { _mm512_storeu_si512((void *)p, v); }
static inline VI vi_add(VI a, VI b) { return _mm512_add_epi32(a, b); }
static inline VI vi_sub(VI a, VI b) { return _mm512_sub_epi32(a, b); }
static inline VI vi_mullo(VI a, VI b) { return _mm512_mullo_epi32(a, b); }
static inline VI vi_mulhi(VI a, VI b) {
  const VI even = _mm512_srli_epi64(_mm512_mul_epu32(a, b), 32);
  const VI odd = _mm512_mul_epu32(_mm512_srli_epi64(a, 32), _mm512_srli_epi64(b, 32));
  return _mm512_mask_blend_epi32((__mmask16)0xAAAA, even, odd);
}
static inline VI vi_srl1(VI a) { return _mm512_srli_epi32(a, 1); }
static inline VI vi_srl4(VI a) { return _mm512_srli_epi32(a, 4); }
static inline VI vi_andv(VI a, VI b) { return _mm512_and_si512(a, b); }
static inline MI vi_le(VI a, VI b) { return _mm512_cmple_epu32_mask(a, b); }
static inline MI vi_gt(VI a, VI b) { return _mm512_cmpgt_epu32_mask(a, b); }
static inline MI vi_and_m(MI a, MI b) { return (MI)(a & b); }
static inline VI vi_sel(MI m, VI a, VI b) { return _mm512_mask_blend_epi32(m, b, a); }
static inline VI vi_max(VI a, VI b) { return _mm512_max_epu32(a, b); }
static inline VI vi_gather(const uint32_t *base, VI idx) {
  return _mm512_i32gather_epi32(idx, (const void *)base, 4);
}

/* floor((hi * 2^32 + lo) / d), exact, for hi < d (see batch_avx2.c). */
static inline VI vi_div_hilo(VI hi, VI lo, VI d) {
  __m256i qh[2];
  for (int h = 0; h < 2; ++h) {
    __m256i H = _mm512_extracti64x4_epi64(hi, 0), L = _mm512_extracti64x4_epi64(lo, 0),
            D = _mm512_extracti64x4_epi64(d, 0);
    if (h) {
      H = _mm512_extracti64x4_epi64(hi, 1);
      L = _mm512_extracti64x4_epi64(lo, 1);
      D = _mm512_extracti64x4_epi64(d, 1);
    }
    __m512d num = _mm512_add_pd(_mm512_mul_pd(_mm512_cvtepu32_pd(H), _mm512_set1_pd(4294967296.0)),
                                _mm512_cvtepu32_pd(L));
    __m512d q = _mm512_roundscale_pd(_mm512_div_pd(num, _mm512_cvtepu32_pd(D)),
                                     _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    q = _mm512_min_pd(q, _mm512_set1_pd(4294967295.0));
    qh[h] = _mm512_cvttpd_epu32(q);
  }
  VI q = _mm512_inserti64x4(_mm512_castsi256_si512(qh[0]), qh[1], 1);
  const VI ph = vi_mulhi(q, d), pl = vi_mullo(q, d);
  const VI rl = vi_sub(lo, pl);
  const VI rh = _mm512_mask_sub_epi32(vi_sub(hi, ph), vi_gt(pl, lo), vi_sub(hi, ph), _mm512_set1_epi32(1));
  const MI neg = _mm512_cmpeq_epi32_mask(rh, _mm512_set1_epi32(-1));
  const MI ge = (MI)(_mm512_cmpeq_epi32_mask(rh, _mm512_set1_epi32(1)) |
                     (_mm512_cmpeq_epi32_mask(rh, _mm512_setzero_si512()) & vi_le(d, rl)));
  q = _mm512_mask_add_epi32(q, ge, q, _mm512_set1_epi32(1));
  return _mm512_mask_sub_epi32(q, neg, q, _mm512_set1_epi32(1));
}

/* ---- doubles, 8 lanes ---- */
#define AE_DLV 8
typedef __m512d VD;
typedef __mmask8 MD;

static inline VD vd_set1(double x) { return _mm512_set1_pd(x); }
static inline VD vd_load(const double *p) { return _mm512_loadu_pd(p); }
static inline VD vd_load_f(const float *p) { return _mm512_cvtps_pd(_mm256_loadu_ps(p)); }
static inline VD vd_from_u32(const uint32_t *p) {
  return _mm512_cvtepu32_pd(_mm256_loadu_si256((const __m256i *)(const void *)p));
}
static inline VD vd_gather(const double *base, const uint32_t *idx) {
  return _mm512_i32gather_pd(_mm256_loadu_si256((const __m256i *)(const void *)idx),
                             (const void *)base, 8);
}
static inline VD vd_add(VD a, VD b) { return _mm512_add_pd(a, b); }
static inline VD vd_sub(VD a, VD b) { return _mm512_sub_pd(a, b); }
static inline VD vd_mul(VD a, VD b) { return _mm512_mul_pd(a, b); }
static inline VD vd_div(VD a, VD b) { return _mm512_div_pd(a, b); }
static inline VD vd_sqrt(VD a) { return _mm512_sqrt_pd(a); }
/* Approximations for the pixel lookup only (its edge margin guards them):
   1/a and 1/sqrt(a) from the 14-bit estimates and two Newton steps (about
   2^-52 relative). */
static inline VD vd_rcp(VD a) {
  const VD one = _mm512_set1_pd(1.0);
  VD r = _mm512_rcp14_pd(a);
  for (int k = 0; k < 2; ++k)
    r = _mm512_fmadd_pd(r, _mm512_fnmadd_pd(a, r, one), r);
  return r;
}
static inline VD vd_rsqrt(VD a) {
  VD r = _mm512_rsqrt14_pd(a);
  const VD h = _mm512_mul_pd(_mm512_set1_pd(0.5), a), th = _mm512_set1_pd(1.5);
  for (int k = 0; k < 2; ++k)
    r = _mm512_mul_pd(r, _mm512_fnmadd_pd(h, _mm512_mul_pd(r, r), th));
  return r;
}
static inline VD vd_fma(VD a, VD b, VD c) { return _mm512_fmadd_pd(a, b, c); }
static inline VD vd_floor(VD a) { return _mm512_roundscale_pd(a, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); }
static inline VD vd_nearest(VD a) { return _mm512_roundscale_pd(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
static inline VD vd_min(VD a, VD b) { return _mm512_min_pd(a, b); }
static inline VD vd_max(VD a, VD b) { return _mm512_max_pd(a, b); }
static inline VD vd_abs(VD a) { return _mm512_abs_pd(a); }
static inline VD vd_neg(VD a) { return _mm512_xor_pd(_mm512_set1_pd(-0.0), a); }
static inline MD vd_gt(VD a, VD b) { return _mm512_cmp_pd_mask(a, b, _CMP_GT_OQ); }
static inline MD vd_lt(VD a, VD b) { return _mm512_cmp_pd_mask(a, b, _CMP_LT_OQ); }
static inline VD vd_sel(MD m, VD a, VD b) { return _mm512_mask_blend_pd(m, b, a); }
/* a where m's sign bit is set, else b */
static inline VD vd_sel_sign(VD m, VD a, VD b) {
  return _mm512_mask_blend_pd(_mm512_movepi64_mask(_mm512_castpd_si512(m)), b, a);
}
/* a where m, +0 elsewhere */
static inline VD vd_keep(MD m, VD a) { return _mm512_maskz_mov_pd(m, a); }
/* a (sign bit clear) with the sign of s */
static inline VD vd_or_sign(VD a, VD s) { return _mm512_or_pd(a, _mm512_and_pd(s, _mm512_set1_pd(-0.0))); }
static inline MD md_and(MD a, MD b) { return (MD)(a & b); }
static inline MD md_or(MD a, MD b) { return (MD)(a | b); }
static inline unsigned md_bits(MD m) { return (unsigned)m; }
static inline void vd_store_f(float *p, VD v) { _mm256_storeu_ps(p, _mm512_cvtpd_ps(v)); }
static inline void vd_store_u32(uint32_t *p, VD v) {
  _mm256_storeu_si256((__m256i *)(void *)p, _mm512_cvttpd_epi32(v));
}

#include "batch/batch_simd_impl.h"

#endif
