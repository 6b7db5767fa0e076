/* The light grid's learning phase: learning rays for a learning point, and
   lock-free, order-independent accumulation of the renderer's reports. */
#include "grid/light_grid_internal.h"

#include <stdlib.h>
#include <string.h>

static void lg_ray_in_tile(const ae_light_grid *g, uint32_t tile, uint64_t h, float weight,
                           ae_learning_ray *ray) {
  uint32_t x, y;
  uint64_t q;
  ae__lg_sample_in_tile(g->sampler, tile, (uint32_t)(h >> 32), (uint32_t)h, ray->direction, &x,
                        &y, &q);
  ray->tile = tile;
  ray->weight = weight;
}

/* Whether every direction of tile t lies behind the plane of unit normal n
   (n . omega < 0 throughout: a learning ray there has value 0). */
static inline int lg_tile_behind(const ae_light_grid *g, uint32_t t, const double n[3]) {
  const float *c = g->tile_cone + 4 * (size_t)t;
  return n && n[0] * c[0] + n[1] * c[1] + n[2] * c[2] < -(double)c[3];
}

static ae_status lg_learning_rays(const ae_light_grid *grid, uint64_t seed, const double *n,
                                  ae_learning_ray *out_rays, uint32_t capacity,
                                  uint32_t *out_count, const char *fn) {
  if (!grid || !out_rays || !out_count)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (capacity < grid->rays_per_point)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: capacity %u < rays_per_point %u", fn,
                           capacity, grid->rays_per_point);
  const ae_sampler *s = grid->sampler;
  const ae__tables *tb = &s->tables;
  uint32_t n_out = 0;
  switch (grid->cfg.estimator) {
  case AE_LEARN_PER_TILE_ALL:
    for (uint32_t t = 0; t < grid->num_tiles; ++t)
      if (grid->base_prob[t] > 0.0 && !lg_tile_behind(grid, t, n))
        lg_ray_in_tile(grid, t, ae__lg_hash(seed, t), (float)grid->energy_share[t],
                       &out_rays[n_out++]);
    break;
  case AE_LEARN_PER_TILE_BLOCKS: {
    uint32_t block = 0;
    for (uint32_t r0 = 0; r0 < tb->tile_rows; r0 += AE_LG_BLOCK_ROWS)
      for (uint32_t c0 = 0; c0 < tb->tile_cols; c0 += AE_LG_BLOCK_COLS, ++block) {
        uint32_t members[AE_LG_BLOCK_ROWS * AE_LG_BLOCK_COLS], m = 0;
        for (uint32_t r = r0; r < r0 + AE_LG_BLOCK_ROWS && r < tb->tile_rows; ++r)
          for (uint32_t c = c0; c < c0 + AE_LG_BLOCK_COLS && c < tb->tile_cols; ++c) {
            uint32_t t = r * tb->tile_cols + c;
            if (grid->base_prob[t] > 0.0)
              members[m++] = t;
          }
        if (m == 0)
          continue;
        uint64_t h = ae__lg_hash(seed, block);
        uint32_t pick = (uint32_t)(((ae__lg_mix(h) >> 32) * m) >> 32);
        uint32_t t = members[pick];
        if (!lg_tile_behind(grid, t, n))
          lg_ray_in_tile(grid, t, h, (float)(grid->energy_share[t] * m), &out_rays[n_out++]);
      }
    break;
  }
  case AE_LEARN_NAIVE:
    for (uint32_t k = 0; k < grid->rays_per_point; ++k) {
      uint64_t h = ae__lg_hash(seed, k);
      uint32_t rest;
      uint32_t t = ae__lg_pick_cdf(tb->tile_cdf + 1, grid->num_tiles, (uint32_t)(h >> 32), &rest);
      if (lg_tile_behind(grid, t, n))
        continue;
      /* Y(L) / pdf of the classical distribution, normalized by sum E:
         E_t / (P(t) sum E) inside tile t. */
      float w = (float)(grid->energy_share[t] / grid->base_prob[t]);
      uint32_t x, y;
      uint64_t q;
      ae__lg_sample_in_tile(s, t, rest, (uint32_t)h, out_rays[n_out].direction, &x, &y, &q);
      out_rays[n_out].tile = t;
      out_rays[n_out].weight = w < AE_LG_MAX_WEIGHT ? w : AE_LG_MAX_WEIGHT;
      ++n_out;
    }
    break;
  }
  *out_count = n_out;
  return AE_SUCCESS;
}

