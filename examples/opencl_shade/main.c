/* ae_opencl_shade: how a GPU renderer embeds adaptenv's device code.

     ae_opencl_shade [--points N] [--samples S] [--kernel PATH/shade.cl]

   1. adaptenv_opencl makes (or takes) the OpenCL context and queue and builds
      the sampler's tables on the device (ae_opencl_sampler_build).
   2. A light grid learns on the device: learning rays drawn by the device,
      the renderer's visibility values reported with 64-bit atomics, and the
      commit run on the device (ae_opencl_grid_commit). The same learning is
      merged into the CPU grid and committed there too, only for the check
      in step 4.
   3. The renderer builds ITS OWN program from ae_opencl_device_source() plus
      its kernel (shade.cl, next to this executable by default) and passes the
      library's buffers as kernel arguments (ae_opencl_sampler_set_args /
      ae_opencl_grid_set_args).
   4. The shaded colours are checked against the same estimator on the CPU
      (ae_light_grid_sample with the same uniforms). */
#include <adaptenv/adaptenv.h>
#include <adaptenv/opencl.h>
#include <adaptenv/opencl/layout.h> /* AE_PI, as the device code has it */

#include "testmaps.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static float ex_hash(uint32_t a, uint32_t b) { /* = ae_ex_hash in shade.cl */
  uint32_t h = a * 0x9E3779B9u ^ (b + 0x7F4A7C15u) * 0x85EBCA6Bu;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return (float)(h >> 8) * 0x1p-24f;
}

static char *read_text(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f)
    return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *s = n >= 0 ? malloc((size_t)n + 1) : NULL;
  if (s && fread(s, 1, (size_t)n, f) != (size_t)n) {
    free(s);
    s = NULL;
  }
  if (s)
    s[n] = 0;
  fclose(f);
  return s;
}

