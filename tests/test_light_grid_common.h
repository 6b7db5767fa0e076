/* Shared setup of the light-grid tests: maps, samplers and a synthetic
   visibility that differs per cell, so that learned cells differ from the
   classical distribution. */
#ifndef AE_TEST_LIGHT_GRID_COMMON_H
#define AE_TEST_LIGHT_GRID_COMMON_H

#include "test_util.h"
#include "testmaps.h"

typedef struct tg_env {
  float *pixels;
  ae_envmap *map;
  ae_sampler *sampler;
} tg_env;

/* kind 0: sun and sky; 1: constant. */
static inline int tg_env_create(tg_env *e, uint32_t w, uint32_t h, int kind) {
  memset(e, 0, sizeof *e);
  e->pixels = kind == 1 ? aet_make_constant(w, h, 0.5f)
                        : aet_make_sun_sky(w, h, 1e3, 0.6, 1.0, 0.05);
  ae_image_view v = {e->pixels, w, h, 3, 0};
  if (ae_envmap_create(&v, NULL, &e->map) != AE_SUCCESS)
    return 0;
  return ae_sampler_create(e->map, NULL, &e->sampler) == AE_SUCCESS;
}

static inline void tg_env_destroy(tg_env *e) {
  ae_sampler_release(e->sampler);
  ae_envmap_release(e->map);
  free(e->pixels);
}

/* Synthetic visibility times cosine of a learning point in `cell` (normal +Y,
   occluded where dir.x is below a per-cell threshold). */
static inline float tg_visibility(uint32_t cell, const float d[3]) {
  double threshold = -0.6 + 0.15 * (double)(cell % 9);
  if (d[0] < threshold)
    return 0.0f;
  return d[1] > 0.0f ? d[1] : 0.0f;
}

/* Reports `points` learning points for `cell` with the synthetic visibility
   (scale 0 = fully occluded). Returns 0 on an API failure. */
static inline int tg_learn_cell(ae_light_grid *g, uint32_t cell, uint32_t points, float scale,
                                uint64_t seed_base, ae_learning_ray *rays, float *values,
                                uint32_t capacity) {
  for (uint32_t p = 0; p < points; ++p) {
    uint32_t n = 0;
    uint64_t seed = seed_base + (uint64_t)cell * 1000003u + p;
    if (ae_light_grid_learning_rays(g, seed, rays, capacity, &n) != AE_SUCCESS)
      return 0;
    for (uint32_t i = 0; i < n; ++i)
      values[i] = scale * tg_visibility(cell, rays[i].direction);
    if (ae_light_grid_report(g, cell, rays, values, n) != AE_SUCCESS)
      return 0;
  }
  return 1;
}

/* A counter-based uniform in [0, 1) (the same value for the same key on any
   thread). */
static inline float tg_uniform(uint64_t key) {
  key += 0x9E3779B97F4A7C15ull;
  key = (key ^ (key >> 30)) * 0xBF58476D1CE4E5B9ull;
  key = (key ^ (key >> 27)) * 0x94D049BB133111EBull;
  key ^= key >> 31;
  return (float)(key >> 40) * (1.0f / 16777216.0f);
}

/* `count` next-event samples of shading points in `cell`, drawn from the
   grid's committed distribution with the synthetic visibility (V: dir.x
   above the cell's threshold; normal +Y), as a renderer would report them.
   Returns 0 on an API failure. */
static inline int tg_make_reports(const ae_light_grid *g, const ae_envmap *map, uint32_t cell,
                                  uint32_t count, uint64_t seed, ae_light_report *out) {
  for (uint32_t i = 0; i < count; ++i) {
    const uint64_t key = (seed * 0x2545F4914F6CDD1Dull) ^ ((uint64_t)cell << 40) ^ i;
    const float u[2] = {tg_uniform(2 * key), tg_uniform(2 * key + 1)};
    ae_sample s;
    float rgb[3];
    if (ae_light_grid_sample(g, cell, u, &s) != AE_SUCCESS ||
        ae_envmap_eval(map, s.direction, rgb) != AE_SUCCESS)
      return 0;
    ae_light_report *r = &out[i];
    memset(r, 0, sizeof *r);
    memcpy(r->direction, s.direction, sizeof r->direction);
    r->pdf = s.pdf;
    r->visibility = s.direction[0] < -0.6 + 0.15 * (double)(cell % 9) ? 0.0f : 1.0f;
    r->cosine = s.direction[1];
    r->contribution = (float)tu_luminance(rgb);
    r->cell = cell;
    r->tile = (i & 1) ? s.tile : AE_REPORT_TILE_UNKNOWN; /* both ways to name the tile */
  }
  return 1;
}

#endif
