/* adaptenv_opencl: host side of the OpenCL backend (include/adaptenv/opencl.h).
   It is a library of its own on top of libadaptenv, yet it reads the core's
   internal structs (sampler, map, light grid, learning accumulators) to
   export their buffers without copies: it is only valid against the core of
   the same source tree, which ae_opencl_create checks through the version
   (AE_ERROR_MISMATCH otherwise). The device code is embedded at build time
   (ae_cl_source.c). */
#include <adaptenv/opencl.h>
#include <adaptenv/version.h>

#include "grid/light_grid_internal.h"
#include "sampler/sampler_internal.h"

#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

_Static_assert(sizeof(ae_cl_tile) == 40, "ae_cl_tile layout");
_Static_assert(sizeof(ae_cl_map) == 80, "ae_cl_map layout");
_Static_assert(sizeof(ae_cl_grid) == 128, "ae_cl_grid layout");
_Static_assert(AE_CL_NO_SLOT == AE_LG_NO_SLOT, "no-slot marker");
_Static_assert(AE_CL_CELL_ADAPTIVE == AE_CELL_ADAPTIVE &&
                   AE_CL_CELL_UNVISITED == AE_CELL_UNVISITED &&
                   AE_CL_CELL_FEW_POINTS == AE_CELL_FEW_POINTS &&
                   AE_CL_CELL_OCCLUDED == AE_CELL_OCCLUDED &&
                   AE_CL_CELL_NO_GAIN == AE_CELL_NO_GAIN,
               "cell states");

/* Embedded sources (generated from opencl/ at build time). */
extern const char ae__cl_device_source[];
extern const size_t ae__cl_device_source_length;
extern const char ae__cl_kernels_source[];

enum {
  K_SAMPLE, K_PDF, K_GRID_SAMPLE, K_GRID_PDF, K_CELL_OF_POINT, K_LEARNING_RAYS, K_LEARN_REPORT,
  K_SAT_BUILD, K_TILE_CDF, K_PDF_FIX, K_GRID_PDF_FIX, K_COMMIT_CLASSIFY, K_COMMIT_CELL,
  K_COMMIT_LAYOUT, K_COUNT
};
/* The kernels that need cl_khr_int64_base_atomics (built without AE_CL_NO_LEARNING). */
#define AE_K_LEARNING(k) ((k) == K_LEARN_REPORT || (k) >= K_COMMIT_CLASSIFY)
static const char *const ae_kernel_names[K_COUNT] = {
    "ae_k_sample",        "ae_k_pdf",           "ae_k_grid_sample",
    "ae_k_grid_pdf",      "ae_k_cell_of_point", "ae_k_learning_rays",
    "ae_k_learn_report",  "ae_k_sat_build",     "ae_k_tile_cdf",
    "ae_k_pdf_fix",       "ae_k_grid_pdf_fix",  "ae_k_commit_classify",
    "ae_k_commit_cell",   "ae_k_commit_layout"};

struct ae_opencl {
  cl_platform_id platform;
  cl_device_id device;
  cl_context context;
  cl_command_queue queue;
  cl_program program;
  cl_kernel kernels[K_COUNT];
  int has_int64_atomics;
  uint32_t lanes; /* queries a work-item of the sample / pdf kernels (AE_CL_LANES) */
  uint32_t build_wg; /* work-group size of the table build and commit kernels */
  int host_memory; /* a CPU device: its buffers are host memory */
  size_t batch_local; /* work-group size of the batch kernels (0: the runtime's choice) */
  size_t max_wg;
  uint64_t max_alloc, max_total, used;
  char name[256];
};

typedef struct ae_io {
  cl_mem mem[5];
  size_t size[5];
} ae_io;

struct ae_opencl_sampler {
  ae_opencl *cl;
  cl_mem map, tiles, tile_cdf, table, row_cdf, cos_edge, row_omega;
  ae_cl_map host_map;
  uint32_t num_tiles;
  uint64_t table_entries, row_entries;
  size_t bytes;
  ae_io io;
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
  uint32_t min_points;
  ae_io io;
};

/* ---- errors ------------------------------------------------------------- */

static const char *ae_cl_error_name(cl_int e) {
  switch (e) {
#define N(x) case x: return #x;
    N(CL_DEVICE_NOT_FOUND) N(CL_DEVICE_NOT_AVAILABLE) N(CL_COMPILER_NOT_AVAILABLE)
    N(CL_MEM_OBJECT_ALLOCATION_FAILURE) N(CL_OUT_OF_RESOURCES) N(CL_OUT_OF_HOST_MEMORY)
    N(CL_BUILD_PROGRAM_FAILURE) N(CL_INVALID_VALUE) N(CL_INVALID_PLATFORM) N(CL_INVALID_DEVICE)
    N(CL_INVALID_CONTEXT) N(CL_INVALID_COMMAND_QUEUE) N(CL_INVALID_MEM_OBJECT)
    N(CL_INVALID_BUFFER_SIZE) N(CL_INVALID_PROGRAM) N(CL_INVALID_KERNEL_NAME)
    N(CL_INVALID_KERNEL) N(CL_INVALID_ARG_INDEX) N(CL_INVALID_ARG_VALUE) N(CL_INVALID_ARG_SIZE)
    N(CL_INVALID_KERNEL_ARGS) N(CL_INVALID_WORK_GROUP_SIZE) N(CL_INVALID_WORK_ITEM_SIZE)
    N(CL_INVALID_GLOBAL_WORK_SIZE) N(CL_INVALID_OPERATION) N(CL_INVALID_BUILD_OPTIONS)
#undef N
  case -1001: return "CL_PLATFORM_NOT_FOUND_KHR";
  default: return "CL error";
  }
}

static ae_status ae_cl_fail(cl_int e, const char *fn, const char *what) {
  ae_status st = (e == CL_MEM_OBJECT_ALLOCATION_FAILURE || e == CL_OUT_OF_RESOURCES ||
                  e == CL_OUT_OF_HOST_MEMORY || e == CL_INVALID_BUFFER_SIZE)
                     ? AE_ERROR_OUT_OF_MEMORY
                     : AE_ERROR_UNSUPPORTED;
  return ae_report_error(st, "%s: %s failed with %d (%s)%s", fn, what, (int)e, ae_cl_error_name(e),
                         st == AE_ERROR_OUT_OF_MEMORY ? ": out of device memory" : "");
}

/* ---- context -------------------------------------------------------------- */

void ae_opencl_config_init(ae_opencl_config *config) {
  if (!config)
    return;
  memset(config, 0, sizeof *config);
  config->struct_size = sizeof *config;
}

const char *ae_opencl_device_source(size_t *out_length) {
  if (out_length)
    *out_length = ae__cl_device_source_length;
  return ae__cl_device_source;
}

uint32_t ae_opencl_platform_count(void) {
  cl_uint n = 0;
  if (clGetPlatformIDs(0, NULL, &n) != CL_SUCCESS)
    return 0;
  return n;
}

static int ae_has_ext(cl_device_id d, const char *ext) {
  size_t n = 0;
  if (clGetDeviceInfo(d, CL_DEVICE_EXTENSIONS, 0, NULL, &n) != CL_SUCCESS || !n)
    return 0;
  char *s = (char *)malloc(n + 1);
  if (!s)
    return 0;
  int found = 0;
  if (clGetDeviceInfo(d, CL_DEVICE_EXTENSIONS, n, s, NULL) == CL_SUCCESS) {
    s[n] = 0;
    size_t len = strlen(ext);
    for (const char *p = strstr(s, ext); p && !found; p = strstr(p + 1, ext))
      found = (p == s || p[-1] == ' ') && (p[len] == ' ' || p[len] == 0);
  }
  free(s);
  return found;
}

/* Device `index` of platform `pi`, GPUs / accelerators before the others. */
static ae_status ae_pick_device(uint32_t pi, uint32_t di, cl_platform_id *op, cl_device_id *od) {
  const char *fn = "ae_opencl_create";
  cl_uint np = 0;
  cl_int e = clGetPlatformIDs(0, NULL, &np);
  if (e != CL_SUCCESS || np == 0)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: no OpenCL platform (clGetPlatformIDs: %d %s); install an ICD "
                           "(e.g. pocl-opencl-icd); with PoCL, set POCL_CACHE_DIR to a writable "
                           "folder",
                           fn, (int)e, e == CL_SUCCESS ? "0 platforms" : ae_cl_error_name(e));
  if (pi >= np)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: platform index %u >= %u platforms", fn, pi,
                           np);
  cl_platform_id plats[64];
  if (np > 64)
    np = 64;
  if ((e = clGetPlatformIDs(np, plats, NULL)) != CL_SUCCESS)
    return ae_cl_fail(e, fn, "clGetPlatformIDs");
  cl_device_id devs[64];
  cl_uint nd = 0, total = 0;
  const cl_device_type types[2] = {CL_DEVICE_TYPE_GPU | CL_DEVICE_TYPE_ACCELERATOR,
                                   CL_DEVICE_TYPE_CPU | CL_DEVICE_TYPE_DEFAULT |
                                       CL_DEVICE_TYPE_CUSTOM};
  for (int k = 0; k < 2 && total < 64; ++k) {
    nd = 0;
    e = clGetDeviceIDs(plats[pi], types[k], 64 - total, devs + total, &nd);
    if (e == CL_SUCCESS)
      total += nd;
    else if (e != CL_DEVICE_NOT_FOUND)
      return ae_cl_fail(e, fn, "clGetDeviceIDs");
  }
  if (total == 0)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: platform %u has no OpenCL device (clGetDeviceIDs: "
                           "CL_DEVICE_NOT_FOUND; with PoCL this also means POCL_CACHE_DIR is "
                           "not a writable folder)",
                           fn, pi);
  if (di >= total)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: device index %u >= %u devices", fn, di,
                           total);
  *op = plats[pi];
  *od = devs[di];
  return AE_SUCCESS;
}

