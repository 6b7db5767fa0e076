/* The tiled integer summed-area tables of a map: tiles, their tables and the
   tile CDF, built once (tile_table.c, tile_table_wide.c) and read by the
   sampler's searches. The sampler owns one; nothing here knows the sampler. */
#ifndef AE_TABLES_H
#define AE_TABLES_H

#include <adaptenv/sampler.h> /* ae_isa */
#include <stddef.h>
#include <stdint.h>

#include "map/envmap_internal.h"
#include <adaptenv/opencl/shared_math.h>

#define AE_NO_TABLE UINT64_MAX
#define AE_TILE_GUIDE_BITS 10
#define AE_ROW_GUIDE_BITS 5
#define AE_ROW_GUIDE (1u << AE_ROW_GUIDE_BITS)

typedef struct ae__tile {
  uint32_t x0, y0, w, h;
  uint64_t units;      /* Q_t, 0 for a tile without energy (< 2^32 in a 32-bit table) */
  uint64_t offset;     /* first entry of the tile's prefix-sum table, or AE_NO_TABLE */
  uint64_t row_offset; /* first entry of its cumulative row sums */
  double energy;       /* E_t */
} ae__tile;

/* The SIMD kernels (32-bit tables only) gather a tile's units as the 32-bit
   word at offsetof(ae__tile, units): the low half on the little-endian CPUs
   they run on, which holds all of Q_t there. */
_Static_assert(offsetof(ae__tile, units) % 8 == 0 && sizeof(ae__tile) % 8 == 0,
               "ae__tile layout read by 32-bit gathers");

typedef struct ae__tables {
  const ae_envmap *map;
  uint32_t tile_rows, tile_cols, num_tiles;
  ae__tile *tiles;
  uint32_t *tile_cdf;  /* num_tiles + 1 entries, tile_cdf[num_tiles] = tile_total */
  uint32_t tile_total;
  /* Guide for the tile search: tile_guide[g] is the tile of the smallest
     target of the uniforms whose top AE_TILE_GUIDE_BITS bits are g (g = 2^bits:
     the largest uniform's), so that those uniforms' tile lies in
     [tile_guide[g], tile_guide[g + 1]]. */
  uint32_t tile_guide[(1u << AE_TILE_GUIDE_BITS) + 1];
  uint32_t *table;     /* tile-major, row-major inside a tile: inclusive 2D prefix sums */
  uint32_t *row_cdf;   /* per tile, inclusive cumulative row sums (the last column) */
  /* Guide for the row search of a whole tile (32-bit tables; NULL otherwise):
     per tile AE_ROW_GUIDE + 1 rows, entry g the row of the smallest target of
     the uniforms whose top bits are g (the last: the largest uniform's). */
  uint32_t *row_guide;
  size_t table_entries, row_entries;
  int constant;        /* no table: uniform sphere */
  int wide;            /* 64-bit tables (table_bits 64, not constant): table and row_cdf
                          are NULL, table64 and row_cdf64 hold the entries */
  uint64_t *table64;   /* as table, 64-bit entries */
  uint64_t *row_cdf64; /* as row_cdf, 64-bit entries */
  double total_energy;
} ae__tables;

/* Builds the tables of `map` (positive energy) in rows x cols tiles into *t
   (zeroed by the caller), with entries of table_bits (32 or 64) and the
   per-pixel loops of `isa` (not AUTO; the caller has checked that the CPU
   runs it; 64-bit tables use the scalar loops). On failure *t may hold
   partial storage: ae__tables_release frees it. */
ae_status ae__tables_build(ae__tables *t, const ae_envmap *map, uint32_t rows, uint32_t cols,
                           uint32_t table_bits, uint32_t num_threads, ae_isa isa);
void ae__tables_release(ae__tables *t);

/* Tile index of a pixel. */
static inline uint32_t ae__tile_of(const ae__tables *s, uint32_t x, uint32_t y) {
  return ae__tile_index(x, y, s->tile_rows, s->tile_cols, s->map->width, s->map->height);
}

/* Inclusive prefix sum at tile-local (x, y); 0 left of or above the tile.
   32-bit tables. */
static inline uint32_t ae__prefix(const ae__tables *s, const ae__tile *t, int64_t x, int64_t y) {
  return ae__sat_prefix(s->table, t->offset, t->w, x, y);
}

/* The same for 64-bit tables. */
static inline uint64_t ae__prefix64(const ae__tables *s, const ae__tile *t, int64_t x,
                                    int64_t y) {
  if (x < 0 || y < 0)
    return 0;
  return s->table64[t->offset + (uint64_t)y * t->w + (uint64_t)x];
}

/* Units of a tile-local rectangle [x0, x1) x [y0, y1), exact (wrapping
   arithmetic is exact because the true value fits the entries' width). */
static inline uint32_t ae__rect_units32(const ae__tables *s, const ae__tile *t, uint32_t x0,
                                        uint32_t y0, uint32_t x1, uint32_t y1) {
  return ae__sat_rect(s->table, t->offset, t->w, x0, y0, x1, y1);
}

static inline uint64_t ae__rect_units64(const ae__tables *s, const ae__tile *t, uint32_t x0,
                                        uint32_t y0, uint32_t x1, uint32_t y1) {
  return ae__prefix64(s, t, (int64_t)x1 - 1, (int64_t)y1 - 1) -
         ae__prefix64(s, t, (int64_t)x0 - 1, (int64_t)y1 - 1) -
         ae__prefix64(s, t, (int64_t)x1 - 1, (int64_t)y0 - 1) +
         ae__prefix64(s, t, (int64_t)x0 - 1, (int64_t)y0 - 1);
}

/* Either width. */
static inline uint64_t ae__rect_units(const ae__tables *s, const ae__tile *t, uint32_t x0,
                                      uint32_t y0, uint32_t x1, uint32_t y1) {
  if (s->wide)
    return ae__rect_units64(s, t, x0, y0, x1, y1);
  return ae__rect_units32(s, t, x0, y0, x1, y1);
}

#endif
