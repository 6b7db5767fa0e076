/* The per-pixel loops of the SAT build (tile_table.c), one set per ISA, and
   the build steps the 32-bit and 64-bit builds share. Every set computes the
   same integers as the scalar one, bit for bit: the same IEEE operations (no
   fused multiply-add) and exact integer arithmetic. */
#ifndef AE_SAT_KERNELS_H
#define AE_SAT_KERNELS_H

#include "tables/quantize.h"
#include "tables/tables.h"

/* The small-weight flag of a packed entry of the cumulative pass. */
#define AE_CUM_SMALL (1ull << 48)

/* The cumulative pass's packed entry of a fixed-point weight f (<= 2^40):
   AE_CUM_SMALL for 0 < f < small, else f. */
static inline uint64_t ae__cum_entry(uint64_t f, uint64_t small) {
  return f != 0 && f < small ? AE_CUM_SMALL : f;
}

/* ae__to_fixed where w * scale < 2^52, else 0: a weight above the maximum
   the scale was made for gives a value the caller throws away. */
static inline uint64_t ae__to_fixed_row(double w, double scale) {
  return w * scale < 0x1p52 ? ae__to_fixed(w, scale) : 0;
}

typedef struct ae__sat_kernels {
  /* out[x] = bits of the importance weight of pixel x of a row of w pixels
     (channels 1 or 3) times omega; returns the largest of max_in and them. */
  double (*weights_row)(const float *px, uint32_t w, uint32_t channels, const double coeff[3],
                        double omega, uint64_t *out, double max_in);
  /* As weights_row, but out[x] = ae__to_fixed(the weight, scale), *total
     += their sum, *min_positive = the smallest of it and the positive ones:
     where the largest weight (the return value) has fixed scale `scale`;
     else they are to be thrown away. */
  double (*weights_fixed_row)(const float *px, uint32_t w, uint32_t channels,
                              const double coeff[3], double omega, double scale,
                              uint64_t *out, double max_in, uint64_t *total,
                              uint64_t *min_positive);
  /* The sum of the f[k] with 0 < f[k] < small; *count how many there are. */
  uint64_t (*small_sum)(const uint64_t *f, uint32_t n, uint64_t small, uint32_t *count);
  /* A tile's table by the cumulative rule (quantize.h) from its w x h
     fixed-point weights f, those with 0 < f < small (none for small 0) held
     to one unit: q = the inclusive 2D prefix sums, rows[y] = the last
     column; s where the pass stands (all 0 before), advanced past the
     tile. */
  void (*cum_tile)(const uint64_t *f, uint32_t w, uint32_t h, const ae__cum_rule *r,
                   uint64_t small, uint32_t *q, uint32_t *rows, ae__cum_state *s);
} ae__sat_kernels;

extern const ae__sat_kernels ae__sat_kernels_avx2;
extern const ae__sat_kernels ae__sat_kernels_avx512;

/* The 32-bit build with the given loops, and the 64-bit one
   (tile_table_wide.c; scalar, sets t->wide); map, tile counts and tiles'
   storage are set. A constant map has no table: the 32-bit build handles it. */
ae_status ae__build_tables(ae__tables *t, uint32_t num_threads, const ae__sat_kernels *k);
ae_status ae__build_tables_wide(ae__tables *t, uint32_t num_threads);

/* Steps both builds share (tile_table.c). Tiles' rectangles and table
   offsets, and the table sizes, from the map and tile counts: */
void ae__layout_tiles(ae__tables *t);
/* Drops the storage of tiles without energy (never sampled) from *table,
   whose entries are entry_bytes wide, and shrinks it: */
void ae__compact_tables(ae__tables *t, void **table, size_t entry_bytes);
/* The tile CDF from the tiles' energies: */
ae_status ae__build_tile_cdf(ae__tables *t);
/* One row of importance weights (their double bits in out) times omega;
   returns the largest of max_in and them (the scalar weights_row): */
double ae__weights_row_scalar(const float *px, uint32_t w, uint32_t channels,
                              const double coeff[3], double omega, uint64_t *out,
                              double max_in);

#endif
