/* Shared helpers of the libFuzzer targets: a byte reader over the
   fuzzer's input, an invariant check that aborts (so that libFuzzer, or the
   corpus replay test, reports it), and a small procedural sky. Each target
   defines LLVMFuzzerTestOneInput; replay_main.c feeds it corpus files in
   ordinary builds. */
#ifndef AE_FUZZ_COMMON_H
#define AE_FUZZ_COMMON_H

#include <adaptenv/adaptenv.h>

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

#define FZ_CHECK(cond, ...)                                                   \
  do {                                                                        \
    if (!(cond)) {                                                            \
      fprintf(stderr, "fuzz invariant failed at %s:%d: %s: ", __FILE__, __LINE__, #cond); \
      fprintf(stderr, __VA_ARGS__);                                           \
      fprintf(stderr, "\n");                                                  \
      abort();                                                                \
    }                                                                         \
  } while (0)

typedef struct {
  const uint8_t *p;
  size_t n, at;
} fz_reader;

static inline uint8_t fz_u8(fz_reader *r) { return r->at < r->n ? r->p[r->at++] : 0; }

static inline uint32_t fz_u32(fz_reader *r) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i)
    v |= (uint32_t)fz_u8(r) << (8 * i);
  return v;
}

/* Raw float bits (NaN, Inf, denormals and all). */
static inline float fz_float_bits(fz_reader *r) {
  uint32_t b = fz_u32(r);
  float f;
  memcpy(&f, &b, sizeof f);
  return f;
}

/* A float in [0, 1], with the edges likely: 0, 1, the largest below 1. */
static inline float fz_unit(fz_reader *r) {
  uint8_t k = fz_u8(r);
  switch (k & 7) {
  case 0: return 0.0f;
  case 1: return 0x1.fffffep-1f;
  case 2: return 1.0f;
  default: return (float)(fz_u32(r) >> 8) * 0x1p-24f;
  }
}

static inline int fz_same_float(float a, float b) { return memcmp(&a, &b, sizeof a) == 0; }

/* W x H RGB sky with a sun of the given contrast (malloc'd). */
static inline float *fz_make_sky(uint32_t w, uint32_t h, float sun) {
  float *p = (float *)malloc(sizeof(float) * 3 * (size_t)w * h);
  if (!p)
    return NULL;
  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x) {
      float v = y < h / 2 ? 0.3f + 0.7f * (float)(h / 2 - y) / (float)(h / 2) : 0.1f;
      float *px = p + 3 * ((size_t)y * w + x);
      px[0] = v * 0.9f;
      px[1] = v;
      px[2] = v * 1.2f;
    }
  float *s = p + 3 * ((size_t)(h / 4) * w + w / 3);
  s[0] = s[1] = s[2] = sun;
  return p;
}

#endif
