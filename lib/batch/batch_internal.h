/* Batch kernels of every ISA and the run-time choice between them. */
#ifndef AE_BATCH_INTERNAL_H
#define AE_BATCH_INTERNAL_H

#include <adaptenv/batch.h>

#include "grid/light_grid_internal.h"
#include "sampler/sampler_kernels.h"

#include <stddef.h>
#include <stdint.h>

#if defined(__x86_64__) || defined(_M_X64)
#  define AE_HAVE_X86_KERNELS 1
#else
#  define AE_HAVE_X86_KERNELS 0
/* Light-grid kernels: [begin, end) of a checked batch (cells in range), the
   grid's sampler not constant. cells_batch: points != 0 for world-space
   points (finite), 0 for camera-space directions (finite, non-zero). */
void ae__lg_sample_batch_avx2(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                              size_t begin, size_t end, const ae_batch_uniforms *u,
                              const ae_batch_samples *out);
void ae__lg_pdf_batch_avx2(const ae_light_grid *g, const uint32_t *cells, size_t cs, size_t begin,
                           size_t end, const ae_batch_directions *d, float *pdf,
                           size_t pdf_stride);
void ae__lg_cells_batch_avx2(const ae_light_grid *g, int points, size_t begin, size_t end,
                             const ae_batch_directions *p, uint32_t *cells, size_t cs);
void ae__lg_sample_batch_avx512(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                                size_t begin, size_t end, const ae_batch_uniforms *u,
                                const ae_batch_samples *out);
void ae__lg_pdf_batch_avx512(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                             size_t begin, size_t end, const ae_batch_directions *d, float *pdf,
                             size_t pdf_stride);
void ae__lg_cells_batch_avx512(const ae_light_grid *g, int points, size_t begin, size_t end,
                               const ae_batch_directions *p, uint32_t *cells, size_t cs);

#endif

/* Largest table (entries) the SIMD kernels index with 32-bit gathers. */
#define AE_SIMD_MAX_ENTRIES 0x7FFFFFF0ull

/* cpu_features.c: the CPU can run the ISA (no environment involved). */
int ae__cpu_has(ae_isa isa);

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

/* Kernels: samples / pdfs [begin, end) of a checked batch (u in range,
   directions finite and non-zero), sampler not constant. */
void ae__sample_batch_avx2(const ae_sampler *s, size_t begin, size_t end,
                           const ae_batch_uniforms *u, const ae_batch_samples *out);
void ae__pdf_batch_avx2(const ae_sampler *s, size_t begin, size_t end,
                        const ae_batch_directions *d, float *pdf, size_t pdf_stride);
void ae__sample_batch_avx512(const ae_sampler *s, size_t begin, size_t end,
                             const ae_batch_uniforms *u, const ae_batch_samples *out);
void ae__pdf_batch_avx512(const ae_sampler *s, size_t begin, size_t end,
                          const ae_batch_directions *d, float *pdf, size_t pdf_stride);

/* Light-grid kernels: [begin, end) of a checked batch (cells in range), the
   grid's sampler not constant. cells_batch: points != 0 for world-space
   points (finite), 0 for camera-space directions (finite, non-zero). */
void ae__lg_sample_batch_avx2(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                              size_t begin, size_t end, const ae_batch_uniforms *u,
                              const ae_batch_samples *out);
void ae__lg_pdf_batch_avx2(const ae_light_grid *g, const uint32_t *cells, size_t cs, size_t begin,
                           size_t end, const ae_batch_directions *d, float *pdf,
                           size_t pdf_stride);
void ae__lg_cells_batch_avx2(const ae_light_grid *g, int points, size_t begin, size_t end,
                             const ae_batch_directions *p, uint32_t *cells, size_t cs);
void ae__lg_sample_batch_avx512(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                                size_t begin, size_t end, const ae_batch_uniforms *u,
                                const ae_batch_samples *out);
void ae__lg_pdf_batch_avx512(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                             size_t begin, size_t end, const ae_batch_directions *d, float *pdf,
                             size_t pdf_stride);
void ae__lg_cells_batch_avx512(const ae_light_grid *g, int points, size_t begin, size_t end,
                               const ae_batch_directions *p, uint32_t *cells, size_t cs);

#endif
