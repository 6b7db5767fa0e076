/* Building the tile-local integer summed-area tables (docs/design.md §2): one
   pass over the map's pixels, the rest inside a per-worker tile buffer. */
#include "common/memory.h"
#include "common/parallel.h"
#include "tables/quantize.h"
#include "common/cpu_features.h"
#include "tables/sat_kernels.h"

#include <stdlib.h>
#include <string.h>

typedef struct {
  ae__tables *tb;
  uint64_t **scratch; /* per worker: one tile of fixed-point weights */
  const ae__sat_kernels *k;
} build_job;

/* ---- the scalar kernels (the reference; see sat_kernels.h) ---- */

double ae__weights_row_scalar(const float *px, uint32_t w, uint32_t channels,
                                    const double coeff[3], double omega, uint64_t *row,
                                    double max) {
  if (channels == 1) {
    for (uint32_t x = 0; x < w; ++x) {
      double v = (double)px[x] * omega;
      memcpy(&row[x], &v, sizeof v);
      max = v > max ? v : max;
    }
  } else {
    for (uint32_t x = 0; x < w; ++x) {
      double v = ae__importance3(coeff, px + (size_t)x * 3) * omega;
      memcpy(&row[x], &v, sizeof v);
      max = v > max ? v : max;
    }
  }
  return max;
}

static double weights_fixed_row_scalar(const float *px, uint32_t w, uint32_t channels,
                                       const double coeff[3], double omega, double scale,
                                       uint64_t *row, double max, uint64_t *total,
                                       uint64_t *min_positive) {
  uint64_t t = 0, m = *min_positive;
  for (uint32_t x = 0; x < w; ++x) {
    const double v = channels == 1 ? (double)px[x] * omega
                                   : ae__importance3(coeff, px + (size_t)x * 3) * omega;
    max = v > max ? v : max;
    const uint64_t r = ae__to_fixed_row(v, scale);
    row[x] = r;
    t += r;
    m = r != 0 && r < m ? r : m;
  }
  *total += t;
  *min_positive = m;
  return max;
}

static uint64_t small_sum_scalar(const uint64_t *f, uint32_t n, uint64_t small,
                                 uint32_t *count) {
  uint64_t sum = 0;
  uint32_t c = 0;
  for (uint32_t k = 0; k < n; ++k) {
    const int flag = f[k] != 0 && f[k] < small;
    c += (uint32_t)flag;
    sum += flag ? f[k] : 0;
  }
  *count = c;
  return sum;
}

static void cum_tile_scalar(const uint64_t *g, uint32_t w, uint32_t h, const ae__cum_rule *r,
                            uint64_t small, uint32_t *q, uint32_t *rows, ae__cum_state *s) {
  uint64_t sum = s->sum;
  uint32_t flagged = s->small, units = s->units;
  for (uint32_t y = 0; y < h; ++y) {
    const uint64_t *gr = g + (size_t)y * w;
    uint32_t *out = q + (size_t)y * w;
    const uint32_t start = units;
    for (uint32_t x = 0; x < w; ++x) {
      const uint64_t e = ae__cum_entry(gr[x], small);
      sum += e & (AE_CUM_SMALL - 1);
      flagged += (uint32_t)(e >> 48);
      units = ae__cum_units(r, sum, flagged);
      out[x] = units - start + (y ? out[x - (size_t)w] : 0u);
    }
    rows[y] = out[w - 1];
  }
  s->sum = sum;
  s->small = flagged;
  s->units = units;
}

static const ae__sat_kernels sat_kernels_scalar = {
    ae__weights_row_scalar, weights_fixed_row_scalar, small_sum_scalar,
    cum_tile_scalar};

