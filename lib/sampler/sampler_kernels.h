/* The scalar kernels of the classical sampler, shared by the single-sample
   API (sampler.c), the scalar batch path and the SIMD batch paths' per-lane
   fallbacks (batch/batch*.c): one definition of the arithmetic, so that
   every path returns the same integers. Everything here is static inline;
   the library builds with -ffp-contract=off, so these are the same IEEE
   operations in every translation unit, whatever its target ISA. */
#ifndef AE_SAMPLER_KERNELS_H
#define AE_SAMPLER_KERNELS_H

#include "sampler/sampler_internal.h"

/* ae__u_ok, ae__u_bits, ae__u_pair, ae__remap, ae__unit and the constants:
   adaptenv/opencl/shared_math.h (shared with the device code). */

/* Checks and converts a caller's u pair (the single-sample entry points). */
static inline ae_status ae__read_u(const float u[2], uint32_t U[2], const char *function) {
  for (int i = 0; i < 2; ++i) {
    float v = u[i];
    if (!ae__u_ok(v))
      return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: u[%d] = %g is outside [0, 1]", function,
                             i, (double)v);
  }
  ae__u_pair(u[0], u[1], U);
  return AE_SUCCESS;
}

static inline double ae__tile_solid_angle(const ae_envmap *m, const ae__tile *t) {
  return ae__band_solid_angle(m->cos_edge[t->y0], m->cos_edge[t->y0 + t->h], t->w, m->width);
}

/* U (u_mix) and E (u_extra): the tile step's 40-bit uniform. */
static inline uint32_t ae__pick_tile(const ae__tables *s, uint32_t U, uint32_t E,
                                     uint32_t *rest) {
  const uint32_t *cdf = s->tile_cdf;
  uint64_t X = ae__u_scale(U, E, s->tile_total);
  uint32_t target = (uint32_t)(X >> 32);
  /* the guide narrows the search to its bucket's tiles: the same answer */
  const uint32_t g = U >> (32 - AE_TILE_GUIDE_BITS);
  uint32_t lo = s->tile_guide[g], hi = s->tile_guide[g + 1] + 1; /* cdf[lo] <= target < cdf[hi] */
  while (hi - lo > 1) {
    uint32_t mid = lo + (hi - lo) / 2;
    if (cdf[mid] <= target)
      lo = mid;
    else
      hi = mid;
  }
  *rest = ae__remap(X, cdf[lo], cdf[lo + 1] - cdf[lo]);
  return lo;
}

typedef struct {
  uint32_t x, y; /* tile-local pixel */
  uint64_t q;    /* its units */
  uint32_t ua, ub;
} ae__pick;

/* Picks a pixel inside the tile-local rectangle [x0,x1) x [y0,y1) whose units
   `units` are > 0: a row by its cumulative sums, then a column of that row.
   32-bit tables. */
