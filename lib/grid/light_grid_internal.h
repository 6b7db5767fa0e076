/* The light grid's internals, shared by lib/grid/light_grid*.c. Pixels inside a
   tile are picked by the classical sampler's own kernels (sampler_kernels.h:
   same integer searches, same u conventions). */
#ifndef AE_LIGHT_GRID_INTERNAL_H
#define AE_LIGHT_GRID_INTERNAL_H

#include <adaptenv/light_grid.h>

#include "sampler/sampler_internal.h"
#include "sampler/sampler_kernels.h"

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#define AE_LG_NO_SLOT UINT32_MAX
/* The accumulators' fixed point (AE_LG_FIXED_SCALE: 32 fractional bits) and
   the largest ray weight (AE_LG_MAX_WEIGHT) are in adaptenv/opencl/layout.h:
   a ray adds at most AE_LG_MAX_WEIGHT * 2^32 < 2^37, so 2^26 rays per
   (cell, tile) fit. */
#define AE_LG_GUIDE_BINS 32u
/* The width of one guide bin in U: bin k holds U in [k, k + 1) * SPAN. */
#define AE_LG_GUIDE_SPAN ((uint32_t)((1ull << 32) / AE_LG_GUIDE_BINS))
#define AE_LG_BLOCK_ROWS 2u
#define AE_LG_BLOCK_COLS 4u

/* What a cell's next-event reports add (ae_light_grid_report_samples),
   allocated on its first report. Reports fall in two halves by a hash of
   their content, so that a distribution built from one half can be judged on
   the other (held-out second moments, no optimism from reusing the data). */
typedef struct ae__lg_ext {
  _Atomic uint64_t reports[2]; /* per half */
  _Atomic uint64_t occluded;   /* reports with V < 1 or cos <= 0 */
  _Atomic uint64_t adaptive;   /* reports drawn while the cell had a learned distribution */
  _Atomic uint64_t skipped;    /* reports dropped: the cell stopped learning */
  _Atomic uint64_t pad[3];     /* v starts a cache line (the block is line-aligned) */
  /* per tile t at v[AE_LG_EXT_STRIDE * t], 32.32 fixed point: e0, e1 (each
     half's tile sums, added to a[] by readers), s0, s1 (each half's
     x^2 P_used(t), x the report's estimate: sum_t s[t] / Q(t) / reports
     estimates the second moment under tile distribution Q). A report
     touches one line. */
  _Atomic uint64_t v[];
} ae__lg_ext;
#define AE_LG_EXT_STRIDE 4u

/* Sub-rectangles of a split tile: split_size x split_size, row-major, at
   most AE_LG_SPLIT_MAX_RECTS; a cell tracks at most AE_LG_SPLIT_MAX_TILES. */
#define AE_LG_SPLIT_MAX_TILES 16u
#define AE_LG_SPLIT_MAX_RECTS 16u
#define AE_LG_SUB_STRIDE 4u

/* A cell's sub-rectangle counters for the tiles a commit chose (its heaviest
   ones), filled by later reports. Only the commit (which runs alone) sets
   or replaces them, so reports read a fixed set. */
typedef struct ae__lg_sub {
  uint32_t count;                       /* tracked tiles */
  uint32_t tile[AE_LG_SPLIT_MAX_TILES]; /* their indices, increasing */
  _Atomic uint64_t n[AE_LG_SPLIT_MAX_TILES][2]; /* reports per half */
  /* per tracked tile k and rect r at v[AE_LG_SUB_STRIDE * (k * rects + r)],
     32.32 fixed point: f0, f1 (each half's sum of x, as the tile sums) and
     s0, s1 (each half's x^2 P_used(r | t): sum_r s[r] / Q(r) / reports
     estimates the tile's second moment under rect distribution Q) */
  _Atomic uint64_t v[];
} ae__lg_sub;

/* Learning accumulators of one visited cell. */
typedef struct ae__lg_acc {
  _Atomic uint64_t points;
  _Atomic uint64_t rays;
  _Atomic(ae__lg_ext *) ext; /* NULL until the cell's first next-event report */
  ae__lg_sub *sub;           /* NULL unless a commit chose tiles to split */
  _Atomic uint64_t a[];     /* num_tiles, 32.32 fixed point (learning points; reports: ext) */
} ae__lg_acc;

