/* The light grid's internals, shared by lib/light_grid*.c. The sampling
   helpers are static-inline copies of sampler.c's private ones (same integer
   searches, same u conventions), so the grid picks pixels exactly like
   ae_sampler_sample without changing sampler.c. */
#ifndef AE_LIGHT_GRID_INTERNAL_H
#define AE_LIGHT_GRID_INTERNAL_H

#include <adaptenv/light_grid.h>

#include "sampler_internal.h"

#include <stdatomic.h>

#define AE_LG_TWO_POW_32 4294967296.0
#define AE_LG_INV_TWO_POW_32 (1.0 / 4294967296.0)
#define AE_LG_ONE_MINUS_ULP 0x1.fffffep-1f
#define AE_LG_INV_4PI (1.0 / (4.0 * AE_PI))
#define AE_LG_NO_SLOT UINT32_MAX
/* Fixed point of the accumulated contributions: 32 fractional bits. A ray adds
   at most AE_LG_MAX_WEIGHT * 2^32 < 2^37, so 2^26 rays per (cell, tile) fit. */
#define AE_LG_FIXED_SCALE 4294967296.0
#define AE_LG_MAX_WEIGHT 32.0f
#define AE_LG_BLOCK_ROWS 2u
#define AE_LG_BLOCK_COLS 4u

/* Learning accumulators of one visited cell. */
typedef struct ae_lg_acc {
  _Atomic uint64_t points;
  _Atomic uint64_t rays;
  _Atomic uint64_t a[]; /* num_tiles, 32.32 fixed point */
} ae_lg_acc;

struct ae_light_grid {
  const ae_sampler *sampler; /* the one sampled: the caller's, or mis_sampler */
  const ae_sampler *user_sampler;
  ae_envmap *mis_map;        /* MIS compensation: max(0, I - mean) and its tables */
  ae_sampler *mis_sampler;
  int mis_skipped;           /* requested, but the map has nothing above its mean */
  ae_light_grid_config cfg;
  double w2c[9];
  int rotated;
  uint32_t cells_x, cells_y, num_cells, num_tiles;
  uint32_t rays_per_point;
  uint32_t tiles_with_energy;
  double total_energy;   /* sum of E_t */
  double *energy_share;  /* E_t / sum E */
  double *base_prob;     /* classical P(t), exactly as sampled */
  _Atomic(ae_lg_acc *) *acc; /* num_cells; NULL = unvisited */
  /* Committed state. */
  int committed;
  uint32_t *slot;        /* num_cells: index into cdf, or AE_LG_NO_SLOT */
  uint32_t *cdf;         /* num_active * num_tiles inclusive cumulative units */
  uint32_t num_active;
  uint8_t *state;        /* num_cells ae_cell_state */
  float *gain;           /* num_cells estimated gain (1 for classical cells) */
  double commit_seconds;
};

/* ---- hashing (counter-based, identical on every thread) ---------------- */

static inline uint64_t ae__lg_mix(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/* ---- copies of the sampler's integer choices --------------------------- */

static inline ae_status ae__lg_read_u(const float u[2], uint32_t U[2], const char *function) {
  for (int i = 0; i < 2; ++i) {
    float v = u[i];
    if (!(v >= 0.0f && v <= 1.0f))
      return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: u[%d] = %g is outside [0, 1]", function,
                             i, (double)v);
    if (v == 1.0f)
      v = AE_LG_ONE_MINUS_ULP;
    U[i] = (uint32_t)((double)v * AE_LG_TWO_POW_32);
  }
  return AE_SUCCESS;
}

static inline uint32_t ae__lg_remap(uint64_t X, uint32_t lower, uint32_t width) {
  return (uint32_t)((X - ((uint64_t)lower << 32)) / width);
}

static inline double ae__lg_unit(uint32_t U) { return ((double)U + 0.5) * AE_LG_INV_TWO_POW_32; }

/* Index t with cdf[t-1] <= target < cdf[t] in an inclusive CDF of n entries
   (cdf[-1] = 0), i.e. the tile that X = U * total falls in; *rest the rest. */
