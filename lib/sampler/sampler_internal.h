/* The classical sampler's internals: its tables and its batch kernels. */
#ifndef AE_SAMPLER_INTERNAL_H
#define AE_SAMPLER_INTERNAL_H

#include <adaptenv/sampler.h>

#include "tables/tables.h"
/* Constants and device buffer layouts shared with the OpenCL code. */
#include <adaptenv/opencl/shared_math.h>

struct ae__batch_kernels;

/* What the SIMD pdf reads of a tile, in one 16-byte record: the low half of
   its table offset (AE_PDF_NO_TABLE without energy), and P(t) / Q_t, the
   tile's probability over its units (rounded once). Per row the SIMD pdf
   multiplies by 1 / Omega (rounded once) where the scalar pdf divides; its
   rounding check (batch_simd_impl.h) sends the results these roundings
   could move to the scalar path. */
#define AE_PDF_NO_TABLE 0xFFFFFFFFu
typedef struct ae__pdf_tile {
  uint32_t offset, pad;
  double p_per_unit;
} ae__pdf_tile;

struct ae_sampler {
  ae__tables tables;
  /* The ISA chosen at create time (never AUTO), its batch kernels, and
     whether they may read the tables (32-bit, small enough for 32-bit
     gathers); when not, queries that read them take the scalar kernels. */
  ae_isa isa;
  const struct ae__batch_kernels *batch;
  int batch_reads_tables;
  /* per tile and per row (1 / Omega), for the SIMD pdf; NULL unless
     batch_reads_tables */
  ae__pdf_tile *pdf_tiles;
  double *pdf_inv_omega;
  ae_sampler_info info;
};

#endif