#define TRY(call)                                                                     \
  do {                                                                                \
    ae_status st_ = (call);                                                           \
    if (st_ != AE_SUCCESS) {                                                          \
      fprintf(stderr, "%s: %s: %s\n", #call, ae_status_string(st_), ae_last_error_message()); \
      return 1;                                                                       \
    }                                                                                 \
  } while (0)

int main(int argc, char **argv) {
  uint32_t npts = 4096, samples = 64;
  char kernel_path[4096] = "";
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--points") && i + 1 < argc)
      npts = (uint32_t)atoi(argv[++i]);
    else if (!strcmp(argv[i], "--samples") && i + 1 < argc)
      samples = (uint32_t)atoi(argv[++i]);
    else if (!strcmp(argv[i], "--kernel") && i + 1 < argc)
      snprintf(kernel_path, sizeof kernel_path, "%s", argv[++i]);
    else {
      fprintf(stderr, "usage: %s [--points N] [--samples S] [--kernel shade.cl]\n", argv[0]);
      return 2;
    }
  }
  if (!kernel_path[0]) { /* shade.cl beside the executable */
    const char *slash = strrchr(argv[0], '/');
    int dir = slash ? (int)(slash - argv[0] + 1) : 0;
    snprintf(kernel_path, sizeof kernel_path, "%.*sshade.cl", dir, argv[0]);
  }
  char *kernel_src = read_text(kernel_path);
  if (!kernel_src) {
    fprintf(stderr, "cannot read %s (pass --kernel PATH)\n", kernel_path);
    return 1;
  }
  if (ae_opencl_platform_count() == 0) {
    printf("no OpenCL platform: nothing to do\n");
    free(kernel_src);
    return 77;
  }
  ae_opencl *cl = NULL;
  TRY(ae_opencl_create(NULL, &cl));
  printf("device: %s\n", ae_opencl_device_name(cl));

  /* map, CPU sampler (the grid's learning bookkeeping lives on the CPU) */
  const uint32_t W = 512, H = 256;
  float *rgb = aet_make_sun_sky(W, H, 1e4, 0.5, 1.0, 0.0);
  ae_image_view iv = {rgb, W, H, 3, 0};
  ae_envmap *map = NULL;
  ae_sampler *sampler = NULL;
  TRY(ae_envmap_create(&iv, NULL, &map));
  TRY(ae_sampler_create(map, NULL, &sampler));
  ae_light_grid_config gc;
  ae_light_grid_config_init(&gc);
  gc.cells_x = 32;
  gc.cells_y = 16;
  gc.camera_position[1] = 1.5f;
  ae_light_grid *grid = NULL;
  TRY(ae_light_grid_create(sampler, &gc, &grid));
  ae_opencl_grid *dgrid = NULL;
  TRY(ae_opencl_grid_create(cl, grid, &dgrid));

  /* shading points: a ground plane y = 0 in front of the camera, normals up;
     a wall along x = 0.5 hides the sky at x > 0.5 from points left of it */
  float *pos = malloc(sizeof(float) * 3 * npts), *nrm = malloc(sizeof(float) * 3 * npts);
  float *alb = malloc(sizeof(float) * 3 * npts), *out = malloc(sizeof(float) * 3 * npts);
  aet_rng rng;
  aet_rng_seed(&rng, 5);
  for (uint32_t i = 0; i < npts; ++i) {
    pos[3 * i] = 8.0f * aet_rng_float(&rng) - 4.0f;
    pos[3 * i + 1] = 0.0f;
    pos[3 * i + 2] = 8.0f * aet_rng_float(&rng) + 0.5f;
    nrm[3 * i] = 0.0f;
    nrm[3 * i + 1] = 1.0f;
    nrm[3 * i + 2] = 0.0f;
    alb[3 * i] = 0.8f;
    alb[3 * i + 1] = 0.6f;
    alb[3 * i + 2] = 0.4f;
  }

  /* learning on the device: every shading point is a learning point */
  ae_opencl_grid_buffers gb;
  TRY(ae_opencl_grid_buffers_get(dgrid, &gb));
  const uint32_t rpp = gb.rays_per_point;
  uint64_t *seeds = malloc(sizeof(uint64_t) * npts);
  uint32_t *cells = malloc(sizeof(uint32_t) * npts);
  float *ldir = malloc(sizeof(float) * 3 * (size_t)rpp * npts);
  uint32_t *ltile = malloc(sizeof(uint32_t) * (size_t)rpp * npts);
  float *lw = malloc(sizeof(float) * (size_t)rpp * npts), *lv = malloc(sizeof(float) * (size_t)rpp * npts);
  ae_learning_ray *rays = malloc(sizeof *rays * rpp);
  for (uint32_t i = 0; i < npts; ++i)
    seeds[i] = 1000 + i;
  TRY(ae_opencl_grid_cell_of_point_batch(dgrid, npts, pos, cells));
  TRY(ae_opencl_grid_learning_rays_batch(dgrid, npts, seeds, ldir));
  /* the tiles and weights of the rays (the same for every point) */
  uint32_t n = 0;
  TRY(ae_light_grid_learning_rays(grid, 0, rays, rpp, &n));
  for (uint32_t i = 0; i < npts; ++i)
    for (uint32_t k = 0; k < rpp; ++k) {
      const float *d = ldir + 3 * ((size_t)i * rpp + k);
      int blocked = pos[3 * i] < 0.5f && d[0] > 0.0f &&
                    d[1] < 2.0f * d[0] / (0.5f - pos[3 * i] + 1e-3f); /* a 2-high wall */
      float c = d[1] > 0.0f ? d[1] : 0.0f; /* n = +Y */
      ltile[(size_t)i * rpp + k] = rays[k].tile;
      lw[(size_t)i * rpp + k] = rays[k].weight;
      lv[(size_t)i * rpp + k] = blocked ? 0.0f : c;
    }
  TRY(ae_opencl_grid_report_batch(dgrid, npts, rpp, cells, ltile, lw, lv));
  uint32_t active = 0;
  TRY(ae_opencl_grid_commit(dgrid, &active)); /* a GPU renderer stops here */
  /* the reference for step 4: the same learning on the CPU grid */
  TRY(ae_opencl_grid_merge_learning(dgrid, grid));
  TRY(ae_light_grid_commit(grid));
  ae_light_grid_info info = {.struct_size = sizeof info};
  TRY(ae_light_grid_get_info(grid, &info));
  printf("learning: %u points x %u rays on the device, %u adaptive cells of %u (CPU commit: %u)\n",
         npts, rpp, active, info.num_cells, info.cells_adaptive);
  if (active != info.cells_adaptive) {
    fprintf(stderr, "ae_opencl_shade: the device commit has %u adaptive cells, the CPU %u\n",
            active, info.cells_adaptive);
    return 1;
  }

  /* the renderer's own program: adaptenv's device code + shade.cl */
  cl_int e;
  const char *srcs[2] = {ae_opencl_device_source(NULL), kernel_src};
  cl_context ctx = ae_opencl_context(cl);
  cl_device_id dev = ae_opencl_device(cl);
  cl_command_queue q = ae_opencl_queue(cl);
  cl_program prog = clCreateProgramWithSource(ctx, 2, srcs, NULL, &e);
  if (e == CL_SUCCESS)
    e = clBuildProgram(prog, 1, &dev, "", NULL, NULL);
  if (e != CL_SUCCESS) {
    char log[8192] = "";
    clGetProgramBuildInfo(prog, dev, CL_PROGRAM_BUILD_LOG, sizeof log - 1, log, NULL);
    fprintf(stderr, "building shade.cl failed (%d):\n%s\n", (int)e, log);
    return 1;
  }
  cl_kernel k = clCreateKernel(prog, "shade_points", &e);
  cl_mem mpos = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, 12 * npts, pos, &e);
  cl_mem mnrm = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, 12 * npts, nrm, &e);
  cl_mem malb = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, 12 * npts, alb, &e);
  cl_mem menv = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                               sizeof(float) * 3 * W * H, rgb, &e);
  cl_mem mout = clCreateBuffer(ctx, CL_MEM_WRITE_ONLY, 12 * npts, NULL, &e);
  TRY(ae_opencl_sampler_set_args(ae_opencl_grid_sampler(dgrid), k, 0));
  TRY(ae_opencl_grid_set_args(dgrid, k, 7));
  clSetKernelArg(k, 10, sizeof npts, &npts);
  clSetKernelArg(k, 11, sizeof samples, &samples);
  clSetKernelArg(k, 12, sizeof mpos, &mpos);
  clSetKernelArg(k, 13, sizeof mnrm, &mnrm);
  clSetKernelArg(k, 14, sizeof malb, &malb);
  clSetKernelArg(k, 15, sizeof menv, &menv);
  clSetKernelArg(k, 16, sizeof mout, &mout);
  size_t global = npts;
  e = clEnqueueNDRangeKernel(q, k, 1, NULL, &global, NULL, 0, NULL, NULL);
  if (e == CL_SUCCESS)
    e = clEnqueueReadBuffer(q, mout, CL_TRUE, 0, 12 * npts, out, 0, NULL, NULL);
  if (e != CL_SUCCESS) {
    fprintf(stderr, "shade_points: %d\n", (int)e);
    return 1;
  }

  /* the same estimator on the CPU for every 16th point */
  double mean = 0.0, worst = 0.0;
  for (uint32_t i = 0; i < npts; ++i)
    mean += out[3 * i + 1] / npts;
  for (uint32_t i = 0; i < npts; i += 16) {
    uint32_t cell;
    ae_light_grid_cell_of_point(grid, pos + 3 * i, &cell);
    double sum[3] = {0, 0, 0};
    for (uint32_t s = 0; s < samples; ++s) {
      float u[2] = {ex_hash(i, 2 * s), ex_hash(i, 2 * s + 1)};
      ae_sample smp;
      ae_light_grid_sample(grid, cell, u, &smp);
      float c = smp.direction[1];
      if (!(smp.pdf > 0.0f) || c <= 0.0f)
        continue;
      const float *L = rgb + 3 * ((size_t)smp.pixel_y * W + smp.pixel_x);
      for (int ch = 0; ch < 3; ++ch)
        sum[ch] += L[ch] * (c / smp.pdf);
    }
    for (int ch = 0; ch < 3; ++ch) {
      double ref = sum[ch] * alb[3 * i + ch] / AE_PI / samples;
      double rel = fabs(ref - out[3 * i + ch]) / (fabs(ref) + 1e-12);
      worst = rel > worst ? rel : worst;
    }
  }
  printf("shaded %u points x %u samples: mean green %.4f, CPU reference max relative "
         "difference %.2e\n", npts, samples, mean, worst);
  int ok = worst < 1e-4;
  printf("%s\n", ok ? "device shading matches the CPU" : "MISMATCH");

  clReleaseMemObject(mpos); clReleaseMemObject(mnrm); clReleaseMemObject(malb);
  clReleaseMemObject(menv); clReleaseMemObject(mout);
  clReleaseKernel(k);
  clReleaseProgram(prog);
  free(pos); free(nrm); free(alb); free(out); free(seeds); free(cells); free(ldir); free(ltile);
  free(lw); free(lv); free(rays); free(kernel_src); free(rgb);
  ae_opencl_grid_release(dgrid);
  ae_light_grid_release(grid);
  ae_sampler_release(sampler);
  ae_envmap_release(map);
  ae_opencl_release(cl);
  return ok ? 0 : 1;
}
