/* adaptenv device code (OpenCL C 1.2 or later).

   A renderer's kernel includes this file (after adaptenv/opencl/layout.h and
   adaptenv/opencl/shared_math.h, or with the include path set so that
   <adaptenv/opencl/...> resolves; the string from ae_opencl_device_source()
   holds all three, ready to prepend to a kernel) and calls the ae_cl_*
   functions on the buffers the host library exports
   (ae_opencl_sampler_buffers, ae_opencl_grid_buffers; layouts in
   adaptenv/opencl/layout.h). The arithmetic the C core shares (uniforms,
   quantization, tile and cell maps, pixel directions, hashing) is defined
   once, in shared_math.h.

   Requirements: cl_khr_fp64 (the pdfs and directions are computed in double,
   as in the C core); cl_khr_int64_base_atomics only for the learning
   accumulators (define AE_CL_NO_LEARNING before including to leave them
   out). Build without -cl-fast-relaxed-math / -cl-mad-enable: the quantization
   and the weights rely on IEEE double operations without contraction.

   Same answers as the C core (lib/sampler/sampler_kernels.h,
   lib/grid/light_grid_query.c): every choice (tile, row, column, cell) is
   the same integer search on the same integers, so tiles and pixels are
   identical; the pdf of a sample is the same sequence of IEEE double
   operations and is bit-identical. Directions use
   the device's double sin / cos / atan2 (OpenCL allows 4 ulp in double; PoCL
   uses SLEEF's 1-ulp functions), so each float component is within 1 ulp of the
   CPU's, or within 2^-40 absolute for components that small; in the rare case
   where that difference moves a direction across a pixel edge, the direction
   is pulled to the pixel centre on one side only (the tests count these). The
   pdf of an arbitrary direction is bit-identical whenever the device's atan2
   finds the same pixel, i.e. except within ~1e-15 rad of a pixel edge. */
#ifndef ADAPTENV_CL
#define ADAPTENV_CL

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
#ifndef AE_CL_NO_LEARNING
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#endif

/* layout.h, and the functions shared with the C core (AE_CL_INLINE: define
   it before including to override how device functions are declared) */
#ifndef ADAPTENV_OPENCL_SHARED_MATH_H
#include <adaptenv/opencl/shared_math.h>
#endif

/* The sampler's buffers, as one value to pass around in private memory. */
typedef struct ae_cl_sampler {
  __global const ae_cl_map *map;
  __global const ae_cl_tile *tiles;
  __global const uint *tile_cdf;
  __global const uint *table;
  __global const uint *row_cdf;
  __global const double *cos_edge;
  __global const double *row_omega;
} ae_cl_sampler;

typedef struct ae_cl_light_grid {
  __global const ae_cl_grid *grid;
  __global const uint *slot;
  __global const uint *cell_cdf;
} ae_cl_light_grid;

typedef struct ae_cl_result {
  float dir[3];  /* world space, unit length */
  float pdf;     /* solid angle */
  uint tile, pixel_x, pixel_y;
} ae_cl_result;

/* ---- direction -> cell ----------------------------------------------------
   ae_cl_u_ok, ae_cl_u_bits, ae_cl_remap, ae_cl_unit, the polynomial
   ae_cl_sincos_fast / ae_cl_atan2_fast and ae_cl_latlong_cell (the reference
   mapping, with the builtin atan2): shared_math.h. A direction -> pixel
   mapping whose coordinate lies within AE_PIXEL_MARGIN pixel of an edge
   (or whose components are tiny, huge or on the axis) is recomputed with
   the builtin atan2, so the pixel found is always the one the builtin
   mapping gives. */

/* Fast part of the direction -> cell mapping: returns 0 (cell not set) when
   the coordinate lies within AE_PIXEL_MARGIN of a cell edge, or the
   components are tiny, huge or on the Y axis. */
