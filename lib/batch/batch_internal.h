/* What the batch code of every ISA shares: its kernel table, the internals
   it reads and how it stores a sample. */
#ifndef AE_BATCH_INTERNAL_H
#define AE_BATCH_INTERNAL_H

#include <adaptenv/batch.h>

#include "batch/batch_kernels.h"
#include "common/cpu_features.h"
#include "grid/light_grid_internal.h"
#include "sampler/sampler_kernels.h"

#include <stddef.h>
#include <stdint.h>

/* Stores sample i of a batch. */
static inline void ae__batch_store(const ae_batch_samples *o, size_t i, const float dir[3],
                                   float pdf, uint32_t tile, uint32_t px, uint32_t py) {
  size_t ds = o->dir_stride ? o->dir_stride : 1, s = o->stride ? o->stride : 1;
  if (o->dir_x) {
    o->dir_x[i * ds] = dir[0];
    o->dir_y[i * ds] = dir[1];
    o->dir_z[i * ds] = dir[2];
  }
  if (o->pdf)
    o->pdf[i * s] = pdf;
  if (o->tile)
    o->tile[i * s] = tile;
  if (o->pixel_x)
    o->pixel_x[i * s] = px;
  if (o->pixel_y)
    o->pixel_y[i * s] = py;
}

#endif
