/* ae_bench_light_grid: the adaptive light grid against classical sampling.
   A benchmark, not a test: one `name: value` line per figure, or with --json
   one JSON object on stdout.

     ae_bench_light_grid [--quick] [--json] [--repeat N] [--map sunsky|sky|noise]
                         [--width W] [--no-sweep]

   Figures:
   - throughput (single thread, 2048x1024 sun-and-sky map unless --map and
     --width say otherwise (height W / 2; sky and noise as in testmaps.h),
     16x32 tiles, a full default 100x50 grid whose every cell learned a
     different half-space visibility): classical ae_sampler_sample /
     ae_sampler_pdf against ae_light_grid_sample / ae_light_grid_pdf with
     random cells, with random cells among 256 (their layouts fit the L2,
     as all of them fit a large L3: the tile search without the miss on the
     layout) and with coherent cells (runs of 256 samples per cell), M/s
     in thread CPU time, median of --repeat (default 5), and the ratios
     adaptive/classical, each the median of the per-repeat ratios (target
     >= 0.7); the same through the batch calls (ae_sampler_sample_batch /
     ae_light_grid_sample_batch and the pdf ones, all N at once) on the
     scalar path and on the process's default ISA, whose loops ask for the
     layouts of cells ahead while they compute earlier samples (single calls
     cannot look ahead: a random cell's layout is then one cache-miss round
     before its tile is known), and single calls on random cells with
     ae_light_grid_prefetch of the next call's cell before each call
     (`*_random_cells_prefetched`: what a renderer gets that issues the hint
     when it finds a hit's cell, before shading it); --no-sweep skips the
     learning-budget sweep below;
   - memory: committed bytes of that full grid (target <= 10.5 MB) and of an
     unvisited default grid (~0), learning accumulators;
   - commit time of the full grid, all cores and 1 thread;
   - learning-budget sweep on the window box of test_light_grid_window (256x128
     map, sun through the window, camera 1.5 above the floor centre, a 40x20
     grid, 576 floor points on a regular lattice for evaluation): for each
     estimator (blocks = one ray per 2x4 tile block, all = one ray per tile,
     naive), pooling k = 12 or off, alpha 0.1 / 0.25 / 0.5 and learning rays per
     active cell 512 / 2k / 8k / 32k, the geometric-mean variance reduction
     classical/adaptive over the evaluation points (higher is better), the
     worst point's, and the total (sum of classical variances over sum of
     adaptive ones: the image-MSE view). Variances are exact for each tile distribution: per point
     and tile, S_t = sum over the tile's pixels of f^2 / P(pixel | tile), with
     f = Y * Omega * V * cos at the pixel centre, gives second moment
     sum_t S_t / P(t). Learning points are random floor points, bucketed by
     cell; a cell's budget takes its first points. */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include <adaptenv/adaptenv.h>
#include <adaptenv/batch.h>

#include "testmaps.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define PI 3.14159265358979323846
#define MAX_FIGURES 256
#define CAP 1024

typedef struct {
  char name[96];
  double value;
} figure;

static figure g_fig[MAX_FIGURES];
static int g_nfig;
static int g_json;

static void fig(const char *name, double value) {
  if (g_nfig < MAX_FIGURES) {
    snprintf(g_fig[g_nfig].name, sizeof g_fig[g_nfig].name, "%s", name);
    g_fig[g_nfig].value = value;
    ++g_nfig;
  }
  if (!g_json) {
    printf("%s: %.6g\n", name, value);
    fflush(stdout);
  }
}

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

/* CPU time of the calling thread (the throughput loops are single-threaded). */
static double cpu_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Median of n values (sorts a copy). */
static double median_n(const double *v, int n) {
  double c[101];
  memcpy(c, v, sizeof(double) * (size_t)n);
  qsort(c, (size_t)n, sizeof c[0], cmp_double);
  return n % 2 ? c[n / 2] : 0.5 * (c[n / 2 - 1] + c[n / 2]);
}

static double median3(double a, double b, double c) {
  double v[3] = {a, b, c};
  qsort(v, 3, sizeof v[0], cmp_double);
  return v[1];
}