AE_CL_INLINE int ae_cl_dir_to_cell_fast(const double d[3], uint W, uint H, uint *x, uint *y) {
  const double m = fmax(fabs(d[0]), fmax(fabs(d[1]), fabs(d[2])));
  const double rxz = sqrt(d[0] * d[0] + d[2] * d[2]);
  if (!(m > 0x1p-60 && m < 0x1p60 && rxz > 0.0))
    return 0;
  double u = 0.5 - ae_cl_atan2_fast(d[0], d[2]) / (2.0 * AE_PI);
  double v = ae_cl_atan2_fast(rxz, d[1]) / AE_PI;
  double fx = u * W, fy = v * H;
  double gx = fx - floor(fx), gy = fy - floor(fy);
  if (!(gx > AE_PIXEL_MARGIN && gx < 1.0 - AE_PIXEL_MARGIN && gy > AE_PIXEL_MARGIN &&
        gy < 1.0 - AE_PIXEL_MARGIN && fx > 0.0 && fy > 0.0))
    return 0;
  uint ix = (uint)fx, iy = (uint)fy;
  *x = ix >= W ? 0u : ix;
  *y = iy >= H ? H - 1 : iy;
  return 1;
}

/* Cell (x, y) of a W x H lat-long grid holding direction d (any length > 0),
   with the core's rule (seam: column 0; poles: rows 0 and H - 1). */
AE_CL_INLINE void ae_cl_dir_to_cell(const double d[3], uint W, uint H, uint *x, uint *y) {
  if (!ae_cl_dir_to_cell_fast(d, W, H, x, y))
    ae_cl_latlong_cell(d, W, H, x, y);
}

/* ---- map geometry ------------------------------------------------------- */

AE_CL_INLINE uint ae_cl_tile_of(const ae_cl_sampler *s, uint x, uint y) {
  __global const ae_cl_map *m = s->map;
  return ae_cl_tile_index(x, y, m->tile_rows, m->tile_cols, m->width, m->height);
}

AE_CL_INLINE void ae_cl_world_to_map(const ae_cl_sampler *s, const float w[3], double d[3]) {
  ae_cl_rotate_to_map(s->map->world_to_map, s->map->rotated, w, d);
}

AE_CL_INLINE void ae_cl_map_to_world(const ae_cl_sampler *s, const double d[3], float w[3]) {
  ae_cl_rotate_to_world(s->map->world_to_map, s->map->rotated, d, w);
}

/* Pixel of a map-space direction (any length > 0); the seam belongs to column 0. */
AE_CL_INLINE void ae_cl_map_dir_to_pixel(const ae_cl_sampler *s, const double d[3], uint *x,
                                         uint *y) {
  ae_cl_dir_to_cell(d, s->map->width, s->map->height, x, y);
}

AE_CL_INLINE void ae_cl_world_dir_to_pixel(const ae_cl_sampler *s, const float w[3], uint *x,
                                           uint *y) {
  double d[3];
  ae_cl_world_to_map(s, w, d);
  ae_cl_map_dir_to_pixel(s, d, x, y);
}

/* Direction inside pixel (x, y) at fractions a (down, uniform in cos theta)
   and b (across, uniform in phi). */
AE_CL_INLINE void ae_cl_pixel_point_dir(const ae_cl_sampler *s, uint x, uint y, double a, double b,
                                        float out[3]) {
  double d[3];
  ae_cl_pixel_map_dir(s->cos_edge[y], s->cos_edge[y + 1], x, s->map->width, a, b, d);
  ae_cl_map_to_world(s, d, out);
}

/* Direction inside pixel (x, y); moved to the pixel centre if float rounding
   puts it in a neighbour. */
AE_CL_INLINE void ae_cl_pixel_direction(const ae_cl_sampler *s, uint x, uint y, uint ua, uint ub,
                                        float out[3]) {
  ae_cl_pixel_point_dir(s, x, y, ae_cl_unit(ua), ae_cl_unit(ub), out);
  uint px, py;
  ae_cl_world_dir_to_pixel(s, out, &px, &py);
  if (px != x || py != y)
    ae_cl_pixel_point_dir(s, x, y, 0.5, 0.5, out);
}