static void build_tile(void *context, uint32_t index, uint32_t worker) {
  build_job *job = (build_job *)context;
  ae__tables *tb = job->tb;
  const ae_envmap *m = tb->map;
  ae__tile *t = &tb->tiles[index];
  uint64_t *f = job->scratch[worker];
  const uint32_t n = t->w * t->h;

  const ae__sat_kernels *K = job->k;
  /* Row by row while the row is in cache: the weights, their maximum, and
     their fixed point at the scale of the maximum so far. When that scale
     moves, the rows done are made again from the pixels, up to n pixels in
     all; past that, the whole tile once more at the end. The row of larger
     solid angle first (towards the equator), where the maximum usually is. */
  const uint32_t bits = ae__fixed_bits(n), w = t->w, h = t->h;
  const int down = m->row_omega[t->y0] >= m->row_omega[t->y0 + h - 1];
  double max = 0.0, scale = ae__fixed_scale(0.0, bits);
  uint64_t total = 0, low = UINT64_MAX, again = n;
  int packed = 1;
  for (uint32_t i = 0; i < h; ++i) {
    const uint32_t y = down ? i : h - 1 - i;
    const float *px = ae__pixel(m, t->x0, t->y0 + y);
    const double omega = m->row_omega[t->y0 + y], before = max;
    if (!packed) {
      max = K->weights_row(px, w, m->channels, m->coeff, omega, f + (size_t)y * w, max);
      continue;
    }
    max = K->weights_fixed_row(px, w, m->channels, m->coeff, omega, scale, f + (size_t)y * w,
                               max, &total, &low);
    if (max == before)
      continue;
    const double s = ae__fixed_scale(max, bits);
    if (s == scale)
      continue;
    scale = s;
    /* the rows done before, unless they are all 0 (0 at any scale), and this one */
    uint32_t first = y, count = 1;
    if (before > 0.0) {
      if ((uint64_t)i * w > again) {
        packed = 0;
        continue;
      }
      again -= (uint64_t)i * w;
      first = down ? 0 : y;
      count = i + 1;
    }
    total = 0;
    low = UINT64_MAX;
    for (uint32_t r = first; r < first + count; ++r)
      (void)K->weights_fixed_row(ae__pixel(m, t->x0, t->y0 + r), w, m->channels, m->coeff,
                                 m->row_omega[t->y0 + r], scale, f + (size_t)r * w, 0.0,
                                 &total, &low);
  }
  uint32_t *q = tb->table + t->offset;
  uint32_t *rows = tb->row_cdf + t->row_offset;
  if (!(max > 0.0)) {
    t->units = 0;
    t->energy = 0.0;
    memset(rows, 0, sizeof(uint32_t) * t->h);
    return;
  }
  if (!packed) {
    scale = ae__fixed_scale(max, bits);
    total = 0;
    low = UINT64_MAX;
    for (uint32_t r = 0; r < h; ++r)
      (void)K->weights_fixed_row(ae__pixel(m, t->x0, t->y0 + r), w, m->channels, m->coeff,
                                 m->row_omega[t->y0 + r], scale, f + (size_t)r * w, 0.0,
                                 &total, &low);
  }
  /* The small weights: below min(ceil(F / (2^32 - 1 - n)), m), m the
     largest f; the smallest positive f says whether there are any. */
  const uint64_t top = ae__to_fixed(max, scale);
  const uint64_t c = ae__cum_small(n, total);
  uint64_t small = c < top ? c : top;
  uint32_t count = 0;
  uint64_t shared = total; /* F': the weights that are not small */
  if (low < small)
    shared -= K->small_sum(f, n, small, &count);
  else
    small = 0; /* none: the pass without the test */
  /* E_t from the exact integer sum, so it does not depend on summation order. */
  t->energy = (double)total / scale;
  /* One pass of the cumulative rule: the inclusive 2D prefix sums directly. */
  const ae__cum_rule rule = ae__cum_rule_make(shared, count);
  ae__cum_state state = {0, 0, 0};
  K->cum_tile(f, t->w, t->h, &rule, small, q, rows, &state);
  t->units = state.units; /* 2^32 - 1 */
}

void ae__layout_tiles(ae__tables *tb) {
  const ae_envmap *m = tb->map;
  uint64_t offset = 0, row_offset = 0;
  for (uint32_t r = 0; r < tb->tile_rows; ++r) {
    uint32_t y0 = (uint32_t)((uint64_t)r * m->height / tb->tile_rows);
    uint32_t y1 = (uint32_t)((uint64_t)(r + 1) * m->height / tb->tile_rows);
    for (uint32_t c = 0; c < tb->tile_cols; ++c) {
      uint32_t x0 = (uint32_t)((uint64_t)c * m->width / tb->tile_cols);
      uint32_t x1 = (uint32_t)((uint64_t)(c + 1) * m->width / tb->tile_cols);
      ae__tile *t = &tb->tiles[r * tb->tile_cols + c];
      t->x0 = x0;
      t->y0 = y0;
      t->w = x1 - x0;
      t->h = y1 - y0;
      t->offset = offset;
      t->row_offset = row_offset;
      offset += (uint64_t)t->w * t->h;
      row_offset += t->h;
    }
  }
  tb->table_entries = (size_t)offset;
  tb->row_entries = (size_t)row_offset;
}