struct ae_light_grid {
  const ae_sampler *sampler; /* the one sampled: the caller's, or mis_sampler */
  const ae_sampler *user_sampler;
  ae_envmap *mis_map;        /* MIS compensation: max(0, I - mean) and its tables */
  ae_sampler *mis_sampler;
  int mis_skipped;           /* requested, but the map has nothing above its mean */
  /* AE_MIS_CELL_MEAN: per tile (pixels tile_px[t] .. tile_px[t + 1] - 1),
     its pixels' importance in decreasing order with the running sums of
     their solid angles and weights, so that C_t(m) = sum over pixels of
     max(0, Y - m) Omega is two reads after a search; NULL otherwise. */
  size_t *cm_first;
  double *cm_y, *cm_omega, *cm_weight;
  ae_light_grid_config cfg;
  double w2c[9];
  int rotated;
  uint32_t cells_x, cells_y, num_cells, num_tiles;
  uint32_t rays_per_point;
  double report_weight;  /* one report against one learning point (commit) */
  uint32_t tiles_with_energy;
  double total_energy;   /* sum of E_t */
  double *energy_share;  /* E_t / sum E */
  double *base_prob;     /* classical P(t), exactly as sampled */
  /* num_tiles x 4: a cone holding every direction of the tile (world
     space): its axis, then the sine of its half-angle (with a margin for
     rounding); ae_light_grid_learning_rays_facing skips tiles wholly behind
     a surface by it */
  float *tile_cone;
  _Atomic(ae__lg_acc *) *acc; /* num_cells; NULL = unvisited */
  /* num_cells: each cell's acc->ext once a report has seen it (NULL
     before): the report path finds a cell's report accumulators in this
     small array instead of behind its acc header, a cache miss per cell */
  _Atomic(ae__lg_ext *) *ext_of;
  /* num_cells: set by a report that changed the cell's data since the last
     commit, which rebuilds only those (and their pooling neighbours) */
  _Atomic uint8_t *dirty;
  int force_full;        /* next commit rebuilds every cell (after reset, drop, load) */
  uint32_t cells_rebuilt;
  /* Committed state. */
  int committed;
  uint32_t *slot;        /* num_cells: index into cdf, or AE_LG_NO_SLOT */
  uint32_t *cdf;         /* num_active layouts of num_tiles inclusive cumulative units,
                            slot s's at ae__lg_layout_offset(num_tiles, s) */
  uint32_t num_active;
  /* num_active * AE_LG_GUIDE_BINS: per adaptive cell, the block that
     U = k 2^32 / AE_LG_GUIDE_BINS falls in (NULL: none). Only a prefetch
     hint, so it never changes an answer; it stays in cache where the CDFs
     do not (see ae__lg_pick_layout_w). */
  uint8_t *guide;
  /* num_active: each adaptive cell's total units (its layout's L[nb - 1]),
     in the guide's allocation (NULL with it). A pdf needs the total and
     two entries near its tile: read from here, the entries are one line of
     the layout to wait for instead of two. */
  uint32_t *cell_total;
  uint8_t *state;        /* num_cells ae_cell_state */
  float *gain;           /* num_cells estimated gain (1 for classical cells) */
  /* num_cells: the defensive share of an adaptive cell's committed
     distribution (0 for the others, and for cells loaded from a blob of
     format version 1, which did not carry it) */
  double *alpha;
  /* Split tiles: adaptive slot a's are splits[split_first[a] ..
     split_first[a + 1] - 1], increasing tile; both NULL when no cell has
     one. */
  uint32_t *split_first;
  struct ae__lg_split *splits;
  uint32_t num_splits;
  double commit_seconds;
};

/* One committed split tile: the inclusive cumulative units of its rects
   (split_size^2 of them, row-major; a rect without luminance has none). */
typedef struct ae__lg_split {
  uint32_t tile;
  uint32_t cdf[AE_LG_SPLIT_MAX_RECTS];
} ae__lg_split;

/* Hashing (ae__lg_mix, ae__lg_hash): adaptenv/opencl/shared_math.h. */

/* ---- cell CDFs ---------------------------------------------------------- */

/* Index t with cdf[t-1] <= target < cdf[t] in an inclusive CDF of n entries
   (cdf[-1] = 0), i.e. the tile that X = U * total falls in; *rest the rest. */
static inline uint32_t ae__lg_pick_cdf(const uint32_t *cdf, uint32_t n, uint32_t U,
                                       uint32_t *rest) {
  uint64_t X = (uint64_t)U * cdf[n - 1];
  const uint32_t lo = ae__upper_bound(cdf, n, (uint32_t)(X >> 32));
  uint32_t below = lo ? cdf[lo - 1] : 0u;
  *rest = ae__remap(X, below, cdf[lo] - below);
  return lo;
}