ae_status ae_light_grid_learning_rays(const ae_light_grid *grid, uint64_t seed,
                                      ae_learning_ray *out_rays, uint32_t capacity,
                                      uint32_t *out_count) {
  return lg_learning_rays(grid, seed, NULL, out_rays, capacity, out_count,
                          "ae_light_grid_learning_rays");
}

ae_status ae_light_grid_learning_rays_facing(const ae_light_grid *grid, uint64_t seed,
                                             const float normal[3], ae_learning_ray *out_rays,
                                             uint32_t capacity, uint32_t *out_count) {
  const char *fn = "ae_light_grid_learning_rays_facing";
  if (!normal)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (!ae__direction_ok(normal))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: normal (%g, %g, %g) is zero or not finite", fn,
                           (double)normal[0], (double)normal[1], (double)normal[2]);
  const double len = sqrt((double)normal[0] * normal[0] + (double)normal[1] * normal[1] +
                          (double)normal[2] * normal[2]);
  const double n[3] = {normal[0] / len, normal[1] / len, normal[2] / len};
  return lg_learning_rays(grid, seed, n, out_rays, capacity, out_count, fn);
}

ae_status ae_light_grid_learning_rays_in_cell(const ae_light_grid *grid, uint32_t cell,
                                              uint64_t seed, ae_learning_ray *out_rays,
                                              uint32_t capacity, uint32_t *out_count) {
  if (!grid || !out_rays || !out_count)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_learning_rays_in_cell: NULL argument");
  if (cell >= grid->num_cells)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE,
                           "ae_light_grid_learning_rays_in_cell: cell %u >= %u", cell,
                           grid->num_cells);
  if (capacity < grid->rays_per_point)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_learning_rays_in_cell: capacity %u < rays_per_point %u",
                           capacity, grid->rays_per_point);
  const ae_sampler *s = grid->sampler;
  const uint32_t *cdf = ae__lg_cell_cdf(grid, cell);
  const uint32_t nt = grid->num_tiles, n = grid->rays_per_point;
  const double total = cdf ? (double)ae__lg_layout_total(cdf, nt) : 0.0;
  for (uint32_t k = 0; k < n; ++k) {
    uint64_t h = ae__lg_hash(seed ^ 0x7F4A7C159E3779B9ull, k);
    uint32_t rest, t;
    double p;
    if (cdf) {
      t = ae__lg_pick_layout(cdf, nt, (uint32_t)(h >> 32), &rest);
      uint32_t below = t ? ae__lg_cum(cdf, nt, t - 1) : 0u;
      p = (double)(ae__lg_cum(cdf, nt, t) - below) / total;
    } else {
      t = ae__lg_pick_cdf(s->tables.tile_cdf + 1, nt, (uint32_t)(h >> 32), &rest);
      p = grid->base_prob[t];
    }
    double w = grid->energy_share[t] / (p * (double)n);
    uint32_t x, y;
    uint64_t q;
    ae__lg_sample_in_tile(s, t, rest, (uint32_t)h, out_rays[k].direction, &x, &y, &q);
    out_rays[k].tile = t;
    out_rays[k].weight = w < AE_LG_MAX_WEIGHT ? (float)w : AE_LG_MAX_WEIGHT;
  }
  *out_count = n;
  return AE_SUCCESS;
}

