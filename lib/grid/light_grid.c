/* The light grid: configuration, creation, cell lookup and statistics. */
#include "common/config_struct.h"
#include "grid/light_grid_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void ae_light_grid_config_init(ae_light_grid_config *config) {
  if (!config)
    return;
  memset(config, 0, sizeof *config);
  config->struct_size = sizeof *config;
  for (int i = 0; i < 3; ++i)
    config->world_to_camera[4 * i] = 1.0f;
  config->cells_x = AE_DEFAULT_GRID_CELLS_X;
  config->cells_y = AE_DEFAULT_GRID_CELLS_Y;
  config->estimator = AE_LEARN_PER_TILE_ALL;
  config->naive_rays_per_point = 64;
  config->alpha = 0.25f;
  config->pool_points = 12.0f;
  config->min_points = 2;
  config->rays_per_cell = 8192;
  config->min_gain = 0.02f;
  config->num_threads = 0;
  config->min_reports = 64;
  config->unoccluded_reports = 64;
  config->adaptive_cost = 1.05f;
  config->split_tiles = 0;
  config->split_size = 2;
}

void ae__lg_free_committed(ae_light_grid *g) {
  free(g->slot);
  free(g->cdf);
  free(g->guide); /* and cell_total, in the same block */
  g->guide = NULL;
  g->cell_total = NULL;
  free(g->state);
  free(g->gain);
  free(g->alpha);
  free(g->split_first);
  free(g->splits);
  g->split_first = NULL;
  g->splits = NULL;
  g->num_splits = 0;
  g->alpha = NULL;
  g->slot = NULL;
  g->cdf = NULL;
  g->state = NULL;
  g->gain = NULL;
  g->num_active = 0;
  g->committed = 0;
}

void ae__lg_build_search_hints(ae_light_grid *g) {
  free(g->guide);
  g->guide = NULL;
  g->cell_total = NULL;
  const uint32_t nt = g->num_tiles, nb = ae__lg_nblocks(nt);
  if (!g->num_active || nb > 256)
    return;
  const size_t na = g->num_active;
  uint8_t *guide = (uint8_t *)malloc(na * (AE_LG_GUIDE_BINS + sizeof(uint32_t)));
  if (!guide)
    return;
  uint32_t *total = (uint32_t *)(void *)(guide + na * AE_LG_GUIDE_BINS);
  for (uint32_t a = 0; a < g->num_active; ++a) {
    const uint32_t *L = g->cdf + ae__lg_layout_offset(nt, a);
    for (uint32_t k = 0; k < AE_LG_GUIDE_BINS; ++k) {
      /* the block the search itself finds at the bin's lower end */
      uint32_t rest;
      const uint32_t tile = ae__lg_pick_layout(L, nt, k * AE_LG_GUIDE_SPAN, &rest);
      guide[(size_t)a * AE_LG_GUIDE_BINS + k] = (uint8_t)(tile / AE_LG_BLOCK);
    }
    total[a] = ae__lg_layout_total(L, nt);
  }
  g->guide = guide;
  g->cell_total = total;
}

void ae_light_grid_release(ae_light_grid *grid) {
  if (!grid)
    return;
  if (grid->acc) {
    for (uint32_t c = 0; c < grid->num_cells; ++c)
      ae__lg_free_acc(atomic_load_explicit(&grid->acc[c], memory_order_acquire));
    free((void *)grid->acc);
  }
  free((void *)grid->dirty);
  free((void *)grid->ext_of);
  ae__lg_free_committed(grid);
  ae_sampler_release(grid->mis_sampler);
  free(grid->cm_first);
  free(grid->cm_y);
  free(grid->cm_omega);
  free(grid->cm_weight);
  ae_envmap_release(grid->mis_map);
  free(grid->energy_share);
  free(grid->base_prob);
  free(grid->tile_cone);
  free(grid);
}

