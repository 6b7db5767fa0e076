/* The classical sampler's internals: its tables and its batch kernels. */
#ifndef AE_SAMPLER_INTERNAL_H
#define AE_SAMPLER_INTERNAL_H

#include <adaptenv/sampler.h>

#include "tables/tables.h"
/* Constants and device buffer layouts shared with the OpenCL code. */
#include <adaptenv/opencl/shared_math.h>

struct ae__batch_kernels;

struct ae_sampler {
  ae__tables tables;
  /* The ISA chosen at create time (never AUTO), its batch kernels, and
     whether they may read the tables (32-bit, small enough for 32-bit
     gathers); when not, queries that read them take the scalar kernels. */
  ae_isa isa;
  const struct ae__batch_kernels *batch;
  int batch_reads_tables;
  ae_sampler_info info;
};

#endif