/* A cell's CDF is stored in a two-level layout of exactly num_tiles entries,
   so that a search touches ~3 cache lines instead of ~6 for a flat 2 KB CDF
   (cells are often visited in random order): first the inclusive cumulative
   units at the end of each block of AE_LG_BLOCK tiles (nb entries), then per
   block the cumulative units of its other tiles (AE_LG_BLOCK - 1 slots each;
   only the last block may be shorter). */

/* ae__lg_nblocks and ae__lg_pos (the position of tile t's inclusive
   cumulative units): adaptenv/opencl/shared_math.h. */

/* Where slot s's layout starts in g->cdf: after every AE_LG_SKEW_CELLS
   layouts, one cache line of nothing. The default grid's layouts are 2 KB
   apiece, so without it the same line of every layout falls in the same 2
   of the L1's 64 sets (and 64 of the L2's 2048): random cells then evict
   each other's lines, prefetched or not. A line between every pair of
   layouts would cost 64 bytes a cell (the full default grid 10.8 MB); one
   every 16 costs 4 and spreads random cells' lines as well (Zen 3, paired
   runs: AVX2 batch on random cells 0.63-0.67 -> 0.66-0.69 of classical,
   its pdf 0.72-0.76 -> 0.75-0.77). The device's copy (ae_opencl_grid) is
   dense. */
#define AE_LG_SKEW_CELLS 16u
#define AE_LG_SKEW_ENTRIES 16u /* one 64-byte line of uint32_t */
static inline size_t ae__lg_layout_offset(uint32_t n, uint32_t slot) {
  return (size_t)slot * n + (size_t)(slot / AE_LG_SKEW_CELLS) * AE_LG_SKEW_ENTRIES;
}
/* Entries of g->cdf for `active` layouts (the last one's end). */
static inline size_t ae__lg_layout_entries(uint32_t n, uint32_t active) {
  return active ? ae__lg_layout_offset(n, active - 1) + n : 0;
}
/* Zeroes the spare lines of a fresh cdf of `active` layouts (never read:
   only so that no byte of it is left uninitialised). */
static inline void ae__lg_clear_spare_lines(uint32_t *cdf, uint32_t n, uint32_t active) {
  for (uint32_t s = AE_LG_SKEW_CELLS; s < active; s += AE_LG_SKEW_CELLS)
    memset(cdf + ae__lg_layout_offset(n, s) - AE_LG_SKEW_ENTRIES, 0,
           sizeof(uint32_t) * AE_LG_SKEW_ENTRIES);
}


/* The layout's total units: the last block's top. */
static inline uint32_t ae__lg_layout_total(const uint32_t *L, uint32_t n) {
  return L[ae__lg_nblocks(n) - 1];
}

/* For the helpers below that only prefetch: GCC (12) finds such a function
   pure (it models no effect of a prefetch), so unless it is inlined first a
   call to it is deleted as dead, prefetches and all. */
#define AE_LG_PREFETCH_FN static inline __attribute__((always_inline)) void

/* A block's AE_LG_BLOCK - 1 second-level entries mostly straddle two cache
   lines: asks for both at once. */
AE_LG_PREFETCH_FN ae__lg_prefetch_block(const uint32_t *L, uint32_t nb, uint32_t b) {
  const uint32_t *inner = L + nb + b * (AE_LG_BLOCK - 1);
  __builtin_prefetch(inner);
  __builtin_prefetch(inner + AE_LG_BLOCK - 2);
}

/* Asks for every line a search of layout L at U reads: both lines of the
   first level and, by the cell's guide (if any), the second-level lines of
   the blocks that bracket U, so that they load together instead of one
   after the other. */
AE_LG_PREFETCH_FN ae__lg_prefetch_pick(const uint32_t *L, uint32_t nb, const uint8_t *guide,
                                        uint32_t U) {
  __builtin_prefetch(L);
  __builtin_prefetch(L + nb - 1);
  if (guide) {
    const uint32_t k = U / AE_LG_GUIDE_SPAN;
    const uint32_t b0 = guide[k], b1 = k + 1 < AE_LG_GUIDE_BINS ? guide[k + 1] : nb - 1;
    /* no test for b1 == b0: a branch on a guide that misses the cache,
       mispredicted, would hold back everything after it until the guide
       arrives (a repeated prefetch costs next to nothing) */
    ae__lg_prefetch_block(L, nb, b0);
    ae__lg_prefetch_block(L, nb, b1);
  }
}

/* Tile t with cum(t-1) <= target < cum(t), target = (U * tot) >> 32, tot the
   layout's total (ae__lg_cell_total: from the hints, so that the search does
   not wait for the layout's last top entry); also the tile's units
   cum(t) - cum(t-1), from which its probability follows without reading the
   layout again. */