static ae_status ae_build_program(ae_opencl *cl, const ae_opencl_config *cfg) {
  const char *fn = "ae_opencl_create";
  const char *srcs[3] = {ae__cl_device_source, ae__cl_kernels_source,
                         cfg->extra_source ? cfg->extra_source : ""};
  cl_int e;
  cl->program = clCreateProgramWithSource(cl->context, 3, srcs, NULL, &e);
  if (e != CL_SUCCESS)
    return ae_cl_fail(e, fn, "clCreateProgramWithSource");
  /* On a CPU device a work-group runs on one thread, where every local
     atomic is a locked instruction: the table build's histograms count in
     per-work-item rows there instead. AE_OPENCL_HIST_ROWS (testing) forces
     a row count, 0 for the atomics. */
  cl_device_type type = 0;
  clGetDeviceInfo(cl->device, CL_DEVICE_TYPE, sizeof type, &type, NULL);
  /* Two rows, not one: with a single row PoCL 3.1 returns the tile CDF
     kernel's floors (its one row, n = tiles, h = 1) unscanned and without
     the rounding's extra units, as if work-item 0's last row pass never ran;
     with or without the few-candidates step, with either PoCL work-group
     method, at every work-group size above 1. The table build and the
     commit came out right, and 2, 4 and 16 rows are right everywhere. */
  int hist_rows = (type & CL_DEVICE_TYPE_CPU) ? 2 : 0;
  const char *env = getenv("AE_OPENCL_HIST_ROWS");
  if (env && atoi(env) >= 0 && atoi(env) <= 64)
    hist_rows = atoi(env);
  /* The same reason for 8 queries a work-item in the sample and pdf kernels
     there: their direction arithmetic runs in double8, which a CPU runtime
     does not do by itself across work-items; for the same reason the table
     build's and the commit's elementwise passes run 8 entries at a time
     there. AE_OPENCL_LANES=1 (testing) keeps one. CPU devices also get the
     in-tile search's prefetches (AE_CL_PREFETCH): a GPU hides its misses
     with other warps instead. */
  cl->lanes = (type & CL_DEVICE_TYPE_CPU) ? 8 : 1;
  /* A CPU runtime also runs a work-group's work-items one after the other
     between barriers: a table of 4096 entries or a cell of 512 tiles gains
     nothing from more of them, only the cost of stepping each through the
     build's barriers, and with one the passes run straight through in 8-wide
     vectors (PoCL, paired runs, 2048x1024 map: table build 27 ms with 256,
     13-15 with 16, 11-12 with 1; commit 1.0 -> 1.3-1.4x the CPU's speed
     from 16 to 1). */
  cl->build_wg = (type & CL_DEVICE_TYPE_CPU) ? 1 : 256;
  cl->host_memory = (type & CL_DEVICE_TYPE_CPU) != 0;
  env = getenv("AE_OPENCL_LANES");
  if (env && (atoi(env) == 1 || atoi(env) == 8))
    cl->lanes = (uint32_t)atoi(env);
  char options[1024];
  snprintf(options, sizeof options, "%s -DAE_CL_HIST_ROWS=%d -DAE_CL_LANES=%u %s %s",
           cl->has_int64_atomics ? "" : "-DAE_CL_NO_LEARNING", hist_rows, cl->lanes,
           (type & CL_DEVICE_TYPE_CPU) ? "-DAE_CL_PREFETCH" : "",
           cfg->build_options ? cfg->build_options : "");
  e = clBuildProgram(cl->program, 1, &cl->device, options, NULL, NULL);
  if (e != CL_SUCCESS) {
    size_t n = 0;
    char *log = NULL;
    if (clGetProgramBuildInfo(cl->program, cl->device, CL_PROGRAM_BUILD_LOG, 0, NULL, &n) ==
            CL_SUCCESS &&
        (log = (char *)malloc(n + 1)) != NULL) {
      if (clGetProgramBuildInfo(cl->program, cl->device, CL_PROGRAM_BUILD_LOG, n, log, NULL) !=
          CL_SUCCESS)
        n = 0;
      log[n] = 0;
    }
    if (cfg->build_log && cfg->build_log_capacity)
      snprintf(cfg->build_log, cfg->build_log_capacity, "%s", log ? log : "");
    ae_status st = ae_report_error(AE_ERROR_UNSUPPORTED,
                                   "%s: clBuildProgram failed with %d (%s) on %s; build log: %.300s",
                                   fn, (int)e, ae_cl_error_name(e), cl->name, log ? log : "");
    free(log);
    return st;
  }
  for (int k = 0; k < K_COUNT; ++k) {
    if (!cl->has_int64_atomics && AE_K_LEARNING(k))
      continue;
    cl->kernels[k] = clCreateKernel(cl->program, ae_kernel_names[k], &e);
    if (e != CL_SUCCESS)
      return ae_cl_fail(e, fn, ae_kernel_names[k]);
  }
  return AE_SUCCESS;
}

ae_status ae_opencl_create(const ae_opencl_config *config, ae_opencl **out_cl) {
  const char *fn = "ae_opencl_create";
  if (!out_cl)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: out_cl is NULL", fn);
  *out_cl = NULL;
  if (ae_version() != AE_VERSION)
    return ae_report_error(AE_ERROR_MISMATCH,
                           "%s: adaptenv_opencl %s reads the core's internals and needs "
                           "libadaptenv %s, but %s is loaded",
                           fn, AE_VERSION_STRING, AE_VERSION_STRING, ae_version_string());
  ae_opencl_config cfg;
  ae_opencl_config_init(&cfg);
  if (config) {
    if (config->struct_size < offsetof(ae_opencl_config, build_options) ||
        config->struct_size > sizeof cfg)
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: bad ae_opencl_config.struct_size %zu",
                             fn, config->struct_size);
    memcpy(&cfg, config, config->struct_size);
  }
  ae_opencl *cl = (ae_opencl *)calloc(1, sizeof *cl);
  if (!cl)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  ae_status st = AE_SUCCESS;
  cl_int e = CL_SUCCESS;
  if (cfg.queue && !cfg.context) {
    e = clGetCommandQueueInfo(cfg.queue, CL_QUEUE_CONTEXT, sizeof cfg.context, &cfg.context, NULL);
    if (e == CL_SUCCESS && !cfg.device)
      e = clGetCommandQueueInfo(cfg.queue, CL_QUEUE_DEVICE, sizeof cfg.device, &cfg.device, NULL);
    if (e != CL_SUCCESS) {
      st = ae_cl_fail(e, fn, "clGetCommandQueueInfo");
      goto fail;
    }
  }
  if (cfg.context) {
    cl->context = cfg.context;
    clRetainContext(cl->context);
    cl->device = cfg.device;
    if (!cl->device &&
        (e = clGetContextInfo(cl->context, CL_CONTEXT_DEVICES, sizeof cl->device, &cl->device,
                              NULL)) != CL_SUCCESS) {
      st = ae_cl_fail(e, fn, "clGetContextInfo(CL_CONTEXT_DEVICES)");
      goto fail;
    }
    clGetDeviceInfo(cl->device, CL_DEVICE_PLATFORM, sizeof cl->platform, &cl->platform, NULL);
  } else {
    if ((st = ae_pick_device(cfg.platform_index, cfg.device_index, &cl->platform, &cl->device)) !=
        AE_SUCCESS)
      goto fail;
    cl->context = clCreateContext(NULL, 1, &cl->device, NULL, NULL, &e);
    if (e != CL_SUCCESS) {
      cl->context = NULL;
      st = ae_cl_fail(e, fn, "clCreateContext");
      goto fail;
    }
  }
  {
    char pname[120] = "", dname[120] = "";
    if (cl->platform)
      clGetPlatformInfo(cl->platform, CL_PLATFORM_NAME, sizeof pname, pname, NULL);
    clGetDeviceInfo(cl->device, CL_DEVICE_NAME, sizeof dname, dname, NULL);
    pname[sizeof pname - 1] = dname[sizeof dname - 1] = 0;
    snprintf(cl->name, sizeof cl->name, "%s: %s", pname, dname);
  }
  if (!ae_has_ext(cl->device, "cl_khr_fp64")) {
    st = ae_report_error(AE_ERROR_UNSUPPORTED,
                         "%s: device %s lacks cl_khr_fp64, which the device code needs", fn,
                         cl->name);
    goto fail;
  }
  cl->has_int64_atomics = ae_has_ext(cl->device, "cl_khr_int64_base_atomics");
  if (cfg.queue) {
    cl->queue = cfg.queue;
    clRetainCommandQueue(cl->queue);
  } else {
    cl->queue = clCreateCommandQueueWithProperties(cl->context, cl->device, NULL, &e);
    if (e != CL_SUCCESS) {
      cl->queue = NULL;
      st = ae_cl_fail(e, fn, "clCreateCommandQueueWithProperties");
      goto fail;
    }
  }
  {
    cl_ulong alloc = 0, global = 0;
    clGetDeviceInfo(cl->device, CL_DEVICE_MAX_MEM_ALLOC_SIZE, sizeof alloc, &alloc, NULL);
    clGetDeviceInfo(cl->device, CL_DEVICE_GLOBAL_MEM_SIZE, sizeof global, &global, NULL);
    clGetDeviceInfo(cl->device, CL_DEVICE_MAX_WORK_GROUP_SIZE, sizeof cl->max_wg, &cl->max_wg,
                    NULL);
    cl->max_alloc = alloc;
    cl->max_total = global;
    if (cfg.max_device_bytes && (!cl->max_total || cfg.max_device_bytes < cl->max_total))
      cl->max_total = cfg.max_device_bytes;
  }
  if ((st = ae_build_program(cl, &cfg)) != AE_SUCCESS)
    goto fail;
  {
    const char *env = getenv("AE_OPENCL_LOCAL");
    if (env && atoi(env) > 0)
      cl->batch_local = (size_t)atoi(env);
  }
  *out_cl = cl;
  return AE_SUCCESS;
