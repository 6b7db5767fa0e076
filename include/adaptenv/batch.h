/* adaptenv: batch queries with SIMD kernels and run-time ISA dispatch.

   One call handles N queries given as strided arrays (structure of arrays,
   or arrays of structures through the strides). No call allocates memory,
   and every call may run from any number of threads at once.

   ISA: a scalar path and, on x86-64, AVX2+FMA and AVX-512 (F, DQ, BW, VL)
   kernels in the same binary. The best one the CPU supports is chosen once
   per process, unless the environment variable AE_ISA is `scalar`, `avx2` or
   `avx512` (a request the CPU cannot run falls back to the best below it).
   A sampler takes that choice, or its ae_sampler_config.isa, when it is
   created; ae_batch_options.isa forces one for a call.

   Same answers on every ISA: tiles, pixels, cells and pdfs are bit-identical
   to the single-sample calls; direction components are within 1 float ulp
   (or 2^-44 absolute when smaller), and a direction always lies in the pixel
   returned. The table build gives the same integers on every ISA. Tables of
   2^31 entries or more use the scalar path. docs/design.md section 6 says
   how. */
#ifndef ADAPTENV_BATCH_H
#define ADAPTENV_BATCH_H

#include <adaptenv/export.h>
#include <adaptenv/light_grid.h>
#include <adaptenv/sampler.h>
#include <adaptenv/status.h>
#include <stddef.h>
#include <stdint.h>

AE_EXTERN_C_BEGIN

/* ae_isa: sampler.h. */
/* The ISA the batch calls use by default in this process (never AUTO). */
AE_API ae_isa ae_batch_isa(void);
/* 1 if this build and CPU can run `isa` (AUTO and SCALAR: always 1). */
AE_API int ae_isa_supported(ae_isa isa);
/* "auto", "scalar", "avx2", "avx512"; "unknown" for other values. */
AE_API const char *ae_isa_name(ae_isa isa);

typedef struct ae_batch_options {
  size_t struct_size; /* sizeof(ae_batch_options); set by ae_batch_options_init */
  ae_isa isa;         /* default AE_ISA_AUTO: the sampler's */
} ae_batch_options;

AE_API void ae_batch_options_init(ae_batch_options *options);

/* N pairs of uniforms: u0[i * stride], u1[i * stride]; stride 0 means 1.
   Interleaved pairs: u0 = p, u1 = p + 1, stride 2. Each value in [0, 1] as
   in ae_sampler_sample. */
typedef struct ae_batch_uniforms {
  const float *u0;
  const float *u1;
  size_t stride;
} ae_batch_uniforms;

/* N directions: x[i * stride], y[i * stride], z[i * stride]; stride 0 means 1.
   Packed float[3] triples: x = p, y = p + 1, z = p + 2, stride 3. */
typedef struct ae_batch_directions {
  const float *x;
  const float *y;
  const float *z;
  size_t stride;
} ae_batch_directions;

/* Outputs of a batch of samples. Every array may be NULL (not wanted), the
   three direction arrays together. dir_stride and stride: 0 means 1. */
typedef struct ae_batch_samples {
  float *dir_x, *dir_y, *dir_z; /* as ae_sample.direction */
  size_t dir_stride;
  float *pdf;       /* pdf[i * stride] */
  uint32_t *tile;   /* tile[i * stride] */
  uint32_t *pixel_x, *pixel_y;
  size_t stride;
} ae_batch_samples;

/* N samples of the classical distribution: element i is exactly what
   ae_sampler_sample gives for (u0[i], u1[i]) (directions within the bound
   above). A u outside [0, 1] or NaN: AE_ERROR_OUT_OF_RANGE, nothing written.
   options may be NULL. */
AE_API ae_status ae_sampler_sample_batch(const ae_sampler *sampler, size_t count,
                                         const ae_batch_uniforms *u,
                                         const ae_batch_samples *out,
                                         const ae_batch_options *options);

/* N pdfs, pdf[i * pdf_stride] (0 means 1): exactly ae_sampler_pdf of direction
   i. A zero or non-finite direction: AE_ERROR_INVALID_ARGUMENT, nothing
   written. options may be NULL. */
AE_API ae_status ae_sampler_pdf_batch(const ae_sampler *sampler, size_t count,
                                      const ae_batch_directions *dirs, float *pdf,
                                      size_t pdf_stride, const ae_batch_options *options);

/* N samples of the light grid: element i is ae_light_grid_sample of
   (cells[i * cell_stride], u0[i], u1[i]); cell_stride 0 means 1. A cell or u
   out of range: AE_ERROR_OUT_OF_RANGE, nothing written. options may be NULL. */
AE_API ae_status ae_light_grid_sample_batch(const ae_light_grid *grid, size_t count,
                                            const uint32_t *cells, size_t cell_stride,
                                            const ae_batch_uniforms *u,
                                            const ae_batch_samples *out,
                                            const ae_batch_options *options);

/* N pdfs, pdf[i * pdf_stride]: exactly ae_light_grid_pdf of
   (cells[i * cell_stride], direction i). A cell >= num_cells:
   AE_ERROR_OUT_OF_RANGE; a zero or non-finite direction:
   AE_ERROR_INVALID_ARGUMENT; nothing written on error. */
AE_API ae_status ae_light_grid_pdf_batch(const ae_light_grid *grid, size_t count,
                                         const uint32_t *cells, size_t cell_stride,
                                         const ae_batch_directions *dirs, float *pdf,
                                         size_t pdf_stride, const ae_batch_options *options);

/* N cells, cells[i * cell_stride]: exactly ae_light_grid_cell_of_point of
   world-space point i (given through the x/y/z descriptor of directions).
   A non-finite point: AE_ERROR_INVALID_ARGUMENT, nothing written. */
AE_API ae_status ae_light_grid_cell_of_point_batch(const ae_light_grid *grid, size_t count,
                                                   const ae_batch_directions *points,
                                                   uint32_t *cells, size_t cell_stride,
                                                   const ae_batch_options *options);

/* N cells: exactly ae_light_grid_cell_of_direction of camera-space direction
   i. A zero or non-finite direction: AE_ERROR_INVALID_ARGUMENT, nothing
   written. */
AE_API ae_status ae_light_grid_cell_of_direction_batch(const ae_light_grid *grid, size_t count,
                                                       const ae_batch_directions *dirs,
                                                       uint32_t *cells, size_t cell_stride,
                                                       const ae_batch_options *options);

AE_EXTERN_C_END

#endif