static ae_status lg_check_config(const ae_light_grid_config *c, double w2c[9], int *rotated) {
  const char *fn = "ae_light_grid_create";
  for (int i = 0; i < 3; ++i)
    if (!isfinite(c->camera_position[i]))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: camera_position is not finite", fn);
  for (int i = 0; i < 9; ++i) {
    if (!isfinite(c->world_to_camera[i]))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: world_to_camera is not finite", fn);
    w2c[i] = c->world_to_camera[i];
  }
  *rotated = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double dot = 0.0;
      for (int k = 0; k < 3; ++k)
        dot += w2c[3 * i + k] * w2c[3 * j + k];
      if (fabs(dot - (i == j ? 1.0 : 0.0)) > 1e-4)
        return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                               "%s: world_to_camera is not orthonormal (row %d . row %d = %g)", fn,
                               i, j, dot);
      if (w2c[3 * i + j] != (i == j ? 1.0 : 0.0))
        *rotated = 1;
    }
  double det = w2c[0] * (w2c[4] * w2c[8] - w2c[5] * w2c[7]) -
               w2c[1] * (w2c[3] * w2c[8] - w2c[5] * w2c[6]) +
               w2c[2] * (w2c[3] * w2c[7] - w2c[4] * w2c[6]);
  if (det < 0.0)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: world_to_camera is a reflection (determinant %g)", fn, det);
  if (c->cells_x == 0 || c->cells_y == 0)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: %ux%u cells (need >= 1 each)", fn,
                           c->cells_x, c->cells_y);
  if ((uint64_t)c->cells_x * c->cells_y > AE_MAX_GRID_CELLS)
    return ae_report_error(AE_ERROR_TOO_LARGE, "%s: %ux%u cells exceed %u", fn, c->cells_x,
                           c->cells_y, AE_MAX_GRID_CELLS);
  if ((unsigned)c->estimator > (unsigned)AE_LEARN_NAIVE)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: unknown estimator %d", fn,
                           (int)c->estimator);
  if (c->estimator == AE_LEARN_NAIVE &&
      (c->naive_rays_per_point == 0 || c->naive_rays_per_point > 65536))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: naive_rays_per_point %u outside [1, 65536]", fn,
                           c->naive_rays_per_point);
  if (!(c->alpha > 0.0f && c->alpha <= 1.0f))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: alpha %g outside (0, 1] (alpha = 0 would be biased)", fn,
                           (double)c->alpha);
  if (!(c->pool_points >= 0.0f && c->pool_points <= 1e6f))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: pool_points %g outside [0, 1e6]", fn,
                           (double)c->pool_points);
  if (!(c->min_gain >= 0.0f && c->min_gain < 1.0f))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: min_gain %g outside [0, 1)", fn,
                           (double)c->min_gain);
  if (c->min_reports < 2)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: min_reports %u < 2", fn,
                           c->min_reports);
  if (!(c->adaptive_cost >= 1.0f && c->adaptive_cost <= 100.0f))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: adaptive_cost %g outside [1, 100]", fn,
                           (double)c->adaptive_cost);
  if (c->split_tiles > AE_LG_SPLIT_MAX_TILES)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: split_tiles %u > %u", fn,
                           c->split_tiles, AE_LG_SPLIT_MAX_TILES);
  if (c->split_size != 2 && c->split_size != 4)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: split_size %u is not 2 or 4", fn,
                           c->split_size);
  return AE_SUCCESS;
}

/* A cone around tile t's directions: the axis through the mean of its
   corners, the half-angle that of the farthest corner (the farthest point of
   a latitude-longitude rectangle from a point on its middle meridian is a
   corner) plus 1e-3 rad for rounding. */
static void lg_tile_cone(const ae__tables *tb, const ae__tile *t, float cone[4]) {
  /* every corner of the four corner pixels: the tile's corners among them */
  float d[16][3];
  const uint32_t xs[2] = {t->x0, t->x0 + t->w - 1}, ys[2] = {t->y0, t->y0 + t->h - 1};
  double axis[3] = {0.0, 0.0, 0.0};
  for (int k = 0; k < 16; ++k) {
    ae__pixel_point_dir(tb->map, xs[k & 1], ys[(k >> 1) & 1], (double)((k >> 2) & 1),
                        (double)(k >> 3), d[k]);
    for (int c = 0; c < 3; ++c)
      axis[c] += d[k][c];
  }
  const double len = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  double lowest = 1.0;
  for (int k = 0; k < 16 && len > 0.0; ++k) {
    const double c = (axis[0] * d[k][0] + axis[1] * d[k][1] + axis[2] * d[k][2]) / len;
    lowest = c < lowest ? c : lowest;
  }
  lowest = lowest < -1.0 ? -1.0 : lowest;
  const double half = acos(lowest) + 1e-3;
  for (int c = 0; c < 3; ++c)
    cone[c] = len > 0.0 ? (float)(axis[c] / len) : 0.0f;
  /* a degenerate axis (not for real tiles) or a cone past a hemisphere: never skipped */
  cone[3] = len > 1e-6 && half < 0.5 * AE_PI ? (float)sin(half) : 2.0f;
}