static void die(const char *what, ae_status st) {
  fprintf(stderr, "bench_light_grid: %s failed: %s (%s)\n", what, ae_status_string(st),
          ae_last_error_message());
  exit(1);
}

#define CHECK(call)                                                                    \
  do {                                                                                 \
    ae_status st_ = (call);                                                            \
    if (st_ != AE_SUCCESS)                                                             \
      die(#call, st_);                                                                 \
  } while (0)

/* ------------------------------------------------------------ throughput */

static float synthetic_visibility(uint32_t cell, const float d[3]) {
  double a = 0.37 * (double)cell;
  double n[3] = {0.6 * cos(a), 0.8, 0.6 * sin(a)};
  double c = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
  double threshold = -0.5 + 0.1 * (double)(cell % 11);
  if (d[0] * cos(a) + d[2] * sin(a) < threshold || c <= 0.0)
    return 0.0f;
  return (float)c;
}

static volatile float g_sink;

/* Thread CPU time of ae_light_grid_sample over N (cell, u) pairs; writes the
   directions (for the pdf loop after it) and adds the pdfs to *acc. With
   `ahead`, each call is preceded by ae_light_grid_prefetch of the next
   (cell, u), as a renderer can issue it when it finds a hit's cell. */
static double time_grid_sample(const ae_light_grid *g, const uint32_t *cells, const float *u,
                               uint32_t N, int ahead, float *dirs, float *acc) {
  ae_sample smp;
  const double t0 = cpu_now();
  for (uint32_t i = 0; i < N; ++i) {
    if (ahead && i + 1 < N)
      ae_light_grid_prefetch(g, cells[i + 1], u + 2 * (i + 1));
    ae_light_grid_sample(g, cells[i], u + 2 * i, &smp);
    memcpy(dirs + 3 * i, smp.direction, sizeof smp.direction);
    *acc += smp.pdf;
  }
  return cpu_now() - t0;
}

/* Thread CPU time of ae_light_grid_pdf over N (cell, direction) pairs. */
static double time_grid_pdf(const ae_light_grid *g, const uint32_t *cells, const float *dirs,
                            uint32_t N, float *acc) {
  float p;
  const double t0 = cpu_now();
  for (uint32_t i = 0; i < N; ++i) {
    ae_light_grid_pdf(g, cells[i], dirs + 3 * i, &p);
    *acc += p;
  }
  return cpu_now() - t0;
}

static void bench_throughput(int quick, const char *kind, uint32_t width, int repeat) {
  const uint32_t W = width ? width : (quick ? 1024 : 2048), H = W / 2;
  float *pix = !strcmp(kind, "sky")     ? aet_make_sky(W, H)
               : !strcmp(kind, "noise") ? aet_make_noise(W, H, 7, 0.1f, 10.0f)
                                        : aet_make_sun_sky(W, H, 1e4, 0.5, 1.0, 0.0);
  ae_image_view view = {pix, W, H, 3, 0};
  ae_envmap *map = NULL;
  ae_sampler *s = NULL;
  CHECK(ae_envmap_create(&view, NULL, &map));
  CHECK(ae_sampler_create(map, NULL, &s));
  ae_light_grid *g = NULL;
  CHECK(ae_light_grid_create(s, NULL, &g));
  ae_light_grid_info info = {.struct_size = sizeof info};
  CHECK(ae_light_grid_commit(g));
  CHECK(ae_light_grid_get_info(g, &info));
  fig("unvisited_grid_committed_bytes", (double)info.committed_bytes);
  fig("unvisited_grid_bytes", (double)info.bytes);

  static ae_learning_ray rays[CAP];
  static float values[CAP];
  for (uint32_t cell = 0; cell < info.num_cells; ++cell)
    for (uint32_t p = 0; p < 8; ++p) {
      uint32_t n = 0;
      CHECK(ae_light_grid_learning_rays(g, (uint64_t)cell * 64 + p, rays, CAP, &n));
      for (uint32_t i = 0; i < n; ++i)
        values[i] = synthetic_visibility(cell, rays[i].direction);
      CHECK(ae_light_grid_report(g, cell, rays, values, n));
    }
  double t_all[3], t_one[3];
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  for (int r = 0; r < 3; ++r) {
    double t0 = now();
    CHECK(ae_light_grid_commit(g));
    t_all[r] = now() - t0;
  }
  c.num_threads = 1;
  ae_light_grid *g1 = NULL;
  CHECK(ae_light_grid_create(s, &c, &g1));
  for (uint32_t cell = 0; cell < info.num_cells; cell += 1) {
    uint32_t n = 0;
    for (uint32_t p = 0; p < 8; ++p) {
      CHECK(ae_light_grid_learning_rays(g1, (uint64_t)cell * 64 + p, rays, CAP, &n));
      for (uint32_t i = 0; i < n; ++i)
        values[i] = synthetic_visibility(cell, rays[i].direction);
      CHECK(ae_light_grid_report(g1, cell, rays, values, n));
    }
  }
  for (int r = 0; r < 3; ++r) {
    double t0 = now();
    CHECK(ae_light_grid_commit(g1));
    t_one[r] = now() - t0;
  }
  ae_light_grid_release(g1);
  CHECK(ae_light_grid_get_info(g, &info));
  fig("full_grid_cells_adaptive", info.cells_adaptive);
  fig("full_grid_committed_bytes", (double)info.committed_bytes);
  fig("full_grid_committed_mb", (double)info.committed_bytes / 1e6);
  fig("full_grid_bytes_per_tile_weight",
      (double)info.committed_bytes / ((double)info.cells_adaptive * info.num_tiles));
  fig("full_grid_learning_bytes", (double)info.learning_bytes);
  fig("full_grid_commit_ms", 1e3 * median3(t_all[0], t_all[1], t_all[2]));
  fig("full_grid_commit_1t_ms", 1e3 * median3(t_one[0], t_one[1], t_one[2]));

  const uint32_t N = quick ? (1u << 18) : (1u << 20);
  float *u = (float *)malloc(sizeof(float) * 2 * N);
  uint32_t *cells = (uint32_t *)malloc(sizeof(uint32_t) * N);
  uint32_t *coherent = (uint32_t *)malloc(sizeof(uint32_t) * N);
  float *dirs = (float *)malloc(sizeof(float) * 3 * N);
  aet_rng rng;
  aet_rng_seed(&rng, 1);
  for (uint32_t i = 0; i < N; ++i) {
    u[2 * i] = aet_rng_float(&rng);
    u[2 * i + 1] = aet_rng_float(&rng);
    cells[i] = (uint32_t)(aet_rng_next_u64(&rng) % info.num_cells);
  }
  /* random cells among 256 (their layouts, 512 KB, fit the L2): the cost of
     the tile search itself, without the miss on a random cell's layout */
  uint32_t *few = (uint32_t *)malloc(sizeof(uint32_t) * N);
  uint32_t pool[256];
  for (uint32_t k = 0; k < 256; ++k)
    pool[k] = (uint32_t)(aet_rng_next_u64(&rng) % info.num_cells);
  for (uint32_t i = 0; few && i < N; ++i)
    few[i] = pool[aet_rng_next_u64(&rng) % 256];
  uint32_t run_cell = 0;
  for (uint32_t i = 0; i < N; ++i) {
    if (i % 256 == 0)
      run_cell = (uint32_t)(aet_rng_next_u64(&rng) % info.num_cells);
    coherent[i] = run_cell;
  }
  /* Thread CPU time, and each ratio the median of per-repeat ratios (the
     loops of a repeat run back to back): far less disturbed by other load on
     a shared machine than wall time and medians taken apart. */
  enum { MAXR = 101 };
  double t[9][MAXR], rt[7][MAXR];
  /* batch: per ISA (scalar, default), classical sample, adaptive sample
     random / coherent cells, classical pdf, adaptive pdf random cells */
  const ae_isa isas[2] = {AE_ISA_SCALAR, ae_batch_isa()};
  double bt[2][5][MAXR], brt[2][3][MAXR];
  float *bdir[2] = {(float *)malloc(sizeof(float) * 3 * N), (float *)malloc(sizeof(float) * 3 * N)};
  float *bpdf = (float *)malloc(sizeof(float) * N);
  if (!u || !cells || !coherent || !few || !dirs || !bdir[0] || !bdir[1] || !bpdf) {
    fprintf(stderr, "bench_light_grid: out of memory\n");
    exit(1);
  }
  const ae_batch_uniforms bu = {u, u + 1, 2};
  for (int r = 0; r < repeat; ++r) {
    ae_sample smp;
    float acc = 0.0f, p;
    double t0 = cpu_now();
    for (uint32_t i = 0; i < N; ++i) {
      ae_sampler_sample(s, u + 2 * i, &smp);
      memcpy(dirs + 3 * i, smp.direction, sizeof smp.direction);
      acc += smp.pdf;
    }
    t[0][r] = cpu_now() - t0;
    t0 = cpu_now();
    for (uint32_t i = 0; i < N; ++i) {
      ae_sampler_pdf(s, dirs + 3 * i, &p);
      acc += p;
    }
    t[1][r] = cpu_now() - t0;
    t[2][r] = time_grid_sample(g, cells, u, N, 0, dirs, &acc);
    t[3][r] = time_grid_pdf(g, cells, dirs, N, &acc);
    t[4][r] = time_grid_sample(g, coherent, u, N, 0, dirs, &acc);
    t[5][r] = time_grid_pdf(g, coherent, dirs, N, &acc);
    t[6][r] = time_grid_sample(g, few, u, N, 0, dirs, &acc);
    t[7][r] = time_grid_pdf(g, few, dirs, N, &acc);
    t[8][r] = time_grid_sample(g, cells, u, N, 1, dirs, &acc);
    for (int k = 0; k < 2; ++k) {
      ae_batch_options o;
      ae_batch_options_init(&o);
      o.isa = isas[k];
      ae_batch_samples bs[2];
      ae_batch_directions bd[2];
      for (int j = 0; j < 2; ++j) {
        ae_batch_samples z = {bdir[j], bdir[j] + 1, bdir[j] + 2, 3, bpdf, NULL, NULL, NULL, 1};
        ae_batch_directions dj = {bdir[j], bdir[j] + 1, bdir[j] + 2, 3};
        bs[j] = z;
        bd[j] = dj;
      }
      t0 = cpu_now();
      CHECK(ae_sampler_sample_batch(s, N, &bu, &bs[0], &o));
      bt[k][0][r] = cpu_now() - t0;
      t0 = cpu_now();
      CHECK(ae_light_grid_sample_batch(g, N, cells, 1, &bu, &bs[1], &o));
      bt[k][1][r] = cpu_now() - t0;
      t0 = cpu_now();
      CHECK(ae_sampler_pdf_batch(s, N, &bd[0], bpdf, 1, &o));
      bt[k][3][r] = cpu_now() - t0;
      acc += bpdf[N / 2];
      t0 = cpu_now();
      CHECK(ae_light_grid_pdf_batch(g, N, cells, 1, &bd[1], bpdf, 1, &o));
      bt[k][4][r] = cpu_now() - t0;
      acc += bpdf[N / 3];
      t0 = cpu_now();
      CHECK(ae_light_grid_sample_batch(g, N, coherent, 1, &bu, &bs[0], &o));
      bt[k][2][r] = cpu_now() - t0;
      brt[k][0][r] = bt[k][0][r] / bt[k][1][r];
      brt[k][1][r] = bt[k][3][r] / bt[k][4][r];
      brt[k][2][r] = bt[k][0][r] / bt[k][2][r];
    }
    g_sink = acc;
    rt[0][r] = t[0][r] / t[2][r];
    rt[1][r] = t[1][r] / t[3][r];
    rt[2][r] = t[0][r] / t[4][r];
    rt[3][r] = t[1][r] / t[5][r];
    rt[4][r] = t[0][r] / t[6][r];
    rt[5][r] = t[1][r] / t[7][r];
    rt[6][r] = t[0][r] / t[8][r];
  }
  double mt[9];
  for (int k = 0; k < 9; ++k)
    mt[k] = N / median_n(t[k], repeat) / 1e6;
  double mcs = mt[0], mcp = mt[1], mas = mt[2], map_ = mt[3], mhs = mt[4], mhp = mt[5];
  fig("throughput_map_width", W);
  fig("classical_sample_msps", mcs);
  fig("classical_pdf_msps", mcp);
  fig("adaptive_sample_random_cells_msps", mas);
  fig("adaptive_pdf_random_cells_msps", map_);
  fig("adaptive_sample_coherent_cells_msps", mhs);
  fig("adaptive_pdf_coherent_cells_msps", mhp);
  fig("ratio_sample_random_cells", median_n(rt[0], repeat));
  fig("ratio_pdf_random_cells", median_n(rt[1], repeat));
  fig("ratio_sample_coherent_cells", median_n(rt[2], repeat));
  fig("ratio_pdf_coherent_cells", median_n(rt[3], repeat));
  fig("adaptive_sample_random_of_256_cells_msps", mt[6]);
  fig("adaptive_pdf_random_of_256_cells_msps", mt[7]);
  fig("ratio_sample_random_of_256_cells", median_n(rt[4], repeat));
  fig("ratio_pdf_random_of_256_cells", median_n(rt[5], repeat));
  fig("adaptive_sample_random_cells_prefetched_msps", mt[8]);
  fig("ratio_sample_random_cells_prefetched", median_n(rt[6], repeat));
  for (int k = 0; k < 2; ++k) {
    char name[96];
    const char *in = ae_isa_name(isas[k]);
    static const char *const what[5] = {"classical_sample", "adaptive_sample_random_cells",
                                        "adaptive_sample_coherent_cells", "classical_pdf",
                                        "adaptive_pdf_random_cells"};
    for (int j = 0; j < 5; ++j) {
      snprintf(name, sizeof name, "batch_%s_%s_msps", in, what[j]);
      fig(name, N / median_n(bt[k][j], repeat) / 1e6);
    }
    snprintf(name, sizeof name, "batch_%s_ratio_sample_random_cells", in);
    fig(name, median_n(brt[k][0], repeat));
    snprintf(name, sizeof name, "batch_%s_ratio_pdf_random_cells", in);
    fig(name, median_n(brt[k][1], repeat));
    snprintf(name, sizeof name, "batch_%s_ratio_sample_coherent_cells", in);
    fig(name, median_n(brt[k][2], repeat));
  }
  free(bdir[0]);
  free(bdir[1]);
  free(bpdf);
  free(u);
  free(cells);
  free(coherent);
  free(few);
  free(dirs);
  ae_light_grid_release(g);
  ae_sampler_release(s);
  ae_envmap_release(map);
  free(pix);
}

/* ------------------------------------------------------------ window box */

static int window_visible(const float p[3], const float d[3]) {
  if (!(d[0] > 0.0f))
    return 0;
  double t = (1.0 - (double)p[0]) / (double)d[0];
  double y = (double)p[1] + t * d[1], z = (double)p[2] + t * d[2];
  return y >= 0.6 && y <= 1.4 && z >= -0.4 && z <= 0.4;
}

#define NCFG 6 /* pooling {12, 0} x alpha {0.1, 0.25, 0.5} */
static const float k_pool[NCFG] = {12, 12, 12, 0, 0, 0};
static const float k_alpha[NCFG] = {0.1f, 0.25f, 0.5f, 0.1f, 0.25f, 0.5f};

typedef struct {
  uint32_t W, H, nt, cells_x, cells_y, neval;
  ae_envmap *map;
  ae_sampler *s;
  double *S;       /* neval x nt */
  double *I;       /* neval */
  uint32_t *cell;  /* neval */
  double *base;    /* nt */
  float (*eval)[3];
} window_case;

static void window_setup(window_case *w, float *pix) {
  w->W = 256;
  w->H = 128;
  ae_image_view view = {pix, w->W, w->H, 3, 0};
  CHECK(ae_envmap_create(&view, NULL, &w->map));
  CHECK(ae_sampler_create(w->map, NULL, &w->s));
  ae_sampler_info si;
  ae_sampler_get_info(w->s, &si);
  w->nt = si.tile_rows * si.tile_cols;
  w->cells_x = 40;
  w->cells_y = 20;
  w->neval = 24 * 24;
  w->S = (double *)calloc((size_t)w->neval * w->nt, sizeof(double));
  w->I = (double *)calloc(w->neval, sizeof(double));
  w->cell = (uint32_t *)calloc(w->neval, sizeof(uint32_t));
  w->base = (double *)calloc(w->nt, sizeof(double));
  w->eval = (float(*)[3])calloc(w->neval, sizeof(float[3]));
  for (uint32_t t = 0; t < w->nt; ++t) {
    ae_tile_info ti;
    ae_sampler_get_tile_info(w->s, t, &ti);
    w->base[t] = ti.probability;
  }
  /* Per pixel: direction, Y * Omega, P(pixel | tile), tile. */
  size_t np = (size_t)w->W * w->H;
  float (*dir)[3] = (float(*)[3])malloc(sizeof(float[3]) * np);
  double *yo = (double *)malloc(sizeof(double) * np), *cond = (double *)malloc(sizeof(double) * np);
  uint32_t *tile = (uint32_t *)malloc(sizeof(uint32_t) * np);
  for (uint32_t y = 0; y < w->H; ++y) {
    double omega;
    ae_envmap_row_solid_angle(w->map, y, &omega);
    for (uint32_t x = 0; x < w->W; ++x) {
      size_t i = (size_t)y * w->W + x;
      ae_envmap_pixel_to_direction(w->map, x + 0.5, y + 0.5, dir[i]);
      float rgb[3];
      ae_envmap_eval(w->map, dir[i], rgb);
      yo[i] = (0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]) * omega;
      double pp;
      ae_sampler_pixel_probability(w->s, x, y, &pp);
      uint32_t tr = (uint32_t)(((uint64_t)(y + 1) * si.tile_rows - 1) / w->H);
      uint32_t tc = (uint32_t)(((uint64_t)(x + 1) * si.tile_cols - 1) / w->W);
      tile[i] = tr * si.tile_cols + tc;
      cond[i] = w->base[tile[i]] > 0 ? pp / w->base[tile[i]] : 0.0;
    }
  }
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = w->cells_x;
  c.cells_y = w->cells_y;
  c.camera_position[1] = 1.5f;
  ae_light_grid *g = NULL;
  CHECK(ae_light_grid_create(w->s, &c, &g));
  for (uint32_t k = 0; k < w->neval; ++k) {
    float *p = w->eval[k];
    p[0] = -1.0f + (2.0f * (float)(k % 24) + 1.0f) / 24.0f;
    p[1] = 0.0f;
    p[2] = -1.0f + (2.0f * (float)(k / 24) + 1.0f) / 24.0f;
    CHECK(ae_light_grid_cell_of_point(g, p, &w->cell[k]));
    double *S = w->S + (size_t)k * w->nt;
    for (size_t i = 0; i < np; ++i) {
      if (!(dir[i][1] > 0.0f) || cond[i] <= 0.0 || !window_visible(p, dir[i]))
        continue;
      double f = yo[i] * dir[i][1];
      w->I[k] += f;
      S[tile[i]] += f * f / cond[i];
    }
  }
  ae_light_grid_release(g);
  free(dir);
  free(yo);
  free(cond);
  free(tile);
}