fail:
  ae_opencl_release(cl);
  return st;
}

void ae_opencl_release(ae_opencl *cl) {
  if (!cl)
    return;
  for (int k = 0; k < K_COUNT; ++k)
    if (cl->kernels[k])
      clReleaseKernel(cl->kernels[k]);
  if (cl->program)
    clReleaseProgram(cl->program);
  if (cl->queue)
    clReleaseCommandQueue(cl->queue);
  if (cl->context)
    clReleaseContext(cl->context);
  free(cl);
}

cl_context ae_opencl_context(const ae_opencl *cl) { return cl ? cl->context : NULL; }
cl_command_queue ae_opencl_queue(const ae_opencl *cl) { return cl ? cl->queue : NULL; }
cl_device_id ae_opencl_device(const ae_opencl *cl) { return cl ? cl->device : NULL; }
cl_program ae_opencl_program(const ae_opencl *cl) { return cl ? cl->program : NULL; }
const char *ae_opencl_device_name(const ae_opencl *cl) { return cl ? cl->name : ""; }

/* ---- buffers -------------------------------------------------------------- */

static ae_status ae_buffer(ae_opencl *cl, const char *fn, cl_mem_flags flags, size_t bytes,
                           const void *host, cl_mem *out, size_t *account) {
  if (bytes == 0)
    bytes = 8;
  if ((cl->max_alloc && bytes > cl->max_alloc) ||
      (cl->max_total && cl->used + bytes > cl->max_total))
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "%s: out of device memory: a %zu-byte buffer exceeds the limit of %s "
                           "(max allocation %llu, total %llu, in use %llu bytes)",
                           fn, bytes, cl->name, (unsigned long long)cl->max_alloc,
                           (unsigned long long)cl->max_total, (unsigned long long)cl->used);
  cl_int e;
  if (host && !(flags & CL_MEM_USE_HOST_PTR))
    flags |= CL_MEM_COPY_HOST_PTR;
  *out = clCreateBuffer(cl->context, flags, bytes, (void *)host, &e);
  if (e != CL_SUCCESS) {
    *out = NULL;
    return ae_cl_fail(e, fn, "clCreateBuffer");
  }
  cl->used += bytes;
  if (account)
    *account += bytes;
  return AE_SUCCESS;
}

static void ae_release_mem(ae_opencl *cl, cl_mem *m) {
  if (*m) {
    size_t sz = 0;
    if (clGetMemObjectInfo(*m, CL_MEM_SIZE, sizeof sz, &sz, NULL) == CL_SUCCESS && sz <= cl->used)
      cl->used -= sz;
    clReleaseMemObject(*m);
    *m = NULL;
  }
}

/* Scratch I/O buffer slot i of at least `bytes`. */
static ae_status ae_io_get(ae_opencl *cl, ae_io *io, int i, size_t bytes, const char *fn) {
  if (io->mem[i] && io->size[i] >= bytes)
    return AE_SUCCESS;
  ae_release_mem(cl, &io->mem[i]);
  io->size[i] = 0;
  ae_status st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, bytes, NULL, &io->mem[i], NULL);
  if (st == AE_SUCCESS)
    io->size[i] = bytes ? bytes : 8;
  return st;
}

static void ae_io_free(ae_opencl *cl, ae_io *io) {
  for (int i = 0; i < 5; ++i)
    ae_release_mem(cl, &io->mem[i]);
}

static ae_status ae_write(ae_opencl *cl, cl_mem m, size_t bytes, const void *p, const char *fn) {
  cl_int e = clEnqueueWriteBuffer(cl->queue, m, CL_TRUE, 0, bytes, p, 0, NULL, NULL);
  return e == CL_SUCCESS ? AE_SUCCESS : ae_cl_fail(e, fn, "clEnqueueWriteBuffer");
}

static ae_status ae_read(ae_opencl *cl, cl_mem m, size_t bytes, void *p, const char *fn) {
  cl_int e = clEnqueueReadBuffer(cl->queue, m, CL_TRUE, 0, bytes, p, 0, NULL, NULL);
  return e == CL_SUCCESS ? AE_SUCCESS : ae_cl_fail(e, fn, "clEnqueueReadBuffer");
}

static ae_status ae_set_arg(cl_kernel k, cl_uint i, size_t size, const void *v, const char *fn) {
  cl_int e = clSetKernelArg(k, i, size, v);
  return e == CL_SUCCESS ? AE_SUCCESS : ae_cl_fail(e, fn, "clSetKernelArg");
}

static ae_status ae_set_mem(cl_kernel k, cl_uint i, cl_mem m, const char *fn) {
  return ae_set_arg(k, i, sizeof(cl_mem), m ? (const void *)&m : NULL, fn);
}

static ae_status ae_run(ae_opencl *cl, cl_kernel k, size_t global, size_t local, const char *fn) {
  if (global == 0)
    return AE_SUCCESS;
  if (!local && cl->batch_local)
    local = cl->batch_local;
  size_t g = local ? (global + local - 1) / local * local : global;
  cl_int e = clEnqueueNDRangeKernel(cl->queue, k, 1, NULL, &g, local ? &local : NULL, 0, NULL,
                                    NULL);
  if (e == CL_SUCCESS)
    e = clFinish(cl->queue);
  return e == CL_SUCCESS ? AE_SUCCESS : ae_cl_fail(e, fn, "clEnqueueNDRangeKernel");
}

/* Work-items of a pdf kernel for `count` queries (AE_CL_PDF_GROUPS). */
static size_t ae_pdf_work_items(const ae_opencl *cl, size_t count) {
  const size_t per = cl->lanes == 8 ? 8 * (size_t)AE_CL_PDF_GROUPS : cl->lanes;
  return (count + per - 1) / per;
}

/* ---- device samplers ------------------------------------------------------ */

static void ae_fill_map(const ae_envmap *m, uint32_t rows, uint32_t cols, int constant,
                        ae_cl_map *out) {
  memset(out, 0, sizeof *out);
  out->width = m->width;
  out->height = m->height;
  out->tile_rows = rows;
  out->tile_cols = cols;
  out->num_tiles = rows * cols;
  out->is_constant = (ae_cl_u32)constant;
  out->rotated = (ae_cl_u32)m->rotated;
  out->channels = m->channels;
  memcpy(out->world_to_map, m->world_to_map, sizeof out->world_to_map);
}

static ae_opencl_sampler *ae_sampler_new(ae_opencl *cl) {
  ae_opencl_sampler *s = (ae_opencl_sampler *)calloc(1, sizeof *s);
  if (s)
    s->cl = cl;
  return s;
}

