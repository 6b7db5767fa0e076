/* AVX2 loops of the SAT build (compiled with -mavx2 -mfma; no FMA is used:
   the weights must be the scalar path's IEEE operations). The loops are
   sat_simd_impl.h; this file supplies 64-bit-lane primitives, 4 lanes. */
#include "common/cpu_features.h"
#include "tables/sat_kernels.h"

#include <string.h>

#if AE_HAVE_X86_KERNELS
#include <immintrin.h>

#define AE_SAT_FN(name) name##_avx2
#define AE_QLV 4u
typedef __m256i VQ;
typedef __m256i MQ;
typedef __m256d VD;

static inline VQ vq_load(const uint64_t *p) { return _mm256_loadu_si256((const __m256i *)(const void *)p); }
static inline void vq_store(uint64_t *p, VQ v) { _mm256_storeu_si256((__m256i *)(void *)p, v); }
static inline VQ vq_set1(uint64_t x) { return _mm256_set1_epi64x((long long)x); }
static inline VQ vq_add(VQ a, VQ b) { return _mm256_add_epi64(a, b); }
static inline VQ vq_sub(VQ a, VQ b) { return _mm256_sub_epi64(a, b); }
static inline VQ vq_or(VQ a, VQ b) { return _mm256_or_si256(a, b); }
static inline VQ vq_srl(VQ a, int n) { return _mm256_srli_epi64(a, n); }
static inline VQ vq_sll(VQ a, int n) { return _mm256_slli_epi64(a, n); }
static inline VQ vq_mul32(VQ a, VQ b) { return _mm256_mul_epu32(a, b); }
static inline MQ vq_gt_s(VQ a, VQ b) { return _mm256_cmpgt_epi64(a, b); }
static inline VQ vq_sel(MQ m, VQ a, VQ b) { return _mm256_blendv_epi8(b, a, m); }
static inline MQ mq_and(MQ a, MQ b) { return _mm256_and_si256(a, b); }
static inline int mq_any(MQ m) { return !_mm256_testz_si256(m, m); }
static inline MQ mq_from_md(__m256d m) { return _mm256_castpd_si256(m); }
static inline VD vq_as_d(VQ a) { return _mm256_castsi256_pd(a); }
static inline VQ vd_as_q(VD a) { return _mm256_castpd_si256(a); }
/* inclusive prefix sum of the 4 lanes: shifted in by one lane, then two */
static inline VQ vq_scan(VQ x) {
  const __m256i z = _mm256_setzero_si256();
  x = _mm256_add_epi64(x, _mm256_blend_epi32(_mm256_permute4x64_epi64(x, 0x90), z, 0x03));
  return _mm256_add_epi64(x, _mm256_permute2x128_si256(x, x, 0x08));
}
static inline VQ vq_bcast_last(VQ x) { return _mm256_permute4x64_epi64(x, 0xFF); }
static inline uint64_t vq_last(VQ x) { return (uint64_t)_mm256_extract_epi64(x, 3); }
static inline uint64_t vq_hsum(VQ v) {
  uint64_t t[4];
  vq_store(t, v);
  return t[0] + t[1] + t[2] + t[3];
}
static inline VD vd_set1(double x) { return _mm256_set1_pd(x); }
static inline VD vd_add(VD a, VD b) { return _mm256_add_pd(a, b); }
static inline VD vd_sub(VD a, VD b) { return _mm256_sub_pd(a, b); }
static inline VD vd_mul(VD a, VD b) { return _mm256_mul_pd(a, b); }
static inline VD vd_max(VD a, VD b) { return _mm256_max_pd(a, b); }
static inline VD vd_floor(VD a) { return _mm256_floor_pd(a); }
static inline __m256d vd_gt(VD a, VD b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
static inline double vd_hmax(VD v) {
  double t[4];
  _mm256_storeu_pd(t, v);
  double m = t[0];
  for (int i = 1; i < 4; ++i)
    m = t[i] > m ? t[i] : m;
  return m;
}
static inline VD vd_load_f32(const float *p) { return _mm256_cvtps_pd(_mm_loadu_ps(p)); }
/* R, G, B of 4 packed RGB pixels:
   a = r0 g0 b0 r1, c = g1 b1 r2 g2, e = b2 r3 g3 b3 */
static inline void vd_load_rgb(const float *p, VD *r, VD *g, VD *b) {
  const __m128 a = _mm_loadu_ps(p), c = _mm_loadu_ps(p + 4), e = _mm_loadu_ps(p + 8);
  const __m128 rr = _mm_shuffle_ps(_mm_shuffle_ps(a, c, _MM_SHUFFLE(2, 2, 3, 0)),
                                   _mm_shuffle_ps(c, e, _MM_SHUFFLE(1, 1, 2, 2)),
                                   _MM_SHUFFLE(2, 0, 1, 0));
  const __m128 gg = _mm_shuffle_ps(_mm_shuffle_ps(a, c, _MM_SHUFFLE(0, 0, 1, 1)),
                                   _mm_shuffle_ps(c, e, _MM_SHUFFLE(2, 2, 3, 3)),
                                   _MM_SHUFFLE(2, 0, 2, 0));
  const __m128 bb = _mm_shuffle_ps(_mm_shuffle_ps(a, c, _MM_SHUFFLE(1, 1, 2, 2)),
                                   _mm_shuffle_ps(e, e, _MM_SHUFFLE(3, 3, 0, 0)),
                                   _MM_SHUFFLE(2, 0, 2, 0));
  *r = _mm256_cvtps_pd(rr);
  *g = _mm256_cvtps_pd(gg);
  *b = _mm256_cvtps_pd(bb);
}

/* The same for 8 pixels (24 floats) in two vectors: pixels 0-3 in the low
   128-bit lanes, 4-7 in the high ones, one set of shuffles for both. */
static inline void vd_load_rgb_pair(const float *p, VD *r0, VD *g0, VD *b0, VD *r1, VD *g1,
                                    VD *b1) {
  const __m256 a = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(p)), _mm_loadu_ps(p + 12), 1);
  const __m256 c = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(p + 4)), _mm_loadu_ps(p + 16), 1);
  const __m256 e = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(p + 8)), _mm_loadu_ps(p + 20), 1);
  const __m256 rr = _mm256_shuffle_ps(_mm256_shuffle_ps(a, c, _MM_SHUFFLE(2, 2, 3, 0)),
                                      _mm256_shuffle_ps(c, e, _MM_SHUFFLE(1, 1, 2, 2)),
                                      _MM_SHUFFLE(2, 0, 1, 0));
  const __m256 gg = _mm256_shuffle_ps(_mm256_shuffle_ps(a, c, _MM_SHUFFLE(0, 0, 1, 1)),
                                      _mm256_shuffle_ps(c, e, _MM_SHUFFLE(2, 2, 3, 3)),
                                      _MM_SHUFFLE(2, 0, 2, 0));
  const __m256 bb = _mm256_shuffle_ps(_mm256_shuffle_ps(a, c, _MM_SHUFFLE(1, 1, 2, 2)),
                                      _mm256_shuffle_ps(e, e, _MM_SHUFFLE(3, 3, 0, 0)),
                                      _MM_SHUFFLE(2, 0, 2, 0));
  *r0 = _mm256_cvtps_pd(_mm256_castps256_ps128(rr));
  *g0 = _mm256_cvtps_pd(_mm256_castps256_ps128(gg));
  *b0 = _mm256_cvtps_pd(_mm256_castps256_ps128(bb));
  *r1 = _mm256_cvtps_pd(_mm256_extractf128_ps(rr, 1));
  *g1 = _mm256_cvtps_pd(_mm256_extractf128_ps(gg, 1));
  *b1 = _mm256_cvtps_pd(_mm256_extractf128_ps(bb, 1));
}
#define AE_SAT_RGB_PAIRS 1

typedef __m128i VS;
static inline VQ vq_and(VQ a, VQ b) { return _mm256_and_si256(a, b); }
/* v where m, else 0; and lanes of -1 where a == b */
static inline VQ vq_and_m(MQ m, VQ v) { return _mm256_and_si256(m, v); }
static inline VQ vq_eq_m(VQ a, VQ b) { return _mm256_cmpeq_epi64(a, b); }
static inline VS vs_from_q(VQ v) {
  return _mm256_castsi256_si128(
      _mm256_permutevar8x32_epi32(v, _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6)));
}
static inline VS vs_add(VS a, VS b) { return _mm_add_epi32(a, b); }
static inline VS vs_load(const uint32_t *p) { return _mm_loadu_si128((const __m128i *)(const void *)p); }
static inline void vs_store(uint32_t *p, VS v) { _mm_storeu_si128((__m128i *)(void *)p, v); }

#include "tables/sat_simd_impl.h"

#endif