void ae__compact_tables(ae__tables *tb, void **table, size_t entry_bytes) {
  uint8_t *base = (uint8_t *)*table;
  uint64_t dst = 0;
  for (uint32_t i = 0; i < tb->num_tiles; ++i) {
    ae__tile *t = &tb->tiles[i];
    if (t->units == 0) {
      t->offset = AE_NO_TABLE;
      continue;
    }
    uint64_t n = (uint64_t)t->w * t->h;
    if (dst != t->offset)
      memmove(base + dst * entry_bytes, base + t->offset * entry_bytes, entry_bytes * n);
    t->offset = dst;
    dst += n;
  }
  if (dst != tb->table_entries) {
    void *shrunk = realloc(base, entry_bytes * (dst ? dst : 1));
    if (shrunk)
      *table = shrunk;
    tb->table_entries = (size_t)dst;
  }
}

ae_status ae__build_tile_cdf(ae__tables *tb) {
  double *energy = (double *)malloc(sizeof(double) * tb->num_tiles);
  uint32_t *units = (uint32_t *)malloc(sizeof(uint32_t) * tb->num_tiles);
  if (!energy || !units) {
    free(energy);
    free(units);
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_sampler_create: out of memory");
  }
  double total = 0.0;
  for (uint32_t i = 0; i < tb->num_tiles; ++i) {
    energy[i] = tb->tiles[i].energy;
    total += energy[i];
  }
  uint32_t sum = 0;
  ae_status st = ae__quantize_weights(energy, tb->num_tiles, units, &sum);
  if (st == AE_SUCCESS) {
    tb->tile_cdf[0] = 0;
    for (uint32_t i = 0; i < tb->num_tiles; ++i)
      tb->tile_cdf[i + 1] = tb->tile_cdf[i] + units[i];
    tb->tile_total = sum;
    tb->total_energy = total;
    /* the guide: each bucket's smallest uniform (and the largest uniform at
       the end), its target's tile by the plain search */
    const uint32_t n = 1u << AE_TILE_GUIDE_BITS;
    for (uint32_t g = 0; g <= n; ++g) {
      const uint32_t U = g < n ? g << (32 - AE_TILE_GUIDE_BITS) : UINT32_MAX;
      const uint32_t target = (uint32_t)(((uint64_t)U * sum) >> 32);
      uint32_t lo = 0, hi = tb->num_tiles; /* cdf[lo] <= target < cdf[hi] */
      while (hi - lo > 1) {
        uint32_t mid = lo + (hi - lo) / 2;
        if (tb->tile_cdf[mid] <= target)
          lo = mid;
        else
          hi = mid;
      }
      tb->tile_guide[g] = lo;
    }
  }
  free(energy);
  free(units);
  return st;
}