AE_CL_INLINE double ae_cl_tile_solid_angle(const ae_cl_sampler *s, uint tile) {
  __global const ae_cl_tile *t = &s->tiles[tile];
  return ae_cl_band_solid_angle(s->cos_edge[t->y0], s->cos_edge[t->y0 + t->h], t->w,
                                s->map->width);
}

/* ---- tables ------------------------------------------------------------- */

/* Inclusive prefix sum at tile-local (x, y); 0 left of or above the tile. */
AE_CL_INLINE uint ae_cl_prefix(const ae_cl_sampler *s, __global const ae_cl_tile *t, long x,
                               long y) {
  return ae_cl_sat_prefix(s->table, t->offset, t->w, x, y);
}

AE_CL_INLINE uint ae_cl_pixel_units(const ae_cl_sampler *s, __global const ae_cl_tile *t, uint lx,
                                    uint ly) {
  return ae_cl_sat_rect(s->table, t->offset, t->w, lx, ly, lx + 1, ly + 1);
}

/* Tile by the classical integer tile CDF; *rest the fresh uniform left. */
AE_CL_INLINE uint ae_cl_pick_tile(const ae_cl_sampler *s, uint U, uint E, uint *rest) {
  __global const uint *cdf = s->tile_cdf;
  const uint n = s->map->num_tiles;
  ulong X = ae_cl_u_scale(U, E, cdf[n]);
  uint target = (uint)(X >> 32);
  /* the one lo with cdf[lo] <= target < cdf[lo + 1], within [lo, lo + len).
     The searches here take the same number of steps for every target (the
     loop depends on the length only: no divergence on a GPU), each step a
     select; the answer is the same as any bisection's. cdf[lo] is the last
     probe that moved lo (cdf[0] = 0): kept, not read again. */
  uint lo = 0, lower = 0;
  for (uint len = n; len > 1;) {
    const uint step = len >> 1;
    const uint c = cdf[lo + step];
    const int go = c <= target;
    lo = go ? lo + step : lo;
    lower = go ? c : lower;
    len -= step;
  }
  *rest = ae_cl_remap(X, lower, cdf[lo + 1] - lower);
  return lo;
}

/* The two halves of ae_cl_pick_pixel: a row by the tile's cumulative row
   sums (its units *orow, the rest of U0 *oua), then a column of that row.
   Kernels that pick several pixels run every row first, so that the column
   searches' cache misses (prefetched on CPU devices) overlap. */
AE_CL_INLINE uint ae_cl_pick_row(const ae_cl_sampler *s, __global const ae_cl_tile *t, uint U0,
                                 uint *orow, uint *oua) {
  __global const uint *rows = s->row_cdf + t->row_offset;
  ulong X = (ulong)U0 * t->units;
  uint target = (uint)(X >> 32);
  uint lo = 0; /* the smallest y with R(y) > target, within [lo, lo + len) */
  uint below = 0; /* R(lo - 1): the last probe that moved lo (0 at y = 0) */
  for (uint len = t->h; len > 1;) {
    const uint step = len >> 1;
    const uint r = rows[lo + step - 1];
    const int go = r <= target;
    lo = go ? lo + step : lo;
    below = go ? r : below;
    len -= step;
  }
  const uint y = lo;
  *orow = rows[y] - below;
  *oua = ae_cl_remap(X, below, *orow);
#if defined(AE_CL_PREFETCH) && defined(__has_builtin)
#if __has_builtin(__builtin_prefetch)
  /* CPU devices (the host defines AE_CL_PREFETCH there): a prefetch of the
     column search's first lines, as the C core's (lib/sampler/sampler_kernels.h),
     so that their cache misses overlap; here each line once (a 64-pixel
     tile row is 4 lines, which 8 prefetches at w / 8 steps asked for twice:
     PoCL sample kernel 1.02-1.03x in paired runs). */
  {
    __global const uint *row = s->table + t->offset + (ulong)y * t->w;
    const uint step = t->w >> 3 > 16u ? t->w >> 3 : 16u;
    for (uint off = 0; off < t->w; off += step) {
      __builtin_prefetch(row + off);
      if (y)
        __builtin_prefetch(row - t->w + off);
    }
  }
#endif
#endif
  return y;
}

