/* adaptenv_opencl: the optional OpenCL part of adaptenv (CMake option
   AE_WITH_OPENCL, library adaptenv::adaptenv_opencl; the core never links
   OpenCL).

   Two halves:
   - Device code for a renderer's own kernels: ae_opencl_device_source()
     returns OpenCL C (cl_layout.h + opencl/adaptenv.cl, also installed under
     <datadir>/adaptenv/opencl) with ae_cl_sample, ae_cl_pdf,
     ae_cl_cell_of_point, ae_cl_grid_sample, ae_cl_grid_pdf,
     ae_cl_learning_ray, ae_cl_learn_report, working on the buffers that
     ae_opencl_sampler_buffers / ae_opencl_grid_buffers export (layouts in
     <adaptenv/cl_layout.h>). examples/opencl_shade shows the embedding.
   - Host side: a context (the caller's cl_context / cl_command_queue, or its
     own), device tables (uploaded from a CPU sampler, or built on the device
     by a parallel quantize + 2D prefix-sum kernel that reproduces the CPU's
     integers exactly), light grids (committed CDFs uploaded; learning
     accumulated on the device with 64-bit atomics, then committed on the
     device or merged into the CPU grid), and batch sample / pdf calls.

   Same answers as the CPU: tiles, pixels, cells and SAT contents are
   identical; the pdf of a sample is bit-identical; directions are within
   1 float ulp per component (or 2^-40 absolute for smaller components), see
   opencl/adaptenv.cl. Device requirements: OpenCL 1.2+, cl_khr_fp64;
   cl_khr_int64_base_atomics for device learning (AE_ERROR_UNSUPPORTED
   without it).

   Errors: every OpenCL failure gives a status and a message naming the call
   and the OpenCL error: no platform or no device (AE_ERROR_UNSUPPORTED; with
   PoCL, POCL_CACHE_DIR must name a writable folder), program build failure
   (AE_ERROR_UNSUPPORTED, the build log in the message and in
   config.build_log), device memory exhausted or over the device's allocation
   limit (AE_ERROR_OUT_OF_MEMORY).

   Thread safety: the objects are not internally locked; use one from one
   thread at a time (the kernels enqueue on the context's queue). */
#ifndef ADAPTENV_OPENCL_H
#define ADAPTENV_OPENCL_H

#ifndef CL_TARGET_OPENCL_VERSION
#define CL_TARGET_OPENCL_VERSION 300
#endif
#ifdef __APPLE__
#include <OpenCL/opencl.h>
#else
#include <CL/cl.h>
#endif

#include <adaptenv/cl_layout.h>
#include <adaptenv/export.h>
#include <adaptenv/light_grid.h>
#include <adaptenv/sampler.h>
#include <adaptenv/status.h>
#include <stddef.h>
#include <stdint.h>

AE_EXTERN_C_BEGIN

typedef struct ae_opencl ae_opencl;
typedef struct ae_opencl_sampler ae_opencl_sampler;
typedef struct ae_opencl_grid ae_opencl_grid;

typedef struct ae_opencl_config {
  size_t struct_size;       /* sizeof(ae_opencl_config); set by ae_opencl_config_init */
  /* The caller's objects (retained, released with the ae_opencl). NULL: the
     library makes its own. A queue without a context: its context is used.
     A context without a device: its first device. */
  cl_context context;
  cl_device_id device;
  cl_command_queue queue;
  /* Without a context: platform and device index among those with a GPU /
     accelerator first, then the others (default 0, 0). */
  uint32_t platform_index;
  uint32_t device_index;
  /* Extra options for clBuildProgram (NULL: none) and extra OpenCL C source
     built into the same program (NULL: none): a renderer's kernels can live
     beside the library's, see ae_opencl_program. */
  const char *build_options;
  const char *extra_source;
  /* Device memory cap for the library's buffers, bytes (0: the device's own
     limits). Exceeding it gives AE_ERROR_OUT_OF_MEMORY. */
  uint64_t max_device_bytes;
  /* Optional: receives the program's build log (NUL-terminated, truncated to
     the capacity) when the build fails. */
  char *build_log;
  size_t build_log_capacity;
} ae_opencl_config;

AE_API void ae_opencl_config_init(ae_opencl_config *config);

/* OpenCL C of the device code (NUL-terminated; static storage). length may
   be NULL. */
AE_API const char *ae_opencl_device_source(size_t *out_length);

/* Number of OpenCL platforms (0 when there is none, or the ICD loader finds
   none: then every ae_opencl_create fails with AE_ERROR_UNSUPPORTED). */
