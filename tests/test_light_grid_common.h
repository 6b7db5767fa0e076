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

#endif