static uint32_t lg_rays_per_point(const ae_light_grid *g) {
  const ae_sampler *s = g->sampler;
  if (g->cfg.estimator == AE_LEARN_NAIVE)
    return g->cfg.naive_rays_per_point;
  if (g->cfg.estimator == AE_LEARN_PER_TILE_ALL)
    return g->tiles_with_energy;
  uint32_t br = (s->tables.tile_rows + AE_LG_BLOCK_ROWS - 1) / AE_LG_BLOCK_ROWS;
  uint32_t bc = (s->tables.tile_cols + AE_LG_BLOCK_COLS - 1) / AE_LG_BLOCK_COLS;
  return br * bc;
}

ae_status ae_light_grid_create(const ae_sampler *sampler, const ae_light_grid_config *config,
                               ae_light_grid **out_grid) {
  if (!out_grid)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_create: out_grid is NULL");
  *out_grid = NULL;
  if (!sampler)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_create: sampler is NULL");
  ae_light_grid_config cfg;
  ae_light_grid_config_init(&cfg);
  if (config) {
    /* callers built before the split fields keep their defaults */
    ae_status st = ae__read_config(&cfg, sizeof cfg, config,
                                   offsetof(ae_light_grid_config, split_tiles),
                                   "ae_light_grid_create", "ae_light_grid_config");
    if (st != AE_SUCCESS)
      return st;
  }
  double w2c[9];
  int rotated = 0;
  ae_status st = lg_check_config(&cfg, w2c, &rotated);
  if (st != AE_SUCCESS)
    return st;
  ae_light_grid *g = (ae_light_grid *)calloc(1, sizeof *g);
  if (!g)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_light_grid_create: out of memory");
  g->sampler = sampler;
  g->user_sampler = sampler;
  g->cfg = cfg;
  if (cfg.mis_compensation == AE_MIS_CELL_MEAN) {
    st = ae__lg_build_cell_mean(g);
    if (st != AE_SUCCESS) {
      ae_light_grid_release(g);
      return st;
    }
  } else if (cfg.mis_compensation) {
    st = ae__lg_build_compensated(g);
    if (st != AE_SUCCESS) {
      ae_light_grid_release(g);
      return st;
    }
    sampler = g->sampler;
  }
  memcpy(g->w2c, w2c, sizeof w2c);
  g->rotated = rotated;
  g->cells_x = cfg.cells_x;
  g->cells_y = cfg.cells_y;
  g->num_cells = cfg.cells_x * cfg.cells_y;
  g->num_tiles = sampler->tables.num_tiles;
  g->energy_share = (double *)malloc(sizeof(double) * g->num_tiles);
  g->base_prob = (double *)malloc(sizeof(double) * g->num_tiles);
  g->tile_cone = (float *)malloc(sizeof(float) * 4 * (size_t)g->num_tiles);
  g->acc = (_Atomic(ae__lg_acc *) *)calloc(g->num_cells, sizeof(*g->acc));
  g->ext_of = (_Atomic(ae__lg_ext *) *)calloc(g->num_cells, sizeof(*g->ext_of));
  g->dirty = (_Atomic uint8_t *)calloc(g->num_cells, sizeof(*g->dirty));
  g->force_full = 1;
  if (!g->energy_share || !g->base_prob || !g->tile_cone || !g->acc || !g->ext_of ||
      !g->dirty) {
    ae_light_grid_release(g);
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_light_grid_create: out of memory");
  }
  for (uint32_t c = 0; c < g->num_cells; ++c) {
    atomic_init(&g->acc[c], NULL);
    atomic_init(&g->ext_of[c], NULL);
    atomic_init(&g->dirty[c], 0);
  }
  double total = 0.0;
  for (uint32_t t = 0; t < g->num_tiles; ++t)
    total += sampler->tables.tiles[t].energy;
  g->total_energy = total;
  for (uint32_t t = 0; t < g->num_tiles; ++t) {
    uint32_t units = sampler->tables.tile_cdf[t + 1] - sampler->tables.tile_cdf[t];
    g->energy_share[t] = sampler->tables.tiles[t].energy / total;
    /* A constant map is sampled uniformly over the sphere: P(t) = Omega_t / 4 pi. */
    g->base_prob[t] =
        sampler->tables.constant
            ? ae__tile_solid_angle(sampler->tables.map, &sampler->tables.tiles[t]) * AE_INV_4PI
            : (double)units / (double)sampler->tables.tile_total;
    g->tiles_with_energy += units > 0;
  }
  for (uint32_t t = 0; t < g->num_tiles; ++t)
    lg_tile_cone(&sampler->tables, &sampler->tables.tiles[t], g->tile_cone + 4 * (size_t)t);
  g->rays_per_point = lg_rays_per_point(g);
  /* A report is one ray, a learning point rays_per_point of them (every
     tile's, stratified): weighted as one learning point, thousands of
     reports drown the points' precise estimates and the pooling (its
     pseudo-points are learning points). time_vs_error, 320x180, equal-spp
     error ratios at 16 spp, weight 1 -> 1/32 -> 1/rays_per_point: interior
     4.05 -> 5.17 -> 5.26, exterior 1.34 -> 1.68 -> 1.75, fog 0.93 -> 1.02
     -> 1.11, blinds 1.54 -> 1.62 -> 1.63. */
  g->report_weight = g->rays_per_point ? 1.0 / (double)g->rays_per_point : 1.0;
  *out_grid = g;
  return AE_SUCCESS;
}

