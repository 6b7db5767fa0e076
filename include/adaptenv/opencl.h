/* adaptenv_opencl: the optional OpenCL part of adaptenv (CMake option
   AE_WITH_OPENCL, library adaptenv::adaptenv_opencl; the core never links
   OpenCL). opencl/README.md is the user's guide.

   - Device code for a renderer's own kernels: ae_opencl_device_source()
     (ae_cl_sample, ae_cl_pdf, ae_cl_grid_sample, ...) on the buffers that
     ae_opencl_sampler_buffers_get / ae_opencl_grid_buffers_get export
     (layouts in <adaptenv/opencl/layout.h>).
   - Host side: a context, device tables (uploaded or built on the device),
     light grids (uploaded, or learned and committed on the device) and batch
     sample / pdf calls, with the CPU's integers.

   Device requirements: OpenCL 1.2+, cl_khr_fp64; cl_khr_int64_base_atomics
   for device learning (AE_ERROR_UNSUPPORTED without it). Every OpenCL failure
   gives a status and a message naming the call and the OpenCL error.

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
/* Builds the tables on the device from the map: the same integers as
   ae_sampler_create with the same config (NULL: defaults; table_bits 64:
   AE_ERROR_UNSUPPORTED). The map may be released afterwards. */
AE_API ae_status ae_opencl_sampler_build(ae_opencl *cl, const ae_envmap *map,
                                         const ae_sampler_config *config,
                                         ae_opencl_sampler **out);
/* The same from pixels already on the device: width * height * info.channels
   floats, packed, top row first, exactly what the map stores (opencl/README.md).
   Only read during the call; AE_ERROR_INVALID_ARGUMENT when too small. */
AE_API ae_status ae_opencl_sampler_build_mem(ae_opencl *cl, const ae_envmap *map,
                                             const ae_sampler_config *config, cl_mem pixels,
                                             ae_opencl_sampler **out);
AE_API void ae_opencl_sampler_release(ae_opencl_sampler *sampler);

/* The buffers a renderer's kernel passes to the device code (layouts in
   adaptenv/opencl/layout.h). Owned by the ae_opencl_sampler. */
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
  cl_mem acc;                  /* learning accumulators (adaptenv/opencl/layout.h) */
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
/* Reports `points` learning points of rays_per_point rays each (tiles[],
   weights[] and values[] point-major), summed on the device as ae_light_grid_report. */
AE_API ae_status ae_opencl_grid_report_batch(ae_opencl_grid *dgrid, size_t points,
                                             uint32_t rays_per_point, const uint32_t *cells,
                                             const uint32_t *tiles, const float *weights,
                                             const float *values);
/* Adds the device accumulators (learning points and next-event reports)
   into the CPU grid (as if every report had been made there) and clears
   them. Then ae_light_grid_commit(grid) on the host and
   ae_opencl_grid_update. */
AE_API ae_status ae_opencl_grid_merge_learning(ae_opencl_grid *dgrid, ae_light_grid *grid);
/* Next-event reports of samples drawn from the device copy's committed
   distributions (ae_light_report, as ae_light_grid_report_samples takes
   them), summed on the device with 64-bit integer atomics: the same sums
   whatever the order, so that ae_opencl_grid_merge_learning and a host
   commit give what ae_light_grid_report_samples of the same reports gives.
   The whole batch is checked first: a batch with a bad report adds nothing.
   Keep the device copy current (ae_opencl_grid_update after each commit). */
AE_API ae_status ae_opencl_grid_report_samples(ae_opencl_grid *dgrid,
                                               const ae_light_report *reports, size_t count);
/* The same from a device buffer of `count` reports (ae_cl_report, the same
   40-byte layout), e.g. written by the renderer's kernels; checked on the
   device, the first bad one's message read back. */
AE_API ae_status ae_opencl_grid_report_samples_mem(ae_opencl_grid *dgrid, size_t count,
                                                   cl_mem reports);
/* Commits on the device what ae_opencl_grid_report_batch accumulated: the same
   CDFs and cell states as ae_light_grid_commit; the CPU grid is not touched.
   Next-event reports are not part of it: merge them and commit on the host.
   out_active_cells (may be NULL): cells with their own distribution. */
AE_API ae_status ae_opencl_grid_commit(ae_opencl_grid *dgrid, uint32_t *out_active_cells);

AE_EXTERN_C_END

#endif