static inline uint32_t ae__lg_pick_cdf(const uint32_t *cdf, uint32_t n, uint32_t U,
                                       uint32_t *rest) {
  uint64_t X = (uint64_t)U * cdf[n - 1];
  uint32_t target = (uint32_t)(X >> 32);
  uint32_t lo = 0, hi = n - 1; /* smallest t with cdf[t] > target */
  while (lo < hi) {
    uint32_t mid = lo + (hi - lo) / 2;
    if (cdf[mid] > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  uint32_t below = lo ? cdf[lo - 1] : 0u;
  *rest = ae__lg_remap(X, below, cdf[lo] - below);
  return lo;
}

/* A cell's CDF is stored in a two-level layout of exactly num_tiles entries,
   so that a search touches ~3 cache lines instead of ~6 for a flat 2 KB CDF
   (cells are often visited in random order): first the inclusive cumulative
   units at the end of each block of AE_LG_BLOCK tiles (nb entries), then per
   block the cumulative units of its other tiles (AE_LG_BLOCK - 1 slots each;
   only the last block may be shorter). */
#define AE_LG_BLOCK 16u

static inline uint32_t ae__lg_nblocks(uint32_t n) { return (n + AE_LG_BLOCK - 1) / AE_LG_BLOCK; }

/* Position in the layout of the inclusive cumulative units of tile t. */
static inline uint32_t ae__lg_pos(uint32_t n, uint32_t t) {
  uint32_t b = t / AE_LG_BLOCK, j = t % AE_LG_BLOCK;
  uint32_t len = n - b * AE_LG_BLOCK < AE_LG_BLOCK ? n - b * AE_LG_BLOCK : AE_LG_BLOCK;
  return j == len - 1 ? b : ae__lg_nblocks(n) + b * (AE_LG_BLOCK - 1) + j;
}

static inline uint32_t ae__lg_cum(const uint32_t *L, uint32_t n, uint32_t t) {
  return L[ae__lg_pos(n, t)];
}

/* Tile t with cum(t-1) <= target < cum(t), target = (U * total) >> 32. */
static inline uint32_t ae__lg_pick_layout(const uint32_t *L, uint32_t n, uint32_t U,
                                          uint32_t *rest) {
  const uint32_t nb = ae__lg_nblocks(n);
  uint64_t X = (uint64_t)U * L[nb - 1];
  uint32_t target = (uint32_t)(X >> 32);
  uint32_t lo = 0, hi = nb - 1; /* smallest block b with top[b] > target */
  while (lo < hi) {
    uint32_t mid = lo + (hi - lo) / 2;
    if (L[mid] > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  const uint32_t b = lo;
  const uint32_t len =
      n - b * AE_LG_BLOCK < AE_LG_BLOCK ? n - b * AE_LG_BLOCK : AE_LG_BLOCK;
  const uint32_t *inner = L + nb + b * (AE_LG_BLOCK - 1);
  uint32_t j = 0; /* smallest j < len - 1 with inner[j] > target, else len - 1 */
  while (j < len - 1 && inner[j] <= target)
    ++j;
  uint32_t at = j < len - 1 ? inner[j] : L[b];
  uint32_t below = j ? inner[j - 1] : (b ? L[b - 1] : 0u);
  *rest = ae__lg_remap(X, below, at - below);
  return b * AE_LG_BLOCK + j;
}

/* A pixel of a whole tile (units > 0) by its row sums, then its row. */
static inline void ae__lg_pick_pixel(const ae_sampler *s, const ae_tile *t, uint32_t U0,
                                     uint32_t U1, uint32_t *ox, uint32_t *oy, uint32_t *oq,
                                     uint32_t *oua, uint32_t *oub) {
  const uint32_t *rows = s->row_cdf + t->row_offset;
  uint64_t X = (uint64_t)U0 * t->units;
  uint32_t target = (uint32_t)(X >> 32);
  uint32_t lo = 0, hi = t->h - 1;
  while (lo < hi) {
    uint32_t mid = lo + (hi - lo) / 2;
    if (rows[mid] > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  const uint32_t y = lo;
  const uint32_t below = y ? rows[y - 1] : 0u;
  const uint32_t row_units = rows[y] - below;
  *oua = ae__lg_remap(X, below, row_units);
  X = (uint64_t)U1 * row_units;
  target = (uint32_t)(X >> 32);
  lo = 0;
  hi = t->w - 1;
  while (lo < hi) {
    uint32_t mid = lo + (hi - lo) / 2;
    uint32_t c = ae__prefix(s, t, mid, y) - ae__prefix(s, t, mid, (int64_t)y - 1);
    if (c > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  const uint32_t x = lo;
  uint32_t cbelow = x ? ae__prefix(s, t, (int64_t)x - 1, y) -
                            ae__prefix(s, t, (int64_t)x - 1, (int64_t)y - 1)
                      : 0u;
  uint32_t cat = ae__prefix(s, t, x, y) - ae__prefix(s, t, x, (int64_t)y - 1);
  *ox = x;
  *oy = y;
  *oq = cat - cbelow;
  *oub = ae__lg_remap(X, cbelow, *oq);
}

/* Direction inside pixel (x, y), moved to the centre if rounding leaves it. */
static inline void ae__lg_pixel_direction(const ae_envmap *m, uint32_t x, uint32_t y, uint32_t ua,
                                          uint32_t ub, float out[3]) {
  ae__pixel_point_dir(m, x, y, ae__lg_unit(ua), ae__lg_unit(ub), out);
  uint32_t px, py;
  ae__world_dir_to_pixel(m, out, &px, &py);
  if (px != x || py != y)
    ae__pixel_point_dir(m, x, y, 0.5, 0.5, out);
}

/* Uniform direction in the band of rows [y0, y1), columns [x0, x1). */
static inline void ae__lg_band_direction(const ae_envmap *m, uint32_t x0, uint32_t y0,
                                         uint32_t x1, uint32_t y1, double a, double b,
                                         float out[3]) {
  double c0 = m->cos_edge[y0], c1 = m->cos_edge[y1];
  double z = c0 - a * (c0 - c1);
  double st = sqrt(fmax(0.0, (1.0 - z) * (1.0 + z)));
  double u = ((double)x0 + b * (double)(x1 - x0)) / (double)m->width;
  double phi = AE_PI * (1.0 - 2.0 * u);
  double d[3] = {sin(phi) * st, z, cos(phi) * st};
  ae__map_to_world(m, d, out);
}

static inline double ae__lg_tile_solid_angle(const ae_envmap *m, const ae_tile *t) {
  return (m->cos_edge[t->y0] - m->cos_edge[t->y0 + t->h]) * (2.0 * AE_PI * t->w / m->width);
}

/* Draws a direction inside tile `tile` (energy > 0) with 32-bit uniforms.
   Returns the pixel and its units q (constant map: q = 0). */
static inline void ae__lg_sample_in_tile(const ae_sampler *s, uint32_t tile, uint32_t U0,
                                         uint32_t U1, float dir[3], uint32_t *px, uint32_t *py,
                                         uint32_t *pq) {
  const ae_envmap *m = s->map;
  const ae_tile *t = &s->tiles[tile];
  if (s->constant) {
    ae__lg_band_direction(m, t->x0, t->y0, t->x0 + t->w, t->y0 + t->h, ae__lg_unit(U0),
                          ae__lg_unit(U1), dir);
    ae__world_dir_to_pixel(m, dir, px, py);
    *pq = 0;
    return;
  }
  uint32_t x, y, q, ua, ub;
  ae__lg_pick_pixel(s, t, U0, U1, &x, &y, &q, &ua, &ub);
  *px = t->x0 + x;
  *py = t->y0 + y;
  *pq = q;
  ae__lg_pixel_direction(m, *px, *py, ua, ub, dir);
}

/* Density of a direction inside tile t given the tile (q: the pixel's units). */
static inline double ae__lg_in_tile_density(const ae_sampler *s, uint32_t tile, uint32_t q,
                                            uint32_t y) {
  const ae_tile *t = &s->tiles[tile];
  if (s->constant)
    return 1.0 / ae__lg_tile_solid_angle(s->map, t);
  return ((double)q / (double)t->units) / s->map->row_omega[y];
}

static inline const uint32_t *ae__lg_cell_cdf(const ae_light_grid *g, uint32_t cell) {
  if (!g->committed)
    return NULL;
  uint32_t slot = g->slot[cell];
  return slot == AE_LG_NO_SLOT ? NULL : g->cdf + (size_t)slot * g->num_tiles;
}

/* Internal entry points shared between the files. */
ae_status ae__lg_build_compensated(ae_light_grid *g);
void ae__lg_free_committed(ae_light_grid *g);
uint64_t ae__lg_fingerprint(const ae_light_grid *g);

#endif