static inline uint32_t ae__lg_pick_layout_w(const uint32_t *L, uint32_t n, uint32_t U,
                                            uint32_t E, const uint8_t *guide, uint32_t tot,
                                            uint32_t *rest, uint32_t *width) {
  const uint32_t nb = ae__lg_nblocks(n);
  ae__lg_prefetch_pick(L, nb, guide, U);
  uint64_t X = ae__u_scale(U, E, tot); /* E: the sampler's tile step (ae__u_scale) */
  const uint32_t b = ae__upper_bound(L, nb, (uint32_t)(X >> 32));
  ae__lg_prefetch_block(L, nb, b);
  return ae__lg_pick_in_block(L, n, nb, b, X, rest, width);
}

static inline uint32_t ae__lg_pick_layout(const uint32_t *L, uint32_t n, uint32_t U,
                                          uint32_t *rest) {
  uint32_t width;
  return ae__lg_pick_layout_w(L, n, U, 0, NULL, ae__lg_layout_total(L, n), rest, &width);
}

/* Draws a direction inside tile `tile` (energy > 0) with 32-bit uniforms.
   Returns the pixel and its units q (constant map: q = 0). */
static inline void ae__lg_sample_in_tile(const ae_sampler *s, uint32_t tile, uint32_t U0,
                                         uint32_t U1, float dir[3], uint32_t *px, uint32_t *py,
                                         uint64_t *pq) {
  const ae__tile *t = &s->tables.tiles[tile];
  if (s->tables.constant) {
    const uint32_t U[2] = {U0, U1};
    ae_sample sample;
    ae__band_sample(&s->tables, t->x0, t->y0, t->x0 + t->w, t->y0 + t->h, U, &sample);
    dir[0] = sample.direction[0];
    dir[1] = sample.direction[1];
    dir[2] = sample.direction[2];
    *px = sample.pixel_x;
    *py = sample.pixel_y;
    *pq = 0;
    return;
  }
  ae__pick p;
  ae__pick_pixel(&s->tables, t, 0, 0, t->w, t->h, t->units, U0, U1, &p);
  *px = t->x0 + p.x;
  *py = t->y0 + p.y;
  *pq = p.q;
  ae__pixel_direction(s->tables.map, *px, *py, p.ua, p.ub, dir);
}

/* Density of a direction inside tile t given the tile (q: the pixel's units). */
static inline double ae__lg_in_tile_density(const ae_sampler *s, uint32_t tile, uint64_t q,
                                            uint32_t y) {
  const ae__tile *t = &s->tables.tiles[tile];
  if (s->tables.constant)
    return 1.0 / ae__tile_solid_angle(s->tables.map, t);
  return ae__pixel_density(ae__units_d(q), ae__units_d(t->units), s->tables.map->row_omega[y]);
}

/* ---- split tiles ------------------------------------------------------- */

/* Rect r of a tile split n x n: tile-local [x0, x1) x [y0, y1), the
   boundaries floor(i w / n) (empty where the tile is narrower than n). */
static inline void ae__lg_split_rect(const ae__tile *t, uint32_t n, uint32_t r, uint32_t *x0,
                                     uint32_t *y0, uint32_t *x1, uint32_t *y1) {
  const uint32_t rx = r % n, ry = r / n;
  *x0 = rx * t->w / n;
  *x1 = (rx + 1) * t->w / n;
  *y0 = ry * t->h / n;
  *y1 = (ry + 1) * t->h / n;
}

/* The rect holding tile-local pixel (lx, ly): the largest i with
   floor(i w / n) <= lx, per axis. */
static inline uint32_t ae__lg_split_index(const ae__tile *t, uint32_t n, uint32_t lx,
                                          uint32_t ly) {
  const uint32_t rx = ((lx + 1) * n - 1) / t->w, ry = ((ly + 1) * n - 1) / t->h;
  return ry * n + rx;
}

/* Adaptive slot `slot`'s split of `tile`, or NULL (a short scan: a cell has
   at most AE_LG_SPLIT_MAX_TILES). */
static inline const ae__lg_split *ae__lg_find_split(const ae_light_grid *g, uint32_t slot,
                                                    uint32_t tile) {
  if (!g->split_first)
    return NULL;
  for (uint32_t i = g->split_first[slot], e = g->split_first[slot + 1]; i < e; ++i)
    if (g->splits[i].tile == tile)
      return &g->splits[i];
  return NULL;
}