AE_CL_INLINE void ae_cl_pick_col(const ae_cl_sampler *s, __global const ae_cl_tile *t, uint y,
                                 uint row_units, uint U1, uint *ox, uint *oq, uint *oub) {
  const ulong X = (ulong)U1 * row_units;
  const uint target = (uint)(X >> 32);
  /* the row above's prefixes are subtracted, masked to 0 in the tile's
     first row (its pointer then reads this row again) */
  __global const uint *r = s->table + t->offset + (ulong)y * t->w;
  __global const uint *up = y ? r - t->w : r;
  const uint keep = y ? 0xFFFFFFFFu : 0u;
  uint lo = 0;    /* the smallest x whose row prefix C(x) exceeds target */
  uint below = 0; /* C(lo - 1): the last probe that moved lo (0 at x = 0) */
  for (uint len = t->w; len > 1;) {
    const uint step = len >> 1, mid = lo + step - 1;
    const uint c = r[mid] - (up[mid] & keep);
    const int go = c <= target;
    lo = go ? lo + step : lo;
    below = go ? c : below;
    len -= step;
  }
  *ox = lo;
  *oq = r[lo] - (up[lo] & keep) - below;
  *oub = ae_cl_remap(X, below, *oq);
}

/* A pixel of a whole tile (units > 0): row by the row sums, then column.
   Tile-local x, y; q its units; ua, ub the uniforms left for the position. */
AE_CL_INLINE void ae_cl_pick_pixel(const ae_cl_sampler *s, __global const ae_cl_tile *t, uint U0,
                                   uint U1, uint *ox, uint *oy, uint *oq, uint *oua, uint *oub) {
  uint row_units;
  *oy = ae_cl_pick_row(s, t, U0, &row_units, oua);
  ae_cl_pick_col(s, t, *oy, row_units, U1, ox, oq, oub);
}

/* Uniform direction over rows [y0, y1) x columns [x0, x1) of a constant map. */
AE_CL_INLINE void ae_cl_band_sample(const ae_cl_sampler *s, uint x0, uint y0, uint x1, uint y1,
                                    uint U0, uint U1, ae_cl_result *out) {
  uint x, y;
  double a, b;
  ae_cl_band_point(s->cos_edge, x0, y0, x1, y1, U0, U1, &x, &y, &a, &b);
  ae_cl_pixel_point_dir(s, x, y, a, b, out->dir);
  uint px, py;
  ae_cl_world_dir_to_pixel(s, out->dir, &px, &py);
  if (px != x || py != y)
    ae_cl_pixel_point_dir(s, x, y, 0.5, 0.5, out->dir);
  out->pixel_x = x;
  out->pixel_y = y;
  out->tile = ae_cl_tile_of(s, x, y);
}

AE_CL_INLINE double ae_cl_pixel_probability(const ae_cl_sampler *s, uint tile, uint q) {
  __global const uint *cdf = s->tile_cdf;
  return ae_cl_pixel_prob(cdf[tile + 1] - cdf[tile], cdf[s->map->num_tiles], (double)q,
                          (double)s->tiles[tile].units);
}

/* ---- the classical sampler: what ae_sampler_sample / _pdf compute -------- */

/* Sample from two 32-bit uniforms (ae_cl_u_bits of u in [0, 1]). */
AE_CL_INLINE void ae_cl_sample_bits(const ae_cl_sampler *s, uint U0, uint U1, ae_cl_result *out) {
  __global const ae_cl_map *m = s->map;
  if (m->is_constant) {
    ae_cl_band_sample(s, 0, 0, m->width, m->height, U0, U1, out);
    out->pdf = (float)AE_INV_4PI;
    return;
  }
  uint rest;
  uint tile = ae_cl_pick_tile(s, U0, ae_cl_u_extra(U1), &rest);
  __global const ae_cl_tile *t = &s->tiles[tile];
  uint lx, ly, q, ua, ub;
  ae_cl_pick_pixel(s, t, rest, U1, &lx, &ly, &q, &ua, &ub);
  uint x = t->x0 + lx, y = t->y0 + ly;
  ae_cl_pixel_direction(s, x, y, ua, ub, out->dir);
  out->pdf = (float)(ae_cl_pixel_probability(s, tile, q) / s->row_omega[y]);
  out->tile = tile;
  out->pixel_x = x;
  out->pixel_y = y;
}