/* Common buffers: map, cos_edge, row_omega. */
static ae_status ae_sampler_common(ae_opencl_sampler *d, const ae_envmap *m, const char *fn) {
  ae_status st = ae_buffer(d->cl, fn, CL_MEM_READ_ONLY, sizeof d->host_map, &d->host_map, &d->map,
                           &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(d->cl, fn, CL_MEM_READ_ONLY, sizeof(double) * ((size_t)m->height + 1),
                   m->cos_edge, &d->cos_edge, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(d->cl, fn, CL_MEM_READ_ONLY, sizeof(double) * m->height, m->row_omega,
                   &d->row_omega, &d->bytes);
  return st;
}

ae_status ae_opencl_sampler_upload(ae_opencl *cl, const ae_sampler *s, ae_opencl_sampler **out) {
  const char *fn = "ae_opencl_sampler_upload";
  if (!out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
  *out = NULL;
  if (!cl || !s)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (s->info.table_bits != 32)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: the sampler has %u-bit tables; the device code reads 32-bit "
                           "tables only (create the sampler with table_bits 32)",
                           fn, s->info.table_bits);
  ae_opencl_sampler *d = ae_sampler_new(cl);
  if (!d)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  const ae_envmap *m = s->map;
  ae_fill_map(m, s->tile_rows, s->tile_cols, s->constant, &d->host_map);
  d->num_tiles = s->num_tiles;
  d->table_entries = s->table_entries;
  d->row_entries = s->row_entries;
  ae_cl_tile *tiles = (ae_cl_tile *)calloc(s->num_tiles, sizeof *tiles);
  ae_status st = tiles ? AE_SUCCESS : ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  for (uint32_t i = 0; tiles && i < s->num_tiles; ++i) {
    const ae_tile *t = &s->tiles[i];
    tiles[i].x0 = t->x0;
    tiles[i].y0 = t->y0;
    tiles[i].w = t->w;
    tiles[i].h = t->h;
    tiles[i].units = s->constant ? 0 : t->units;
    tiles[i].offset = t->offset == AE_NO_TABLE ? 0 : t->offset;
    tiles[i].row_offset = t->row_offset;
  }
  if (st == AE_SUCCESS)
    st = ae_sampler_common(d, m, fn);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof *tiles * s->num_tiles, tiles, &d->tiles,
                   &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * ((size_t)s->num_tiles + 1),
                   s->tile_cdf, &d->tile_cdf, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * s->table_entries,
                   s->table_entries ? s->table : NULL, &d->table, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * s->row_entries,
                   s->row_entries ? s->row_cdf : NULL, &d->row_cdf, &d->bytes);
  free(tiles);
  if (st != AE_SUCCESS) {
    ae_opencl_sampler_release(d);
    return st;
  }
  *out = d;
  return AE_SUCCESS;
}

static uint32_t ae_wg(ae_opencl *cl, cl_kernel k) {
  size_t kw = 0;
  if (clGetKernelWorkGroupInfo(k, cl->device, CL_KERNEL_WORK_GROUP_SIZE, sizeof kw, &kw, NULL) !=
      CL_SUCCESS)
    kw = 1;
  size_t lim = kw < cl->max_wg ? kw : cl->max_wg;
  uint32_t L = cl->build_wg;
  const char *env = getenv("AE_OPENCL_SAT_WG"); /* testing: other work-group sizes */
  if (env && atoi(env) > 0 && atoi(env) <= 256)
    L = (uint32_t)atoi(env);
  while (L > 1 && L > lim)
    L >>= 1;
  return L;
}

/* The tile CDF from a device array of tile energies (one work-group). */
static ae_status ae_run_tile_cdf(ae_opencl_sampler *d, cl_mem energy, cl_mem scratch,
                                 const char *fn) {
  ae_opencl *cl = d->cl;
  cl_kernel k = cl->kernels[K_TILE_CDF];
  cl_uint n = d->num_tiles, one = 1;
  ae_status st = ae_set_mem(k, 0, energy, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 1, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 2, sizeof one, &one, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 3, NULL, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 4, scratch, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 5, d->tile_cdf, fn);
  uint32_t L = ae_wg(cl, k);
  if (st == AE_SUCCESS) st = ae_run(cl, k, L, L, fn);
  return st;
}

/* dev_pixels: the map's pixels already on the device, or NULL to upload them. */
static ae_status ae_sampler_build_impl(ae_opencl *cl, const ae_envmap *m,
                                       const ae_sampler_config *config, cl_mem dev_pixels,
                                       const char *fn, ae_opencl_sampler **out) {
  if (!out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
  *out = NULL;
  if (!cl || !m)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (m->info.positive_pixels == 0)
    return ae_report_error(AE_ERROR_ZERO_ENERGY,
                           "%s: the %ux%u map has no pixel with positive importance", fn,
                           m->width, m->height);
  uint32_t rows = config ? config->tile_rows : 0, cols = config ? config->tile_cols : 0;
  if (config && config->struct_size != sizeof *config)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: bad ae_sampler_config.struct_size", fn);
  if (config && config->table_bits != 32 && config->table_bits != 0)
    return ae_report_error(config->table_bits == 64 ? AE_ERROR_UNSUPPORTED
                                                    : AE_ERROR_INVALID_ARGUMENT,
                           "%s: table_bits %u: the device builds 32-bit tables only", fn,
                           config->table_bits);
  if (rows == 0)
    rows = AE_DEFAULT_TILE_ROWS < m->height ? AE_DEFAULT_TILE_ROWS : m->height;
  if (cols == 0)
    cols = AE_DEFAULT_TILE_COLS < m->width ? AE_DEFAULT_TILE_COLS : m->width;
  if (rows > m->height || cols > m->width) /* the rule of ae_sampler_create */
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: %ux%u tiles do not fit a %ux%u map", fn,
                           rows, cols, m->width, m->height);
  if ((uint64_t)rows * cols > AE_MAX_QUANTIZE_COUNT)
    return ae_report_error(AE_ERROR_TOO_LARGE, "%s: %ux%u tiles exceed 2^31", fn, rows, cols);
  const uint32_t nt = rows * cols;
  ae_opencl_sampler *d = ae_sampler_new(cl);
  if (!d)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  const int constant = m->info.is_constant != 0;
  ae_fill_map(m, rows, cols, constant, &d->host_map);
  d->num_tiles = nt;
  ae_cl_tile *tiles = (ae_cl_tile *)calloc(nt, sizeof *tiles);
  double *energy = (double *)calloc(nt, sizeof(double));
  cl_mem pixels = NULL, scratch = NULL, denergy = NULL;
  ae_status st = tiles && energy ? AE_SUCCESS
                                 : ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  uint64_t offset = 0, row_offset = 0, largest = 0;
  for (uint32_t r = 0; st == AE_SUCCESS && r < rows; ++r) {
    uint32_t y0 = (uint32_t)((uint64_t)r * m->height / rows);
    uint32_t y1 = (uint32_t)((uint64_t)(r + 1) * m->height / rows);
    for (uint32_t c = 0; c < cols; ++c) {
      uint32_t x0 = (uint32_t)((uint64_t)c * m->width / cols);
      uint32_t x1 = (uint32_t)((uint64_t)(c + 1) * m->width / cols);
      ae_cl_tile *t = &tiles[r * cols + c];
      t->x0 = x0;
      t->y0 = y0;
      t->w = x1 - x0;
      t->h = y1 - y0;
      t->offset = constant ? 0 : offset;
      t->row_offset = constant ? 0 : row_offset;
      uint64_t n = (uint64_t)t->w * t->h;
      largest = n > largest ? n : largest;
      if (!constant) {
        offset += n;
        row_offset += t->h;
      } else {
        /* Same expression as the core's constant-map tile energy. */
        double value = ae__importance(m, m->pixels);
        energy[r * cols + c] = value * (m->cos_edge[t->y0] - m->cos_edge[t->y0 + t->h]) *
                               (2.0 * AE_PI * t->w / m->width);
      }
    }
  }
  if (st == AE_SUCCESS && largest > AE_MAX_QUANTIZE_COUNT)
    st = ae_report_error(AE_ERROR_TOO_LARGE, "%s: a tile of %llu pixels exceeds 2^31; use more tiles",
                         fn, (unsigned long long)largest);
  d->table_entries = offset;
  d->row_entries = row_offset;
  if (st == AE_SUCCESS)
    st = ae_sampler_common(d, m, fn);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof *tiles * nt, tiles, &d->tiles, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(uint32_t) * ((size_t)nt + 1), NULL,
                   &d->tile_cdf, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(uint32_t) * offset, NULL, &d->table,
                   &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(uint32_t) * row_offset, NULL, &d->row_cdf,
                   &d->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(double) * nt, constant ? energy : NULL,
                   &denergy, NULL);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE,
                   sizeof(uint64_t) * (offset > nt ? offset : nt), NULL, &scratch, NULL);
  const size_t pixel_bytes = sizeof(float) * (size_t)m->width * m->height * m->channels;
  if (st == AE_SUCCESS && !constant && dev_pixels) {
    size_t have = 0;
    cl_int e = clGetMemObjectInfo(dev_pixels, CL_MEM_SIZE, sizeof have, &have, NULL);
    if (e != CL_SUCCESS)
      st = ae_cl_fail(e, fn, "clGetMemObjectInfo(pixels)");
    else if (have < pixel_bytes)
      st = ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: the pixel buffer holds %zu bytes, the %ux%u map with %u channels "
                           "needs %zu",
                           fn, have, m->width, m->height, m->channels, pixel_bytes);
  }
  if (st == AE_SUCCESS && !constant) {
    /* A CPU device reads the map where it is (the buffer is gone before
       this returns); a GPU gets a copy. */
    if (!dev_pixels)
      st = ae_buffer(cl, fn, CL_MEM_READ_ONLY | (cl->host_memory ? CL_MEM_USE_HOST_PTR : 0),
                     pixel_bytes, m->pixels, &pixels, NULL);
    cl_kernel k = cl->kernels[K_SAT_BUILD];
    cl_uint width = m->width, channels = m->channels;
    double c0 = m->coeff[0], c1 = m->coeff[1], c2 = m->coeff[2];
    if (st == AE_SUCCESS) st = ae_set_mem(k, 0, dev_pixels ? dev_pixels : pixels, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 1, sizeof width, &width, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 2, sizeof channels, &channels, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 3, sizeof c0, &c0, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 4, sizeof c1, &c1, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 5, sizeof c2, &c2, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 6, d->row_omega, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 7, d->tiles, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 8, d->table, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 9, d->row_cdf, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 10, scratch, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 11, denergy, fn);
    uint32_t L = ae_wg(cl, k);
    if (st == AE_SUCCESS) st = ae_run(cl, k, (size_t)nt * L, L, fn);
  }
  if (st == AE_SUCCESS)
    st = ae_run_tile_cdf(d, denergy, scratch, fn);
  ae_release_mem(cl, &pixels);
  ae_release_mem(cl, &scratch);
  ae_release_mem(cl, &denergy);
  free(tiles);
  free(energy);
  if (st != AE_SUCCESS) {
    ae_opencl_sampler_release(d);
    return st;
  }
  *out = d;
  return AE_SUCCESS;
}

