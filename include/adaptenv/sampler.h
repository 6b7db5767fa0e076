/* adaptenv: the classical (non-adaptive) tiled sampler over an integer
   summed-area table.

   The map is cut into tile_rows x tile_cols tiles (boundaries at
   floor(k * H / tile_rows) and floor(k * W / tile_cols)). Each tile maps its
   own importance weights onto 32-bit integers q (sum <= 2^32 - 1, every pixel
   with positive weight gets q >= 1) and stores their exact 2D prefix sums, so
   every rectangle sum is exact and non-negative. Tiles are chosen by an
   integer CDF of their energies with the same rule. The distribution actually
   sampled is therefore
     P(pixel) = P(tile) * q(pixel) / Q(tile),   pdf(dir) = P(pixel) / Omega(pixel)
   and ae_sampler_pdf reads the same integers, so pdf(sample.direction) equals
   sample.pdf bit for bit and pdf > 0 wherever the importance weight is > 0.

   With ae_sampler_config.table_bits = 64 the tables hold each pixel's exact
   fixed-point weight instead, with the same contracts. The construction is
   described in docs/design.md section 2.

   Thread safety: a sampler is immutable after creation; every query may be
   called from any number of threads at once. */
#ifndef ADAPTENV_SAMPLER_H
#define ADAPTENV_SAMPLER_H

#include <adaptenv/envmap.h>
#include <adaptenv/export.h>
#include <adaptenv/status.h>
#include <stddef.h>
#include <stdint.h>

AE_EXTERN_C_BEGIN

typedef struct ae_sampler ae_sampler;

/* Instruction sets of the table build and the batch kernels (batch.h). */
typedef enum ae_isa {
  AE_ISA_AUTO = 0,   /* the process-wide choice (CPU features, AE_ISA) */
  AE_ISA_SCALAR = 1, /* portable C */
  AE_ISA_AVX2 = 2,   /* x86-64 AVX2 + FMA */
  AE_ISA_AVX512 = 3  /* x86-64 AVX-512 F, DQ, BW, VL */
} ae_isa;

#define AE_DEFAULT_TILE_ROWS 16u
#define AE_DEFAULT_TILE_COLS 32u

typedef struct ae_sampler_config {
  size_t struct_size;  /* sizeof(ae_sampler_config); set by ae_sampler_config_init */
  /* Tile counts. 0 = default (16 x 32), reduced to the map's height / width
     when the map is smaller. Explicit values must satisfy
     1 <= tile_rows <= height and 1 <= tile_cols <= width. */
  uint32_t tile_rows;
  uint32_t tile_cols;
  /* Threads used to build the table; 0 = all online cores. */
  uint32_t num_threads;
  /* Width of the table entries: 32 (default; 0 also means 32) or 64 (8 B per
     pixel, exact weights; scalar kernels only, no OpenCL upload). */
  uint32_t table_bits;
  /* ISA of the table build and of the batch calls (default AE_ISA_AUTO:
     ae_batch_isa()); one this CPU lacks: AE_ERROR_UNSUPPORTED. */
  ae_isa isa;
} ae_sampler_config;

AE_API void ae_sampler_config_init(ae_sampler_config *config);

/* Half-open pixel rectangle [x0, x1) x [y0, y1). Functions taking one refuse
   an inverted rectangle or one reaching outside the map with
   AE_ERROR_OUT_OF_RANGE; an empty one has weight and units 0. */
typedef struct ae_rect {
  uint32_t x0, y0, x1, y1;
} ae_rect;

typedef struct ae_sample {
  float direction[3]; /* world space, unit length */
  float pdf;          /* solid-angle density of the distribution sampled */
  uint32_t tile;      /* row-major tile index: tile_row * tile_cols + tile_col */
  uint32_t pixel_x;
  uint32_t pixel_y;
} ae_sample;

