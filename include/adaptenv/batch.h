/* adaptenv: batch queries with SIMD kernels and run-time ISA dispatch.

   One call handles N queries given as strided arrays (structure of arrays,
   or arrays of structures through the strides). No call allocates memory,
   and every call may run from any number of threads at once on the same
   sampler (the sampler is immutable; the only shared state is the ISA choice,
   made once per process).

   ISA: the library contains a scalar path and, on x86-64, AVX2+FMA and
   AVX-512 (F, DQ, BW, VL) kernels compiled into the same baseline binary.
   The process-wide choice is made once, on first use, from the CPU's features
   (the best one it supports) unless the environment variable AE_ISA is set to
   `scalar`, `avx2` or `avx512` (a request the CPU cannot run falls back to the
   best supported ISA below it). A call can force an ISA with
   ae_batch_options.isa (AE_ERROR_UNSUPPORTED if this CPU or build lacks it).

   Same answers on every ISA, for the same inputs:
   - tiles, pixels and pdfs are bit-identical to the scalar path (and to the
     single-sample calls ae_sampler_sample / ae_sampler_pdf): every choice is
     an integer search on the same tables, and the pdf is the same sequence of
     IEEE double operations (no fused multiply-add);
   - directions: each component is within 1 ulp (float) of the scalar result,
     or within 2^-44 absolute for components that small (a rotated map's
     rotation can cancel); in the tests (millions of samples) none differed at
     all. The SIMD kernels evaluate sin and cos of the longitude with their
     own polynomials (fdlibm's; FMA allowed there and in the vector atan2 that
     maps a direction to its pixel, which also uses reciprocal and
     square-root estimates refined by Newton steps, and nowhere else); a lane
     whose pixel coordinate lies within 1e-7 pixel of an edge, or whose
     largest component lies outside (2^-60, 2^60), is recomputed by the
     scalar path, so the pixel, and hence the pdf, is always the scalar one;
     a lane whose direction lies so close to a pixel edge that float rounding
     could move it to a neighbour takes the scalar path, so the direction
     returned always lies in the pixel returned, as in ae_sampler_sample.

   The table build (ae_sampler_create) uses the same ISA choice; its SIMD
   loops produce tables identical to the scalar build's, integer for integer.

   The SIMD kernels need a table of fewer than 2^31 entries (maps up to about
   2^31 pixels); larger samplers use the scalar path on every ISA.

   The light grid's batch queries (ae_light_grid_sample_batch with a cell
   array beside the uniforms, ae_light_grid_pdf_batch with cells beside the
   directions, ae_light_grid_cell_of_point_batch and
   ae_light_grid_cell_of_direction_batch) take the same descriptors and give
   the same guarantees against the single-sample light-grid calls: cells,
   tiles, pixels and pdfs bit-identical, directions within the bound above.
   Inside, only the tile choice differs (each lane searches its cell's CDF;
   cells without their own distribution use the classical one). The cell
   lookup's SIMD atan2 is guarded like the pdf's: a lane within 1e-7 cell of
   a cell edge (or on the grid's axis) is recomputed by the scalar path. */
#ifndef ADAPTENV_BATCH_H
#define ADAPTENV_BATCH_H

#include <adaptenv/export.h>
#include <adaptenv/light_grid.h>
#include <adaptenv/sampler.h>
#include <adaptenv/status.h>
#include <stddef.h>
#include <stdint.h>

AE_EXTERN_C_BEGIN

typedef enum ae_isa {
  AE_ISA_AUTO = 0,   /* the process-wide choice (CPU features, AE_ISA) */
  AE_ISA_SCALAR = 1, /* portable C */
  AE_ISA_AVX2 = 2,   /* x86-64 AVX2 + FMA */
  AE_ISA_AVX512 = 3  /* x86-64 AVX-512 F, DQ, BW, VL */
} ae_isa;

/* The ISA the batch calls use by default in this process (never AUTO). */
AE_API ae_isa ae_batch_isa(void);
/* 1 if this build and CPU can run `isa` (AUTO and SCALAR: always 1). */
AE_API int ae_isa_supported(ae_isa isa);
/* "auto", "scalar", "avx2", "avx512"; "unknown" for other values. */
AE_API const char *ae_isa_name(ae_isa isa);

typedef struct ae_batch_options {
  size_t struct_size; /* sizeof(ae_batch_options); set by ae_batch_options_init */
  ae_isa isa;         /* default AE_ISA_AUTO */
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

/* ae_sampler_create whose table build runs the loops of `isa` (AUTO: the
   process-wide choice, which ae_sampler_create uses). The tables are
   identical on every ISA; this exists to test and measure that.
   AE_ERROR_UNSUPPORTED if this CPU or build lacks `isa`. */
AE_API ae_status ae_sampler_create_isa(const ae_envmap *map, const ae_sampler_config *config,
                                       ae_isa isa, ae_sampler **out_sampler);

/* N samples of the light grid: element i is exactly what ae_light_grid_sample
   gives for (cells[i * cell_stride], u0[i], u1[i]) (cell_stride 0 means 1;
   directions within the bound above). A cell >= num_cells:
   AE_ERROR_OUT_OF_RANGE; a u outside [0, 1] or NaN: AE_ERROR_OUT_OF_RANGE;
   nothing written on error. options may be NULL. */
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