/* Density of a pixel of a split tile: P_c(t) (width / total) * P(r | t)
   (qr / qtot) * its share q of the rect's units ur / Omega. The one
   expression of both the sample and the pdf. */
static inline double ae__lg_split_density(uint32_t width, uint32_t total, uint32_t qr,
                                          uint32_t qtot, uint64_t q, uint64_t ur, double omega) {
  return (double)width / (double)total *
         ((double)qr / (double)qtot * ae__pixel_density(ae__units_d(q), ae__units_d(ur), omega));
}

/* Draws a pixel of split tile `tile`: its rect from the split's CDF at U0,
   then the pixel in the rect with the SAT's rectangle search. */
static inline void ae__lg_sample_in_split(const ae_sampler *s, const ae__lg_split *sp,
                                          uint32_t n, uint32_t tile, uint32_t U0, uint32_t U1,
                                          float dir[3], uint32_t *px, uint32_t *py,
                                          uint64_t *pq, uint64_t *pur, uint32_t *pqr,
                                          uint32_t *pqtot) {
  const ae__tile *t = &s->tables.tiles[tile];
  uint32_t rest;
  const uint32_t nr = n * n;
  const uint32_t r = ae__lg_pick_cdf(sp->cdf, nr, U0, &rest);
  uint32_t x0, y0, x1, y1;
  ae__lg_split_rect(t, n, r, &x0, &y0, &x1, &y1);
  const uint64_t ur = ae__rect_units(&s->tables, t, x0, y0, x1, y1);
  ae__pick p;
  ae__pick_pixel(&s->tables, t, x0, y0, x1, y1, ur, rest, U1, &p);
  *px = t->x0 + p.x;
  *py = t->y0 + p.y;
  *pq = p.q;
  *pur = ur;
  *pqr = sp->cdf[r] - (r ? sp->cdf[r - 1] : 0u);
  *pqtot = sp->cdf[nr - 1];
  ae__pixel_direction(s->tables.map, *px, *py, p.ua, p.ub, dir);
}

static inline const uint32_t *ae__lg_cell_cdf(const ae_light_grid *g, uint32_t cell) {
  if (!g->committed)
    return NULL;
  uint32_t slot = g->slot[cell];
  return slot == AE_LG_NO_SLOT ? NULL : g->cdf + ae__lg_layout_offset(g->num_tiles, slot);
}

/* The guide of a cell with a CDF (NULL where the grid has none). */
static inline const uint8_t *ae__lg_cell_guide(const ae_light_grid *g, uint32_t cell) {
  return g->guide ? g->guide + (size_t)g->slot[cell] * AE_LG_GUIDE_BINS : NULL;
}

/* How many samples ahead the scalar batch asks for a cell's layout: random
   cells miss the cache, and one sample's work does not cover the miss. */
#define AE_LG_SAMPLE_AHEAD 8u

/* The scalar batch's look-ahead and ae_light_grid_prefetch: requests the
   lines ae__lg_sample_bits(g, cell, U0, ...) will search first, while
   earlier samples are computed (nothing for a cell without its own
   layout). */
AE_LG_PREFETCH_FN ae__lg_prefetch_sample(const ae_light_grid *g, uint32_t cell, uint32_t U0) {
  const uint32_t *L = ae__lg_cell_cdf(g, cell);
  if (L)
    ae__lg_prefetch_pick(L, ae__lg_nblocks(g->num_tiles), ae__lg_cell_guide(g, cell), U0);
}

/* ae__lg_cum and ae__lg_tile_prob_t (P_c(t) of a layout with `total`
   units): adaptenv/opencl/shared_math.h. */
static inline double ae__lg_tile_prob(const uint32_t *L, uint32_t n, uint32_t t) {
  return ae__lg_tile_prob_t(L, n, t, ae__lg_layout_total(L, n));
}

/* The total units of a cell with layout L: the same integer either way. */
static inline uint32_t ae__lg_cell_total(const ae_light_grid *g, uint32_t cell,
                                         const uint32_t *L) {
  return g->cell_total ? g->cell_total[g->slot[cell]] : ae__lg_layout_total(L, g->num_tiles);
}

/* Cell of a camera-space direction (the arithmetic of light_grid.c's cell
   lookup, for the batch paths: same IEEE operations, same answer). */
static inline uint32_t ae__lg_cell_of_camera_dir(const ae_light_grid *g, const double d[3]) {
  uint32_t ix, iy;
  ae__latlong_cell(d, g->cells_x, g->cells_y, &ix, &iy);
  return iy * g->cells_x + ix;
}

