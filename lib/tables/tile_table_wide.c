/* The tile-local summed-area tables with 64-bit entries
   (ae_sampler_config.table_bits = 64).

   Why no quantization step: the 32-bit build first turns a tile's weights
   into exact fixed point, f = round(w * 2^(bits - e)) with 2^e just above
   the tile's largest weight (quantize.h), and then has to squeeze those
   integers onto a 2^32 budget, where a pixel 1e-8 of its tile's total keeps
   only a few units. With 64-bit entries the fixed-point integers themselves
   fit: bits = 62 - ceil(log2 n) for an n-pixel tile bounds each f by 2^bits
   and their sum by n * 2^bits <= 2^62, so every inclusive prefix sum and
   every four-corner difference is exact in uint64, and the sampler's
   searches can form U * Q_t (< 2^94) from two 64-bit products. So q = f:
   - nothing else to round, so the table is as precise as the fixed point,
     which here gets up to 51 bits (ae__to_fixed is exact for
     w * scale < 2^52) instead of the 32-bit build's 40 (AE_FIXED_BITS: its
     quantization kernels, SIMD and OpenCL, are written for f < 2^41);
   - ae__to_fixed gives every positive weight at least 1, so pdf > 0
     wherever the importance is > 0;
   - each f depends only on its own weight and the tile's maximum (a power
     of two: exact scaling), never on summation order or threads, and the
     integer sums are exact, so the table and E_t = Q_t / scale are the same
     on every run and thread count.
   The tile CDF is built by tile_table.c's rule (32-bit units from the
   tiles' energies E_t, which agree with the 32-bit build's to about 2^-40),
   so the tiles are chosen as on a 32-bit sampler of the same map.

   The weights, layout, compaction and tile CDF are tile_table.c's own
   steps. */
#include "common/memory.h"
#include "common/parallel.h"
#include "tables/sat_kernels.h"

#include <stdlib.h>
#include <string.h>

/* Fixed-point bits of an n-pixel tile: n * 2^bits <= 2^62, at most 51. */
static uint32_t wide_bits(uint64_t n) {
  uint32_t log2n = 0;
  while (log2n < 62 && (1ull << log2n) < n)
    ++log2n;
  uint32_t room = 62u - log2n;
  return room < 51u ? room : 51u;
}

static void wide_tile(void *context, uint32_t index, uint32_t worker) {
  (void)worker;
  ae__tables *tb = (ae__tables *)context;
  const ae_envmap *m = tb->map;
  ae__tile *t = &tb->tiles[index];
  uint64_t *f = tb->table64 + t->offset; /* the weights' double bits first, then f, then sums */
  uint64_t *rows = tb->row_cdf64 + t->row_offset;
  const uint32_t w = t->w, n = t->w * t->h;

  /* Weights exactly as tile_table.c computes them, parked as their bits in
     the tile's own table, and their maximum. */
  double max = 0.0;
  for (uint32_t y = 0; y < t->h; ++y)
    max = ae__weights_row_scalar(ae__pixel(m, t->x0, t->y0 + y), w, m->channels, m->coeff,
                                 m->row_omega[t->y0 + y], f + (size_t)y * w, max);
  if (!(max > 0.0)) {
    t->units = 0;
    t->energy = 0.0;
    memset(rows, 0, sizeof(uint64_t) * t->h);
    return;
  }
  const double scale = ae__fixed_scale(max, wide_bits(n));
  /* q = f, then inclusive 2D prefix sums, row by row, in place. */
  uint64_t total = 0;
  for (uint32_t y = 0; y < t->h; ++y) {
    uint64_t *row = f + (size_t)y * w;
    const uint64_t *above = y ? row - w : NULL;
    uint64_t run = 0;
    for (uint32_t x = 0; x < w; ++x) {
      double v;
      memcpy(&v, &row[x], sizeof v);
      run += ae__to_fixed(v, scale);
      row[x] = above ? run + above[x] : run;
    }
    total += run;
    rows[y] = row[w - 1];
  }
  t->units = total;
  /* E_t from the exact integer sum, as in tile_table.c. */
  t->energy = (double)total / scale;
}

ae_status ae__build_tables_wide(ae__tables *tb, uint32_t num_threads) {
  for (uint32_t i = 0; i < tb->num_tiles; ++i)
    if ((uint64_t)tb->tiles[i].w * tb->tiles[i].h > AE_MAX_QUANTIZE_COUNT)
      return ae_report_error(AE_ERROR_TOO_LARGE,
                             "ae_sampler_create: a tile of %llu pixels exceeds 2^31 pixels; use "
                             "more tiles",
                             (unsigned long long)tb->tiles[i].w * tb->tiles[i].h);
  tb->wide = 1;
  if (tb->table_entries > SIZE_MAX / sizeof(uint64_t))
    return ae_report_error(AE_ERROR_TOO_LARGE, "ae_sampler_create: a %zu-entry table is too large",
                           tb->table_entries);
  tb->table64 = (uint64_t *)ae__alloc_large(sizeof(uint64_t) * tb->table_entries);
  tb->row_cdf64 = (uint64_t *)malloc(sizeof(uint64_t) * tb->row_entries);
  if (!tb->table64 || !tb->row_cdf64)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "ae_sampler_create: out of memory for a %zu-entry 64-bit table "
                           "(%zu bytes)",
                           tb->table_entries, sizeof(uint64_t) * tb->table_entries);
  ae__parallel_for(ae__parallel_workers(num_threads, tb->num_tiles), tb->num_tiles, wide_tile,
                   tb);
  void *table = tb->table64;
  ae__compact_tables(tb, &table, sizeof(uint64_t));
  tb->table64 = (uint64_t *)table;
  return ae__build_tile_cdf(tb);
}
