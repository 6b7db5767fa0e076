/* The classical sampler's internals: its tables and its batch kernels. */
#ifndef AE_SAMPLER_INTERNAL_H
#define AE_SAMPLER_INTERNAL_H

#include <adaptenv/sampler.h>

#include "tables/tables.h"
/* Constants and device buffer layouts shared with the OpenCL code. */
#include <adaptenv/opencl/shared_math.h>

struct ae__batch_kernels;

/* What the SIMD pdf reads of a tile, in one 16-byte record: the low half of
   its table offset (0 without a table), its units Q_t (< 2^32: 32-bit
   tables; 0 without energy) and its probability P(t) = tw / total, the
   double the scalar pdf divides out (ae__pixel_prob). */
typedef struct ae__pdf_tile {
  uint32_t offset, units;
  double tile_p;
} ae__pdf_tile;

struct ae_sampler {
  ae__tables tables;
  /* The ISA chosen at create time (never AUTO), its batch kernels, and
     whether they may read the tables (32-bit, small enough for 32-bit
     gathers); when not, queries that read them take the scalar kernels. */
  ae_isa isa;
  const struct ae__batch_kernels *batch;
  int batch_reads_tables;
  /* per tile, for the SIMD pdf; NULL unless batch_reads_tables */
  ae__pdf_tile *pdf_tiles;
  ae_sampler_info info;
};

#endif