ae_status ae_opencl_sampler_build(ae_opencl *cl, const ae_envmap *m,
                                  const ae_sampler_config *config, ae_opencl_sampler **out) {
  return ae_sampler_build_impl(cl, m, config, NULL, "ae_opencl_sampler_build", out);
}

ae_status ae_opencl_sampler_build_mem(ae_opencl *cl, const ae_envmap *m,
                                      const ae_sampler_config *config, cl_mem pixels,
                                      ae_opencl_sampler **out) {
  if (!pixels) {
    if (out)
      *out = NULL;
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_opencl_sampler_build_mem: pixels is NULL");
  }
  return ae_sampler_build_impl(cl, m, config, pixels, "ae_opencl_sampler_build_mem", out);
}

void ae_opencl_sampler_release(ae_opencl_sampler *d) {
  if (!d)
    return;
  ae_opencl *cl = d->cl;
  ae_io_free(cl, &d->io);
  ae_release_mem(cl, &d->fix);
  cl_mem *ms[7] = {&d->map, &d->tiles, &d->tile_cdf, &d->table, &d->row_cdf, &d->cos_edge,
                   &d->row_omega};
  for (int i = 0; i < 7; ++i)
    ae_release_mem(cl, ms[i]);
  free(d);
}

ae_status ae_opencl_sampler_buffers_get(const ae_opencl_sampler *d, ae_opencl_sampler_buffers *o) {
  if (!d || !o)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_opencl_sampler_buffers_get: NULL argument");
  o->map = d->map;
  o->tiles = d->tiles;
  o->tile_cdf = d->tile_cdf;
  o->table = d->table;
  o->row_cdf = d->row_cdf;
  o->cos_edge = d->cos_edge;
  o->row_omega = d->row_omega;
  o->num_tiles = d->num_tiles;
  o->table_entries = d->table_entries;
  o->row_entries = d->row_entries;
  o->bytes = d->bytes;
  return AE_SUCCESS;
}

ae_status ae_opencl_sampler_set_args(const ae_opencl_sampler *d, cl_kernel k, cl_uint a) {
  const char *fn = "ae_opencl_sampler_set_args";
  if (!d || !k)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  const cl_mem ms[7] = {d->map, d->tiles, d->tile_cdf, d->table, d->row_cdf, d->cos_edge,
                        d->row_omega};
  for (cl_uint i = 0; i < 7; ++i) {
    ae_status st = ae_set_mem(k, a + i, ms[i], fn);
    if (st != AE_SUCCESS)
      return st;
  }
  return AE_SUCCESS;
}

/* ---- batch queries -------------------------------------------------------- */

static ae_status ae_check_count(size_t count, const char *fn) {
  if (count > 0xFFFFFFFFu / 3)
    return ae_report_error(AE_ERROR_TOO_LARGE, "%s: %zu queries exceed one call's limit", fn, count);
  return AE_SUCCESS;
}

static ae_status ae_check_u(size_t count, const float *u, const char *fn) {
  for (size_t i = 0; i < 2 * count; ++i)
    if (!(u[i] >= 0.0f && u[i] <= 1.0f))
      return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: u[%zu] = %g is outside [0, 1]", fn, i,
                             (double)u[i]);
  return AE_SUCCESS;
}

static ae_status ae_check_dirs(size_t count, const float *d, const char *fn) {
  for (size_t i = 0; i < count; ++i)
    if (!ae__direction_ok(d + 3 * i))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                             "%s: direction %zu is zero or not finite", fn, i);
  return AE_SUCCESS;
}

/* The list of directions near a pixel edge that ae_k_pdf and ae_k_grid_pdf
   leave to their fix kernels: room for `count`, its length set to 0. */
static ae_status ae_fix_prepare(ae_opencl_sampler *d, size_t count, const char *fn) {
  ae_opencl *cl = d->cl;
  if (d->fix_size < 4 * (count + 1)) {
    ae_release_mem(cl, &d->fix);
    d->fix_size = 0;
    ae_status st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, 4 * (count + 1), NULL, &d->fix, NULL);
    if (st != AE_SUCCESS)
      return st;
    d->fix_size = 4 * (count + 1);
  }
  static const cl_uint zero = 0; /* static: the write is not waited for */
  cl_int e =
      clEnqueueWriteBuffer(cl->queue, d->fix, CL_FALSE, 0, sizeof zero, &zero, 0, NULL, NULL);
  return e == CL_SUCCESS ? AE_SUCCESS : ae_cl_fail(e, fn, "clEnqueueWriteBuffer");
}

ae_status ae_opencl_sample_batch_mem(ae_opencl_sampler *d, size_t count, cl_mem u, cl_mem dir,
                                     cl_mem pdf, cl_mem tile, cl_mem pixel) {
  const char *fn = "ae_opencl_sample_batch";
  if (!d || (count && !u))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae_check_count(count, fn);
  cl_kernel k = d->cl->kernels[K_SAMPLE];
  cl_uint n = (cl_uint)count;
  if (st == AE_SUCCESS) st = ae_opencl_sampler_set_args(d, k, 0);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 7, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 8, u, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 9, dir, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 10, pdf, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 11, tile, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 12, pixel, fn);
  const size_t lanes = d->cl->lanes;
  if (st == AE_SUCCESS) st = ae_run(d->cl, k, (count + lanes - 1) / lanes, 0, fn);
  return st;
}

ae_status ae_opencl_pdf_batch_mem(ae_opencl_sampler *d, size_t count, cl_mem dir, cl_mem pdf,
                                  cl_mem pixel) {
  const char *fn = "ae_opencl_pdf_batch";
  if (!d || (count && (!dir || !pdf)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae_check_count(count, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = d->cl;
  if ((st = ae_fix_prepare(d, count, fn)) != AE_SUCCESS)
    return st;
  cl_uint nfix = 0;
  cl_kernel k = cl->kernels[K_PDF];
  cl_uint n = (cl_uint)count;
  st = ae_opencl_sampler_set_args(d, k, 0);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 7, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 8, dir, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 9, pdf, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 10, pixel, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 11, d->fix, fn);
  if (st == AE_SUCCESS) st = ae_run(cl, k, ae_pdf_work_items(cl, count), 0, fn);
  if (st == AE_SUCCESS) st = ae_read(cl, d->fix, sizeof nfix, &nfix, fn);
  if (st == AE_SUCCESS && nfix) {
    k = cl->kernels[K_PDF_FIX];
    st = ae_opencl_sampler_set_args(d, k, 0);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 7, dir, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 8, pdf, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 9, pixel, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 10, d->fix, fn);
    if (st == AE_SUCCESS) st = ae_run(cl, k, nfix, 0, fn);
  }
  return st;
}

ae_status ae_opencl_sample_batch(ae_opencl_sampler *d, size_t count, const float *u, float *dir,
                                 float *pdf, uint32_t *tile, uint32_t *pixel) {
  const char *fn = "ae_opencl_sample_batch";
  if (!d || (count && !u))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae_check_count(count, fn);
  if (st == AE_SUCCESS) st = ae_check_u(count, u, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = d->cl;
  ae_io *io = &d->io;
  st = ae_io_get(cl, io, 0, 8 * count, fn);
  if (st == AE_SUCCESS && dir) st = ae_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS && pdf) st = ae_io_get(cl, io, 2, 4 * count, fn);
  if (st == AE_SUCCESS && tile) st = ae_io_get(cl, io, 3, 4 * count, fn);
  if (st == AE_SUCCESS && pixel) st = ae_io_get(cl, io, 4, 8 * count, fn);
  if (st == AE_SUCCESS) st = ae_write(cl, io->mem[0], 8 * count, u, fn);
  if (st == AE_SUCCESS)
    st = ae_opencl_sample_batch_mem(d, count, io->mem[0], dir ? io->mem[1] : NULL,
                                    pdf ? io->mem[2] : NULL, tile ? io->mem[3] : NULL,
                                    pixel ? io->mem[4] : NULL);
  if (st == AE_SUCCESS && dir) st = ae_read(cl, io->mem[1], 12 * count, dir, fn);
  if (st == AE_SUCCESS && pdf) st = ae_read(cl, io->mem[2], 4 * count, pdf, fn);
  if (st == AE_SUCCESS && tile) st = ae_read(cl, io->mem[3], 4 * count, tile, fn);
  if (st == AE_SUCCESS && pixel) st = ae_read(cl, io->mem[4], 8 * count, pixel, fn);
  return st;
}

ae_status ae_opencl_pdf_batch(ae_opencl_sampler *d, size_t count, const float *dir, float *pdf,
                              uint32_t *pixel) {
  const char *fn = "ae_opencl_pdf_batch";
  if (!d || (count && (!dir || !pdf)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae_check_count(count, fn);
  if (st == AE_SUCCESS) st = ae_check_dirs(count, dir, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = d->cl;
  ae_io *io = &d->io;
  st = ae_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 2, 4 * count, fn);
  if (st == AE_SUCCESS && pixel) st = ae_io_get(cl, io, 4, 8 * count, fn);
  if (st == AE_SUCCESS) st = ae_write(cl, io->mem[1], 12 * count, dir, fn);
  if (st == AE_SUCCESS)
    st = ae_opencl_pdf_batch_mem(d, count, io->mem[1], io->mem[2], pixel ? io->mem[4] : NULL);
  if (st == AE_SUCCESS) st = ae_read(cl, io->mem[2], 4 * count, pdf, fn);
  if (st == AE_SUCCESS && pixel) st = ae_read(cl, io->mem[4], 8 * count, pixel, fn);
  return st;
}

/* ---- light grids ---------------------------------------------------------- */

static ae_status ae_grid_upload_committed(ae_opencl_grid *dg, const ae_light_grid *g,
                                          const char *fn) {
  ae_opencl *cl = dg->cl;
  ae_cl_grid hg;
  memset(&hg, 0, sizeof hg);
  for (int i = 0; i < 9; ++i)
    hg.world_to_camera[i] = g->w2c[i];
  for (int i = 0; i < 3; ++i)
    hg.camera_position[i] = (double)g->cfg.camera_position[i];
  hg.cells_x = g->cells_x;
  hg.cells_y = g->cells_y;
  hg.num_cells = g->num_cells;
  hg.num_tiles = g->num_tiles;
  hg.rotated = (ae_cl_u32)g->rotated;
  hg.committed = (ae_cl_u32)(g->committed && g->slot);
  hg.num_active = hg.committed ? g->num_active : 0;
  dg->host_grid = hg;
  ae_release_mem(cl, &dg->slot);
  ae_release_mem(cl, &dg->cell_cdf);
  ae_status st = AE_SUCCESS;
  if (!dg->grid)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof hg, &hg, &dg->grid, &dg->bytes);
  else
    st = ae_write(cl, dg->grid, sizeof hg, &hg, fn);
  size_t cdf_n = (size_t)hg.num_active * g->num_tiles;
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * (hg.committed ? g->num_cells : 1),
                   hg.committed ? g->slot : NULL, &dg->slot, NULL);
  /* the device's layouts are dense (slot * num_tiles): the host's have a
     line between every AE_LG_SKEW_CELLS of them (ae__lg_layout_offset) */
  uint32_t *dense = cdf_n ? (uint32_t *)malloc(sizeof(uint32_t) * cdf_n) : NULL;
  if (st == AE_SUCCESS && cdf_n && !dense)
    st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  for (uint32_t a = 0; dense && a < hg.num_active; ++a)
    memcpy(dense + (size_t)a * g->num_tiles, g->cdf + ae__lg_layout_offset(g->num_tiles, a),
           sizeof(uint32_t) * g->num_tiles);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * cdf_n, dense, &dg->cell_cdf, NULL);
  free(dense);
  dg->cdf_entries = cdf_n;
  return st;
}