/* u[0] picks tile and row, u[1] column; both in [0, 1] (not checked). */
AE_CL_INLINE void ae_cl_sample(const ae_cl_sampler *s, float u0, float u1, ae_cl_result *out) {
  uint U[2];
  ae_cl_u_pair(u0, u1, U);
  ae_cl_sample_bits(s, U[0], U[1], out);
}

/* CPU devices (AE_CL_PREFETCH): requests the table lines that pixel
   (x, y)'s units are read from (its row and the one above), so that a
   kernel looking up several pixels has their cache misses overlap; nothing
   elsewhere. */
AE_CL_INLINE void ae_cl_prefetch_pixel(const ae_cl_sampler *s, uint tile, uint x, uint y) {
#if defined(AE_CL_PREFETCH) && defined(__has_builtin)
#if __has_builtin(__builtin_prefetch)
  if (s->map->is_constant)
    return;
  __global const ae_cl_tile *t = &s->tiles[tile];
  if (t->units == 0)
    return;
  __global const uint *p = s->table + t->offset + (ulong)(y - t->y0) * t->w + (x - t->x0);
  __builtin_prefetch(p);
  if (y > t->y0)
    __builtin_prefetch(p - t->w);
#endif
#endif
}

/* pdf of the classical distribution in pixel (x, y) of tile `tile`. */
AE_CL_INLINE float ae_cl_pdf_of_tile_pixel(const ae_cl_sampler *s, uint tile, uint x, uint y) {
  if (s->map->is_constant)
    return (float)AE_INV_4PI;
  __global const ae_cl_tile *t = &s->tiles[tile];
  if (t->units == 0)
    return 0.0f;
  uint q = ae_cl_pixel_units(s, t, x - t->x0, y - t->y0);
  return (float)(ae_cl_pixel_probability(s, tile, q) / s->row_omega[y]);
}

/* pdf of the classical distribution in pixel (x, y). */
AE_CL_INLINE float ae_cl_pdf_of_pixel(const ae_cl_sampler *s, uint x, uint y) {
  return ae_cl_pdf_of_tile_pixel(s, ae_cl_tile_of(s, x, y), x, y);
}

/* pdf of a world-space direction (finite, non-zero); also its pixel. */
AE_CL_INLINE float ae_cl_pdf_pixel(const ae_cl_sampler *s, const float dir[3], uint *ox, uint *oy) {
  uint x, y;
  ae_cl_world_dir_to_pixel(s, dir, &x, &y);
  *ox = x;
  *oy = y;
  return ae_cl_pdf_of_pixel(s, x, y);
}

AE_CL_INLINE float ae_cl_pdf(const ae_cl_sampler *s, const float dir[3]) {
  uint x, y;
  return ae_cl_pdf_pixel(s, dir, &x, &y);
}

/* ---- the light grid ----------------------------------------------------- */

AE_CL_INLINE uint ae_cl_cell_of_direction(const ae_cl_light_grid *g, const double d[3]) {
  __global const ae_cl_grid *G = g->grid;
  uint ix, iy;
  ae_cl_dir_to_cell(d, G->cells_x, G->cells_y, &ix, &iy);
  return iy * G->cells_x + ix;
}

/* Cell of a world-space shading point (finite). */
AE_CL_INLINE uint ae_cl_cell_of_point(const ae_cl_light_grid *g, const float p[3]) {
  __global const ae_cl_grid *G = g->grid;
  double w[3], d[3];
  for (int i = 0; i < 3; ++i)
    w[i] = (double)p[i] - G->camera_position[i];
  ae_cl_camera_dir(G->world_to_camera, G->rotated, w, d);
  return ae_cl_cell_of_direction(g, d);
}

