/* Small vector math and a counter-based RNG for the example renderer. */
#ifndef AE_RT_MATH_H
#define AE_RT_MATH_H

#include <math.h>
#include <stdint.h>

#define RT_PI 3.14159265358979323846f

typedef struct vec3 {
  float x, y, z;
} vec3;

static inline vec3 v3(float x, float y, float z) {
  vec3 r = {x, y, z};
  return r;
}
static inline vec3 v_add(vec3 a, vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline vec3 v_sub(vec3 a, vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline vec3 v_mul(vec3 a, vec3 b) { return v3(a.x * b.x, a.y * b.y, a.z * b.z); }
static inline vec3 v_scale(vec3 a, float s) { return v3(a.x * s, a.y * s, a.z * s); }
static inline float v_dot(vec3 a, vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline vec3 v_cross(vec3 a, vec3 b) {
  return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline float v_len(vec3 a) { return sqrtf(v_dot(a, a)); }
static inline vec3 v_norm(vec3 a) {
  float l = v_len(a);
  return l > 0.0f ? v_scale(a, 1.0f / l) : a;
}
static inline float v_maxc(vec3 a) { return fmaxf(a.x, fmaxf(a.y, a.z)); }
static inline float v_lum(vec3 a) { return 0.2126f * a.x + 0.7152f * a.y + 0.0722f * a.z; }

/* Orthonormal basis around n (Duff et al. 2017). */
static inline void v_basis(vec3 n, vec3 *t, vec3 *b) {
  float sign = copysignf(1.0f, n.z);
  float a = -1.0f / (sign + n.z);
  float bb = n.x * n.y * a;
  *t = v3(1.0f + sign * n.x * n.x * a, sign * bb, -sign * n.x);
  *b = v3(bb, sign + n.y * n.y * a, -n.y);
}

/* Counter-based RNG: a stream per (seed, pixel, sample), independent of threads. */
typedef struct rt_rng {
  uint64_t state;
} rt_rng;

static inline uint64_t rt_mix64(uint64_t z) {
  z += 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}
static inline rt_rng rt_rng_make(uint64_t seed, uint64_t a, uint64_t b) {
  rt_rng r;
  r.state = rt_mix64(seed ^ rt_mix64(a ^ rt_mix64(b + 0x1234567ull)));
  return r;
}
static inline uint64_t rt_rng_u64(rt_rng *r) {
  r->state += 0x9e3779b97f4a7c15ull;
  uint64_t z = r->state;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}
/* Uniform in [0, 1). */
static inline float rt_rng_float(rt_rng *r) {
  return (float)(rt_rng_u64(r) >> 40) * (1.0f / 16777216.0f);
}

#endif