/* Cell of a finite world-space point, as ae_light_grid_cell_of_point. */
static inline uint32_t ae__lg_cell_of_world_point(const ae_light_grid *g, const float p[3]) {
  double w[3], d[3];
  for (int i = 0; i < 3; ++i)
    w[i] = (double)p[i] - (double)g->cfg.camera_position[i];
  ae__camera_dir(g->w2c, g->rotated, w, d);
  return ae__lg_cell_of_camera_dir(g, d);
}

/* The rest of a sample whose tile search picked split tile `tile` (rest,
   width and total as the search found them): shared by the single sample
   and the SIMD batch's lanes that land in a split tile. */
static inline void ae__lg_sample_split_tail(const ae_light_grid *g, const ae__lg_split *sp,
                                            uint32_t tile, uint32_t rest, uint32_t U1,
                                            uint32_t width, uint32_t total, ae_sample *out) {
  const ae_sampler *s = g->sampler;
  uint32_t x, y, qr, qtot;
  uint64_t q, ur;
  ae__lg_sample_in_split(s, sp, g->cfg.split_size, tile, rest, U1, out->direction, &x, &y, &q,
                         &ur, &qr, &qtot);
  out->pdf =
      (float)ae__lg_split_density(width, total, qr, qtot, q, ur, s->tables.map->row_omega[y]);
  out->tile = tile;
  out->pixel_x = x;
  out->pixel_y = y;
}

/* ae_light_grid_sample after its checks (cell in range, U from valid u). */
static inline void ae__lg_sample_bits(const ae_light_grid *g, uint32_t cell, uint32_t U0,
                                      uint32_t U1, ae_sample *out) {
  const uint32_t *cdf = ae__lg_cell_cdf(g, cell);
  const ae_sampler *s = g->sampler;
  if (!cdf) {
    ae__sample_bits(s, U0, U1, out);
    return;
  }
  uint32_t rest, width;
  const uint32_t total = ae__lg_cell_total(g, cell, cdf);
  uint32_t tile = ae__lg_pick_layout_w(cdf, g->num_tiles, U0, ae__u_extra(U1),
                                       ae__lg_cell_guide(g, cell), total, &rest, &width);
  uint32_t x, y;
  uint64_t q;
  const ae__lg_split *sp = ae__lg_find_split(g, g->slot[cell], tile);
  if (sp) {
    ae__lg_sample_split_tail(g, sp, tile, rest, U1, width, total, out);
    return;
  }
  ae__lg_sample_in_tile(s, tile, rest, U1, out->direction, &x, &y, &q);
  if (s->tables.constant) {
    uint32_t in = ae__tile_of(&s->tables, x, y);
    out->pdf = (float)(ae__lg_tile_prob(cdf, g->num_tiles, in) * ae__lg_in_tile_density(s, in, 0, y));
    tile = in;
  } else {
    /* ae__lg_tile_prob's operands, as the search found them */
    out->pdf = (float)((double)width / (double)total * ae__lg_in_tile_density(s, tile, q, y));
  }
  out->tile = tile;
  out->pixel_x = x;
  out->pixel_y = y;
}