static inline void ae__pick_pixel32(const ae__tables *s, const ae__tile *t, uint32_t x0, uint32_t y0,
                          uint32_t x1, uint32_t y1, uint32_t units, uint32_t U0, uint32_t U1,
                          ae__pick *out) {
  const int whole = x0 == 0 && y0 == 0 && x1 == t->w && y1 == t->h;
  const uint32_t *rows = s->row_cdf + t->row_offset;
  const uint32_t corner_a = ae__prefix(s, t, (int64_t)x1 - 1, (int64_t)y0 - 1);
  const uint32_t corner_b = ae__prefix(s, t, (int64_t)x0 - 1, (int64_t)y0 - 1);

  uint64_t X = (uint64_t)U0 * units;
  uint32_t target = (uint32_t)(X >> 32);
  uint32_t lo = y0, hi = y1 - 1; /* smallest y with R(y) > target */
  if (whole && s->row_guide) { /* the guide's bucket holds the answer */
    const uint32_t *gd =
        s->row_guide + (size_t)(t - s->tiles) * (AE_ROW_GUIDE + 1) + (U0 >> (32 - AE_ROW_GUIDE_BITS));
    lo = gd[0];
    hi = gd[1];
  }
  while (lo < hi) {
    uint32_t mid = lo + (hi - lo) / 2;
    uint32_t r = whole ? rows[mid]
                       : ae__prefix(s, t, (int64_t)x1 - 1, mid) -
                             ae__prefix(s, t, (int64_t)x0 - 1, mid) - corner_a + corner_b;
    if (r > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  const uint32_t y = lo;
  uint32_t below = 0;
  if (y > y0)
    below = whole ? rows[y - 1]
                  : ae__prefix(s, t, (int64_t)x1 - 1, (int64_t)y - 1) -
                        ae__prefix(s, t, (int64_t)x0 - 1, (int64_t)y - 1) - corner_a + corner_b;
  uint32_t at = whole ? rows[y]
                      : ae__prefix(s, t, (int64_t)x1 - 1, y) - ae__prefix(s, t, (int64_t)x0 - 1, y) -
                            corner_a + corner_b;
  const uint32_t row_units = at - below;
  out->ua = ae__remap(X, below, row_units);

  /* The column search below walks rows y - 1 and y one dependent load at a
     time, and with random tiles each of its first steps misses the cache:
     ask for the lines of its first three levels at once (every line of a
     row of up to 128 entries) so that the misses overlap. */
  {
    const uint32_t *row = s->table + t->offset + (uint64_t)y * t->w + x0;
    const uint64_t span = x1 - x0;
    for (uint32_t j = 0; j < 8; ++j) {
      __builtin_prefetch(row + (span * j >> 3));
      if (y)
        __builtin_prefetch(row - t->w + (span * j >> 3));
    }
  }
  /* Cumulative units of row y from column x0: C(x). */
  const uint32_t left = ae__prefix(s, t, (int64_t)x0 - 1, y) -
                        ae__prefix(s, t, (int64_t)x0 - 1, (int64_t)y - 1);
  X = (uint64_t)U1 * row_units;
  target = (uint32_t)(X >> 32);
  lo = x0;
  hi = x1 - 1;
  while (lo < hi) {
    uint32_t mid = lo + (hi - lo) / 2;
    uint32_t c = ae__prefix(s, t, mid, y) - ae__prefix(s, t, mid, (int64_t)y - 1) - left;
    if (c > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  const uint32_t x = lo;
  uint32_t cbelow = 0;
  if (x > x0)
    cbelow = ae__prefix(s, t, (int64_t)x - 1, y) - ae__prefix(s, t, (int64_t)x - 1, (int64_t)y - 1) -
             left;
  uint32_t cat = ae__prefix(s, t, x, y) - ae__prefix(s, t, x, (int64_t)y - 1) - left;
  out->x = x;
  out->y = y;
  out->q = cat - cbelow;
  out->ub = ae__remap(X, cbelow, out->q);
}


/* ---- 64-bit tables ----------------------------------------------------- */

/* X = U * n for n < 2^63 (a 96-bit product) as X >> 32 (< 2^63) and the low
   32 bits of X: the 64-bit counterpart of `X = (uint64_t)U * units`. */
static inline uint64_t ae__mul_hi64(uint32_t U, uint64_t n, uint32_t *lo) {
  const uint64_t a = (uint64_t)U * (uint32_t)n;
  const uint64_t b = (uint64_t)U * (n >> 32);
  *lo = (uint32_t)a;
  return b + (a >> 32);
}

/* ae__remap for 64-bit intervals: X = hi * 2^32 + lo fell in
   [lower, lower + width) * 2^32 (so hi - lower < width < 2^63); returns
   (X - lower * 2^32) / width, exactly, < 2^32. */
static inline uint32_t ae__remap64(uint64_t hi, uint32_t lo, uint64_t lower, uint64_t width) {
  const uint64_t d = hi - lower;
  if (d >> 32 == 0) /* the numerator fits 64 bits */
    return (uint32_t)(((d << 32) | lo) / width);
#if defined(__SIZEOF_INT128__)
  return (uint32_t)((((unsigned __int128)d << 32) | lo) / width);
#else
  uint64_t r = d; /* long division, one quotient bit at a time; r < width < 2^63 */
  uint32_t qt = 0;
  for (int k = 31; k >= 0; --k) {
    r = (r << 1) | ((lo >> k) & 1u);
    qt <<= 1;
    if (r >= width) {
      r -= width;
      qt |= 1u;
    }
  }
  return qt;
#endif
}

/* ae__pick_pixel32 on a 64-bit table: the same searches on 64-bit sums. The
   choices still come from 32-bit uniforms, as on a 32-bit table: each step
   resolves 2^-32 of the interval it splits (a tile, a row), which the
   tables' integers do not depend on. */
static inline void ae__pick_pixel64(const ae__tables *s, const ae__tile *t, uint32_t x0,
                                    uint32_t y0, uint32_t x1, uint32_t y1, uint64_t units,
                                    uint32_t U0, uint32_t U1, ae__pick *out) {
  const int whole = x0 == 0 && y0 == 0 && x1 == t->w && y1 == t->h;
  const uint64_t *rows = s->row_cdf64 + t->row_offset;
  const uint64_t corner_a = ae__prefix64(s, t, (int64_t)x1 - 1, (int64_t)y0 - 1);
  const uint64_t corner_b = ae__prefix64(s, t, (int64_t)x0 - 1, (int64_t)y0 - 1);

  uint32_t xlo;
  uint64_t target = ae__mul_hi64(U0, units, &xlo); /* < units */
  uint32_t lo = y0, hi = y1 - 1; /* smallest y with R(y) > target */
  while (lo < hi) {
    uint32_t mid = lo + (hi - lo) / 2;
    uint64_t r = whole ? rows[mid]
                       : ae__prefix64(s, t, (int64_t)x1 - 1, mid) -
                             ae__prefix64(s, t, (int64_t)x0 - 1, mid) - corner_a + corner_b;
    if (r > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  const uint32_t y = lo;
  uint64_t below = 0;
  if (y > y0)
    below = whole ? rows[y - 1]
                  : ae__prefix64(s, t, (int64_t)x1 - 1, (int64_t)y - 1) -
                        ae__prefix64(s, t, (int64_t)x0 - 1, (int64_t)y - 1) - corner_a +
                        corner_b;
  uint64_t at = whole ? rows[y]
                      : ae__prefix64(s, t, (int64_t)x1 - 1, y) -
                            ae__prefix64(s, t, (int64_t)x0 - 1, y) - corner_a + corner_b;
  const uint64_t row_units = at - below;
  out->ua = ae__remap64(target, xlo, below, row_units);

  /* Cumulative units of row y from column x0: C(x). */
  const uint64_t left = ae__prefix64(s, t, (int64_t)x0 - 1, y) -
                        ae__prefix64(s, t, (int64_t)x0 - 1, (int64_t)y - 1);
  target = ae__mul_hi64(U1, row_units, &xlo);
  lo = x0;
  hi = x1 - 1;
  while (lo < hi) {
    uint32_t mid = lo + (hi - lo) / 2;
    uint64_t c = ae__prefix64(s, t, mid, y) - ae__prefix64(s, t, mid, (int64_t)y - 1) - left;
    if (c > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  const uint32_t x = lo;
  uint64_t cbelow = 0;
  if (x > x0)
    cbelow = ae__prefix64(s, t, (int64_t)x - 1, y) -
             ae__prefix64(s, t, (int64_t)x - 1, (int64_t)y - 1) - left;
  uint64_t cat = ae__prefix64(s, t, x, y) - ae__prefix64(s, t, x, (int64_t)y - 1) - left;
  out->x = x;
  out->y = y;
  out->q = cat - cbelow;
  out->ub = ae__remap64(target, xlo, cbelow, out->q);
}

/* Either width (units: of the rectangle, > 0). */
static inline void ae__pick_pixel(const ae__tables *s, const ae__tile *t, uint32_t x0, uint32_t y0,
                                  uint32_t x1, uint32_t y1, uint64_t units, uint32_t U0,
                                  uint32_t U1, ae__pick *out) {
  if (s->wide)
    ae__pick_pixel64(s, t, x0, y0, x1, y1, units, U0, U1, out);
  else
    ae__pick_pixel32(s, t, x0, y0, x1, y1, (uint32_t)units, U0, U1, out);
}

static inline int ae__dir_in_pixel(const ae_envmap *m, const float dir[3], uint32_t x,
                                   uint32_t y) {
  uint32_t px, py;
  ae__world_dir_to_pixel(m, dir, &px, &py);
  return px == x && py == y;
}

/* Direction inside pixel (x, y). If float rounding puts it in a neighbouring
   pixel (a direction on a pixel edge), it moves to the pixel centre, so that
   the pdf of the returned direction is always the pdf of the pixel chosen.
   A pixel can be narrower than the spacing of float directions (the pole rows
   of a rotated map wider than about 16k pixels: 4e-8 rad across); then the
   centre may round out too, and other points along the pixel are tried, in a
   fixed order, until one's float direction lies inside. */
static inline void ae__pixel_direction(const ae_envmap *m, uint32_t x, uint32_t y, uint32_t ua,
                                       uint32_t ub, float out[3]) {
  const double a = ae__unit(ua), b = ae__unit(ub);
  ae__pixel_point_dir(m, x, y, a, b, out);
  /* the check's two atan2 only near an edge or a pole */
  if (ae__point_clear_of_edges(m->cos_edge[y], m->cos_edge[y + 1], m->width, a, b) ||
      ae__dir_in_pixel(m, out, x, y))
    return;
  for (int k = 0; k < 64; ++k) {
    /* a: 0.5, then outwards in steps of 1/64; b: centre, then quarters. */
    int step = (k + 1) / 2 * (k % 2 ? 1 : -1);
    double pa = 0.5 + step / 64.0;
    for (int j = 0; j < 3; ++j) {
      double pb = j == 0 ? 0.5 : (j == 1 ? 0.25 : 0.75);
      if (pa <= 0.0 || pa >= 1.0)
        continue;
      ae__pixel_point_dir(m, x, y, pa, pb, out);
      if (ae__dir_in_pixel(m, out, x, y))
        return;
    }
  }
  ae__pixel_point_dir(m, x, y, 0.5, 0.5, out);
}

/* Units (< 2^63 on either width) as a double: the signed conversion is one
   instruction, and exact below 2^53 (32-bit tables: the values of before). */
static inline double ae__units_d(uint64_t q) { return (double)(int64_t)q; }

static inline double ae__pixel_probability_of(const ae__tables *s, uint32_t tile, uint64_t q) {
  const ae__tile *t = &s->tiles[tile];
  return ae__pixel_prob(s->tile_cdf[tile + 1] - s->tile_cdf[tile], s->tile_total,
                        ae__units_d(q), ae__units_d(t->units));
}

/* Uniform direction over the band of rows [y0, y1) and columns [x0, x1) of a
   constant map (uniform in solid angle). The pixel is the one the continuous
   position falls in; as in ae__pixel_direction, a direction that float
   rounding moves out of it goes to the pixel centre, so the returned pixel
   and tile always contain the returned direction. */
static inline void ae__band_sample(const ae__tables *s, uint32_t x0, uint32_t y0, uint32_t x1,
                           uint32_t y1, const uint32_t U[2], ae_sample *out) {
  const ae_envmap *m = s->map;
  uint32_t x, y;
  double a, b;
  ae__band_point(m->cos_edge, x0, y0, x1, y1, U[0], U[1], &x, &y, &a, &b);
  ae__pixel_point_dir(m, x, y, a, b, out->direction);
  uint32_t px, py;
  ae__world_dir_to_pixel(m, out->direction, &px, &py);
  if (px != x || py != y)
    ae__pixel_point_dir(m, x, y, 0.5, 0.5, out->direction);
  out->pixel_x = x;
  out->pixel_y = y;
  out->tile = ae__tile_of(s, x, y);
}


/* The whole of ae_sampler_sample after its argument checks. */
static inline void ae__sample_bits(const ae_sampler *s, uint32_t U0, uint32_t U1,
                                   ae_sample *out) {
  const ae__tables *tb = &s->tables;
  const ae_envmap *m = tb->map;
  if (tb->constant) {
    const uint32_t U[2] = {U0, U1};
    ae__band_sample(tb, 0, 0, m->width, m->height, U, out);
    out->pdf = (float)AE_INV_4PI;
    return;
  }
  uint32_t rest;
  uint32_t tile = ae__pick_tile(tb, U0, ae__u_extra(U1), &rest);
  const ae__tile *t = &tb->tiles[tile];
  ae__pick p;
  ae__pick_pixel(tb, t, 0, 0, t->w, t->h, t->units, rest, U1, &p);
  uint32_t x = t->x0 + p.x, y = t->y0 + p.y;
  ae__pixel_direction(m, x, y, p.ua, p.ub, out->direction);
  out->pdf = (float)(ae__pixel_probability_of(tb, tile, p.q) / m->row_omega[y]);
  out->tile = tile;
  out->pixel_x = x;
  out->pixel_y = y;
}

/* Units of tile-local pixel (lx, ly) of a tile with units, through its pdf
   lookup record (32-bit tables): ae__rect_units' integer from the pixel's
   own prefix-sum entries. */
static inline uint32_t ae__pdf_lookup_units(const ae__tables *tb, const ae__pdf_tile *pt,
                                            uint32_t lx, uint32_t ly) {
  const uint32_t w = pt->w;
  const uint32_t *e = tb->table + pt->offset + (uint64_t)ly * w + lx;
  uint32_t q = e[0]; /* inclusive prefix sums: wrapping arithmetic is exact */
  if (lx)
    q -= e[-1];
  if (ly) {
    q -= e[-(int64_t)w];
    if (lx)
      q += e[-(int64_t)w - 1];
  }
  return q;
}

/* The whole of ae_sampler_pdf after its argument checks (dir finite, non-zero). */
static inline float ae__pdf_of(const ae_sampler *s, const float dir[3]) {
  const ae__tables *tb = &s->tables;
  if (tb->constant)
    return (float)AE_INV_4PI;
  const ae_envmap *m = tb->map;
  uint32_t x, y;
  ae__world_dir_to_pixel(m, dir, &x, &y);
  if (s->pdf_tiles) { /* the same integers and operations from the lookups */
    const ae__pdf_col c = s->pdf_cols[x];
    const ae__pdf_row r = s->pdf_rows[y];
    const ae__pdf_tile *pt = &s->pdf_tiles[r.tile + c.tile];
    if (!(pt->units > 0.0))
      return 0.0f;
    const uint32_t q = ae__pdf_lookup_units(tb, pt, c.local, r.local);
    return (float)(pt->tile_p * ((double)q / pt->units) / r.omega);
  }
  uint32_t tile = ae__tile_of(tb, x, y);
  const ae__tile *t = &tb->tiles[tile];
  if (t->units == 0)
    return 0.0f;
  uint32_t lx = x - t->x0, ly = y - t->y0;
  uint64_t q = ae__rect_units(tb, t, lx, ly, lx + 1, ly + 1);
  return (float)(ae__pixel_probability_of(tb, tile, q) / m->row_omega[y]);
}

#endif
