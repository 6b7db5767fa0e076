/* The classical sampler's internals: tiles, their tables, the tile CDF. */
#ifndef AE_SAMPLER_INTERNAL_H
#define AE_SAMPLER_INTERNAL_H

#include <adaptenv/sampler.h>
#include <stddef.h>

#include "map/envmap_internal.h"
/* Constants and device buffer layouts shared with the OpenCL code. */
#include <adaptenv/opencl/shared_math.h>

#define AE_NO_TABLE UINT64_MAX

typedef struct ae_tile {
  uint32_t x0, y0, w, h;
  uint64_t units;      /* Q_t, 0 for a tile without energy (< 2^32 in a 32-bit table) */
  uint64_t offset;     /* first entry of the tile's prefix-sum table, or AE_NO_TABLE */
  uint64_t row_offset; /* first entry of its cumulative row sums */
  double energy;       /* E_t */
} ae_tile;

/* The SIMD kernels (32-bit tables only) gather a tile's units as the 32-bit
   word at offsetof(ae_tile, units): the low half on the little-endian CPUs
   they run on, which holds all of Q_t there. */
_Static_assert(offsetof(ae_tile, units) % 8 == 0 && sizeof(ae_tile) % 8 == 0,
               "ae_tile layout read by 32-bit gathers");

struct ae_sampler {
  const ae_envmap *map;
  uint32_t tile_rows, tile_cols, num_tiles;
  ae_tile *tiles;
  uint32_t *tile_cdf;  /* num_tiles + 1 entries, tile_cdf[num_tiles] = tile_total */
  uint32_t tile_total;
  uint32_t *table;     /* tile-major, row-major inside a tile: inclusive 2D prefix sums */
  uint32_t *row_cdf;   /* per tile, inclusive cumulative row sums (the last column) */
  size_t table_entries, row_entries;
  int constant;        /* no table: uniform sphere */
  int wide;            /* 64-bit tables (table_bits 64, not constant): table and row_cdf
                          are NULL, table64 and row_cdf64 hold the entries */
  uint64_t *table64;   /* as table, 64-bit entries */
  uint64_t *row_cdf64; /* as row_cdf, 64-bit entries */
  double total_energy;
  ae_sampler_info info;
};

/* Builds tiles, tables and the tile CDF of a sampler whose map and tile
   counts are set. */
ae_status ae__build_tables(ae_sampler *s, uint32_t num_threads);
/* The same with 64-bit entries (tile_table_wide.c); sets s->wide. A constant
   map has no table: use ae__build_tables for it. */
ae_status ae__build_tables_wide(ae_sampler *s, uint32_t num_threads);

/* Steps both builds share (tile_table.c). Tiles' rectangles and table
   offsets, and the table sizes, from the map and tile counts: */
void ae__layout_tiles(ae_sampler *s);
/* Drops the storage of tiles without energy (never sampled) from *table,
   whose entries are entry_bytes wide, and shrinks it: */
void ae__compact_tables(ae_sampler *s, void **table, size_t entry_bytes);
/* The tile CDF from the tiles' energies: */
ae_status ae__build_tile_cdf(ae_sampler *s);
/* One row of importance weights (their double bits in out) times omega;
   returns the largest of max_in and them (sat_kernels.h, scalar): */
double ae__weights_row_scalar(const float *px, uint32_t w, uint32_t channels,
                              const double coeff[3], double omega, uint64_t *out,
                              double max_in);

/* Tile index of a pixel. */
static inline uint32_t ae__tile_of(const ae_sampler *s, uint32_t x, uint32_t y) {
  return ae__tile_index(x, y, s->tile_rows, s->tile_cols, s->map->width, s->map->height);
}

/* Inclusive prefix sum at tile-local (x, y); 0 left of or above the tile.
   32-bit tables. */
static inline uint32_t ae__prefix(const ae_sampler *s, const ae_tile *t, int64_t x, int64_t y) {
  return ae__sat_prefix(s->table, t->offset, t->w, x, y);
}

/* The same for 64-bit tables. */
static inline uint64_t ae__prefix64(const ae_sampler *s, const ae_tile *t, int64_t x, int64_t y) {
  if (x < 0 || y < 0)
    return 0;
  return s->table64[t->offset + (uint64_t)y * t->w + (uint64_t)x];
}

/* Units of a tile-local rectangle [x0, x1) x [y0, y1), exact (wrapping
   arithmetic is exact because the true value fits the entries' width). */
static inline uint32_t ae__rect_units32(const ae_sampler *s, const ae_tile *t, uint32_t x0,
                                        uint32_t y0, uint32_t x1, uint32_t y1) {
  return ae__sat_rect(s->table, t->offset, t->w, x0, y0, x1, y1);
}

static inline uint64_t ae__rect_units64(const ae_sampler *s, const ae_tile *t, uint32_t x0,
                                        uint32_t y0, uint32_t x1, uint32_t y1) {
  return ae__prefix64(s, t, (int64_t)x1 - 1, (int64_t)y1 - 1) -
         ae__prefix64(s, t, (int64_t)x0 - 1, (int64_t)y1 - 1) -
         ae__prefix64(s, t, (int64_t)x1 - 1, (int64_t)y0 - 1) +
         ae__prefix64(s, t, (int64_t)x0 - 1, (int64_t)y0 - 1);
}

/* Either width. */
static inline uint64_t ae__rect_units(const ae_sampler *s, const ae_tile *t, uint32_t x0,
                                      uint32_t y0, uint32_t x1, uint32_t y1) {
  if (s->wide)
    return ae__rect_units64(s, t, x0, y0, x1, y1);
  return ae__rect_units32(s, t, x0, y0, x1, y1);
}

#endif