/* ae_light_grid_pdf after its checks (cell in range, dir finite, non-zero). */
static inline float ae__lg_pdf_of(const ae_light_grid *g, uint32_t cell, const float dir[3]) {
  const uint32_t *cdf = ae__lg_cell_cdf(g, cell);
  const ae_sampler *s = g->sampler;
  if (!cdf)
    return ae__pdf_of(s, dir);
  uint32_t x, y;
  ae__world_dir_to_pixel(s->tables.map, dir, &x, &y);
  if (s->pdf_tiles) {
    /* the classical pdf's lookups (no divisions; 32-bit, non-constant
       tables): the same tile, units and operations as below */
    const ae__pdf_col c = s->pdf_cols[x];
    const ae__pdf_row r = s->pdf_rows[y];
    const uint32_t tile = r.tile + c.tile;
    const ae__pdf_tile *pt = &s->pdf_tiles[tile];
    if (!(pt->units > 0.0))
      return 0.0f;
    const double p =
        ae__lg_tile_prob_t(cdf, g->num_tiles, tile, ae__lg_cell_total(g, cell, cdf));
    if (!(p > 0.0))
      return 0.0f;
    if (!ae__lg_find_split(g, g->slot[cell], tile)) {
      const uint32_t q = ae__pdf_lookup_units(&s->tables, pt, c.local, r.local);
      return (float)(p * (((double)q / pt->units) / r.omega));
    }
  }
  uint32_t tile = ae__tile_of(&s->tables, x, y);
  double p = ae__lg_tile_prob_t(cdf, g->num_tiles, tile, ae__lg_cell_total(g, cell, cdf));
  if (s->tables.constant)
    return (float)(p * ae__lg_in_tile_density(s, tile, 0, y));
  const ae__tile *t = &s->tables.tiles[tile];
  if (t->units == 0 || !(p > 0.0))
    return 0.0f;
  uint32_t lx = x - t->x0, ly = y - t->y0;
  uint64_t q = ae__rect_units(&s->tables, t, lx, ly, lx + 1, ly + 1);
  const ae__lg_split *sp = ae__lg_find_split(g, g->slot[cell], tile);
  if (sp) {
    const uint32_t n = g->cfg.split_size, nr = n * n;
    const uint32_t r = ae__lg_split_index(t, n, lx, ly);
    const uint32_t qr = sp->cdf[r] - (r ? sp->cdf[r - 1] : 0u);
    if (qr == 0)
      return 0.0f;
    uint32_t x0, y0, x1, y1;
    ae__lg_split_rect(t, n, r, &x0, &y0, &x1, &y1);
    const uint64_t ur = ae__rect_units(&s->tables, t, x0, y0, x1, y1);
    const uint32_t total = ae__lg_cell_total(g, cell, cdf);
    const uint32_t below = tile ? ae__lg_cum(cdf, g->num_tiles, tile - 1) : 0u;
    return (float)ae__lg_split_density(ae__lg_cum(cdf, g->num_tiles, tile) - below, total, qr,
                                       sp->cdf[nr - 1], q, ur, s->tables.map->row_omega[y]);
  }
  return (float)(p * ae__lg_in_tile_density(s, tile, q, y));
}

/* A visited cell's accumulators, allocated on its first report: lock-free,
   the first thread to publish wins and the others free theirs. */
static inline ae__lg_acc *ae__lg_cell_acc(ae_light_grid *g, uint32_t cell) {
  ae__lg_acc *a = atomic_load_explicit(&g->acc[cell], memory_order_acquire);
  if (a)
    return a;
  ae__lg_acc *fresh =
      (ae__lg_acc *)calloc(1, sizeof(ae__lg_acc) + sizeof(uint64_t) * (size_t)g->num_tiles);
  if (!fresh)
    return NULL;
  /* calloc's zero bytes are the lock-free atomics' zeros (and NULL): no
     atomic_init pass over the tiles */
  ae__lg_acc *expected = NULL;
  if (atomic_compare_exchange_strong_explicit(&g->acc[cell], &expected, fresh,
                                              memory_order_acq_rel, memory_order_acquire))
    return fresh;
  free(fresh); /* another thread published first */
  return expected;
}

/* A cell's report accumulators, allocated like ae__lg_cell_acc's. */
static inline ae__lg_ext *ae__lg_cell_ext(ae_light_grid *g, ae__lg_acc *a) {
  ae__lg_ext *e = atomic_load_explicit(&a->ext, memory_order_acquire);
  if (e)
    return e;
  const size_t n = AE_LG_EXT_STRIDE * (size_t)g->num_tiles;
  const size_t bytes = (sizeof(ae__lg_ext) + sizeof(uint64_t) * n + 63) / 64 * 64;
  ae__lg_ext *fresh = (ae__lg_ext *)aligned_alloc(64, bytes);
  if (!fresh)
    return NULL;
  memset(fresh, 0, bytes); /* zeros of every counter, as in ae__lg_cell_acc */
  ae__lg_ext *expected = NULL;
  if (atomic_compare_exchange_strong_explicit(&a->ext, &expected, fresh, memory_order_acq_rel,
                                              memory_order_acquire))
    return fresh;
  free(fresh);
  return expected;
}

/* Cell `cell`'s report accumulators (allocated on first use), through
   g->ext_of. */
static inline ae__lg_ext *ae__lg_report_ext(ae_light_grid *g, uint32_t cell) {
  ae__lg_ext *e = atomic_load_explicit(&g->ext_of[cell], memory_order_acquire);
  if (e)
    return e;
  ae__lg_acc *a = ae__lg_cell_acc(g, cell);
  e = a ? ae__lg_cell_ext(g, a) : NULL;
  if (e) /* every thread stores the same pointer */
    atomic_store_explicit(&g->ext_of[cell], e, memory_order_release);
  return e;
}

static inline void ae__lg_free_acc(ae__lg_acc *a) {
  if (a) {
    free(atomic_load_explicit(&a->ext, memory_order_acquire));
    free(a->sub);
  }
  free(a);
}

/* A cell's tile sum: its learning points' and its reports', each report
   weighted `rw` (g->report_weight) against a learning point. */
