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
  const ae__tables *tb = &s->tables;
  const ae_envmap *m = tb->map;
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
  sc.tile_rows = tb->tile_rows;
  sc.tile_cols = tb->tile_cols;
  sc.num_threads = g->cfg.num_threads;
  sc.table_bits = s->info.table_bits; /* the caller chose the precision */
  sc.isa = s->isa;
  st = ae_sampler_create(g->mis_map, &sc, &g->mis_sampler);
  if (st != AE_SUCCESS)
    return st;
  g->sampler = g->mis_sampler;
  return AE_SUCCESS;
}

/* ---- the cell's own mean (AE_MIS_CELL_MEAN) -------------------------------
   A cell that adapts samples, in its learned part, tile t in proportion to
   own_t * C_t(m_c) / C_t(0): its visible estimate scaled by the share of
   the tile's energy above the cell's visible mean m_c, as if visibility were
   uniform inside the tile. m_c = (energy the cell sees) / (solid angle it
   sees), both from own_t (own_t / share_t is the tile's seen fraction), so
   the cosine weighting cancels. Pixels inside a tile are still drawn by the
   map's tables and the defensive part stays classical: pdf > 0 wherever
   there is radiance, only less of the budget goes below the cell's mean. */

typedef struct {
  double y, omega;
} lg_px;

static int lg_px_desc(const void *a, const void *b) {
  const double ya = ((const lg_px *)a)->y, yb = ((const lg_px *)b)->y;
  return ya < yb ? 1 : (ya > yb ? -1 : 0);
}

ae_status ae__lg_build_cell_mean(ae_light_grid *g) {
  const ae_sampler *s = g->user_sampler;
  const ae_envmap *m = s->tables.map;
  const uint32_t nt = s->tables.num_tiles;
  if (m->info.is_constant) {
    g->mis_skipped = 1; /* nothing above any mean */
    return AE_SUCCESS;
  }
  size_t total = 0;
  for (uint32_t t = 0; t < nt; ++t)
    total += (size_t)s->tables.tiles[t].w * s->tables.tiles[t].h;
  g->cm_first = (size_t *)malloc(sizeof(size_t) * (nt + 1));
  g->cm_y = (double *)malloc(sizeof(double) * (total ? total : 1));
  g->cm_omega = (double *)malloc(sizeof(double) * (total ? total : 1));
  g->cm_weight = (double *)malloc(sizeof(double) * (total ? total : 1));
  size_t widest = 1;
  for (uint32_t t = 0; t < nt; ++t)
    widest = (size_t)s->tables.tiles[t].w * s->tables.tiles[t].h > widest ? (size_t)s->tables.tiles[t].w * s->tables.tiles[t].h
                                                            : widest;
  lg_px *px = (lg_px *)malloc(sizeof(lg_px) * widest);
  if (!g->cm_first || !g->cm_y || !g->cm_omega || !g->cm_weight || !px) {
    free(px);
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "ae_light_grid_create: out of memory for the per-cell mean tables");
  }
  size_t at = 0;
  for (uint32_t t = 0; t < nt; ++t) {
    const ae__tile *tl = &s->tables.tiles[t];
    size_t n = 0;
    for (uint32_t y = tl->y0; y < tl->y0 + tl->h; ++y)
      for (uint32_t x = tl->x0; x < tl->x0 + tl->w; ++x) {
        px[n].y = ae__importance(m, ae__pixel(m, x, y));
        px[n].omega = m->row_omega[y];
        ++n;
      }
    qsort(px, n, sizeof *px, lg_px_desc);
    g->cm_first[t] = at;
    double so = 0.0, sw = 0.0;
    for (size_t i = 0; i < n; ++i, ++at) {
      so += px[i].omega;
      sw += px[i].y * px[i].omega;
      g->cm_y[at] = px[i].y;
      g->cm_omega[at] = so;
      g->cm_weight[at] = sw;
    }
  }
  g->cm_first[nt] = at;
  free(px);
  return AE_SUCCESS;
}

/* C_t(mean) = sum over the tile's pixels of max(0, Y - mean) * Omega. */
static double lg_above(const ae_light_grid *g, uint32_t t, double mean) {
  const size_t first = g->cm_first[t], end = g->cm_first[t + 1];
  size_t lo = first, hi = end; /* first pixel with Y <= mean */
  while (lo < hi) {
    const size_t mid = lo + (hi - lo) / 2;
    if (g->cm_y[mid] > mean)
      lo = mid + 1;
    else
      hi = mid;
  }
  if (lo == first)
    return 0.0;
  return g->cm_weight[lo - 1] - mean * g->cm_omega[lo - 1];
}

double ae__lg_cell_mean_compensate(const ae_light_grid *g, double *own, double sum) {
  const ae_sampler *s = g->sampler;
  double seen_omega = 0.0;
  for (uint32_t t = 0; t < g->num_tiles; ++t)
    if (own[t] > 0.0 && g->energy_share[t] > 0.0)
      seen_omega += own[t] / g->energy_share[t] * ae__tile_solid_angle(s->tables.map, &s->tables.tiles[t]);
  if (!(seen_omega > 0.0))
    return 0.0;
  const double mean = sum / seen_omega * g->total_energy;
  double out = 0.0;
  for (uint32_t t = 0; t < g->num_tiles; ++t) {
    if (!(own[t] > 0.0))
      continue;
    const double all = g->cm_weight[g->cm_first[t + 1] - 1];
    own[t] = all > 0.0 ? own[t] * (lg_above(g, t, mean) / all) : 0.0;
    out += own[t];
  }
  return out;
}
