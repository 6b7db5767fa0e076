/* adaptenv_opencl: host side of the OpenCL backend (include/adaptenv/opencl.h).
   It is a library of its own on top of libadaptenv, yet it reads the core's
   internal structs (sampler, map, light grid, learning accumulators) to
   export their buffers without copies: it is only valid against the core of
   the same source tree, which ae_opencl_create checks through the version
   (AE_ERROR_MISMATCH otherwise). The device code is embedded at build time
   (ae_cl_source.c).

   This file: errors, the device choice, the program build and the context.
   Buffers and launches are in opencl_buffers.c, device samplers (their
   tables) in opencl_tables.c, the batch queries in opencl_queries.c, device
   light grids in opencl_grid.c and their commit in opencl_grid_commit.c. */
#include <adaptenv/version.h>

#include "opencl/opencl_internal.h"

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

static const char *const kernel_names[AE_K_COUNT] = {
    "ae_k_sample",        "ae_k_pdf",           "ae_k_grid_sample",
    "ae_k_grid_pdf",      "ae_k_cell_of_point", "ae_k_learning_rays",
    "ae_k_learn_report",  "ae_k_sat_build",     "ae_k_tile_cdf",
    "ae_k_pdf_fix",       "ae_k_grid_pdf_fix",  "ae_k_commit_classify",
    "ae_k_commit_cell",   "ae_k_commit_layout", "ae_k_grid_report"};

/* ---- errors ------------------------------------------------------------- */

static const char *cl_error_name(cl_int e) {
  switch (e) {
#define AE_CL_ERR(x) case x: return #x;
    AE_CL_ERR(CL_DEVICE_NOT_FOUND) AE_CL_ERR(CL_DEVICE_NOT_AVAILABLE)
    AE_CL_ERR(CL_COMPILER_NOT_AVAILABLE) AE_CL_ERR(CL_MEM_OBJECT_ALLOCATION_FAILURE)
    AE_CL_ERR(CL_OUT_OF_RESOURCES) AE_CL_ERR(CL_OUT_OF_HOST_MEMORY)
    AE_CL_ERR(CL_BUILD_PROGRAM_FAILURE) AE_CL_ERR(CL_INVALID_VALUE) AE_CL_ERR(CL_INVALID_PLATFORM)
    AE_CL_ERR(CL_INVALID_DEVICE) AE_CL_ERR(CL_INVALID_CONTEXT) AE_CL_ERR(CL_INVALID_COMMAND_QUEUE)
    AE_CL_ERR(CL_INVALID_MEM_OBJECT) AE_CL_ERR(CL_INVALID_BUFFER_SIZE) AE_CL_ERR(CL_INVALID_PROGRAM)
    AE_CL_ERR(CL_INVALID_KERNEL_NAME) AE_CL_ERR(CL_INVALID_KERNEL) AE_CL_ERR(CL_INVALID_ARG_INDEX)
    AE_CL_ERR(CL_INVALID_ARG_VALUE) AE_CL_ERR(CL_INVALID_ARG_SIZE) AE_CL_ERR(CL_INVALID_KERNEL_ARGS)
    AE_CL_ERR(CL_INVALID_WORK_GROUP_SIZE) AE_CL_ERR(CL_INVALID_WORK_ITEM_SIZE)
    AE_CL_ERR(CL_INVALID_GLOBAL_WORK_SIZE) AE_CL_ERR(CL_INVALID_OPERATION)
    AE_CL_ERR(CL_INVALID_BUILD_OPTIONS)
#undef AE_CL_ERR
  case -1001: return "CL_PLATFORM_NOT_FOUND_KHR";
  default: return "CL error";
  }
}