static double variance_of(const window_case *w, uint32_t k, const double *P) {
  const double *S = w->S + (size_t)k * w->nt;
  double m = 0.0;
  for (uint32_t t = 0; t < w->nt; ++t)
    if (S[t] > 0.0)
      m += P[t] > 0.0 ? S[t] / P[t] : INFINITY;
  return m - w->I[k] * w->I[k];
}

/* Geometric-mean and worst variance reduction classical/adaptive. */
static void reduction(const window_case *w, const ae_light_grid *g, double *geo, double *worst,
                      double *total) {
  double *P = (double *)malloc(sizeof(double) * w->nt);
  double lsum = 0.0, wmin = INFINITY, sc = 0.0, sa = 0.0;
  uint32_t n = 0;
  for (uint32_t k = 0; k < w->neval; ++k) {
    double vc = variance_of(w, k, w->base);
    if (!(vc > 0.0))
      continue;
    ae_light_grid_tile_probabilities(g, w->cell[k], P, w->nt);
    double va = variance_of(w, k, P);
    double r = va > 0.0 ? vc / va : 1e6;
    sc += vc;
    sa += va;
    lsum += log(r);
    wmin = r < wmin ? r : wmin;
    ++n;
  }
  *geo = n ? exp(lsum / n) : 1.0;
  *worst = wmin;
  *total = sa > 0.0 ? sc / sa : 1.0;
  free(P);
}