ae_status ae_opencl_grid_create(ae_opencl *cl, const ae_light_grid *g, ae_opencl_grid **out) {
  const char *fn = "ae_opencl_grid_create";
  if (!out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
  *out = NULL;
  if (!cl || !g)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (g->sampler->info.table_bits != 32)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: the grid's sampler has %u-bit tables; the device code reads "
                           "32-bit tables only (create the sampler with table_bits 32)",
                           fn, g->sampler->info.table_bits);
  ae_opencl_grid *dg = (ae_opencl_grid *)calloc(1, sizeof *dg);
  if (!dg)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  dg->cl = cl;
  dg->num_cells = g->num_cells;
  dg->num_tiles = g->num_tiles;
  dg->pool_k = g->cfg.pool_points;
  dg->alpha = g->cfg.alpha;
  dg->min_gain = g->cfg.min_gain;
  dg->min_points = g->cfg.min_points;
  ae_status st = ae_opencl_sampler_upload(cl, g->sampler, &dg->sampler);
  if (st == AE_SUCCESS)
    st = ae_grid_upload_committed(dg, g, fn);
  /* The per-tile learning rays: one into every tile with energy. */
  uint32_t *rt = (uint32_t *)malloc(sizeof(uint32_t) * (g->num_tiles ? g->num_tiles : 1));
  float *rw = (float *)malloc(sizeof(float) * (g->num_tiles ? g->num_tiles : 1));
  if (st == AE_SUCCESS && (!rt || !rw))
    st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  uint32_t n = 0;
  if (st == AE_SUCCESS && g->cfg.estimator == AE_LEARN_PER_TILE_ALL)
    for (uint32_t t = 0; t < g->num_tiles; ++t)
      if (g->base_prob[t] > 0.0) {
        rt[n] = t;
        rw[n++] = (float)g->energy_share[t];
      }
  dg->rays_per_point = n;
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * n, n ? rt : NULL, &dg->ray_tiles,
                   &dg->bytes);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(float) * n, n ? rw : NULL, &dg->ray_weights,
                   &dg->bytes);
  free(rt);
  free(rw);
  if (st == AE_SUCCESS && cl->has_int64_atomics)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(double) * g->num_tiles, g->energy_share,
                   &dg->energy_share, &dg->bytes);
  if (st == AE_SUCCESS && cl->has_int64_atomics)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(double) * g->num_tiles, g->base_prob,
                   &dg->base_prob, &dg->bytes);
  if (st == AE_SUCCESS && cl->has_int64_atomics) {
    size_t bytes = sizeof(uint64_t) * (size_t)g->num_cells * AE_CL_ACC_STRIDE(g->num_tiles);
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, bytes, NULL, &dg->acc, &dg->bytes);
    if (st == AE_SUCCESS) {
      cl_ulong zero = 0;
      cl_int e = clEnqueueFillBuffer(cl->queue, dg->acc, &zero, sizeof zero, 0, bytes, 0, NULL, NULL);
      if (e == CL_SUCCESS)
        e = clFinish(cl->queue);
      if (e != CL_SUCCESS)
        st = ae_cl_fail(e, fn, "clEnqueueFillBuffer");
    }
  }
  if (st != AE_SUCCESS) {
    ae_opencl_grid_release(dg);
    return st;
  }
  *out = dg;
  return AE_SUCCESS;
}

ae_status ae_opencl_grid_update(ae_opencl_grid *dg, const ae_light_grid *g) {
  const char *fn = "ae_opencl_grid_update";
  if (!dg || !g)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (g->num_cells != dg->num_cells || g->num_tiles != dg->num_tiles)
    return ae_report_error(AE_ERROR_MISMATCH, "%s: the grid is not the one the device copy was made from",
                           fn);
  return ae_grid_upload_committed(dg, g, fn);
}

void ae_opencl_grid_release(ae_opencl_grid *dg) {
  if (!dg)
    return;
  ae_opencl *cl = dg->cl;
  ae_io_free(cl, &dg->io);
  cl_mem *ms[8] = {&dg->grid,      &dg->slot,        &dg->cell_cdf,     &dg->acc,
                   &dg->ray_tiles, &dg->ray_weights, &dg->energy_share, &dg->base_prob};
  for (int i = 0; i < 8; ++i)
    ae_release_mem(cl, ms[i]);
  ae_opencl_sampler_release(dg->sampler);
  free(dg);
}

ae_opencl_sampler *ae_opencl_grid_sampler(ae_opencl_grid *dg) { return dg ? dg->sampler : NULL; }

ae_status ae_opencl_grid_buffers_get(const ae_opencl_grid *dg, ae_opencl_grid_buffers *o) {
  if (!dg || !o)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_opencl_grid_buffers_get: NULL argument");
  o->grid = dg->grid;
  o->slot = dg->slot;
  o->cell_cdf = dg->cell_cdf;
  o->acc = dg->acc;
  o->ray_tiles = dg->ray_tiles;
  o->ray_weights = dg->ray_weights;
  o->num_cells = dg->num_cells;
  o->num_tiles = dg->num_tiles;
  o->rays_per_point = dg->rays_per_point;
  o->bytes = dg->bytes + sizeof(uint32_t) * (dg->num_cells + dg->cdf_entries);
  return AE_SUCCESS;
}

ae_status ae_opencl_grid_set_args(const ae_opencl_grid *dg, cl_kernel k, cl_uint a) {
  const char *fn = "ae_opencl_grid_set_args";
  if (!dg || !k)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae_set_mem(k, a, dg->grid, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, a + 1, dg->slot, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, a + 2, dg->cell_cdf, fn);
  return st;
}

static ae_status ae_check_cells(const ae_opencl_grid *dg, size_t count, const uint32_t *cells,
                                const char *fn) {
  for (size_t i = 0; i < count; ++i)
    if (cells[i] >= dg->num_cells)
      return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: cell %u >= %u", fn, cells[i],
                             dg->num_cells);
  return AE_SUCCESS;
}