/* ---- lookup ------------------------------------------------------------ */


ae_status ae_light_grid_cell_of_point(const ae_light_grid *grid, const float point[3],
                                      uint32_t *out_cell) {
  if (!grid || !point || !out_cell)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_cell_of_point: NULL argument");
  if (!isfinite(point[0]) || !isfinite(point[1]) || !isfinite(point[2]))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_cell_of_point: point (%g, %g, %g) is not finite",
                           (double)point[0], (double)point[1], (double)point[2]);
  *out_cell = ae__lg_cell_of_world_point(grid, point);
  return AE_SUCCESS;
}

ae_status ae_light_grid_cell_of_direction(const ae_light_grid *grid, const float dir[3],
                                          uint32_t *out_cell) {
  if (!grid || !dir || !out_cell)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_cell_of_direction: NULL argument");
  if (!ae__direction_ok(dir))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_cell_of_direction: direction (%g, %g, %g) is zero or "
                           "not finite",
                           (double)dir[0], (double)dir[1], (double)dir[2]);
  double d[3] = {dir[0], dir[1], dir[2]};
  *out_cell = ae__lg_cell_of_camera_dir(grid, d);
  return AE_SUCCESS;
}

/* ---- statistics -------------------------------------------------------- */

static size_t lg_acc_bytes(const ae_light_grid *g) {
  return sizeof(ae__lg_acc) + sizeof(uint64_t) * (size_t)g->num_tiles;
}

static size_t lg_ext_bytes(const ae_light_grid *g) {
  return sizeof(ae__lg_ext) + 4 * sizeof(uint64_t) * (size_t)g->num_tiles;
}

