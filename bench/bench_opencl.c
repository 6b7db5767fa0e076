/* ae_bench_opencl: the OpenCL backend against the CPU SIMD batch path in the
   same run. A benchmark, not a test: one `name: value` line per
   figure. Runs unchanged on PoCL or a GPU (first GPU / accelerator, else the
   first device; --platform / --device pick another) and prints the device.

     ae_bench_opencl [--size WxH] [--samples N] [--repeat N] [--platform I] [--device I]

   Every figure is the median of --repeat rounds, and each round times the
   CPU and the device figures one after the other (interleaved), so that a
   load that comes and goes on a shared machine weighs on both alike. Every
   device call runs once untimed first (kernel compilation, first touch).
   M/s = million queries a second.
   - cpu_sample_<isa>_<1t|Nt>_mps, cpu_pdf_...: ae_sampler_sample_batch /
     ae_sampler_pdf_batch, one thread and one thread per online core (the
     baseline; host arrays, which are the CPU's own memory);
   - cl_sample_kernel_mps, cl_pdf_kernel_mps: device-resident, the batch
     kernels on device buffers (ae_opencl_*_batch_mem: enqueue + finish, no
     transfers; what a GPU renderer's own kernels see);
   - cl_sample_host_mps, cl_pdf_host_mps: end to end, host arrays in and out
     (argument checks and transfers included);
   - cl_*_over_cpu_simd: device-resident figure / the CPU SIMD figure on all
     cores (target >= 0.5 on PoCL, which runs on the same cores);
     cl_*_host_over_cpu_simd: the same end to end;
   - cpu_build_ms (ae_sampler_create, all cores); cl_build_kernel_ms
     (device-resident: ae_opencl_sampler_build_mem from pixels already on
     the device: table buffers, SAT and tile CDF kernels); cl_build_ms (end
     to end: ae_opencl_sampler_build, the pixel upload included); their speed
     ratios cl_build_kernel_speed_over_cpu and cl_build_speed_over_cpu (CPU
     time / device time, higher is better, target >= 0.5);
   - cpu_commit_ms (ae_light_grid_commit, all cores) and cl_commit_ms
     (ae_opencl_grid_commit on the device accumulators) of the default grid
     with two learning points a cell, and cl_commit_speed_over_cpu;
   - cpu_report_1t_mps, cpu_report_<N>t_mps: ae_light_grid_report_samples of
     next-event reports drawn from that commit (runs of 64 a cell, as a
     renderer's batch), one thread and one thread per core (each its share
     of the batch); cl_report_kernel_mps (ae_opencl_grid_report_samples_mem:
     the device check and the atomic adds, reports already on the device)
     and cl_report_host_mps (ae_opencl_grid_report_samples: host checks and
     the upload included), and their ratios to the CPU's on all cores. */
#define _GNU_SOURCE
#include <adaptenv/adaptenv.h>
#include <adaptenv/opencl.h>

#include "testmaps.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int cmp_d(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

static double median(double *v, int n) {
  qsort(v, (size_t)n, sizeof *v, cmp_d);
  return v[n / 2];
}

static void die(const char *what, ae_status st) {
  fprintf(stderr, "ae_bench_opencl: %s: %s: %s\n", what, ae_status_string(st),
          ae_last_error_message());
  exit(1);
}

typedef struct {
  const ae_sampler *s;
  size_t begin, end, total;
  const float *u, *dir;
  float *odir, *pdf;
  uint32_t *tile, *pix;
  int pdf_query;
} job;

static void *run_job(void *p) {
  job *j = (job *)p;
  size_t n = j->end - j->begin;
  if (j->pdf_query) {
    const float *d = j->dir + 3 * j->begin;
    ae_batch_directions bd = {d, d + 1, d + 2, 3};
    ae_sampler_pdf_batch(j->s, n, &bd, j->pdf + j->begin, 1, NULL);
  } else {
    const float *u = j->u + 2 * j->begin;
    ae_batch_uniforms bu = {u, u + 1, 2};
    float *od = j->odir + 3 * j->begin;
    /* the same outputs as the OpenCL kernel: direction, pdf, tile, pixel */
    ae_batch_samples out = {od, od + 1, od + 2, 3, j->pdf + j->begin, j->tile + j->begin,
                            j->pix + j->begin, j->pix + j->total + j->begin, 1};
    ae_sampler_sample_batch(j->s, n, &bu, &out, NULL);
  }
  return NULL;
}

