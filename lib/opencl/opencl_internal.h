/* adaptenv_opencl's internals, shared by the files of lib/opencl: the
   handles' structs, the kernel list and the buffer and launch helpers
   (opencl_buffers.c). */
#ifndef AE_OPENCL_INTERNAL_H
#define AE_OPENCL_INTERNAL_H

#include <adaptenv/opencl.h>

#include "grid/light_grid_internal.h"
#include "sampler/sampler_internal.h"

#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Embedded sources (generated from opencl/ at build time). */
extern const char ae__cl_device_source[];
extern const size_t ae__cl_device_source_length;
extern const char ae__cl_kernels_source[];

/* The kernels, in the order of their names in opencl.c. */
enum {
  AE_K_SAMPLE, AE_K_PDF, AE_K_GRID_SAMPLE, AE_K_GRID_PDF, AE_K_CELL_OF_POINT, AE_K_LEARNING_RAYS,
  AE_K_LEARN_REPORT, AE_K_SAT_BUILD, AE_K_TILE_CDF, AE_K_PDF_FIX, AE_K_GRID_PDF_FIX,
  AE_K_COMMIT_CLASSIFY, AE_K_COMMIT_CELL, AE_K_COMMIT_LAYOUT, AE_K_GRID_REPORT, AE_K_COUNT
};
/* The kernels that need cl_khr_int64_base_atomics (built without AE_CL_NO_LEARNING). */
#define AE_K_LEARNING(k) ((k) == AE_K_LEARN_REPORT || (k) >= AE_K_COMMIT_CLASSIFY)

struct ae_opencl {
  cl_platform_id platform;
  cl_device_id device;
  cl_context context;
  cl_command_queue queue;
  cl_program program;
  cl_kernel kernels[AE_K_COUNT];
  int has_int64_atomics;
  uint32_t lanes; /* queries a work-item of the sample / pdf kernels (AE_CL_LANES) */
  uint32_t build_wg; /* work-group size of the table build and commit kernels */
  int host_memory; /* a CPU device: its buffers are host memory */
  size_t batch_local; /* work-group size of the batch kernels (0: the runtime's choice) */
  size_t max_wg;
  uint64_t max_alloc, max_total, used;
  char name[256];
};

typedef struct ae__io {
  cl_mem mem[5];
  size_t size[5];
} ae__io;

struct ae_opencl_sampler {
  ae_opencl *cl;
  cl_mem map, tiles, tile_cdf, table, row_cdf, cos_edge, row_omega;
  ae_cl_map host_map;
  uint32_t num_tiles;
  uint64_t table_entries, row_entries;
  size_t bytes;
  ae__io io;
  /* ae_k_pdf's lookups: per tile P(t), rounded as ae_cl_pixel_prob rounds it;
     W tile columns of the pixel columns, then H first tiles of the rows */
  cl_mem tile_p, tile_look;
  cl_mem fix;        /* ae_k_pdf's list of directions near a pixel edge */
  size_t fix_size;
};

struct ae_opencl_grid {
  ae_opencl *cl;
  ae_opencl_sampler *sampler;
  cl_mem grid, slot, cell_cdf, acc, ray_tiles, ray_weights;
  cl_mem energy_share, base_prob; /* per tile, for the device commit */
  uint32_t num_cells, num_tiles, rays_per_point;
  size_t cdf_entries, bytes;
  ae_cl_grid host_grid;           /* what the grid buffer holds */
  /* the commit's parameters, as the core's commit converts them */
  double pool_k, alpha, min_gain;
  int cell_mean; /* AE_MIS_CELL_MEAN: the device commit does not compensate */
  uint32_t min_points;
  ae__io io;
  /* next-event reports (opencl_grid_reports.c; layout.h): their sums
     (allocated on the first report), the cells that stopped learning, and
     1 / sum E */
  cl_mem rep, closed;
  double inv_total;
};

/* Reports a failed OpenCL call `what` of `fn`: AE_ERROR_OUT_OF_MEMORY for the
   allocation failures, AE_ERROR_UNSUPPORTED otherwise (opencl.c). */
ae_status ae__cl_fail(cl_int e, const char *fn, const char *what);

/* A buffer of `bytes` (0: 8) within the device's limits, counted in cl->used
   and in *account (if not NULL); `host` is copied unless CL_MEM_USE_HOST_PTR. */
ae_status ae__cl_buffer(ae_opencl *cl, const char *fn, cl_mem_flags flags, size_t bytes,
                        const void *host, cl_mem *out, size_t *account);
/* Releases *m (if any), uncounts it and sets it to NULL. */
void ae__cl_release_mem(ae_opencl *cl, cl_mem *m);
/* Scratch I/O buffer slot i of at least `bytes`. */
ae_status ae__cl_io_get(ae_opencl *cl, ae__io *io, int i, size_t bytes, const char *fn);
void ae__cl_io_free(ae_opencl *cl, ae__io *io);
/* Blocking transfers between a buffer's start and host memory. */
ae_status ae__cl_write(ae_opencl *cl, cl_mem m, size_t bytes, const void *p, const char *fn);
ae_status ae__cl_read(ae_opencl *cl, cl_mem m, size_t bytes, void *p, const char *fn);
ae_status ae__cl_set_arg(cl_kernel k, cl_uint i, size_t size, const void *v, const char *fn);
/* m NULL: a NULL buffer argument. */
ae_status ae__cl_set_mem(cl_kernel k, cl_uint i, cl_mem m, const char *fn);
/* Runs k over `global` work-items (rounded up to whole work-groups of `local`,
   0: cl->batch_local or the runtime's choice) and waits for it. */
ae_status ae__cl_run(ae_opencl *cl, cl_kernel k, size_t global, size_t local, const char *fn);
/* Work-items of a pdf kernel for `count` queries (AE_CL_PDF_GROUPS). */
size_t ae__cl_pdf_work_items(const ae_opencl *cl, size_t count);
/* Work-group size of the table build and commit kernels for k. */
uint32_t ae__cl_wg(ae_opencl *cl, cl_kernel k);

/* Next-event reports (opencl_grid_reports.c): uploads which cells of the
   host grid stopped learning (with the committed state); adds the device's
   report sums into the host grid and clears them (ae_opencl_grid_merge_learning);
   releases their buffers. */
ae_status ae__cl_grid_upload_closed(ae_opencl_grid *dg, const ae_light_grid *g, const char *fn);
ae_status ae__cl_grid_merge_reports(ae_opencl_grid *dg, ae_light_grid *g, const char *fn);
void ae__cl_grid_release_reports(ae_opencl_grid *dg);

/* Argument checks of the batch calls (opencl_queries.c). */
ae_status ae__cl_check_count(size_t count, const char *fn);
ae_status ae__cl_check_cells(const ae_opencl_grid *dg, size_t count, const uint32_t *cells,
                             const char *fn);

#endif