ae_status ae_light_grid_get_info(const ae_light_grid *grid, ae_light_grid_info *out_info) {
  if (!grid || !out_info)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_get_info: NULL argument");
  ae_light_grid_info info;
  memset(&info, 0, sizeof info);
  info.cells_x = grid->cells_x;
  info.cells_y = grid->cells_y;
  info.num_cells = grid->num_cells;
  info.num_tiles = grid->num_tiles;
  info.rays_per_point = grid->rays_per_point;
  info.points_per_cell =
      grid->rays_per_point
          ? (uint32_t)(((uint64_t)grid->cfg.rays_per_cell + grid->rays_per_point - 1) /
                       grid->rays_per_point)
          : 0;
  info.committed = grid->committed;
  info.tiles_skipped = grid->num_tiles - grid->tiles_with_energy;
  size_t visited = 0, reported = 0, sub_bytes = 0;
  for (uint32_t c = 0; c < grid->num_cells; ++c) {
    ae__lg_acc *a = atomic_load_explicit(&grid->acc[c], memory_order_acquire);
    if (a) {
      ++visited;
      info.learning_points += atomic_load_explicit(&a->points, memory_order_relaxed);
      info.learning_rays += atomic_load_explicit(&a->rays, memory_order_relaxed);
      if (a->sub)
        sub_bytes += sizeof(ae__lg_sub) + sizeof(uint64_t) * AE_LG_SUB_STRIDE *
                                              (size_t)a->sub->count * grid->cfg.split_size *
                                              grid->cfg.split_size;
      ae__lg_ext *e = atomic_load_explicit(&a->ext, memory_order_acquire);
      if (e) {
        ++reported;
        info.reports += atomic_load_explicit(&e->reports[0], memory_order_relaxed) +
                        atomic_load_explicit(&e->reports[1], memory_order_relaxed);
        info.reports_skipped += atomic_load_explicit(&e->skipped, memory_order_relaxed);
      }
    }
    if (grid->committed) {
      switch ((ae_cell_state)grid->state[c]) {
      case AE_CELL_ADAPTIVE: ++info.cells_adaptive; break;
      case AE_CELL_UNVISITED: ++info.cells_unvisited; break;
      case AE_CELL_FEW_POINTS: ++info.cells_few_points; break;
      case AE_CELL_OCCLUDED: ++info.cells_occluded; break;
      case AE_CELL_NO_GAIN: ++info.cells_no_gain; break;
      case AE_CELL_UNCOMMITTED: break;
      case AE_CELL_UNOCCLUDED: ++info.cells_unoccluded; break;
      case AE_CELL_FEW_REPORTS: ++info.cells_few_reports; break;
      case AE_CELL_NO_PAYOFF: ++info.cells_no_payoff; break;
      }
    }
  }
  if (!grid->committed)
    info.cells_unvisited = grid->num_cells - (uint32_t)visited;
  if (grid->committed)
    info.committed_bytes = sizeof(uint32_t) *
                               ae__lg_layout_entries(grid->num_tiles, grid->num_active) +
                           (sizeof(uint32_t) + sizeof(uint8_t) + sizeof(float) + sizeof(double)) *
                               (size_t)grid->num_cells +
                           (grid->guide ? (size_t)grid->num_active *
                                              (AE_LG_GUIDE_BINS + sizeof(uint32_t))
                                        : 0) +
                           (grid->split_first ? sizeof(uint32_t) * ((size_t)grid->num_active + 1) +
                                                    sizeof(ae__lg_split) * grid->num_splits
                                              : 0);
  info.learning_bytes =
      visited * lg_acc_bytes(grid) + reported * lg_ext_bytes(grid) + sub_bytes;
  info.bytes = sizeof *grid + (2 * sizeof(double) + 4 * sizeof(float)) * grid->num_tiles +
               (sizeof(*grid->acc) + sizeof(*grid->ext_of) + sizeof(*grid->dirty)) * (size_t)grid->num_cells +
               info.committed_bytes + info.learning_bytes;
  info.cells_rebuilt = grid->cells_rebuilt;
  info.commit_seconds = grid->commit_seconds;
  info.mis_compensated = grid->mis_sampler != NULL;
  info.mis_skipped = grid->mis_skipped;
  info.mis_cell_mean = grid->cm_first != NULL;
  if (grid->cm_first)
    info.bytes += sizeof(size_t) * (grid->num_tiles + 1) +
                  3 * sizeof(double) * grid->cm_first[grid->num_tiles];
  if (grid->mis_sampler) {
    ae_envmap_info mi;
    ae_sampler_info si;
    ae_envmap_get_info(grid->mis_map, &mi);
    ae_sampler_get_info(grid->mis_sampler, &si);
    info.bytes += mi.bytes + si.bytes;
  }
  return ae__write_info(out_info, &info, sizeof info,
                        offsetof(ae_light_grid_info, cells_x) + sizeof info.cells_x,
                        "ae_light_grid_get_info", "ae_light_grid_info");
}

ae_status ae_light_grid_get_cell_info(const ae_light_grid *grid, uint32_t cell,
                                      ae_light_grid_cell_info *out_info) {
  if (!grid || !out_info)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_get_cell_info: NULL argument");
  if (cell >= grid->num_cells)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_light_grid_get_cell_info: cell %u >= %u",
                           cell, grid->num_cells);
  ae_light_grid_cell_info info;
  memset(&info, 0, sizeof info);
  ae__lg_acc *a = atomic_load_explicit(&grid->acc[cell], memory_order_acquire);
  if (a) {
    info.points = atomic_load_explicit(&a->points, memory_order_relaxed);
    info.rays = atomic_load_explicit(&a->rays, memory_order_relaxed);
    ae__lg_ext *e = atomic_load_explicit(&a->ext, memory_order_acquire);
    if (e) {
      info.reports = atomic_load_explicit(&e->reports[0], memory_order_relaxed) +
                     atomic_load_explicit(&e->reports[1], memory_order_relaxed);
      info.reports_skipped = atomic_load_explicit(&e->skipped, memory_order_relaxed);
    }
  }
  if (grid->committed) {
    info.state = (ae_cell_state)grid->state[cell];
    info.estimated_gain = grid->gain[cell];
    info.alpha = grid->alpha ? grid->alpha[cell] : 0.0;
  } else {
    info.state = AE_CELL_UNCOMMITTED;
    info.estimated_gain = 1.0;
  }
  return ae__write_info(out_info, &info, sizeof info,
                        offsetof(ae_light_grid_cell_info, state) + sizeof info.state,
                        "ae_light_grid_get_cell_info", "ae_light_grid_cell_info");
}