typedef struct {
  ae_light_grid *g;
  const ae_light_report *r;
  size_t n;
} report_job;

static void *run_report_job(void *p) {
  report_job *j = (report_job *)p;
  ae_status st = ae_light_grid_report_samples(j->g, j->r, j->n);
  if (st != AE_SUCCESS)
    die("ae_light_grid_report_samples", st);
  return NULL;
}

/* ae_light_grid_report_samples of n reports from `threads` threads. */
static double cpu_report_seconds(ae_light_grid *g, const ae_light_report *r, size_t n,
                                 int threads) {
  pthread_t th[64];
  report_job jobs[64];
  double t0 = now();
  for (int i = 0; i < threads; ++i) {
    size_t b = n * (size_t)i / (size_t)threads, e = n * (size_t)(i + 1) / (size_t)threads;
    jobs[i] = (report_job){g, r + b, e - b};
    pthread_create(&th[i], NULL, run_report_job, &jobs[i]);
  }
  for (int i = 0; i < threads; ++i)
    pthread_join(th[i], NULL);
  return now() - t0;
}

static double cpu_rate(const ae_sampler *s, size_t n, int threads, int pdf_query, const float *u,
                       const float *dir, float *odir, float *pdf, uint32_t *tile, uint32_t *pix,
                       int repeat) {
  double t[32];
  for (int r = 0; r < repeat; ++r) {
    pthread_t th[64];
    job jobs[64];
    double t0 = now();
    for (int i = 0; i < threads; ++i) {
      jobs[i] = (job){s, n * (size_t)i / (size_t)threads, n * (size_t)(i + 1) / (size_t)threads, n,
                      u, dir, odir, pdf, tile, pix, pdf_query};
      pthread_create(&th[i], NULL, run_job, &jobs[i]);
    }
    for (int i = 0; i < threads; ++i)
      pthread_join(th[i], NULL);
    t[r] = now() - t0;
  }
  return (double)n / median(t, repeat) * 1e-6;
}