ae_status ae_light_grid_report(ae_light_grid *grid, uint32_t cell, const ae_learning_ray *rays,
                               const float *values, uint32_t count) {
  if (!grid || (count && (!rays || !values)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_report: NULL argument");
  if (cell >= grid->num_cells)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_light_grid_report: cell %u >= %u", cell,
                           grid->num_cells);
  for (uint32_t i = 0; i < count; ++i) {
    if (rays[i].tile >= grid->num_tiles)
      return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_light_grid_report: ray %u: tile %u >= %u",
                             i, rays[i].tile, grid->num_tiles);
    if (!(rays[i].weight >= 0.0f && rays[i].weight <= AE_LG_MAX_WEIGHT))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                             "ae_light_grid_report: ray %u: weight %g is not one the library "
                             "handed out",
                             i, (double)rays[i].weight);
    if (isnan(values[i]))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_report: value %u is NaN",
                             i);
  }
  ae__lg_acc *a = ae__lg_cell_acc(grid, cell);
  if (!a)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "ae_light_grid_report: out of memory for cell %u's accumulators", cell);
  for (uint32_t i = 0; i < count; ++i) {
    /* One rounding of an exact-enough product: the same bits on any thread. */
    uint64_t f = ae__lg_report_units(rays[i].weight, values[i]);
    if (f)
      atomic_fetch_add_explicit(&a->a[rays[i].tile], f, memory_order_relaxed);
  }
  atomic_fetch_add_explicit(&a->rays, count, memory_order_relaxed);
  atomic_fetch_add_explicit(&a->points, 1, memory_order_relaxed);
  ae__lg_mark_dirty(grid, cell);
  return AE_SUCCESS;
}

/* Reports are applied in chunks: first every report's increments are
   computed while the lines they will add to are prefetched, then the atomics
   go out. A locked add waits for its line and holds back every later load,
   so applied one by one, each report paid a full cache miss into the
   accumulators (tens of MB for a full grid) and one into its cell's layout. */
#define AE_LG_REPORT_CHUNK 64u

typedef struct lg_increment {
  _Atomic uint64_t *v; /* the tile's e0, e1, s0, s1 */
  uint64_t f, f2;
  uint32_t half;
} lg_increment;

/* Asks for the lines a report of a cell with accumulators will read (its
   layout's two entries) and write (its tile's accumulator line). */
AE_LG_PREFETCH_FN lg_prefetch_report(const ae_light_grid *g, const ae_light_report *r) {
  if (r->tile == AE_REPORT_TILE_UNKNOWN)
    return;
  const uint32_t nt = g->num_tiles, t = r->tile;
  const uint32_t *L = ae__lg_cell_cdf(g, r->cell);
  if (L) {
    __builtin_prefetch(L + ae__lg_pos(nt, t));
    if (t)
      __builtin_prefetch(L + ae__lg_pos(nt, t - 1));
  }
  const ae__lg_ext *e = atomic_load_explicit(&g->ext_of[r->cell], memory_order_acquire);
  if (e) {
    __builtin_prefetch(e->v + AE_LG_EXT_STRIDE * (size_t)t, 1);
    __builtin_prefetch(e, 1); /* its counters, added once per batch */
  }
}

static void lg_apply_increments(const lg_increment *inc, uint32_t n) {
  for (uint32_t i = 0; i < n; ++i) {
    _Atomic uint64_t *v = inc[i].v;
    if (inc[i].f)
      atomic_fetch_add_explicit(&v[inc[i].half], inc[i].f, memory_order_relaxed);
    if (inc[i].f2)
      atomic_fetch_add_explicit(&v[2 + inc[i].half], inc[i].f2, memory_order_relaxed);
  }
}

/* The cells of a batch (a renderer's bounces scatter them: consecutive
   reports rarely share one), each with its counters, which go out once per
   cell and batch instead of once per run of reports: locked adds stall. */
#define AE_LG_REPORT_CELLS 128u /* a power of two */
typedef struct lg_cell_run {
  uint32_t cell; /* UINT32_MAX: free */
  int closed;
  ae__lg_ext *e;
  const uint32_t *L;
  uint32_t L_total;
  ae__lg_sub *sub; /* its tracked tiles' rect counters, or NULL */
  uint64_t n[2], occluded, skipped;
} lg_cell_run;

static void lg_flush_cells(ae_light_grid *g, lg_cell_run *runs) {
  for (uint32_t k = 0; k < AE_LG_REPORT_CELLS; ++k) {
    lg_cell_run *c = &runs[k];
    if (c->cell == UINT32_MAX)
      continue;
    ae__lg_ext *e = c->e;
    const uint64_t n = c->n[0] + c->n[1];
    if (c->n[0]) atomic_fetch_add_explicit(&e->reports[0], c->n[0], memory_order_relaxed);
    if (c->n[1]) atomic_fetch_add_explicit(&e->reports[1], c->n[1], memory_order_relaxed);
    if (c->occluded) atomic_fetch_add_explicit(&e->occluded, c->occluded, memory_order_relaxed);
    if (c->L && n) atomic_fetch_add_explicit(&e->adaptive, n, memory_order_relaxed);
    if (c->skipped) atomic_fetch_add_explicit(&e->skipped, c->skipped, memory_order_relaxed);
    if (n) ae__lg_mark_dirty(g, c->cell);
    c->cell = UINT32_MAX;
  }
}