AE_API uint32_t ae_opencl_platform_count(void);

AE_API ae_status ae_opencl_create(const ae_opencl_config *config, ae_opencl **out_cl);
/* Accepts NULL. Objects made from it must be released first. */
AE_API void ae_opencl_release(ae_opencl *cl);

AE_API cl_context ae_opencl_context(const ae_opencl *cl);
AE_API cl_command_queue ae_opencl_queue(const ae_opencl *cl);
AE_API cl_device_id ae_opencl_device(const ae_opencl *cl);
/* The built program (library kernels + config.extra_source). */
AE_API cl_program ae_opencl_program(const ae_opencl *cl);
/* "<platform>: <device>" (static until release). */
AE_API const char *ae_opencl_device_name(const ae_opencl *cl);

/* ---- device tables ---- */

/* Uploads a CPU sampler's tables (the sampler may be released afterwards).
   The device code reads 32-bit tables only: a sampler created with
   ae_sampler_config.table_bits = 64 gives AE_ERROR_UNSUPPORTED. */
AE_API ae_status ae_opencl_sampler_upload(ae_opencl *cl, const ae_sampler *sampler,
                                          ae_opencl_sampler **out);
/* Builds the tables on the device from the map (which may be released
   afterwards): the same tiles, integers and tile CDF as ae_sampler_create
   with the same config (tile counts; num_threads ignored). config may be NULL.
   config->table_bits 64 gives AE_ERROR_UNSUPPORTED (the device builds 32-bit
   tables only), other values than 32 and 0 AE_ERROR_INVALID_ARGUMENT. */
AE_API ae_status ae_opencl_sampler_build(ae_opencl *cl, const ae_envmap *map,
                                         const ae_sampler_config *config,
                                         ae_opencl_sampler **out);
/* The same from pixels already on the device (a renderer that keeps its
   environment map there): `pixels` must hold what the map stores, width *
   height * info.channels floats, packed, top row first. That is the image
   given to ae_envmap_create when it had 1 or 3 packed channels and the map's
   info counts no negative_clamped or nonfinite_zeroed values. Only read
   during the call; AE_ERROR_INVALID_ARGUMENT when it is too small. */
AE_API ae_status ae_opencl_sampler_build_mem(ae_opencl *cl, const ae_envmap *map,
                                             const ae_sampler_config *config, cl_mem pixels,
                                             ae_opencl_sampler **out);
AE_API void ae_opencl_sampler_release(ae_opencl_sampler *sampler);

/* The buffers a renderer's kernel passes to the device code (cl_layout.h).
   Owned by the ae_opencl_sampler. */
typedef struct ae_opencl_sampler_buffers {
  cl_mem map, tiles, tile_cdf, table, row_cdf, cos_edge, row_omega;
  uint32_t num_tiles;
  uint64_t table_entries, row_entries; /* of table and row_cdf */
  size_t bytes;                        /* device memory held */
} ae_opencl_sampler_buffers;

AE_API ae_status ae_opencl_sampler_buffers_get(const ae_opencl_sampler *sampler,
                                               ae_opencl_sampler_buffers *out);
/* Sets kernel arguments first_arg .. first_arg + 6 to the seven buffers, in
   the order of ae_cl_sampler's members. */
AE_API ae_status ae_opencl_sampler_set_args(const ae_opencl_sampler *sampler, cl_kernel kernel,
                                            cl_uint first_arg);

/* Batch queries, host arrays: u 2 floats a sample in [0, 1] (checked);
   outputs dir (3 floats), pdf, tile, pixel (x, y) may each be NULL. */
AE_API ae_status ae_opencl_sample_batch(ae_opencl_sampler *sampler, size_t count, const float *u,
                                        float *dir, float *pdf, uint32_t *tile, uint32_t *pixel);
/* dir: 3 floats a direction, finite and non-zero (checked). pixel may be NULL. */
AE_API ae_status ae_opencl_pdf_batch(ae_opencl_sampler *sampler, size_t count, const float *dir,
                                     float *pdf, uint32_t *pixel);
/* The same on device buffers (no checks, no transfers; distinct buffers);
   waits for completion. Output buffers may be NULL, except pdf in
   ae_opencl_pdf_batch_mem. */
AE_API ae_status ae_opencl_sample_batch_mem(ae_opencl_sampler *sampler, size_t count, cl_mem u,
                                            cl_mem dir, cl_mem pdf, cl_mem tile, cl_mem pixel);