int main(int argc, char **argv) {
  uint32_t w = 2048, h = 1024;
  size_t n = 2000000;
  int repeat = 5;
  ae_opencl_config cfg;
  ae_opencl_config_init(&cfg);
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--size") && i + 1 < argc) {
      if (sscanf(argv[++i], "%ux%u", &w, &h) != 2) return 2;
    } else if (!strcmp(argv[i], "--samples") && i + 1 < argc) {
      n = (size_t)strtoull(argv[++i], NULL, 10);
    } else if (!strcmp(argv[i], "--repeat") && i + 1 < argc) {
      repeat = atoi(argv[++i]);
    } else if (!strcmp(argv[i], "--platform") && i + 1 < argc) {
      cfg.platform_index = (uint32_t)atoi(argv[++i]);
    } else if (!strcmp(argv[i], "--device") && i + 1 < argc) {
      cfg.device_index = (uint32_t)atoi(argv[++i]);
    } else {
      fprintf(stderr, "usage: %s [--size WxH] [--samples N] [--repeat N] [--platform I] "
                      "[--device I]\n", argv[0]);
      return 2;
    }
  }
  if (repeat < 1) repeat = 1;
  if (repeat > 32) repeat = 32;
  long cores = sysconf(_SC_NPROCESSORS_ONLN);
  int threads = cores < 1 ? 1 : (cores > 64 ? 64 : (int)cores);

  ae_opencl *cl = NULL;
  ae_status st = ae_opencl_create(&cfg, &cl);
  if (st != AE_SUCCESS) die("ae_opencl_create", st);
  printf("device: %s\n", ae_opencl_device_name(cl));
  printf("map: %ux%u sun-sky (contrast 1e5), %zu queries, median of %d\n", w, h, n, repeat);

  float *rgb = aet_make_sun_sky(w, h, 1e5, 0.6, 0.8, 0.0);
  ae_image_view iv = {rgb, w, h, 3, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  if ((st = ae_envmap_create(&iv, NULL, &m)) != AE_SUCCESS) die("ae_envmap_create", st);
  /* SAT build: CPU (all cores), device from device pixels, device from the
     host map, interleaved; round -1 is the untimed one. */
  cl_int e;
  cl_context ctx = ae_opencl_context(cl);
  cl_mem mpix = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                               sizeof(float) * 3 * (size_t)w * h, rgb, &e);
  if (e != CL_SUCCESS) {
    fprintf(stderr, "ae_bench_opencl: clCreateBuffer: %d\n", (int)e);
    return 1;
  }
  double tc[32], tk[32], tg[32];
  ae_opencl_sampler *built = NULL;
  for (int r = -1; r < repeat; ++r) {
    double t0 = now();
    if ((st = ae_sampler_create(m, NULL, &s)) != AE_SUCCESS) die("ae_sampler_create", st);
    double t1 = now();
    if (r + 1 < repeat) ae_sampler_release(s);
    ae_opencl_sampler_release(built);
    built = NULL;
    double t2 = now();
    if ((st = ae_opencl_sampler_build_mem(cl, m, NULL, mpix, &built)) != AE_SUCCESS)
      die("ae_opencl_sampler_build_mem", st);
    double t3 = now();
    ae_opencl_sampler_release(built);
    built = NULL;
    double t4 = now();
    if ((st = ae_opencl_sampler_build(cl, m, NULL, &built)) != AE_SUCCESS)
      die("ae_opencl_sampler_build", st);
    double t5 = now();
    if (r >= 0) {
      tc[r] = t1 - t0;
      tk[r] = t3 - t2;
      tg[r] = t5 - t4;
    }
  }
  clReleaseMemObject(mpix);
  double cpu_build = median(tc, repeat) * 1e3, cl_build_kernel = median(tk, repeat) * 1e3,
         cl_build = median(tg, repeat) * 1e3;

  float *u = malloc(sizeof(float) * 2 * n), *dir = malloc(sizeof(float) * 3 * n);
  float *pdf = malloc(sizeof(float) * n);
  uint32_t *tile = malloc(sizeof(uint32_t) * n), *pix = malloc(sizeof(uint32_t) * 2 * n);
  if (!u || !dir || !pdf || !tile || !pix) die("malloc", AE_ERROR_OUT_OF_MEMORY);
  aet_rng rng;
  aet_rng_seed(&rng, 42);
  for (size_t i = 0; i < 2 * n; ++i)
    u[i] = aet_rng_float(&rng);
  const char *isa = ae_isa_name(ae_batch_isa());

  /* Device buffers for the device-resident figures. */
  cl_mem mu = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, 8 * n, u, &e);
  cl_mem md = e == CL_SUCCESS ? clCreateBuffer(ctx, CL_MEM_READ_WRITE, 12 * n, NULL, &e) : NULL;
  cl_mem mp = e == CL_SUCCESS ? clCreateBuffer(ctx, CL_MEM_READ_WRITE, 4 * n, NULL, &e) : NULL;
  cl_mem mt = e == CL_SUCCESS ? clCreateBuffer(ctx, CL_MEM_READ_WRITE, 4 * n, NULL, &e) : NULL;
  cl_mem mx = e == CL_SUCCESS ? clCreateBuffer(ctx, CL_MEM_READ_WRITE, 8 * n, NULL, &e) : NULL;
  if (e != CL_SUCCESS) {
    fprintf(stderr, "ae_bench_opencl: clCreateBuffer: %d\n", (int)e);
    return 1;
  }
  /* The pdf queries are the sampled directions (the CPU's on the CPU, the
     device's on the device: the same directions within 1 ulp). */
  float *hdir = malloc(sizeof(float) * 3 * n), *hpdf = malloc(sizeof(float) * n);
  uint32_t *htile = malloc(sizeof(uint32_t) * n), *hpix = malloc(sizeof(uint32_t) * 2 * n);
  if (!hdir || !hpdf || !htile || !hpix) die("malloc", AE_ERROR_OUT_OF_MEMORY);
  double t_cs1[32], t_csn[32], t_cp1[32], t_cpn[32], t_gs[32], t_gp[32], t_gsh[32], t_gph[32];
  for (int r = -1; r < repeat; ++r) {
    const int k = r < 0 ? 0 : r; /* round -1 is overwritten */
    t_cs1[k] = cpu_rate(s, n, 1, 0, u, NULL, dir, pdf, tile, pix, 1);
    t_csn[k] = cpu_rate(s, n, threads, 0, u, NULL, dir, pdf, tile, pix, 1);
    double t0 = now();
    if ((st = ae_opencl_sample_batch_mem(built, n, mu, md, mp, mt, mx)) != AE_SUCCESS)
      die("sample", st);
    t_gs[k] = (double)n / (now() - t0) * 1e-6;
    t0 = now();
    if ((st = ae_opencl_sample_batch(built, n, u, hdir, hpdf, htile, hpix)) != AE_SUCCESS)
      die("sample", st);
    t_gsh[k] = (double)n / (now() - t0) * 1e-6;
    t_cp1[k] = cpu_rate(s, n, 1, 1, u, dir, NULL, pdf, NULL, NULL, 1);
    t_cpn[k] = cpu_rate(s, n, threads, 1, u, dir, NULL, pdf, NULL, NULL, 1);
    t0 = now();
    if ((st = ae_opencl_pdf_batch_mem(built, n, md, mp, NULL)) != AE_SUCCESS) die("pdf", st);
    t_gp[k] = (double)n / (now() - t0) * 1e-6;
    t0 = now();
    if ((st = ae_opencl_pdf_batch(built, n, hdir, hpdf, NULL)) != AE_SUCCESS) die("pdf", st);
    t_gph[k] = (double)n / (now() - t0) * 1e-6;
  }
  double cs1 = median(t_cs1, repeat), csn = median(t_csn, repeat);
  double cp1 = median(t_cp1, repeat), cpn = median(t_cpn, repeat);
  double gs = median(t_gs, repeat), gp = median(t_gp, repeat);
  double gsh = median(t_gsh, repeat), gph = median(t_gph, repeat);
  free(hdir); free(hpdf); free(htile); free(hpix);

  /* Light grid commit: the CPU's (all cores) against the device's, on the
     same reports: two learning points in every cell of the default grid,
     with a made-up visibility (an open cone that turns from cell to cell). */
  ae_light_grid *g = NULL;
  ae_opencl_grid *dg = NULL;
  if ((st = ae_light_grid_create(s, NULL, &g)) != AE_SUCCESS) die("ae_light_grid_create", st);
  if ((st = ae_opencl_grid_create(cl, g, &dg)) != AE_SUCCESS) die("ae_opencl_grid_create", st);
  ae_light_grid_info gi = {.struct_size = sizeof gi};
  ae_light_grid_get_info(g, &gi);
  const uint32_t rpp = gi.rays_per_point, gpts = 2 * gi.num_cells;
  ae_learning_ray *rays = malloc(sizeof *rays * rpp);
  uint32_t *gcell = malloc(sizeof(uint32_t) * gpts);
  uint32_t *gtile = malloc(sizeof(uint32_t) * (size_t)gpts * rpp);
  float *gw = malloc(sizeof(float) * (size_t)gpts * rpp);
  float *gv = malloc(sizeof(float) * (size_t)gpts * rpp);
  if (!rays || !gcell || !gtile || !gw || !gv) die("malloc", AE_ERROR_OUT_OF_MEMORY);
  for (uint32_t p = 0; p < gpts; ++p) {
    uint32_t nr = 0, cell = p / 2;
    if ((st = ae_light_grid_learning_rays(g, 1000 + p, rays, rpp, &nr)) != AE_SUCCESS)
      die("ae_light_grid_learning_rays", st);
    const double a = 0.37 * cell;
    gcell[p] = cell;
    for (uint32_t k = 0; k < nr; ++k) {
      const float *d = rays[k].direction;
      double c = 0.6 * cos(a) * d[0] + 0.8 * d[1] + 0.6 * sin(a) * d[2];
      gv[(size_t)p * rpp + k] = c > 0.3 ? (float)c : 0.0f;
      gtile[(size_t)p * rpp + k] = rays[k].tile;
      gw[(size_t)p * rpp + k] = rays[k].weight;
    }
    if ((st = ae_light_grid_report(g, cell, rays, gv + (size_t)p * rpp, nr)) != AE_SUCCESS)
      die("ae_light_grid_report", st);
  }
  if ((st = ae_opencl_grid_report_batch(dg, gpts, rpp, gcell, gtile, gw, gv)) != AE_SUCCESS)
    die("ae_opencl_grid_report_batch", st);
  double t_cc[32], t_gc[32];
  uint32_t cl_active = 0;
  for (int r = -1; r < repeat; ++r) {
    const int k = r < 0 ? 0 : r;
    double t0 = now();
    if ((st = ae_light_grid_commit(g)) != AE_SUCCESS) die("ae_light_grid_commit", st);
    double t1 = now();
    if ((st = ae_opencl_grid_commit(dg, &cl_active)) != AE_SUCCESS)
      die("ae_opencl_grid_commit", st);
    double t2 = now();
    t_cc[k] = t1 - t0;
    t_gc[k] = t2 - t1;
  }
  ae_light_grid_get_info(g, &gi);
  const double cpu_commit = median(t_cc, repeat) * 1e3, cl_commit = median(t_gc, repeat) * 1e3;

  /* Next-event reports drawn from the CPU's commit (the device copy updated
     to it), runs of 64 a cell. */
  if ((st = ae_opencl_grid_update(dg, g)) != AE_SUCCESS) die("ae_opencl_grid_update", st);
  const size_t nrep = n / 2;
  ae_light_report *rep = malloc(sizeof *rep * nrep);
  if (!rep) die("malloc", AE_ERROR_OUT_OF_MEMORY);
  uint64_t key = 0x9E3779B97F4A7C15ull;
  for (size_t i = 0; i < nrep; ++i) {
    key = key * 6364136223846793005ull + 1442695040888963407ull;
    const uint32_t cell = (uint32_t)(((i / 64) * 2654435761u) % gi.num_cells);
    float uu[2] = {(float)(key >> 40) * 0x1p-24f, (float)((key >> 16) & 0xFFFFFF) * 0x1p-24f};
    ae_sample sm;
    if ((st = ae_light_grid_sample(g, cell, uu, &sm)) != AE_SUCCESS) die("ae_light_grid_sample", st);
    memset(&rep[i], 0, sizeof rep[i]);
    memcpy(rep[i].direction, sm.direction, sizeof sm.direction);
    rep[i].pdf = sm.pdf;
    rep[i].visibility = sm.direction[1] > 0.0f ? 1.0f : 0.0f;
    rep[i].cosine = 0.7f;
    rep[i].contribution = 1.0f;
    rep[i].cell = cell;
    rep[i].tile = sm.tile;
  }
  cl_int ce;
  cl_mem mrep = clCreateBuffer(ae_opencl_context(cl), CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                               sizeof *rep * nrep, rep, &ce);
  if (ce != CL_SUCCESS) die("clCreateBuffer", AE_ERROR_OUT_OF_MEMORY);
  double t_r1[32], t_rn[32], t_rk[32], t_rh[32];
  for (int r = -1; r < repeat; ++r) {
    const int k = r < 0 ? 0 : r;
    t_r1[k] = (double)nrep / cpu_report_seconds(g, rep, nrep, 1) * 1e-6;
    t_rn[k] = (double)nrep / cpu_report_seconds(g, rep, nrep, threads) * 1e-6;
    double t0 = now();
    if ((st = ae_opencl_grid_report_samples_mem(dg, nrep, mrep)) != AE_SUCCESS)
      die("ae_opencl_grid_report_samples_mem", st);
    double t1 = now();
    if ((st = ae_opencl_grid_report_samples(dg, rep, nrep)) != AE_SUCCESS)
      die("ae_opencl_grid_report_samples", st);
    double t2 = now();
    t_rk[k] = (double)nrep / (t1 - t0) * 1e-6;
    t_rh[k] = (double)nrep / (t2 - t1) * 1e-6;
  }
  const double cr1 = median(t_r1, repeat), crn = median(t_rn, repeat);
  const double grk = median(t_rk, repeat), grh = median(t_rh, repeat);
  clReleaseMemObject(mrep);
  free(rep);
  free(rays); free(gcell); free(gtile); free(gw); free(gv);
  ae_opencl_grid_release(dg);
  ae_light_grid_release(g);

  printf("cpu_threads: %d\n", threads);
  printf("cpu_sample_%s_1t_mps: %.2f\n", isa, cs1);
  printf("cpu_sample_%s_%dt_mps: %.2f\n", isa, threads, csn);
  printf("cpu_pdf_%s_1t_mps: %.2f\n", isa, cp1);
  printf("cpu_pdf_%s_%dt_mps: %.2f\n", isa, threads, cpn);
  printf("cl_sample_kernel_mps: %.2f\n", gs);
  printf("cl_pdf_kernel_mps: %.2f\n", gp);
  printf("cl_sample_host_mps: %.2f\n", gsh);
  printf("cl_pdf_host_mps: %.2f\n", gph);
  printf("cl_sample_over_cpu_simd: %.2f\n", gs / csn);
  printf("cl_pdf_over_cpu_simd: %.2f\n", gp / cpn);
  printf("cl_sample_host_over_cpu_simd: %.2f\n", gsh / csn);
  printf("cl_pdf_host_over_cpu_simd: %.2f\n", gph / cpn);
  printf("cpu_build_ms: %.2f\n", cpu_build);
  printf("cl_build_kernel_ms: %.2f\n", cl_build_kernel);
  printf("cl_build_ms: %.2f\n", cl_build);
  printf("cl_build_kernel_speed_over_cpu: %.2f\n", cpu_build / cl_build_kernel);
  printf("cl_build_speed_over_cpu: %.2f\n", cpu_build / cl_build);
  printf("grid: %ux%u cells, %u learning points, %u adaptive (CPU), %u (device)\n", gi.cells_x,
         gi.cells_y, gpts, gi.cells_adaptive, cl_active);
  printf("cpu_commit_ms: %.2f\n", cpu_commit);
  printf("cl_commit_ms: %.2f\n", cl_commit);
  printf("cl_commit_speed_over_cpu: %.2f\n", cpu_commit / cl_commit);
  printf("reports: %zu next-event reports, runs of 64 a cell\n", nrep);
  printf("cpu_report_1t_mps: %.2f\n", cr1);
  printf("cpu_report_%dt_mps: %.2f\n", threads, crn);
  printf("cl_report_kernel_mps: %.2f\n", grk);
  printf("cl_report_host_mps: %.2f\n", grh);
  printf("cl_report_over_cpu: %.2f\n", grk / crn);
  printf("cl_report_host_over_cpu: %.2f\n", grh / crn);

  clReleaseMemObject(mu);
  clReleaseMemObject(md);
  clReleaseMemObject(mp);
  clReleaseMemObject(mt);
  clReleaseMemObject(mx);
  free(u); free(dir); free(pdf); free(tile); free(pix);
  ae_opencl_sampler_release(built);
  ae_sampler_release(s);
  ae_envmap_release(m);
  free(rgb);
  ae_opencl_release(cl);
  return 0;
}