/* A report in a tile whose sub-rectangles its cell tracks: adds its
   estimate x (f, as added to the tile) and x^2 P_used(r | t) to the rect it
   landed in (x, y: its pixel, x == UINT32_MAX when not found yet). */
static void lg_report_sub(const ae_light_grid *g, uint32_t cell, const uint32_t *L,
                          ae__lg_sub *sub, uint32_t t, const float dir[3], uint32_t x, uint32_t y,
                          uint64_t f, uint32_t half) {
  uint32_t k = 0;
  while (k < sub->count && sub->tile[k] != t)
    ++k;
  if (k == sub->count)
    return;
  if (!f) { /* adds nothing to any rect: only counted, and no pixel to find */
    atomic_fetch_add_explicit(&sub->n[k][half], 1, memory_order_relaxed);
    return;
  }
  const ae__tables *tb = &g->sampler->tables;
  const ae__tile *tl = &tb->tiles[t];
  if (x == UINT32_MAX)
    ae__world_dir_to_pixel(tb->map, dir, &x, &y);
  if (x < tl->x0 || x >= tl->x0 + tl->w || y < tl->y0 || y >= tl->y0 + tl->h)
    return; /* a caller's tile that does not hold the direction */
  const uint32_t n = g->cfg.split_size, nr = n * n;
  const uint32_t r = ae__lg_split_index(tl, n, x - tl->x0, y - tl->y0);
  /* the rect probability it was drawn with: the committed split's, else
     the rect's share of the tile's luminance */
  const ae__lg_split *sp = L ? ae__lg_find_split(g, g->slot[cell], t) : NULL;
  double p_r;
  if (sp) {
    p_r = (double)(sp->cdf[r] - (r ? sp->cdf[r - 1] : 0u)) / (double)sp->cdf[nr - 1];
  } else {
    uint32_t x0, y0, x1, y1;
    ae__lg_split_rect(tl, n, r, &x0, &y0, &x1, &y1);
    p_r = ae__units_d(ae__rect_units(tb, tl, x0, y0, x1, y1)) / ae__units_d(tl->units);
  }
  _Atomic uint64_t *v = sub->v + AE_LG_SUB_STRIDE * ((size_t)k * nr + r);
  atomic_fetch_add_explicit(&sub->n[k][half], 1, memory_order_relaxed);
  const double value = (double)f / AE_LG_FIXED_SCALE;
  const uint64_t f2 = ae__lg_fixed(value * value * p_r);
  atomic_fetch_add_explicit(&v[half], f, memory_order_relaxed);
  if (f2)
    atomic_fetch_add_explicit(&v[2 + half], f2, memory_order_relaxed);
}