static void bench_window(int quick) {
  float *pix = aet_make_sun_sky(256, 128, 1e3, 0.5, PI / 2, 0.05);
  window_case w;
  memset(&w, 0, sizeof w);
  window_setup(&w, pix);
  /* Floor point pool, bucketed by cell. */
  const uint32_t ncells = w.cells_x * w.cells_y;
  const uint32_t pool = quick ? 60000 : 240000;
  uint32_t *count = (uint32_t *)calloc(ncells, sizeof(uint32_t));
  uint32_t *start = (uint32_t *)calloc(ncells + 1, sizeof(uint32_t));
  float (*pts)[3] = (float(*)[3])malloc(sizeof(float[3]) * pool);
  float (*sorted)[3] = (float(*)[3])malloc(sizeof(float[3]) * pool);
  uint32_t *pcell = (uint32_t *)malloc(sizeof(uint32_t) * pool);
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = w.cells_x;
  c.cells_y = w.cells_y;
  c.camera_position[1] = 1.5f;
  ae_light_grid *probe = NULL;
  CHECK(ae_light_grid_create(w.s, &c, &probe));
  aet_rng rng;
  aet_rng_seed(&rng, 77);
  for (uint32_t i = 0; i < pool; ++i) {
    pts[i][0] = 2.0f * aet_rng_float(&rng) - 1.0f;
    pts[i][1] = 0.0f;
    pts[i][2] = 2.0f * aet_rng_float(&rng) - 1.0f;
    CHECK(ae_light_grid_cell_of_point(probe, pts[i], &pcell[i]));
    count[pcell[i]]++;
  }
  ae_light_grid_release(probe);
  uint32_t active = 0;
  for (uint32_t cc = 0; cc < ncells; ++cc) {
    start[cc + 1] = start[cc] + count[cc];
    active += count[cc] > 0;
  }
  memset(count, 0, sizeof(uint32_t) * ncells);
  for (uint32_t i = 0; i < pool; ++i) {
    uint32_t cc = pcell[i];
    memcpy(sorted[start[cc] + count[cc]++], pts[i], sizeof(float[3]));
  }
  fig("window_active_cells", active);
  const uint32_t budgets[4] = {512, 2048, 8192, 32768};
  const char *est_name[3] = {"blocks", "all", "naive"};
  const ae_learning_estimator est[3] = {AE_LEARN_PER_TILE_BLOCKS, AE_LEARN_PER_TILE_ALL,
                                        AE_LEARN_NAIVE};
  static ae_learning_ray rays[CAP];
  static float values[CAP];
  for (int e = 0; e < 3; ++e) {
    ae_light_grid *g[NCFG];
    for (int k = 0; k < NCFG; ++k) {
      c.estimator = est[e];
      c.naive_rays_per_point = 64;
      c.pool_points = k_pool[k];
      c.alpha = k_alpha[k];
      c.min_points = 1;
      c.min_gain = 0.0f;
      CHECK(ae_light_grid_create(w.s, &c, &g[k]));
    }
    ae_light_grid_info info = {.struct_size = sizeof info};
    ae_light_grid_get_info(g[0], &info);
    uint32_t *done = (uint32_t *)calloc(ncells, sizeof(uint32_t)); /* points used per cell */
    for (int b = 0; b < 4; ++b) {
      if (quick && budgets[b] > 8192)
        break;
      uint32_t want = (budgets[b] + info.rays_per_point - 1) / info.rays_per_point;
      for (uint32_t cc = 0; cc < ncells; ++cc) {
        uint32_t have = start[cc + 1] - start[cc];
        uint32_t upto = want < have ? want : have;
        for (uint32_t j = done[cc]; j < upto; ++j) {
          const float *p = sorted[start[cc] + j];
          uint32_t n = 0;
          CHECK(ae_light_grid_learning_rays(g[0], ((uint64_t)cc << 32) + j, rays, CAP, &n));
          for (uint32_t i = 0; i < n; ++i) {
            const float *d = rays[i].direction;
            values[i] = d[1] > 0.0f && window_visible(p, d) ? d[1] : 0.0f;
          }
          for (int k = 0; k < NCFG; ++k)
            CHECK(ae_light_grid_report(g[k], cc, rays, values, n));
        }
        if (upto > done[cc])
          done[cc] = upto;
      }
      for (int k = 0; k < NCFG; ++k) {
        CHECK(ae_light_grid_commit(g[k]));
        double geo, worst, total;
        reduction(&w, g[k], &geo, &worst, &total);
        char name[96];
        snprintf(name, sizeof name, "sweep_%s_pool%s_alpha%.2f_rays%u_var_reduction_geo",
                 est_name[e], k_pool[k] > 0 ? "12" : "off", (double)k_alpha[k], budgets[b]);
        fig(name, geo);
        snprintf(name, sizeof name, "sweep_%s_pool%s_alpha%.2f_rays%u_var_reduction_worst",
                 est_name[e], k_pool[k] > 0 ? "12" : "off", (double)k_alpha[k], budgets[b]);
        fig(name, worst);
        snprintf(name, sizeof name, "sweep_%s_pool%s_alpha%.2f_rays%u_var_reduction_total",
                 est_name[e], k_pool[k] > 0 ? "12" : "off", (double)k_alpha[k], budgets[b]);
        fig(name, total);
      }
    }
    free(done);
    for (int k = 0; k < NCFG; ++k)
      ae_light_grid_release(g[k]);
  }
  free(count);
  free(start);
  free(pts);
  free(sorted);
  free(pcell);
  free(w.S);
  free(w.I);
  free(w.cell);
  free(w.base);
  free(w.eval);
  ae_sampler_release(w.s);
  ae_envmap_release(w.map);
  free(pix);
}

