/* ae_bench_opencl: the OpenCL backend against the CPU SIMD batch path in the
   same run (issue 6). A benchmark, not a test: one `name: value` line per
   figure. Runs unchanged on PoCL or a GPU (first GPU / accelerator, else the
   first device; --platform / --device pick another).

     ae_bench_opencl [--size WxH] [--samples N] [--repeat N] [--platform I] [--device I]

   Figures (M/s = million queries per second, median of --repeat):
   - cpu_sample_<isa>_<1t|Nt>_mps, cpu_pdf_...: ae_sampler_sample_batch /
     ae_sampler_pdf_batch, one thread and one thread per online core;
   - cl_sample_kernel_mps, cl_pdf_kernel_mps: the batch kernels on device
     buffers (ae_opencl_*_batch_mem: enqueue + finish, no transfers);
   - cl_sample_host_mps, cl_pdf_host_mps: host arrays in and out (transfers
     and argument checks included);
   - cl_*_over_cpu_simd: kernel figure / the CPU SIMD figure on all cores
     (target >= 0.5 on PoCL, which runs on the same cores);
   - cpu_build_ms (ae_sampler_create, all cores), cl_build_ms
     (ae_opencl_sampler_build: pixel upload, SAT + tile CDF kernels),
     cl_build_over_cpu (time ratio, lower is better; speed ratio printed as
     cl_build_speed_over_cpu). */
#define _GNU_SOURCE
#include <adaptenv/adaptenv.h>
#include <adaptenv/opencl.h>

#include "testmaps.h"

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
  /* SAT build: CPU (all cores) and device, interleaved. */
  double tc[32], tg[32];
  ae_opencl_sampler *built = NULL;
  for (int r = 0; r < repeat; ++r) {
    double t0 = now();
    if ((st = ae_sampler_create(m, NULL, &s)) != AE_SUCCESS) die("ae_sampler_create", st);
    tc[r] = now() - t0;
    if (r + 1 < repeat) ae_sampler_release(s);
    ae_opencl_sampler_release(built);
    built = NULL;
    t0 = now();
    if ((st = ae_opencl_sampler_build(cl, m, NULL, &built)) != AE_SUCCESS)
      die("ae_opencl_sampler_build", st);
    tg[r] = now() - t0;
  }
  double cpu_build = median(tc, repeat) * 1e3, cl_build = median(tg, repeat) * 1e3;

  float *u = malloc(sizeof(float) * 2 * n), *dir = malloc(sizeof(float) * 3 * n);
  float *pdf = malloc(sizeof(float) * n);
  uint32_t *tile = malloc(sizeof(uint32_t) * n), *pix = malloc(sizeof(uint32_t) * 2 * n);
  if (!u || !dir || !pdf || !tile || !pix) die("malloc", AE_ERROR_OUT_OF_MEMORY);
  aet_rng rng;
  aet_rng_seed(&rng, 42);
  for (size_t i = 0; i < 2 * n; ++i)
    u[i] = aet_rng_float(&rng);
  const char *isa = ae_isa_name(ae_batch_isa());
  double cs1 = cpu_rate(s, n, 1, 0, u, NULL, dir, pdf, tile, pix, repeat);
  double csn = cpu_rate(s, n, threads, 0, u, NULL, dir, pdf, tile, pix, repeat);
  double cp1 = cpu_rate(s, n, 1, 1, u, dir, NULL, pdf, NULL, NULL, repeat);
  double cpn = cpu_rate(s, n, threads, 1, u, dir, NULL, pdf, NULL, NULL, repeat);

  /* Device buffers for the kernel-only figures. */
  cl_int e;
  cl_context ctx = ae_opencl_context(cl);
  cl_command_queue q = ae_opencl_queue(cl);
  cl_mem mu = clCreateBuffer(ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, 8 * n, u, &e);
  cl_mem md = clCreateBuffer(ctx, CL_MEM_READ_WRITE, 12 * n, NULL, &e);
  cl_mem mp = clCreateBuffer(ctx, CL_MEM_READ_WRITE, 4 * n, NULL, &e);
  cl_mem mt = clCreateBuffer(ctx, CL_MEM_READ_WRITE, 4 * n, NULL, &e);
  cl_mem mx = clCreateBuffer(ctx, CL_MEM_READ_WRITE, 8 * n, NULL, &e);
  if (e != CL_SUCCESS) {
    fprintf(stderr, "ae_bench_opencl: clCreateBuffer: %d\n", (int)e);
    return 1;
  }
  double t[32];
  /* warm-up (first kernel launch) */
  if ((st = ae_opencl_sample_batch_mem(built, n, mu, md, mp, mt, mx)) != AE_SUCCESS)
    die("sample", st);
  for (int r = 0; r < repeat; ++r) {
    double t0 = now();
    ae_opencl_sample_batch_mem(built, n, mu, md, mp, mt, mx);
    t[r] = now() - t0;
  }
  double gs = (double)n / median(t, repeat) * 1e-6;
  ae_opencl_pdf_batch_mem(built, n, md, mp, NULL);
  for (int r = 0; r < repeat; ++r) {
    double t0 = now();
    ae_opencl_pdf_batch_mem(built, n, md, mp, NULL);
    t[r] = now() - t0;
  }
  double gp = (double)n / median(t, repeat) * 1e-6;
  for (int r = 0; r < repeat; ++r) {
    double t0 = now();
    if ((st = ae_opencl_sample_batch(built, n, u, dir, pdf, tile, pix)) != AE_SUCCESS)
      die("sample", st);
    t[r] = now() - t0;
  }
  double gsh = (double)n / median(t, repeat) * 1e-6;
  for (int r = 0; r < repeat; ++r) {
    double t0 = now();
    if ((st = ae_opencl_pdf_batch(built, n, dir, pdf, NULL)) != AE_SUCCESS) die("pdf", st);
    t[r] = now() - t0;
  }
  double gph = (double)n / median(t, repeat) * 1e-6;
  (void)q;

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
  printf("cpu_build_ms: %.2f\n", cpu_build);
  printf("cl_build_ms: %.2f\n", cl_build);
  printf("cl_build_speed_over_cpu: %.2f\n", cpu_build / cl_build);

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