ae_status ae__cl_fail(cl_int e, const char *fn, const char *what) {
  ae_status st = (e == CL_MEM_OBJECT_ALLOCATION_FAILURE || e == CL_OUT_OF_RESOURCES ||
                  e == CL_OUT_OF_HOST_MEMORY || e == CL_INVALID_BUFFER_SIZE)
                     ? AE_ERROR_OUT_OF_MEMORY
                     : AE_ERROR_UNSUPPORTED;
  return ae_report_error(st, "%s: %s failed with %d (%s)%s", fn, what, (int)e, cl_error_name(e),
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

static int has_ext(cl_device_id d, const char *ext) {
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
static ae_status pick_device(uint32_t pi, uint32_t di, cl_platform_id *op, cl_device_id *od) {
  const char *fn = "ae_opencl_create";
  cl_uint np = 0;
  cl_int e = clGetPlatformIDs(0, NULL, &np);
  if (e != CL_SUCCESS || np == 0)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: no OpenCL platform (clGetPlatformIDs: %d %s); install an ICD "
                           "(e.g. pocl-opencl-icd); with PoCL, set POCL_CACHE_DIR to a writable "
                           "folder",
                           fn, (int)e, e == CL_SUCCESS ? "0 platforms" : cl_error_name(e));
  if (pi >= np)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: platform index %u >= %u platforms", fn, pi,
                           np);
  cl_platform_id plats[64];
  if (np > 64)
    np = 64;
  if ((e = clGetPlatformIDs(np, plats, NULL)) != CL_SUCCESS)
    return ae__cl_fail(e, fn, "clGetPlatformIDs");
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
      return ae__cl_fail(e, fn, "clGetDeviceIDs");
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

static ae_status build_program(ae_opencl *cl, const ae_opencl_config *cfg) {
  const char *fn = "ae_opencl_create";
  const char *srcs[3] = {ae__cl_device_source, ae__cl_kernels_source,
                         cfg->extra_source ? cfg->extra_source : ""};
  cl_int e;
  cl->program = clCreateProgramWithSource(cl->context, 3, srcs, NULL, &e);
  if (e != CL_SUCCESS)
    return ae__cl_fail(e, fn, "clCreateProgramWithSource");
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
                                   fn, (int)e, cl_error_name(e), cl->name, log ? log : "");
    free(log);
    return st;
  }
  for (int k = 0; k < AE_K_COUNT; ++k) {
    if (!cl->has_int64_atomics && AE_K_LEARNING(k))
      continue;
    cl->kernels[k] = clCreateKernel(cl->program, kernel_names[k], &e);
    if (e != CL_SUCCESS)
      return ae__cl_fail(e, fn, kernel_names[k]);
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
      st = ae__cl_fail(e, fn, "clGetCommandQueueInfo");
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
      st = ae__cl_fail(e, fn, "clGetContextInfo(CL_CONTEXT_DEVICES)");
      goto fail;
    }
    clGetDeviceInfo(cl->device, CL_DEVICE_PLATFORM, sizeof cl->platform, &cl->platform, NULL);
  } else {
    if ((st = pick_device(cfg.platform_index, cfg.device_index, &cl->platform, &cl->device)) !=
        AE_SUCCESS)
      goto fail;
    cl->context = clCreateContext(NULL, 1, &cl->device, NULL, NULL, &e);
    if (e != CL_SUCCESS) {
      cl->context = NULL;
      st = ae__cl_fail(e, fn, "clCreateContext");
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
  if (!has_ext(cl->device, "cl_khr_fp64")) {
    st = ae_report_error(AE_ERROR_UNSUPPORTED,
                         "%s: device %s lacks cl_khr_fp64, which the device code needs", fn,
                         cl->name);
    goto fail;
  }
  cl->has_int64_atomics = has_ext(cl->device, "cl_khr_int64_base_atomics");
  if (cfg.queue) {
    cl->queue = cfg.queue;
    clRetainCommandQueue(cl->queue);
  } else {
    cl->queue = clCreateCommandQueueWithProperties(cl->context, cl->device, NULL, &e);
    if (e != CL_SUCCESS) {
      cl->queue = NULL;
      st = ae__cl_fail(e, fn, "clCreateCommandQueueWithProperties");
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
  if ((st = build_program(cl, &cfg)) != AE_SUCCESS)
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
  for (int k = 0; k < AE_K_COUNT; ++k)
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
