/* The classical sampler's internals: tiles, their tables, the tile CDF. */
#ifndef AE_SAMPLER_INTERNAL_H
#define AE_SAMPLER_INTERNAL_H

#include <adaptenv/sampler.h>

#include "envmap_internal.h"
/* Constants and device buffer layouts shared with the OpenCL code. */
#include <adaptenv/cl_layout.h>

#define AE_NO_TABLE UINT64_MAX

typedef struct ae_tile {
  uint32_t x0, y0, w, h;
  uint32_t units;      /* Q_t, 0 for a tile without energy */
  uint64_t offset;     /* first entry of the tile's prefix-sum table, or AE_NO_TABLE */
  uint64_t row_offset; /* first entry of its cumulative row sums */
  double energy;       /* E_t */
} ae_tile;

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
  double total_energy;
  ae_sampler_info info;
};

/* Builds tiles, tables and the tile CDF of a sampler whose map and tile
   counts are set. */
ae_status ae__build_tables(ae_sampler *s, uint32_t num_threads);

/* Tile index of a pixel. */
static inline uint32_t ae__tile_of(const ae_sampler *s, uint32_t x, uint32_t y) {
  const ae_envmap *m = s->map;
  uint32_t tr = (uint32_t)((((uint64_t)y + 1) * s->tile_rows - 1) / m->height);
  uint32_t tc = (uint32_t)((((uint64_t)x + 1) * s->tile_cols - 1) / m->width);
  return tr * s->tile_cols + tc;
}

/* Inclusive prefix sum at tile-local (x, y); 0 left of or above the tile. */
static inline uint32_t ae__prefix(const ae_sampler *s, const ae_tile *t, int64_t x, int64_t y) {
  if (x < 0 || y < 0)
    return 0;
  return s->table[t->offset + (uint64_t)y * t->w + (uint64_t)x];
}

/* Units of a tile-local rectangle [x0, x1) x [y0, y1), exact (wrapping
   arithmetic is exact because the true value fits 32 bits). */
static inline uint32_t ae__rect_units(const ae_sampler *s, const ae_tile *t, uint32_t x0,
                                      uint32_t y0, uint32_t x1, uint32_t y1) {
  return ae__prefix(s, t, (int64_t)x1 - 1, (int64_t)y1 - 1) -
         ae__prefix(s, t, (int64_t)x0 - 1, (int64_t)y1 - 1) -
         ae__prefix(s, t, (int64_t)x1 - 1, (int64_t)y0 - 1) +
         ae__prefix(s, t, (int64_t)x0 - 1, (int64_t)y0 - 1);
}

#endif