ae_status ae__build_tables(ae__tables *tb, uint32_t num_threads, const ae__sat_kernels *k) {
  const ae_envmap *m = tb->map;
  uint64_t largest = 0;
  for (uint32_t i = 0; i < tb->num_tiles; ++i) {
    uint64_t n = (uint64_t)tb->tiles[i].w * tb->tiles[i].h;
    if (n > largest)
      largest = n;
  }
  if (largest > AE_MAX_QUANTIZE_COUNT)
    return ae_report_error(AE_ERROR_TOO_LARGE,
                           "ae_sampler_create: a tile of %llu pixels exceeds 2^31 pixels; use "
                           "more tiles",
                           (unsigned long long)largest);

  if (m->info.is_constant) {
    /* Uniform over the sphere: no table at all. */
    tb->constant = 1;
    double value = ae__importance(m, m->pixels);
    for (uint32_t i = 0; i < tb->num_tiles; ++i) {
      ae__tile *t = &tb->tiles[i];
      t->offset = AE_NO_TABLE;
      t->energy =
          ae__band_energy(value, m->cos_edge[t->y0], m->cos_edge[t->y0 + t->h], t->w, m->width);
    }
    tb->table_entries = 0;
    tb->row_entries = 0;
    return ae__build_tile_cdf(tb);
  }

  tb->table = (uint32_t *)ae__alloc_large(sizeof(uint32_t) * tb->table_entries);
  tb->row_cdf = (uint32_t *)malloc(sizeof(uint32_t) * tb->row_entries);
  uint32_t workers = ae__parallel_workers(num_threads, tb->num_tiles);
  uint64_t **scratch = (uint64_t **)calloc(workers, sizeof(uint64_t *));
  int ok = tb->table && tb->row_cdf && scratch;
  for (uint32_t w = 0; ok && w < workers; ++w)
    ok = (scratch[w] = (uint64_t *)malloc(sizeof(uint64_t) * largest)) != NULL;
  if (ok) {
    build_job job = {tb, scratch, k};
    ae__parallel_for(workers, tb->num_tiles, build_tile, &job);
  }
  for (uint32_t w = 0; scratch && w < workers; ++w)
    free(scratch[w]);
  free(scratch);
  if (!ok)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "ae_sampler_create: out of memory for a %zu-entry table",
                           tb->table_entries);
  void *table = tb->table;
  ae__compact_tables(tb, &table, sizeof(uint32_t));
  tb->table = (uint32_t *)table;
  /* the row guide: each bucket's smallest uniform's row by the plain search
     (smallest y with rows[y] > target); tiles without energy are never
     searched */
  tb->row_guide = (uint32_t *)calloc((size_t)tb->num_tiles * (AE_ROW_GUIDE + 1), sizeof(uint32_t));
  if (!tb->row_guide)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_sampler_create: out of memory");
  for (uint32_t i = 0; i < tb->num_tiles; ++i) {
    const ae__tile *t = &tb->tiles[i];
    if (t->units == 0)
      continue;
    const uint32_t *rows = tb->row_cdf + t->row_offset;
    for (uint32_t g = 0; g <= AE_ROW_GUIDE; ++g) {
      const uint32_t U = g < AE_ROW_GUIDE ? g << (32 - AE_ROW_GUIDE_BITS) : UINT32_MAX;
      const uint32_t target = (uint32_t)(((uint64_t)U * (uint32_t)t->units) >> 32);
      uint32_t lo = 0, hi = t->h - 1;
      while (lo < hi) {
        uint32_t mid = lo + (hi - lo) / 2;
        if (rows[mid] > target)
          hi = mid;
        else
          lo = mid + 1;
      }
      tb->row_guide[(size_t)i * (AE_ROW_GUIDE + 1) + g] = lo;
    }
  }
  return ae__build_tile_cdf(tb);
}

void ae__tables_release(ae__tables *tb) {
  free(tb->tiles);
  free(tb->tile_cdf);
  free(tb->table);
  free(tb->row_cdf);
  free(tb->row_guide);
  free(tb->table64);
  free(tb->row_cdf64);
  memset(tb, 0, sizeof *tb);
}

static const ae__sat_kernels *sat_kernels_for(ae_isa isa) {
#if AE_HAVE_X86_KERNELS
  if (isa == AE_ISA_AVX2)
    return &ae__sat_kernels_avx2;
  if (isa == AE_ISA_AVX512)
    return &ae__sat_kernels_avx512;
#endif
  (void)isa;
  return &sat_kernels_scalar;
}

ae_status ae__tables_build(ae__tables *tb, const ae_envmap *map, uint32_t rows, uint32_t cols,
                           uint32_t table_bits, uint32_t num_threads, ae_isa isa) {
  tb->map = map;
  tb->tile_rows = rows;
  tb->tile_cols = cols;
  tb->num_tiles = rows * cols;
  tb->tiles = (ae__tile *)calloc(tb->num_tiles, sizeof(ae__tile));
  tb->tile_cdf = (uint32_t *)malloc(sizeof(uint32_t) * ((size_t)tb->num_tiles + 1));
  if (!tb->tiles || !tb->tile_cdf)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_sampler_create: out of memory for tiles");
  ae__layout_tiles(tb);
  /* A constant map has no table, whatever its width. */
  if (table_bits == 64 && !map->info.is_constant)
    return ae__build_tables_wide(tb, num_threads);
  return ae__build_tables(tb, num_threads, sat_kernels_for(isa));
}