typedef struct ae_sampler_info {
  uint32_t tile_rows, tile_cols;
  uint32_t tiles_with_energy;  /* tiles that can be sampled */
  uint32_t tiles_skipped;      /* zero-energy tiles: never sampled, hold no table */
  int table_skipped;           /* 1 for a constant map: uniform sphere, no table */
  uint32_t table_bits;         /* width of the table entries: 32 or 64 */
  size_t table_bytes;          /* prefix-sum tables and cumulative row sums */
  size_t bytes;                /* everything the sampler holds (map not included) */
  double build_seconds;        /* wall time of the table build */
} ae_sampler_info;

typedef struct ae_tile_info {
  ae_rect rect;           /* pixels of the tile */
  double energy;          /* E_t: sum of the tile's importance weights */
  double probability;     /* P(tile) of the classical sampler, exactly as sampled */
  uint32_t units;         /* Q_t: integer total of the tile's table (0: no energy, or a
                             constant map, which has no table). A 64-bit table's total
                             is above 2^32: units then says UINT32_MAX, and
                             ae_sampler_tile_rect_units over the tile's rect gives Q_t */
  double solid_angle;     /* of the whole tile */
} ae_tile_info;

/* Builds the tables (all cores unless config says otherwise). The sampler keeps
   a reference to `map`, which must outlive it. config may be NULL.
   Fails with AE_ERROR_ZERO_ENERGY on a map with no positive pixel. */
AE_API ae_status ae_sampler_create(const ae_envmap *map, const ae_sampler_config *config,
                                   ae_sampler **out_sampler);
/* Accepts NULL. */
AE_API void ae_sampler_release(ae_sampler *sampler);

AE_API ae_status ae_sampler_get_info(const ae_sampler *sampler, ae_sampler_info *out_info);
AE_API ae_status ae_sampler_get_tile_info(const ae_sampler *sampler, uint32_t tile,
                                          ae_tile_info *out_info);

/* Draws a direction from the whole map. u[0] (tile and row; u[1]'s low bits
   refine them below u[0]'s resolution) and u[1] (column) in [0, 1], 1 taken
   as the largest float below 1; others: AE_ERROR_OUT_OF_RANGE. */
AE_API ae_status ae_sampler_sample(const ae_sampler *sampler, const float u[2],
                                   ae_sample *out_sample);

/* Solid-angle pdf of the classical distribution for any world-space direction
   (0 where the importance is 0). */
AE_API ae_status ae_sampler_pdf(const ae_sampler *sampler, const float dir[3], float *out_pdf);

/* Draws a direction inside one tile from its table; out_sample->pdf is the
   density conditional on that tile (P(pixel | tile) / Omega). A tile with no
   energy gives AE_ERROR_ZERO_ENERGY. */
AE_API ae_status ae_sampler_sample_tile(const ae_sampler *sampler, uint32_t tile,
                                        const float u[2], ae_sample *out_sample);

/* Draws a direction from the map restricted to a rectangle (which may span
   tiles); out_sample->pdf is that distribution's. No weight: AE_ERROR_ZERO_ENERGY. */
AE_API ae_status ae_sampler_sample_rect(const ae_sampler *sampler, const ae_rect *rect,
                                        const float u[2], ae_sample *out_sample);

/* Exact probability of pixel (x, y) under the classical distribution. */
AE_API ae_status ae_sampler_pixel_probability(const ae_sampler *sampler, uint32_t x, uint32_t y,
                                              double *out_probability);

/* Integer units of the pixels of `rect` inside one tile (the part of rect that
   overlaps the tile), read from the four corners of the tile's table. */
AE_API ae_status ae_sampler_tile_rect_units(const ae_sampler *sampler, uint32_t tile,
                                            const ae_rect *rect, uint64_t *out_units);

/* Importance weight of any rectangle, combining the tile pieces
   (units * E_t / Q_t summed over the tiles it overlaps). */
AE_API ae_status ae_sampler_rect_weight(const ae_sampler *sampler, const ae_rect *rect,
                                        double *out_weight);

AE_EXTERN_C_END

#endif
