/* MIS compensation for the light grid (Karlik et al. 2019; pbrt-v4's
   "compensated" distribution): the importance I of every pixel minus the
   solid-angle mean of I over the sphere, clamped at 0, sampled through the
   grid's own one-channel copy of the map and its own tile tables (same tiling
   and orientation as the caller's sampler). A map with nothing above its mean
   (constant) keeps the caller's sampler. */
#include "grid/light_grid_internal.h"

#include <stdlib.h>
#include <string.h>

ae_status ae__lg_build_compensated(ae_light_grid *g) {
  const ae_sampler *s = g->user_sampler;
  const ae_envmap *m = s->map;
  const uint32_t W = m->width, H = m->height;
  /* Mean importance per steradian, from the map's exact total weight. */
  const double mean = m->info.total_weight / (4.0 * AE_PI);
  float *img = (float *)malloc(sizeof(float) * (size_t)W * H);
  if (!img)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "ae_light_grid_create: out of memory for the MIS-compensated map");
  uint64_t positive = 0;
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x) {
      double v = ae__importance(m, ae__pixel(m, x, y)) - mean;
      float f = v > 0.0 ? (float)v : 0.0f;
      img[(size_t)y * W + x] = f;
      positive += f > 0.0f;
    }
  if (positive == 0 || m->info.is_constant) {
    free(img);
    g->mis_skipped = 1;
    return AE_SUCCESS;
  }
  ae_image_view view = {img, W, H, 1, 0};
  ae_envmap_options opt;
  ae_envmap_options_init(&opt);
  memcpy(opt.world_to_map, m->world_to_map, sizeof opt.world_to_map);
  ae_status st = ae_envmap_create(&view, &opt, &g->mis_map);
  free(img);
  if (st != AE_SUCCESS)
    return st;
  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  sc.tile_rows = s->tile_rows;
  sc.tile_cols = s->tile_cols;
  sc.num_threads = g->cfg.num_threads;
  sc.table_bits = s->info.table_bits; /* the caller chose the precision */
  st = ae_sampler_create(g->mis_map, &sc, &g->mis_sampler);
  if (st != AE_SUCCESS)
    return st;
  g->sampler = g->mis_sampler;
  return AE_SUCCESS;
}