ae_status ae_opencl_grid_sample_batch(ae_opencl_grid *dg, size_t count, const uint32_t *cells,
                                      const float *u, float *dir, float *pdf, uint32_t *tile,
                                      uint32_t *pixel) {
  const char *fn = "ae_opencl_grid_sample_batch";
  if (!dg || (count && (!u || !cells)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae_check_count(count, fn);
  if (st == AE_SUCCESS) st = ae_check_u(count, u, fn);
  if (st == AE_SUCCESS) st = ae_check_cells(dg, count, cells, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = dg->cl;
  ae_io *io = &dg->io;
  cl_mem mcells = NULL;
  st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * count, cells, &mcells, NULL);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 0, 8 * count, fn);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 2, 4 * count, fn);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 3, 4 * count, fn);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 4, 8 * count, fn);
  if (st == AE_SUCCESS) st = ae_write(cl, io->mem[0], 8 * count, u, fn);
  cl_kernel k = cl->kernels[K_GRID_SAMPLE];
  cl_uint n = (cl_uint)count;
  if (st == AE_SUCCESS) st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
  if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 7);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 10, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 11, mcells, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 12, io->mem[0], fn);
  for (int i = 1; i <= 4 && st == AE_SUCCESS; ++i)
    st = ae_set_mem(k, 12 + (cl_uint)i, io->mem[i], fn);
  if (st == AE_SUCCESS) st = ae_run(cl, k, count, 0, fn);
  if (st == AE_SUCCESS && dir) st = ae_read(cl, io->mem[1], 12 * count, dir, fn);
  if (st == AE_SUCCESS && pdf) st = ae_read(cl, io->mem[2], 4 * count, pdf, fn);
  if (st == AE_SUCCESS && tile) st = ae_read(cl, io->mem[3], 4 * count, tile, fn);
  if (st == AE_SUCCESS && pixel) st = ae_read(cl, io->mem[4], 8 * count, pixel, fn);
  ae_release_mem(cl, &mcells);
  return st;
}

ae_status ae_opencl_grid_pdf_batch(ae_opencl_grid *dg, size_t count, const uint32_t *cells,
                                   const float *dir, float *pdf) {
  const char *fn = "ae_opencl_grid_pdf_batch";
  if (!dg || (count && (!dir || !cells || !pdf)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae_check_count(count, fn);
  if (st == AE_SUCCESS) st = ae_check_dirs(count, dir, fn);
  if (st == AE_SUCCESS) st = ae_check_cells(dg, count, cells, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = dg->cl;
  ae_io *io = &dg->io;
  cl_mem mcells = NULL;
  st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * count, cells, &mcells, NULL);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 2, 4 * count, fn);
  if (st == AE_SUCCESS) st = ae_write(cl, io->mem[1], 12 * count, dir, fn);
  if (st == AE_SUCCESS) st = ae_fix_prepare(dg->sampler, count, fn);
  cl_kernel k = cl->kernels[K_GRID_PDF];
  cl_uint n = (cl_uint)count, nfix = 0;
  cl_mem fix = dg->sampler->fix;
  if (st == AE_SUCCESS) st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
  if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 7);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 10, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 11, mcells, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 12, io->mem[1], fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 13, io->mem[2], fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 14, fix, fn);
  if (st == AE_SUCCESS) st = ae_run(cl, k, ae_pdf_work_items(cl, count), 0, fn);
  if (st == AE_SUCCESS) st = ae_read(cl, fix, sizeof nfix, &nfix, fn);
  if (st == AE_SUCCESS && nfix) {
    k = cl->kernels[K_GRID_PDF_FIX];
    st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
    if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 7);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 10, mcells, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 11, io->mem[1], fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 12, io->mem[2], fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 13, fix, fn);
    if (st == AE_SUCCESS) st = ae_run(cl, k, nfix, 0, fn);
  }
  if (st == AE_SUCCESS) st = ae_read(cl, io->mem[2], 4 * count, pdf, fn);
  ae_release_mem(cl, &mcells);
  return st;
}

ae_status ae_opencl_grid_cell_of_point_batch(ae_opencl_grid *dg, size_t count,
                                             const float *points, uint32_t *cells) {
  const char *fn = "ae_opencl_grid_cell_of_point_batch";
  if (!dg || (count && (!points || !cells)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae_check_count(count, fn);
  for (size_t i = 0; st == AE_SUCCESS && i < 3 * count; ++i)
    if (!isfinite(points[i]))
      st = ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: point %zu is not finite", fn, i / 3);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = dg->cl;
  ae_io *io = &dg->io;
  st = ae_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS) st = ae_io_get(cl, io, 3, 4 * count, fn);
  if (st == AE_SUCCESS) st = ae_write(cl, io->mem[1], 12 * count, points, fn);
  cl_kernel k = cl->kernels[K_CELL_OF_POINT];
  cl_uint n = (cl_uint)count;
  if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 0);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 3, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 4, io->mem[1], fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 5, io->mem[3], fn);
  if (st == AE_SUCCESS) st = ae_run(cl, k, count, 0, fn);
  if (st == AE_SUCCESS) st = ae_read(cl, io->mem[3], 4 * count, cells, fn);
  return st;
}

ae_status ae_opencl_grid_learning_rays_batch(ae_opencl_grid *dg, size_t points,
                                             const uint64_t *seeds, float *dir) {
  const char *fn = "ae_opencl_grid_learning_rays_batch";
  if (!dg || (points && (!seeds || !dir)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (dg->rays_per_point == 0)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: the grid's estimator draws its learning rays on the host only "
                           "(device rays: AE_LEARN_PER_TILE_ALL)",
                           fn);
  const uint32_t rpp = dg->rays_per_point;
  ae_status st = ae_check_count(points * rpp, fn);
  if (st != AE_SUCCESS || points == 0)
    return st;
  ae_opencl *cl = dg->cl;
  cl_mem mseeds = NULL, mdir = NULL;
  st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 8 * points, seeds, &mseeds, NULL);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_WRITE_ONLY, 12 * points * rpp, NULL, &mdir, NULL);
  cl_kernel k = cl->kernels[K_LEARNING_RAYS];
  cl_uint np = (cl_uint)points, r = rpp;
  if (st == AE_SUCCESS) st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 7, sizeof np, &np, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 8, sizeof r, &r, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 9, mseeds, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 10, dg->ray_tiles, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 11, mdir, fn);
  if (st == AE_SUCCESS) st = ae_run(cl, k, points * rpp, 0, fn);
  if (st == AE_SUCCESS) st = ae_read(cl, mdir, 12 * points * rpp, dir, fn);
  ae_release_mem(cl, &mseeds);
  ae_release_mem(cl, &mdir);
  return st;
}

ae_status ae_opencl_grid_report_batch(ae_opencl_grid *dg, size_t points, uint32_t rpp,
                                      const uint32_t *cells, const uint32_t *tiles,
                                      const float *weights, const float *values) {
  const char *fn = "ae_opencl_grid_report_batch";
  if (!dg || (points && (!cells || (rpp && (!tiles || !weights || !values)))))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (!dg->acc)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: device %s lacks cl_khr_int64_base_atomics",
                           fn, dg->cl->name);
  if (rpp == 0)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: rays_per_point is 0", fn);
  const size_t nr = points * rpp;
  ae_status st = ae_check_count(nr, fn);
  if (st == AE_SUCCESS) st = ae_check_cells(dg, points, cells, fn);
  for (size_t i = 0; st == AE_SUCCESS && i < nr; ++i) {
    if (tiles[i] >= dg->num_tiles)
      st = ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: ray %zu: tile %u >= %u", fn, i, tiles[i],
                           dg->num_tiles);
    else if (!(weights[i] >= 0.0f && weights[i] <= AE_LG_MAX_WEIGHT))
      st = ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: ray %zu: weight %g is not one the "
                           "library handed out", fn, i, (double)weights[i]);
    else if (isnan(values[i]))
      st = ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: value %zu is NaN", fn, i);
  }
  if (st != AE_SUCCESS || points == 0)
    return st;
  ae_opencl *cl = dg->cl;
  cl_mem m[4] = {NULL, NULL, NULL, NULL};
  st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * points, cells, &m[0], NULL);
  if (st == AE_SUCCESS) st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * nr, tiles, &m[1], NULL);
  if (st == AE_SUCCESS) st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * nr, weights, &m[2], NULL);
  if (st == AE_SUCCESS) st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * nr, values, &m[3], NULL);
  cl_kernel k = cl->kernels[K_LEARN_REPORT];
  cl_uint nt = dg->num_tiles, np = (cl_uint)points, r = rpp;
  if (st == AE_SUCCESS) st = ae_set_mem(k, 0, dg->acc, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 1, sizeof nt, &nt, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 2, sizeof np, &np, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 3, sizeof r, &r, fn);
  for (cl_uint i = 0; i < 4 && st == AE_SUCCESS; ++i)
    st = ae_set_mem(k, 4 + i, m[i], fn);
  if (st == AE_SUCCESS) st = ae_run(cl, k, nr, 0, fn);
  for (int i = 0; i < 4; ++i)
    ae_release_mem(cl, &m[i]);
  return st;
}