/* ae_cl_lg_nblocks, ae_cl_lg_pos (the cell CDF layout): shared_math.h. */
AE_CL_INLINE uint ae_cl_lg_pick(__global const uint *L, uint n, uint U, uint E, uint *rest) {
  const uint nb = ae_cl_lg_nblocks(n);
  const ulong X = ae_cl_u_scale(U, E, L[nb - 1]);
  const uint b = ae_cl_upper_bound(L, nb, (uint)(X >> 32));
  uint width;
  return ae_cl_lg_pick_in_block(L, n, nb, b, X, rest, &width);
}

AE_CL_INLINE double ae_cl_lg_tile_prob(__global const uint *L, uint n, uint t) {
  return ae_cl_lg_tile_prob_t(L, n, t, L[ae_cl_lg_nblocks(n) - 1]);
}

/* The cell's CDF, or 0 (NULL) for a cell that samples the classical distribution. */
AE_CL_INLINE __global const uint *ae_cl_cell_cdf(const ae_cl_light_grid *g, uint cell) {
  __global const ae_cl_grid *G = g->grid;
  if (!G->committed || cell >= G->num_cells)
    return 0;
  uint slot = g->slot[cell];
  return slot == AE_CL_NO_SLOT ? 0 : g->cell_cdf + (ulong)slot * G->num_tiles;
}

/* Direction inside tile `tile` (with energy) from two 32-bit uniforms; q the
   pixel's units (0 on a constant map). */
AE_CL_INLINE void ae_cl_sample_in_tile(const ae_cl_sampler *s, uint tile, uint U0, uint U1,
                                       ae_cl_result *out, uint *oq) {
  __global const ae_cl_tile *t = &s->tiles[tile];
  if (s->map->is_constant) {
    ae_cl_band_sample(s, t->x0, t->y0, t->x0 + t->w, t->y0 + t->h, U0, U1, out);
    *oq = 0;
    return;
  }
  uint lx, ly, q, ua, ub;
  ae_cl_pick_pixel(s, t, U0, U1, &lx, &ly, &q, &ua, &ub);
  out->pixel_x = t->x0 + lx;
  out->pixel_y = t->y0 + ly;
  out->tile = tile;
  *oq = q;
  ae_cl_pixel_direction(s, out->pixel_x, out->pixel_y, ua, ub, out->dir);
}

AE_CL_INLINE double ae_cl_in_tile_density(const ae_cl_sampler *s, uint tile, uint q, uint y) {
  if (s->map->is_constant)
    return 1.0 / ae_cl_tile_solid_angle(s, tile);
  return ae_cl_pixel_density((double)q, (double)s->tiles[tile].units, s->row_omega[y]);
}

/* What ae_light_grid_sample computes, from 32-bit uniforms. */
AE_CL_INLINE void ae_cl_grid_sample_bits(const ae_cl_sampler *s, const ae_cl_light_grid *g,
                                         uint cell, uint U0, uint U1, ae_cl_result *out) {
  __global const uint *cdf = ae_cl_cell_cdf(g, cell);
  if (!cdf) {
    ae_cl_sample_bits(s, U0, U1, out);
    return;
  }
  const uint n = g->grid->num_tiles;
  uint rest, q;
  uint tile = ae_cl_lg_pick(cdf, n, U0, ae_cl_u_extra(U1), &rest);
  ae_cl_sample_in_tile(s, tile, rest, U1, out, &q);
  if (s->map->is_constant) {
    uint in = ae_cl_tile_of(s, out->pixel_x, out->pixel_y);
    double p = ae_cl_lg_tile_prob(cdf, n, in);
    out->pdf = (float)(p * ae_cl_in_tile_density(s, in, 0, out->pixel_y));
    out->tile = in;
  } else {
    double p = ae_cl_lg_tile_prob(cdf, n, tile);
    out->pdf = (float)(p * ae_cl_in_tile_density(s, tile, q, out->pixel_y));
    out->tile = tile;
  }
}