AE_API ae_status ae_opencl_pdf_batch_mem(ae_opencl_sampler *sampler, size_t count, cl_mem dir,
                                         cl_mem pdf, cl_mem pixel);

/* ---- light grid ---- */

/* Device copy of a grid: the tables of the sampler it samples (its own under
   MIS compensation), its committed CDFs, learning accumulators (zero). A grid
   over a 64-bit sampler (table_bits 64) gives AE_ERROR_UNSUPPORTED. */
AE_API ae_status ae_opencl_grid_create(ae_opencl *cl, const ae_light_grid *grid,
                                       ae_opencl_grid **out);
/* Uploads the grid's committed state again (after ae_light_grid_commit). */
AE_API ae_status ae_opencl_grid_update(ae_opencl_grid *dgrid, const ae_light_grid *grid);
AE_API void ae_opencl_grid_release(ae_opencl_grid *dgrid);
/* The device sampler the grid samples (owned by the grid). */
AE_API ae_opencl_sampler *ae_opencl_grid_sampler(ae_opencl_grid *dgrid);

typedef struct ae_opencl_grid_buffers {
  cl_mem grid, slot, cell_cdf; /* ae_cl_light_grid's members */
  cl_mem acc;                  /* learning accumulators (cl_layout.h) */
  cl_mem ray_tiles;            /* rays_per_point u32: tile of learning ray k */
  cl_mem ray_weights;          /* rays_per_point float: its weight */
  uint32_t num_cells, num_tiles;
  uint32_t rays_per_point;     /* 0: the estimator draws its rays on the host only */
  size_t bytes;
} ae_opencl_grid_buffers;

AE_API ae_status ae_opencl_grid_buffers_get(const ae_opencl_grid *dgrid,
                                            ae_opencl_grid_buffers *out);
/* Sets kernel arguments first_arg .. first_arg + 2 (grid, slot, cell_cdf). */
AE_API ae_status ae_opencl_grid_set_args(const ae_opencl_grid *dgrid, cl_kernel kernel,
                                         cl_uint first_arg);

AE_API ae_status ae_opencl_grid_sample_batch(ae_opencl_grid *dgrid, size_t count,
                                             const uint32_t *cells, const float *u, float *dir,
                                             float *pdf, uint32_t *tile, uint32_t *pixel);
AE_API ae_status ae_opencl_grid_pdf_batch(ae_opencl_grid *dgrid, size_t count,
                                          const uint32_t *cells, const float *dir, float *pdf);
AE_API ae_status ae_opencl_grid_cell_of_point_batch(ae_opencl_grid *dgrid, size_t count,
                                                    const float *points, uint32_t *cells);
/* Learning rays of `points` learning points drawn on the device from their
   seeds (per-tile estimators; rays_per_point each, the same rays as
   ae_light_grid_learning_rays): dir 3 floats a ray, point-major. */
AE_API ae_status ae_opencl_grid_learning_rays_batch(ae_opencl_grid *dgrid, size_t points,
                                                    const uint64_t *seeds, float *dir);
/* Reports `points` learning points of rays_per_point rays each (any rays the
   library handed out: tiles[] and weights[] point-major, values[] V*cos),
   accumulated on the device with 64-bit atomic adds (same fixed point as
   ae_light_grid_report). */
AE_API ae_status ae_opencl_grid_report_batch(ae_opencl_grid *dgrid, size_t points,
                                             uint32_t rays_per_point, const uint32_t *cells,
                                             const uint32_t *tiles, const float *weights,
                                             const float *values);
/* Adds the device accumulators into the CPU grid (as if every report had
   been made there) and clears them. Then ae_light_grid_commit(grid) on the
   host and ae_opencl_grid_update. */
AE_API ae_status ae_opencl_grid_merge_learning(ae_opencl_grid *dgrid, ae_light_grid *grid);
/* Commits on the device from the device accumulators (what was reported
   through ae_opencl_grid_report_batch since the grid was created or last
   merged): the same integer CDFs, slots and cell states as
   ae_light_grid_commit on a CPU grid holding the same reports, without
   moving the accumulators or CDFs to the host (only 4 bytes a cell each way,
   to order the cells). The device grid then samples the new distributions;
   the CPU grid is not touched. out_active_cells (may be NULL): cells with
   their own distribution. AE_ERROR_UNSUPPORTED without
   cl_khr_int64_base_atomics. */
AE_API ae_status ae_opencl_grid_commit(ae_opencl_grid *dgrid, uint32_t *out_active_cells);

AE_EXTERN_C_END

#endif