ae_status ae_opencl_grid_merge_learning(ae_opencl_grid *dg, ae_light_grid *g) {
  const char *fn = "ae_opencl_grid_merge_learning";
  if (!dg || !g)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (g->num_cells != dg->num_cells || g->num_tiles != dg->num_tiles)
    return ae_report_error(AE_ERROR_MISMATCH, "%s: the grid is not the one the device copy was made from",
                           fn);
  if (!dg->acc)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: device %s lacks cl_khr_int64_base_atomics",
                           fn, dg->cl->name);
  const size_t stride = AE_CL_ACC_STRIDE(g->num_tiles);
  const size_t bytes = sizeof(uint64_t) * g->num_cells * stride;
  uint64_t *h = (uint64_t *)malloc(bytes);
  if (!h)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory for %zu bytes", fn, bytes);
  ae_status st = ae_read(dg->cl, dg->acc, bytes, h, fn);
  for (uint32_t c = 0; st == AE_SUCCESS && c < g->num_cells; ++c) {
    const uint64_t *src = h + (size_t)c * stride;
    if (src[0] == 0 && src[1] == 0)
      continue; /* no learning point: nothing was reported */
    ae_lg_acc *a = ae__lg_cell_acc(g, c);
    if (!a) {
      st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory for cell %u", fn, c);
      break;
    }
    atomic_fetch_add_explicit(&a->points, src[0], memory_order_relaxed);
    atomic_fetch_add_explicit(&a->rays, src[1], memory_order_relaxed);
    for (uint32_t t = 0; t < g->num_tiles; ++t)
      if (src[2 + t])
        atomic_fetch_add_explicit(&a->a[t], src[2 + t], memory_order_relaxed);
  }
  free(h);
  if (st == AE_SUCCESS) {
    cl_ulong zero = 0;
    cl_int e = clEnqueueFillBuffer(dg->cl->queue, dg->acc, &zero, sizeof zero, 0, bytes, 0, NULL,
                                   NULL);
    if (e == CL_SUCCESS)
      e = clFinish(dg->cl->queue);
    if (e != CL_SUCCESS)
      st = ae_cl_fail(e, fn, "clEnqueueFillBuffer");
  }
  return st;
}

/* ---- the commit on the device ---------------------------------------------- */

/* Candidates a launch of ae_k_commit_cell takes (its scratch: 24 bytes a
   tile each). */
#define AE_COMMIT_CHUNK 1024u

ae_status ae_opencl_grid_commit(ae_opencl_grid *dg, uint32_t *out_active_cells) {
  const char *fn = "ae_opencl_grid_commit";
  if (!dg)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (!dg->acc)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: device %s lacks cl_khr_int64_base_atomics",
                           fn, dg->cl->name);
  ae_opencl *cl = dg->cl;
  const uint32_t nc = dg->num_cells, nt = dg->num_tiles;
  uint32_t *state = (uint32_t *)malloc(sizeof(uint32_t) * nc); /* then: per candidate */
  uint32_t *cand = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  uint32_t *slot = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  cl_mem mstate = NULL, mcand = NULL, mcum = NULL, mres = NULL, mown = NULL, mw = NULL, mf = NULL,
         mrows = NULL, mslot = NULL, mcdf = NULL, mcs = NULL;
  ae_status st = state && cand && slot
                     ? AE_SUCCESS
                     : ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  /* 1. which cells have enough points; the host lists them (4 bytes a cell
     each way: the accumulators and CDFs stay on the device) */
  cl_uint unt = nt, unc = nc, minp = dg->min_points;
  cl_kernel k = cl->kernels[K_COMMIT_CLASSIFY];
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, 4 * (size_t)nc, NULL, &mstate, NULL);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 0, dg->acc, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 1, sizeof unt, &unt, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 2, sizeof unc, &unc, fn);
  if (st == AE_SUCCESS) st = ae_set_arg(k, 3, sizeof minp, &minp, fn);
  if (st == AE_SUCCESS) st = ae_set_mem(k, 4, mstate, fn);
  if (st == AE_SUCCESS) st = ae_run(cl, k, nc, 0, fn);
  if (st == AE_SUCCESS) st = ae_read(cl, mstate, 4 * (size_t)nc, state, fn);
  uint32_t ncand = 0;
  for (uint32_t c = 0; st == AE_SUCCESS && c < nc; ++c) {
    slot[c] = AE_LG_NO_SLOT;
    if (state[c] == AE_CL_CELL_CANDIDATE)
      cand[ncand++] = c;
  }
  /* 2. the candidates' distributions and states */
  const uint32_t chunk = ncand < AE_COMMIT_CHUNK ? ncand : AE_COMMIT_CHUNK;
  if (st == AE_SUCCESS && ncand) {
    const cl_mem_flags rw = CL_MEM_READ_WRITE;
    const size_t per_chunk = (size_t)chunk * nt;
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * (size_t)ncand, cand, &mcand, NULL);
    if (st == AE_SUCCESS) st = ae_buffer(cl, fn, rw, 4 * (size_t)ncand * nt, NULL, &mcum, NULL);
    if (st == AE_SUCCESS) st = ae_buffer(cl, fn, rw, 4 * (size_t)ncand, NULL, &mres, NULL);
    if (st == AE_SUCCESS) st = ae_buffer(cl, fn, rw, 8 * per_chunk, NULL, &mown, NULL);
    if (st == AE_SUCCESS) st = ae_buffer(cl, fn, rw, 8 * per_chunk, NULL, &mw, NULL);
    if (st == AE_SUCCESS) st = ae_buffer(cl, fn, rw, 8 * per_chunk, NULL, &mf, NULL);
    if (st == AE_SUCCESS) st = ae_buffer(cl, fn, rw, 4 * (size_t)chunk, NULL, &mrows, NULL);
    k = cl->kernels[K_COMMIT_CELL];
    cl_uint cx = dg->host_grid.cells_x, cy = dg->host_grid.cells_y, one = 1;
    if (st == AE_SUCCESS) st = ae_set_mem(k, 0, dg->acc, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 1, sizeof unt, &unt, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 2, sizeof cx, &cx, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 3, sizeof cy, &cy, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 4, mcand, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 6, sizeof dg->pool_k, &dg->pool_k, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 7, sizeof dg->alpha, &dg->alpha, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 8, sizeof dg->min_gain, &dg->min_gain, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 9, dg->energy_share, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 10, dg->base_prob, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 11, mown, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 12, mw, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 13, mf, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 14, mrows, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 15, sizeof one, &one, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 16, NULL, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 17, mcum, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 18, mres, fn);
    const uint32_t L = ae_wg(cl, k);
    for (uint32_t first = 0; st == AE_SUCCESS && first < ncand; first += chunk) {
      cl_uint f0 = first;
      uint32_t groups = ncand - first < chunk ? ncand - first : chunk;
      st = ae_set_arg(k, 5, sizeof f0, &f0, fn);
      if (st == AE_SUCCESS) st = ae_run(cl, k, (size_t)groups * L, L, fn);
    }
    if (st == AE_SUCCESS) st = ae_read(cl, mres, 4 * (size_t)ncand, state, fn);
  }
  /* 3. slots in cell order, as the core compacts them; state[i] becomes
     candidate i's slot */
  uint32_t active = 0;
  for (uint32_t i = 0; st == AE_SUCCESS && i < ncand; ++i) {
    if (state[i] == AE_CL_CELL_FAILED)
      st = ae_report_error(AE_ERROR_ZERO_ENERGY, "%s: cell %u could not be quantized", fn, cand[i]);
    else if (state[i] == AE_CL_CELL_ADAPTIVE)
      slot[cand[i]] = active++;
    state[i] = slot[cand[i]];
  }
  const size_t cdf_n = (size_t)active * nt;
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * nc, slot, &mslot, NULL);
  if (st == AE_SUCCESS)
    st = ae_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(uint32_t) * cdf_n, NULL, &mcdf, NULL);
  if (st == AE_SUCCESS && active) {
    st = ae_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * (size_t)ncand, state, &mcs, NULL);
    cl_ulong count = (cl_ulong)ncand * nt;
    k = cl->kernels[K_COMMIT_LAYOUT];
    if (st == AE_SUCCESS) st = ae_set_arg(k, 0, sizeof unt, &unt, fn);
    if (st == AE_SUCCESS) st = ae_set_arg(k, 1, sizeof count, &count, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 2, mcs, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 3, mcum, fn);
    if (st == AE_SUCCESS) st = ae_set_mem(k, 4, mcdf, fn);
    if (st == AE_SUCCESS) st = ae_run(cl, k, (size_t)count, 0, fn);
  }
  ae_cl_grid hg = dg->host_grid;
  hg.committed = 1;
  hg.num_active = active;
  if (st == AE_SUCCESS) st = ae_write(cl, dg->grid, sizeof hg, &hg, fn);
  if (st == AE_SUCCESS) {
    ae_release_mem(cl, &dg->slot);
    ae_release_mem(cl, &dg->cell_cdf);
    dg->slot = mslot;
    dg->cell_cdf = mcdf;
    mslot = mcdf = NULL;
    dg->cdf_entries = cdf_n;
    dg->host_grid = hg;
    if (out_active_cells)
      *out_active_cells = active;
  }
  cl_mem *ms[11] = {&mstate, &mcand, &mcum, &mres, &mown, &mw,
                    &mf,     &mrows, &mslot, &mcdf, &mcs};
  for (int i = 0; i < 11; ++i)
    ae_release_mem(cl, ms[i]);
  free(state);
  free(cand);
  free(slot);
  return st;
}
