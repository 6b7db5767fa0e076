/* AVX-512 loops of the SAT build (compiled with -mavx512f -mavx512dq
   -mavx512bw -mavx512vl; no FMA is used). The loops are sat_simd_impl.h;
   this file supplies 64-bit-lane primitives, 8 lanes. */
#include "common/cpu_features.h"
#include "tables/sat_kernels.h"

#include <string.h>

#if AE_HAVE_X86_KERNELS
#include <immintrin.h>

#define AE_SAT_FN(name) name##_avx512
#define AE_QLV 8u
typedef __m512i VQ;
typedef __mmask8 MQ;
typedef __m512d VD;

static inline VQ vq_load(const uint64_t *p) { return _mm512_loadu_si512((const void *)p); }
static inline void vq_store(uint64_t *p, VQ v) { _mm512_storeu_si512((void *)p, v); }
static inline VQ vq_set1(uint64_t x) { return _mm512_set1_epi64((long long)x); }
static inline VQ vq_add(VQ a, VQ b) { return _mm512_add_epi64(a, b); }
static inline VQ vq_sub(VQ a, VQ b) { return _mm512_sub_epi64(a, b); }
static inline VQ vq_or(VQ a, VQ b) { return _mm512_or_si512(a, b); }
static inline VQ vq_srl(VQ a, int n) { return _mm512_srli_epi64(a, (unsigned)n); }
static inline VQ vq_sll(VQ a, int n) { return _mm512_slli_epi64(a, (unsigned)n); }
static inline VQ vq_mul32(VQ a, VQ b) { return _mm512_mul_epu32(a, b); }
static inline MQ vq_gt_s(VQ a, VQ b) { return _mm512_cmpgt_epi64_mask(a, b); }
static inline VQ vq_sel(MQ m, VQ a, VQ b) { return _mm512_mask_blend_epi64(m, b, a); }
static inline MQ mq_and(MQ a, MQ b) { return (MQ)(a & b); }
static inline int mq_any(MQ m) { return m != 0; }
static inline MQ mq_from_md(__mmask8 m) { return m; }
static inline VD vq_as_d(VQ a) { return _mm512_castsi512_pd(a); }
static inline VQ vd_as_q(VD a) { return _mm512_castpd_si512(a); }
/* inclusive prefix sum of the 8 lanes: shifted in by 1, 2, then 4 lanes */
static inline VQ vq_scan(VQ x) {
  const __m512i z = _mm512_setzero_si512();
  x = _mm512_add_epi64(x, _mm512_alignr_epi64(x, z, 7));
  x = _mm512_add_epi64(x, _mm512_alignr_epi64(x, z, 6));
  return _mm512_add_epi64(x, _mm512_alignr_epi64(x, z, 4));
}
static inline VQ vq_bcast_last(VQ x) { return _mm512_permutexvar_epi64(_mm512_set1_epi64(7), x); }
static inline uint64_t vq_last(VQ x) {
  return (uint64_t)_mm_extract_epi64(_mm512_extracti64x2_epi64(x, 3), 1);
}
static inline uint64_t vq_hsum(VQ v) { return (uint64_t)_mm512_reduce_add_epi64(v); }
static inline VD vd_set1(double x) { return _mm512_set1_pd(x); }
static inline VD vd_add(VD a, VD b) { return _mm512_add_pd(a, b); }
static inline VD vd_sub(VD a, VD b) { return _mm512_sub_pd(a, b); }
static inline VD vd_mul(VD a, VD b) { return _mm512_mul_pd(a, b); }
static inline VD vd_max(VD a, VD b) { return _mm512_max_pd(a, b); }
static inline VD vd_floor(VD a) { return _mm512_roundscale_pd(a, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); }
static inline __mmask8 vd_gt(VD a, VD b) { return _mm512_cmp_pd_mask(a, b, _CMP_GT_OQ); }
static inline double vd_hmax(VD v) {
  double t[8];
  _mm512_storeu_pd(t, v);
  double m = t[0];
  for (int i = 1; i < 8; ++i)
    m = t[i] > m ? t[i] : m;
  return m;
}
static inline VD vd_load_f32(const float *p) { return _mm512_cvtps_pd(_mm256_loadu_ps(p)); }
/* R, G, B of 8 packed RGB pixels (24 floats) by two-source permutes */
static inline void vd_load_rgb(const float *p, VD *r, VD *g, VD *b) {
  const __m512 lo = _mm512_loadu_ps(p);
  const __m512 hi = _mm512_castps256_ps512(_mm256_loadu_ps(p + 16));
  const __m512i ir = _mm512_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21, 0, 0, 0, 0, 0, 0, 0, 0);
  const __m512i ig = _mm512_setr_epi32(1, 4, 7, 10, 13, 16, 19, 22, 0, 0, 0, 0, 0, 0, 0, 0);
  const __m512i ib = _mm512_setr_epi32(2, 5, 8, 11, 14, 17, 20, 23, 0, 0, 0, 0, 0, 0, 0, 0);
  *r = _mm512_cvtps_pd(_mm512_castps512_ps256(_mm512_permutex2var_ps(lo, ir, hi)));
  *g = _mm512_cvtps_pd(_mm512_castps512_ps256(_mm512_permutex2var_ps(lo, ig, hi)));
  *b = _mm512_cvtps_pd(_mm512_castps512_ps256(_mm512_permutex2var_ps(lo, ib, hi)));
}

typedef __m256i VS;
static inline VQ vq_and(VQ a, VQ b) { return _mm512_and_si512(a, b); }
/* v where m, else 0; and lanes of -1 where a == b */
static inline VQ vq_and_m(MQ m, VQ v) { return _mm512_maskz_mov_epi64(m, v); }
static inline VQ vq_eq_m(VQ a, VQ b) { return _mm512_movm_epi64(_mm512_cmpeq_epi64_mask(a, b)); }
static inline VS vs_from_q(VQ v) { return _mm512_cvtepi64_epi32(v); }
static inline VS vs_add(VS a, VS b) { return _mm256_add_epi32(a, b); }
static inline VS vs_load(const uint32_t *p) { return _mm256_loadu_si256((const __m256i *)(const void *)p); }
static inline void vs_store(uint32_t *p, VS v) { _mm256_storeu_si256((__m256i *)(void *)p, v); }


#include "tables/sat_simd_impl.h"

#endif