static inline double ae__lg_tile_sum(const ae__lg_acc *a, const ae__lg_ext *e, uint32_t t, double rw) {
  double v = (double)atomic_load_explicit(&a->a[t], memory_order_relaxed);
  if (e) {
    const _Atomic uint64_t *p = e->v + AE_LG_EXT_STRIDE * (size_t)t;
    v += rw * (double)(atomic_load_explicit(&p[0], memory_order_relaxed) +
                       atomic_load_explicit(&p[1], memory_order_relaxed));
  }
  return v;
}

static inline void ae__lg_mark_dirty(ae_light_grid *g, uint32_t cell) {
  if (!atomic_load_explicit(&g->dirty[cell], memory_order_relaxed))
    atomic_store_explicit(&g->dirty[cell], 1, memory_order_relaxed);
}

/* Defensive shares a report-decided cell chooses from; index
   AE_LG_NUM_ALPHAS is config.alpha. */
#define AE_LG_NUM_ALPHAS 4u
static inline double ae__lg_alpha_of(const ae_light_grid *g, uint32_t index) {
  static const double alphas[AE_LG_NUM_ALPHAS] = {0.05, 0.1, 0.25, 0.5};
  return index < AE_LG_NUM_ALPHAS ? alphas[index] : (double)g->cfg.alpha;
}

/* The message of a next-event report's refusal `why` (ae__lg_report_check)
   and the argument checks of ae_light_grid_report_samples; inline, as the
   device's report calls (adaptenv_opencl) use them too. */
static inline ae_status ae__lg_report_error(uint32_t num_cells, uint32_t num_tiles,
                                            const ae_light_report *r, size_t i, uint32_t why,
                                            const char *fn) {
  switch (why) {
  case AE_LG_REPORT_BAD_CELL:
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: report %zu: cell %u >= %u", fn, i, r->cell,
                           num_cells);
  case AE_LG_REPORT_BAD_TILE:
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: report %zu: tile %u >= %u", fn, i, r->tile,
                           num_tiles);
  case AE_LG_REPORT_BAD_DIRECTION:
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: report %zu: direction (%g, %g, %g) is zero or not finite", fn, i,
                           (double)r->direction[0], (double)r->direction[1],
                           (double)r->direction[2]);
  case AE_LG_REPORT_BAD_PDF:
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: report %zu: pdf %g is not finite and > 0", fn, i, (double)r->pdf);
  case AE_LG_REPORT_BAD_VISIBILITY:
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: report %zu: visibility %g outside [0, 1]", fn, i,
                           (double)r->visibility);
  case AE_LG_REPORT_BAD_VALUES:
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: report %zu: cosine %g or contribution %g is not finite (or the "
                           "contribution is negative)",
                           fn, i, (double)r->cosine, (double)r->contribution);
  case AE_LG_REPORT_BAD_RESERVED:
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: report %zu: reserved is %u, not 0", fn,
                           i, r->reserved);
  default:
    return AE_SUCCESS;
  }
}

static inline ae_status ae__lg_check_reports(uint32_t num_cells, uint32_t num_tiles,
                                             const ae_light_report *reports, size_t count,
                                             const char *fn) {
  for (size_t i = 0; i < count; ++i) {
    const ae_light_report *r = &reports[i];
    const uint32_t why = ae__lg_report_check(r->cell, r->tile, r->direction[0], r->direction[1],
                                             r->direction[2], r->pdf, r->visibility, r->cosine,
                                             r->contribution, r->reserved, num_cells, num_tiles);
    if (why != AE_LG_REPORT_OK)
      return ae__lg_report_error(num_cells, num_tiles, r, i, why, fn);
  }
  return AE_SUCCESS;
}

/* Internal entry points shared between the files. */
ae_status ae__lg_build_compensated(ae_light_grid *g);
ae_status ae__lg_build_cell_mean(ae_light_grid *g);
/* AE_MIS_CELL_MEAN: turns a cell's pooled tile estimates own[] (sum `sum`)
   into its compensated ones in place; returns their new sum (0: leave the
   cell uncompensated). */
double ae__lg_cell_mean_compensate(const ae_light_grid *g, double *own, double sum);
void ae__lg_free_committed(ae_light_grid *g);
/* Fills g->guide and g->cell_total from the committed CDFs; leaves both
   NULL where the blocks do not fit a byte or memory is short (they only
   save cache misses: every reader falls back on the layout itself). */
void ae__lg_build_search_hints(ae_light_grid *g);
uint64_t ae__lg_fingerprint(const ae_light_grid *g);
#endif
