/* The classical sampler's internals: its tables and its batch kernels. */
#ifndef AE_SAMPLER_INTERNAL_H
#define AE_SAMPLER_INTERNAL_H

#include <adaptenv/sampler.h>

#include "tables/tables.h"
/* Constants and device buffer layouts shared with the OpenCL code. */
#include <adaptenv/opencl/shared_math.h>

struct ae__batch_kernels;

/* The single-call pdf's lookups (32-bit tables only; NULL otherwise): a
   column's tile column and tile-local x, a row's first tile index, tile-local
   y and pixel solid angle, and per tile in one 32-byte record what the pdf
   reads of it, so that a pdf is two table loads (no divisions) and one
   line of tile data before the pixel's own entries. */
typedef struct {
  uint32_t tile, local;
} ae__pdf_col;

typedef struct {
  uint32_t tile, local;
  double omega;
} ae__pdf_row;

typedef struct {
  uint64_t offset; /* its table's first entry */
  uint32_t w, pad;
  double units;    /* Q_t as ae__units_d gives it; 0: no energy */
  double tile_p;   /* its probability, as ae__pixel_prob computes it */
} ae__pdf_tile;

/* What the SIMD pdf reads of a tile, in one 16-byte record: the low half of
   its table offset (AE_PDF_NO_TABLE without energy), and P(t) / Q_t, the
   tile's probability over its units (rounded once). Per row the SIMD pdf
   multiplies by 1 / Omega (rounded once) where the scalar pdf divides; its
   rounding check (batch_simd_impl.h) sends the results these roundings
   could move to the scalar path. */
#define AE_PDF_NO_TABLE 0xFFFFFFFFu
typedef struct ae__batch_pdf_tile {
  uint32_t offset, pad;
  double p_per_unit;
} ae__batch_pdf_tile;

struct ae_sampler {
  ae__tables tables;
  /* The ISA chosen at create time (never AUTO), its batch kernels, and
     whether they may read the tables (32-bit, small enough for 32-bit
     gathers); when not, queries that read them take the scalar kernels. */
  ae_isa isa;
  const struct ae__batch_kernels *batch;
  int batch_reads_tables;
  ae__pdf_col *pdf_cols;
  ae__pdf_row *pdf_rows;
  ae__pdf_tile *pdf_tiles;
  /* per tile and per row (1 / Omega), for the SIMD pdf; NULL unless
     batch_reads_tables */
  ae__batch_pdf_tile *batch_pdf_tiles;
  double *batch_inv_omega;
  ae_sampler_info info;
};

#endif
