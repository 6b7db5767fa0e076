/* The batch kernels of one ISA as a table of entry points, chosen once per
   sampler at create time (ae_sampler.batch). */
#ifndef AE_BATCH_KERNELS_H
#define AE_BATCH_KERNELS_H

#include <adaptenv/batch.h>

#include "tables/tables.h"

#include <stddef.h>
#include <stdint.h>

/* Every entry handles [begin, end) of a checked batch: u in range,
   directions finite and non-zero, cells in range, cs the cell stride (not
   0). sample and pdf, and the light grid's lg_sample and lg_pdf, read the
   tables: the sampler's must not be constant. lg_cells: points != 0 for
   world-space points (finite), 0 for camera-space directions. */
typedef struct ae__batch_kernels {
  void (*sample)(const ae_sampler *s, size_t begin, size_t end, const ae_batch_uniforms *u,
                 const ae_batch_samples *out);
  void (*pdf)(const ae_sampler *s, size_t begin, size_t end, const ae_batch_directions *d,
              float *pdf, size_t pdf_stride);
  void (*lg_sample)(const ae_light_grid *g, const uint32_t *cells, size_t cs, size_t begin,
                    size_t end, const ae_batch_uniforms *u, const ae_batch_samples *out);
  void (*lg_pdf)(const ae_light_grid *g, const uint32_t *cells, size_t cs, size_t begin,
                 size_t end, const ae_batch_directions *d, float *pdf, size_t pdf_stride);
  void (*lg_cells)(const ae_light_grid *g, int points, size_t begin, size_t end,
                   const ae_batch_directions *p, uint32_t *cells, size_t cs);
  /* 1 if all count directions are finite and non-zero (ae__direction_ok) */
  int (*dirs_ok)(const ae_batch_directions *d, size_t count);
} ae__batch_kernels;

/* The scalar dirs_ok, for kernels without a vector one. */
int ae__dirs_ok_scalar(const ae_batch_directions *d, size_t count);

extern const ae__batch_kernels ae__batch_kernels_scalar;
extern const ae__batch_kernels ae__batch_kernels_avx2;
extern const ae__batch_kernels ae__batch_kernels_avx512;

/* The kernels of a concrete ISA (not AUTO) that the CPU runs. */
const ae__batch_kernels *ae__batch_kernels_for(ae_isa isa);

/* Largest table (entries) the SIMD kernels index with 32-bit gathers. */
#define AE_SIMD_MAX_ENTRIES 0x7FFFFFF0ull

/* Whether the SIMD kernels can read these tables (32-bit, not constant,
   indexable with 32-bit gathers); when not, the scalar kernels read them. */
static inline int ae__batch_can_read(const ae__tables *t) {
  return !t->constant && !t->wide && t->table_entries <= AE_SIMD_MAX_ENTRIES &&
         t->row_entries <= AE_SIMD_MAX_ENTRIES;
}

#endif