ae_status ae_light_grid_report_samples(ae_light_grid *grid, const ae_light_report *reports,
                                       size_t count) {
  const char *fn = "ae_light_grid_report_samples";
  if (!grid || (count && !reports))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__lg_check_reports(grid->num_cells, grid->num_tiles, reports, count, fn);
  if (st != AE_SUCCESS)
    return st;
  const ae_sampler *s = grid->sampler;
  const uint32_t nt = grid->num_tiles;
  const double inv_total = 1.0 / grid->total_energy;
  lg_cell_run runs[AE_LG_REPORT_CELLS];
  uint32_t nruns = 0;
  for (uint32_t k = 0; k < AE_LG_REPORT_CELLS; ++k)
    runs[k].cell = UINT32_MAX;
  lg_cell_run *c = NULL;
  lg_increment inc[AE_LG_REPORT_CHUNK];
  uint32_t ninc = 0;
  for (size_t i = 0; i < count; ++i) {
    const ae_light_report *r = &reports[i];
    if (i % AE_LG_REPORT_CHUNK == 0) {
      lg_apply_increments(inc, ninc);
      ninc = 0;
      const size_t end = count - i < AE_LG_REPORT_CHUNK ? count : i + AE_LG_REPORT_CHUNK;
      for (size_t k = i; k < end; ++k)
        lg_prefetch_report(grid, &reports[k]);
    }
    if (!c || c->cell != r->cell) {
      uint32_t k = (uint32_t)((r->cell * 0x9E3779B1u) >> 25) & (AE_LG_REPORT_CELLS - 1);
      while (runs[k].cell != UINT32_MAX && runs[k].cell != r->cell)
        k = (k + 1) & (AE_LG_REPORT_CELLS - 1);
      c = &runs[k];
      if (c->cell == UINT32_MAX) {
        if (2 * nruns >= AE_LG_REPORT_CELLS) { /* half full: start over */
          lg_apply_increments(inc, ninc);
          ninc = 0;
          lg_flush_cells(grid, runs);
          nruns = 0;
          k = (uint32_t)((r->cell * 0x9E3779B1u) >> 25) & (AE_LG_REPORT_CELLS - 1);
          c = &runs[k];
        }
        ae__lg_ext *e = ae__lg_report_ext(grid, r->cell);
        if (!e) {
          lg_apply_increments(inc, ninc);
          lg_flush_cells(grid, runs);
          return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                                 "%s: out of memory for cell %u's accumulators (reports of "
                                 "other cells may have been added)",
                                 fn, r->cell);
        }
        ++nruns;
        c->cell = r->cell;
        c->e = e;
        c->closed = grid->committed && grid->state[r->cell] == AE_CELL_UNOCCLUDED;
        c->L = ae__lg_cell_cdf(grid, r->cell);
        c->L_total = c->L ? ae__lg_cell_total(grid, r->cell, c->L) : 0;
        c->sub = atomic_load_explicit(&grid->acc[r->cell], memory_order_acquire)->sub;
        c->n[0] = c->n[1] = c->occluded = c->skipped = 0;
      }
    }
    if (c->closed) {
      ++c->skipped;
      continue;
    }
    uint32_t t = r->tile, px = UINT32_MAX, py = 0;
    if (t == AE_REPORT_TILE_UNKNOWN) {
      ae__world_dir_to_pixel(s->tables.map, r->direction, &px, &py);
      t = ae__tile_of(&s->tables, px, py);
    }
    const uint32_t half =
        ae__lg_report_half(r->cell, r->direction[0], r->direction[1], r->direction[2], r->pdf);
    /* The tile probability it was drawn with: the cell's committed one. */
    const double p_used = c->L ? ae__lg_tile_prob_t(c->L, nt, t, c->L_total) : grid->base_prob[t];
    lg_increment *d = &inc[ninc];
    const int occ = ae__lg_next_event(r->visibility, r->cosine, r->contribution, r->pdf,
                                      inv_total, p_used, &d->f, &d->f2);
    if (d->f | d->f2) {
      d->v = c->e->v + AE_LG_EXT_STRIDE * (size_t)t;
      d->half = half;
      /* a cell's first chunk allocated its accumulators after the prefetch */
      __builtin_prefetch(d->v, 1);
      ++ninc;
    }
    if (c->sub && p_used > 0.0)
      lg_report_sub(grid, r->cell, c->L, c->sub, t, r->direction, px, py, d->f, half);
    ++c->n[half];
    c->occluded += (uint64_t)occ;
  }
  lg_apply_increments(inc, ninc);
  lg_flush_cells(grid, runs);
  return AE_SUCCESS;
}

static void lg_free_accumulators(ae_light_grid *grid) {
  for (uint32_t c = 0; c < grid->num_cells; ++c) {
    ae__lg_free_acc(atomic_load_explicit(&grid->acc[c], memory_order_acquire));
    atomic_store_explicit(&grid->acc[c], NULL, memory_order_release);
    atomic_store_explicit(&grid->ext_of[c], NULL, memory_order_release);
    atomic_store_explicit(&grid->dirty[c], 0, memory_order_relaxed);
  }
  grid->force_full = 1;
}

ae_status ae_light_grid_drop_learning(ae_light_grid *grid) {
  if (!grid)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_drop_learning: grid is NULL");
  lg_free_accumulators(grid);
  return AE_SUCCESS;
}

ae_status ae_light_grid_reset(ae_light_grid *grid) {
  if (!grid)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_reset: grid is NULL");
  lg_free_accumulators(grid);
  ae__lg_free_committed(grid);
  grid->commit_seconds = 0.0;
  return AE_SUCCESS;
}