int main(int argc, char **argv) {
  int quick = 0, repeat = 5, no_sweep = 0;
  const char *kind = "sunsky";
  uint32_t width = 0;
  for (int i = 1; i < argc; ++i) {
    const char *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(argv[i], "--quick"))
      quick = 1;
    else if (!strcmp(argv[i], "--json"))
      g_json = 1;
    else if (!strcmp(argv[i], "--no-sweep"))
      no_sweep = 1;
    else if (!strcmp(argv[i], "--repeat") && v && atoi(v) >= 1 && atoi(v) <= 101) {
      repeat = atoi(v);
      ++i;
    } else if (!strcmp(argv[i], "--width") && v && atoi(v) >= 2) {
      width = (uint32_t)atoi(v);
      ++i;
    } else if (!strcmp(argv[i], "--map") && v &&
               (!strcmp(v, "sunsky") || !strcmp(v, "sky") || !strcmp(v, "noise"))) {
      kind = v;
      ++i;
    } else {
      fprintf(stderr,
              "usage: %s [--quick] [--json] [--repeat N] [--map sunsky|sky|noise] "
              "[--width W] [--no-sweep]\n",
              argv[0]);
      return 2;
    }
  }
  bench_throughput(quick, kind, width, repeat);
  if (!no_sweep)
    bench_window(quick);
  if (g_json) {
    printf("{");
    for (int i = 0; i < g_nfig; ++i)
      printf("%s\"%s\": %.9g", i ? ", " : "", g_fig[i].name, g_fig[i].value);
    printf("}\n");
  }
  return 0;
}