AE_CL_INLINE void ae_cl_grid_sample(const ae_cl_sampler *s, const ae_cl_light_grid *g, uint cell,
                                    float u0, float u1, ae_cl_result *out) {
  uint U[2];
  ae_cl_u_pair(u0, u1, U);
  ae_cl_grid_sample_bits(s, g, cell, U[0], U[1], out);
}

/* ae_cl_grid_pdf once the direction's pixel (x, y) and its tile are known. */
AE_CL_INLINE float ae_cl_grid_pdf_of_tile_pixel(const ae_cl_sampler *s,
                                                const ae_cl_light_grid *g, uint cell, uint tile,
                                                uint x, uint y) {
  __global const uint *cdf = ae_cl_cell_cdf(g, cell);
  if (!cdf)
    return ae_cl_pdf_of_tile_pixel(s, tile, x, y);
  const uint n = g->grid->num_tiles;
  double p = ae_cl_lg_tile_prob(cdf, n, tile);
  if (s->map->is_constant)
    return (float)(p * ae_cl_in_tile_density(s, tile, 0, y));
  __global const ae_cl_tile *t = &s->tiles[tile];
  if (t->units == 0 || !(p > 0.0))
    return 0.0f;
  uint q = ae_cl_pixel_units(s, t, x - t->x0, y - t->y0);
  return (float)(p * ae_cl_in_tile_density(s, tile, q, y));
}

/* ae_cl_grid_pdf once the direction's pixel (x, y) is known. */
AE_CL_INLINE float ae_cl_grid_pdf_of_pixel(const ae_cl_sampler *s, const ae_cl_light_grid *g,
                                           uint cell, uint x, uint y) {
  return ae_cl_grid_pdf_of_tile_pixel(s, g, cell, ae_cl_tile_of(s, x, y), x, y);
}

/* What ae_light_grid_pdf computes (dir finite, non-zero). */
AE_CL_INLINE float ae_cl_grid_pdf(const ae_cl_sampler *s, const ae_cl_light_grid *g, uint cell,
                                  const float dir[3]) {
  uint x, y;
  ae_cl_world_dir_to_pixel(s, dir, &x, &y);
  return ae_cl_grid_pdf_of_pixel(s, g, cell, x, y);
}

/* ---- learning ----------------------------------------------------------- */

/* ae_cl_lg_hash (the learning rays' uniforms): shared_math.h. */

/* Learning ray k of a learning point drawn from `seed`, for the per-tile
   estimators: `tile` and `weight` are entry k of the host's ray list
   (ae_opencl_grid_buffers: ray_tiles, ray_weights). Same direction as
   ae_light_grid_learning_rays (within the direction bound). */
AE_CL_INLINE void ae_cl_learning_ray(const ae_cl_sampler *s, ulong seed, uint tile, float dir[3]) {
  ulong h = ae_cl_lg_hash(seed, tile);
  ae_cl_result smp;
  uint q;
  ae_cl_sample_in_tile(s, tile, (uint)(h >> 32), (uint)h, &smp, &q);
  dir[0] = smp.dir[0];
  dir[1] = smp.dir[1];
  dir[2] = smp.dir[2];
}

#ifndef AE_CL_NO_LEARNING
/* One ray's report (value = V * max(0, cos), clamped to [0, 1]): the same
   32.32 fixed-point increment as ae_light_grid_report, added atomically. */
AE_CL_INLINE void ae_cl_learn_report(__global ulong *acc, uint num_tiles, uint cell, uint tile,
                                     float weight, float value) {
  const ulong f = ae_cl_lg_report_units(weight, value);
  if (f)
    atom_add(acc + (ulong)cell * AE_CL_ACC_STRIDE(num_tiles) + 2 + tile, f);
}

/* Counts one learning point of `cell` with `rays` rays. */
AE_CL_INLINE void ae_cl_learn_point(__global ulong *acc, uint num_tiles, uint cell, uint rays) {
  __global ulong *a = acc + (ulong)cell * AE_CL_ACC_STRIDE(num_tiles);
  atom_add(a, (ulong)1);
  atom_add(a + 1, (ulong)rays);
}
#endif

#endif /* ADAPTENV_CL */
