/* ae_bench_peers: adaptenv beside pbrt-v4's marginal/conditional sampler
   (pwc2d, the C copy in this folder) on the same maps, in one process, the
   two interleaved. A benchmark, not a test: one `name: median [min, max]`
   line per figure (or with --json one JSON object).

     ae_bench_peers [--sizes WxH[,WxH...]] [--large] [--maps a,b,...]
                    [--repeat N] [--samples N] [--no-grid] [--json]
     ae_bench_peers --dump-map MAP WxH PATH      (the map as a PFM file)

   Sizes: 1024x512, 2048x1024, 4096x2048 by default; --large adds 8192x4096
   and 15000x7500 (a size is skipped, with a line saying so, when
   MemAvailable is below what it needs). Maps: sun_low, sun_mid, sun_high
   (aet_make_sun_sky, contrast 1e5, sun elevation 0.05 / 0.5 / 1.3 rad),
   noise (aet_make_noise, 0.1 to 10) and lights (aet_make_lights: many small
   lights on a dim sky).

   Allocation: blocks of 1 MiB and more are mapped fresh for every build
   (mallopt M_MMAP_THRESHOLD), so every build and floor pass pays its page
   faults, at every size. Every timing is thread CPU time (CLOCK_THREAD_CPUTIME_ID), one thread;
   builds also in wall time. Each repeat (default 5) runs adaptenv and the
   baseline back to back, the order swapped every other repeat; a ratio is
   the median of the per-repeat ratios, [min, max] their spread. Figures per
   map and size (prefix MAP_WxH_):
   - build_{cpu,wall}_ms_{adaptenv,pbrt,floor}: ae_sampler_create with one
     build thread from the map (the envmap made once before); pwc2d from the
     RGB image (luminance x sin theta into a temporary array, then the
     distribution, as pbrt's light builds it); the floor: a buffer of 4 B per
     pixel allocated as the library allocates its table (2 MiB aligned,
     MADV_HUGEPAGE), filled with the bits of each pixel's luminance read from
     the RGB image. build_over_pbrt_* and build_over_floor_* (time ratios:
     below 1 is faster);
   - sample_msps_*, pdf_own_msps_* (pdf of each sampler's own sample
     directions), pdf_random_msps_* (uniform random directions): single calls,
     M/s; *_over_pbrt: adaptenv rate / baseline rate (above 1 is faster);
   - batch_sample_msps, batch_pdf_own_msps, batch_pdf_random_msps:
     ae_sampler_sample_batch / ae_sampler_pdf_batch over all N at once on the
     process's ISA, and their rates over the baseline's single calls (pbrt has
     no batch call; Mitsuba's vectorised calls are mitsuba_peer.py's);
   - mismatch_ppm_*: per million samples, pdf(sample direction) off the
     sample's pdf by more than 1e-3 relative; unequal_ppm_*: not bit-equal;
   - grid_sample_random_cells_over_classical (single calls) and
     grid_batch_sample_random_cells_over_classical: a full 100 x 50 light grid
     (every cell learned a different half-space visibility) sampled with
     random cells, rate over the classical sampler's on the same u;
     grid_pdf_random_cells_over_classical and
     grid_batch_pdf_random_cells_over_classical: its pdfs of the random
     directions with those cells, over the classical pdfs of them;
   - table_bytes_per_px_{adaptenv,pbrt}.
   Last, summary_* lines: the worst ratio of each kind over every map and
   size, against the targets (sample, pdf >= 1.5x pbrt; build <= 0.7x pbrt
   and <= 2x the floor at 15000x7500; grid >= 0.8x classical). */
#define _GNU_SOURCE /* posix_memalign, madvise, clock_gettime */
#include <adaptenv/adaptenv.h>
#include <adaptenv/batch.h>

#include "pwc2d.h"
#include "testmaps.h"

#include <malloc.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#define PI 3.14159265358979323846
#define MAX_REPEAT 51
#define MAX_SIZES 16
#define MAX_FIGS 4096

/* ------------------------------------------------------------- figures */

typedef struct fig {
  char name[112];
  double med, lo, hi;
  int has_spread;
  const char *text;
} fig;

static fig g_figs[MAX_FIGS];
static int g_nfigs, g_json;

static void emit(const char *name, double med, double lo, double hi, int spread,
                 const char *text) {
  if (g_nfigs < MAX_FIGS) {
    fig *f = &g_figs[g_nfigs++];
    snprintf(f->name, sizeof f->name, "%s", name);
    f->med = med;
    f->lo = lo;
    f->hi = hi;
    f->has_spread = spread;
    f->text = text;
  }
  if (g_json) return;
  if (text)
    printf("%s: %s\n", name, text);
  else if (spread)
    printf("%s: %.4g [%.4g, %.4g]\n", name, med, lo, hi);
  else
    printf("%s: %.4g\n", name, med);
  fflush(stdout);
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

typedef struct stat3 {
  double med, lo, hi;
} stat3;

static stat3 stats(const double *v, int n) {
  double c[MAX_REPEAT];
  memcpy(c, v, sizeof(double) * (size_t)n);
  qsort(c, (size_t)n, sizeof c[0], cmp_double);
  stat3 s = {n % 2 ? c[n / 2] : 0.5 * (c[n / 2 - 1] + c[n / 2]), c[0], c[n - 1]};
  return s;
}

static char g_prefix[64];

static void figs(const char *what, const double *v, int n) {
  char name[112];
  snprintf(name, sizeof name, "%s_%s", g_prefix, what);
  stat3 s = stats(v, n);
  emit(name, s.med, s.lo, s.hi, 1, NULL);
}

static void fig1(const char *what, double value) {
  char name[112];
  snprintf(name, sizeof name, "%s_%s", g_prefix, what);
  emit(name, value, value, value, 0, NULL);
}

/* Worst ratio of each kind over every map and size, for the summary. */
typedef struct worst {
  const char *kind;
  int higher_is_better;
  double target;
  double value;
  char where[64];
  int seen;
} worst;

static worst g_worst[] = {
    {"sample_over_pbrt", 1, 1.5, 0, "", 0},
    {"pdf_own_over_pbrt", 1, 1.5, 0, "", 0},
    {"pdf_random_over_pbrt", 1, 1.5, 0, "", 0},
    {"batch_sample_over_pbrt", 1, 0, 0, "", 0},
    {"batch_pdf_random_over_pbrt", 1, 0, 0, "", 0},
    {"build_over_pbrt_cpu", 0, 0.7, 0, "", 0},
    {"build_over_floor_cpu", 0, 2.0, 0, "", 0},
    {"build_over_floor_wall", 0, 2.0, 0, "", 0},
    {"grid_sample_random_cells_over_classical", 1, 0.8, 0, "", 0},
    {"grid_batch_sample_random_cells_over_classical", 1, 0.8, 0, "", 0},
    {"grid_pdf_random_cells_over_classical", 1, 0.8, 0, "", 0},
    {"grid_batch_pdf_random_cells_over_classical", 1, 0.8, 0, "", 0},
};
#define NWORST (sizeof g_worst / sizeof g_worst[0])

static void ratio_figs(const char *what, const double *v, int n) {
  figs(what, v, n);
  double med = stats(v, n).med;
  for (size_t k = 0; k < NWORST; ++k) {
    worst *w = &g_worst[k];
    if (strcmp(w->kind, what)) continue;
    int worse = !w->seen || (w->higher_is_better ? med < w->value : med > w->value);
    if (worse) {
      w->value = med;
      snprintf(w->where, sizeof w->where, "%s", g_prefix);
      w->seen = 1;
    }
  }
}

/* --------------------------------------------------------------- timing */

static double cpu_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double wall_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static volatile float g_sink;

static void die(const char *what, ae_status st) {
  fprintf(stderr, "ae_bench_peers: %s failed: %s (%s)\n", what, ae_status_string(st),
          ae_last_error_message());
  exit(1);
}

#define CHECK(call)                   \
  do {                                \
    ae_status st_ = (call);           \
    if (st_ != AE_SUCCESS) die(#call, st_); \
  } while (0)

static void *xmalloc(size_t n) {
  void *p = malloc(n ? n : 1);
  if (!p) {
    fprintf(stderr, "ae_bench_peers: out of memory (%zu bytes)\n", n);
    exit(1);
  }
  return p;
}

/* ----------------------------------------------------------------- maps */

static const char *const k_maps[] = {"sun_low", "sun_mid", "sun_high", "noise", "lights"};
#define NMAPS 5

static float *make_map(const char *name, uint32_t w, uint32_t h) {
  if (!strcmp(name, "sun_low")) return aet_make_sun_sky(w, h, 1e5, 0.05, 1.0, 0.0);
  if (!strcmp(name, "sun_mid")) return aet_make_sun_sky(w, h, 1e5, 0.5, 1.0, 0.0);
  if (!strcmp(name, "sun_high")) return aet_make_sun_sky(w, h, 1e5, 1.3, 1.0, 0.0);
  if (!strcmp(name, "noise")) return aet_make_noise(w, h, 7, 0.1f, 10.0f);
  if (!strcmp(name, "lights")) return aet_make_lights(w, h);
  return NULL;
}

/* PFM (colour, little-endian, bottom row first). */
static int dump_pfm(const char *path, const float *rgb, uint32_t w, uint32_t h) {
  FILE *f = fopen(path, "wb");
  if (!f) return 0;
  fprintf(f, "PF\n%u %u\n-1.0\n", w, h);
  int ok = 1;
  for (uint32_t y = h; y-- > 0;)
    ok = ok && fwrite(rgb + (size_t)y * w * 3, sizeof(float) * 3, w, f) == w;
  return fclose(f) == 0 && ok;
}

/* ---------------------------------------------------------------- floor */

/* As the library allocates a table: large blocks 2 MiB aligned and marked for
   transparent huge pages. */
static void *alloc_like_table(size_t bytes) {
  const size_t huge = (size_t)2 << 20;
  if (bytes < 2 * huge) return malloc(bytes);
  void *p = NULL;
  if (posix_memalign(&p, huge, bytes) != 0) return NULL;
#ifdef MADV_HUGEPAGE
  (void)madvise(p, bytes, MADV_HUGEPAGE);
#endif
  return p;
}

/* Reads the RGB image and writes 4 B per pixel into a fresh buffer; returns
   the buffer (freed by the caller, outside the timed region). */
static uint32_t *floor_pass(const float *restrict rgb, size_t n) {
  uint32_t *restrict out = (uint32_t *)alloc_like_table(n * sizeof(uint32_t));
  if (!out) {
    fprintf(stderr, "ae_bench_peers: out of memory in the floor pass\n");
    exit(1);
  }
  for (size_t i = 0; i < n; ++i) {
    float l = 0.2126f * rgb[3 * i] + 0.7152f * rgb[3 * i + 1] + 0.0722f * rgb[3 * i + 2];
    uint32_t bits;
    memcpy(&bits, &l, sizeof bits);
    out[i] = bits;
  }
  return out;
}

/* ------------------------------------------------------------ the bench */

typedef struct opts {
  int repeat;
  uint32_t samples;
  int grid;
} opts;

static double mib_available(void) {
  FILE *f = fopen("/proc/meminfo", "r");
  if (!f) return -1;
  char line[256];
  double v = -1;
  while (fgets(line, sizeof line, f))
    if (!strncmp(line, "MemAvailable:", 13)) {
      v = strtod(line + 13, NULL) / 1024.0;
      break;
    }
  fclose(f);
  return v;
}

static double loadavg1(void) {
  FILE *f = fopen("/proc/loadavg", "r");
  double v = -1;
  if (f) {
    if (fscanf(f, "%lf", &v) != 1) v = -1;
    fclose(f);
  }
  return v;
}

static float synthetic_visibility(uint32_t cell, const float d[3]) {
  double a = 0.37 * (double)cell;
  double n[3] = {0.6 * cos(a), 0.8, 0.6 * sin(a)};
  double c = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
  double threshold = -0.5 + 0.1 * (double)(cell % 11);
  if (d[0] * cos(a) + d[2] * sin(a) < threshold || c <= 0.0) return 0.0f;
  return (float)c;
}

static void count_mismatch(const float *pdf_sample, const float *pdf_back, uint32_t n,
                           double *mismatch_ppm, double *unequal_ppm) {
  uint64_t mis = 0, uneq = 0;
  for (uint32_t i = 0; i < n; ++i) {
    if (pdf_back[i] != pdf_sample[i]) ++uneq;
    if (!(fabsf(pdf_back[i] - pdf_sample[i]) <= 1e-3f * pdf_sample[i])) ++mis;
  }
  *mismatch_ppm = 1e6 * (double)mis / n;
  *unequal_ppm = 1e6 * (double)uneq / n;
}

static void bench_map(const char *map_name, uint32_t w, uint32_t h, const opts *o) {
  const int R = o->repeat;
  const uint32_t N = o->samples;
  const size_t npx = (size_t)w * h;
  snprintf(g_prefix, sizeof g_prefix, "%s_%ux%u", map_name, w, h);

  float *rgb = make_map(map_name, w, h);
  if (!rgb) {
    fprintf(stderr, "ae_bench_peers: cannot make map %s %ux%u\n", map_name, w, h);
    exit(1);
  }
  ae_envmap_options eo;
  ae_envmap_options_init(&eo);
  eo.num_threads = 1;
  ae_image_view view = {rgb, w, h, 3, 0};
  ae_envmap *map = NULL;
  double t0 = cpu_now();
  CHECK(ae_envmap_create(&view, &eo, &map));
  fig1("envmap_create_cpu_ms_adaptenv", 1e3 * (cpu_now() - t0));

  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  sc.num_threads = 1;

  /* ---- build: adaptenv, pbrt, floor; the order rotates each repeat ---- */
  double bc[3][MAX_REPEAT], bw[3][MAX_REPEAT];
  double r_pc[MAX_REPEAT], r_pw[MAX_REPEAT], r_fc[MAX_REPEAT], r_fw[MAX_REPEAT];
  size_t table_bytes = 0;
  uint64_t pbrt_bytes = 0;
  for (int r = 0; r < R; ++r) {
    for (int k = 0; k < 3; ++k) {
      int which = (k + r) % 3;
      double c0 = cpu_now(), w0 = wall_now();
      if (which == 0) {
        ae_sampler *s = NULL;
        CHECK(ae_sampler_create(map, &sc, &s));
        bc[0][r] = cpu_now() - c0;
        bw[0][r] = wall_now() - w0;
        ae_sampler_info info;
        CHECK(ae_sampler_get_info(s, &info));
        table_bytes = info.table_bytes;
        ae_sampler_release(s);
      } else if (which == 1) {
        pwc2d d;
        if (pwc2d_latlong_create(&d, rgb, w, h) != 0) {
          fprintf(stderr, "ae_bench_peers: pwc2d build failed\n");
          exit(1);
        }
        bc[1][r] = cpu_now() - c0;
        bw[1][r] = wall_now() - w0;
        pbrt_bytes = pwc2d_bytes(&d);
        pwc2d_release(&d);
      } else {
        uint32_t *buf = floor_pass(rgb, npx);
        bc[2][r] = cpu_now() - c0;
        bw[2][r] = wall_now() - w0;
        g_sink += (float)buf[npx / 2];
        free(buf);
      }
    }
    r_pc[r] = bc[0][r] / bc[1][r];
    r_pw[r] = bw[0][r] / bw[1][r];
    r_fc[r] = bc[0][r] / bc[2][r];
    r_fw[r] = bw[0][r] / bw[2][r];
  }
  static const char *const who[3] = {"adaptenv", "pbrt", "floor"};
  char nm[64];
  for (int k = 0; k < 3; ++k) {
    double c[MAX_REPEAT], wl[MAX_REPEAT];
    for (int r = 0; r < R; ++r) {
      c[r] = 1e3 * bc[k][r];
      wl[r] = 1e3 * bw[k][r];
    }
    snprintf(nm, sizeof nm, "build_cpu_ms_%s", who[k]);
    figs(nm, c, R);
    snprintf(nm, sizeof nm, "build_wall_ms_%s", who[k]);
    figs(nm, wl, R);
  }
  ratio_figs("build_over_pbrt_cpu", r_pc, R);
  ratio_figs("build_over_pbrt_wall", r_pw, R);
  ratio_figs("build_over_floor_cpu", r_fc, R);
  ratio_figs("build_over_floor_wall", r_fw, R);
  fig1("table_bytes_per_px_adaptenv", (double)table_bytes / (double)npx);
  fig1("table_bytes_per_px_pbrt", (double)pbrt_bytes / (double)npx);

  /* ---- queries ---- */
  ae_sampler *s = NULL;
  CHECK(ae_sampler_create(map, &sc, &s));
  pwc2d d;
  if (pwc2d_latlong_create(&d, rgb, w, h) != 0) {
    fprintf(stderr, "ae_bench_peers: pwc2d build failed\n");
    exit(1);
  }
  free(rgb);
  rgb = NULL;

  float *u = (float *)xmalloc(sizeof(float) * 2 * N);
  float *rnd = (float *)xmalloc(sizeof(float) * 3 * N);
  float *adir = (float *)xmalloc(sizeof(float) * 3 * N);
  float *pdir = (float *)xmalloc(sizeof(float) * 3 * N);
  float *bdir = (float *)xmalloc(sizeof(float) * 3 * N);
  float *apdf = (float *)xmalloc(sizeof(float) * N);
  float *ppdf = (float *)xmalloc(sizeof(float) * N);
  float *back = (float *)xmalloc(sizeof(float) * N);
  uint32_t *cells = (uint32_t *)xmalloc(sizeof(uint32_t) * N);
  aet_rng rng;
  aet_rng_seed(&rng, 2024);
  for (uint32_t i = 0; i < N; ++i) {
    u[2 * i] = aet_rng_float(&rng);
    u[2 * i + 1] = aet_rng_float(&rng);
    double z = 2.0 * aet_rng_double(&rng) - 1.0, phi = 2 * PI * aet_rng_double(&rng);
    double sz = sqrt(fmax(0.0, 1.0 - z * z));
    rnd[3 * i] = (float)(sz * cos(phi));
    rnd[3 * i + 1] = (float)z;
    rnd[3 * i + 2] = (float)(sz * sin(phi));
  }
  const ae_batch_uniforms bu = {u, u + 1, 2};
  const ae_batch_directions bd_own = {adir, adir + 1, adir + 2, 3};
  const ae_batch_directions bd_rnd = {rnd, rnd + 1, rnd + 2, 3};
  const ae_batch_samples bs = {bdir, bdir + 1, bdir + 2, 3, back, NULL, NULL, NULL, 1};

  /* t[kind][who][r], kinds: sample, pdf own, pdf random; who: adaptenv, pbrt */
  double t[3][2][MAX_REPEAT], tb[3][MAX_REPEAT];
  for (int r = 0; r < R; ++r) {
    for (int k = 0; k < 2; ++k) {
      int ae_side = (k + r) % 2 == 0;
      float acc = 0;
      if (ae_side) {
        ae_sample smp;
        double c0 = cpu_now();
        for (uint32_t i = 0; i < N; ++i) {
          ae_sampler_sample(s, u + 2 * i, &smp);
          memcpy(adir + 3 * i, smp.direction, sizeof smp.direction);
          apdf[i] = smp.pdf;
        }
        t[0][0][r] = cpu_now() - c0;
        c0 = cpu_now();
        for (uint32_t i = 0; i < N; ++i) {
          float p;
          ae_sampler_pdf(s, adir + 3 * i, &p);
          acc += p;
        }
        t[1][0][r] = cpu_now() - c0;
        c0 = cpu_now();
        for (uint32_t i = 0; i < N; ++i) {
          float p;
          ae_sampler_pdf(s, rnd + 3 * i, &p);
          acc += p;
        }
        t[2][0][r] = cpu_now() - c0;
      } else {
        double c0 = cpu_now();
        for (uint32_t i = 0; i < N; ++i) pwc2d_sample_direction(&d, u + 2 * i, pdir + 3 * i, ppdf + i);
        t[0][1][r] = cpu_now() - c0;
        c0 = cpu_now();
        for (uint32_t i = 0; i < N; ++i) acc += pwc2d_pdf_direction(&d, pdir + 3 * i);
        t[1][1][r] = cpu_now() - c0;
        c0 = cpu_now();
        for (uint32_t i = 0; i < N; ++i) acc += pwc2d_pdf_direction(&d, rnd + 3 * i);
        t[2][1][r] = cpu_now() - c0;
      }
      g_sink += acc;
    }
    /* batch, after the pair (adaptenv only; ratios against the pair's pbrt) */
    double c0 = cpu_now();
    CHECK(ae_sampler_sample_batch(s, N, &bu, &bs, NULL));
    tb[0][r] = cpu_now() - c0;
    c0 = cpu_now();
    CHECK(ae_sampler_pdf_batch(s, N, &bd_own, back, 1, NULL));
    tb[1][r] = cpu_now() - c0;
    c0 = cpu_now();
    CHECK(ae_sampler_pdf_batch(s, N, &bd_rnd, back, 1, NULL));
    tb[2][r] = cpu_now() - c0;
    g_sink += back[N / 2];
  }
  static const char *const kind[3] = {"sample", "pdf_own", "pdf_random"};
  const double mega = (double)N / 1e6;
  for (int k = 0; k < 3; ++k) {
    double ra[MAX_REPEAT], rp[MAX_REPEAT], rr[MAX_REPEAT], rb[MAX_REPEAT], rbr[MAX_REPEAT];
    for (int r = 0; r < R; ++r) {
      ra[r] = mega / t[k][0][r];
      rp[r] = mega / t[k][1][r];
      rr[r] = t[k][1][r] / t[k][0][r];
      rb[r] = mega / tb[k][r];
      rbr[r] = t[k][1][r] / tb[k][r];
    }
    snprintf(nm, sizeof nm, "%s_msps_adaptenv", kind[k]);
    figs(nm, ra, R);
    snprintf(nm, sizeof nm, "%s_msps_pbrt", kind[k]);
    figs(nm, rp, R);
    snprintf(nm, sizeof nm, "%s_over_pbrt", kind[k]);
    ratio_figs(nm, rr, R);
    snprintf(nm, sizeof nm, "batch_%s_msps", kind[k]);
    figs(nm, rb, R);
    snprintf(nm, sizeof nm, "batch_%s_over_pbrt", kind[k]);
    ratio_figs(nm, rbr, R);
  }

  /* ---- pdf(sample) consistency (untimed) ---- */
  double mis, uneq;
  for (uint32_t i = 0; i < N; ++i) ae_sampler_pdf(s, adir + 3 * i, back + i);
  count_mismatch(apdf, back, N, &mis, &uneq);
  fig1("mismatch_ppm_adaptenv", mis);
  fig1("unequal_ppm_adaptenv", uneq);
  for (uint32_t i = 0; i < N; ++i) back[i] = pwc2d_pdf_direction(&d, pdir + 3 * i);
  count_mismatch(ppdf, back, N, &mis, &uneq);
  fig1("mismatch_ppm_pbrt", mis);
  fig1("unequal_ppm_pbrt", uneq);
  pwc2d_release(&d);

  /* ---- light grid, random cells, against classical on the same u ---- */
  if (o->grid) {
    ae_light_grid *g = NULL;
    CHECK(ae_light_grid_create(s, NULL, &g));
    ae_light_grid_info gi = {.struct_size = sizeof gi};
    CHECK(ae_light_grid_get_info(g, &gi));
    enum { CAP = 4096 };
    static ae_learning_ray rays[CAP];
    static float values[CAP];
    for (uint32_t cell = 0; cell < gi.num_cells; ++cell)
      for (uint32_t p = 0; p < 4; ++p) {
        uint32_t n = 0;
        CHECK(ae_light_grid_learning_rays(g, (uint64_t)cell * 64 + p, rays, CAP, &n));
        for (uint32_t i = 0; i < n; ++i) values[i] = synthetic_visibility(cell, rays[i].direction);
        CHECK(ae_light_grid_report(g, cell, rays, values, n));
      }
    CHECK(ae_light_grid_commit(g));
    CHECK(ae_light_grid_drop_learning(g));
    CHECK(ae_light_grid_get_info(g, &gi));
    fig1("grid_cells_adaptive", gi.cells_adaptive);
    for (uint32_t i = 0; i < N; ++i) cells[i] = (uint32_t)(aet_rng_next_u64(&rng) % gi.num_cells);
    double rs[MAX_REPEAT], rbt[MAX_REPEAT], rps[MAX_REPEAT], rpb[MAX_REPEAT];
    for (int r = 0; r < R; ++r) {
      double tc = 0, tg = 0;
      float acc = 0;
      ae_sample smp;
      for (int k = 0; k < 2; ++k) {
        double c0 = cpu_now();
        if ((k + r) % 2 == 0) {
          for (uint32_t i = 0; i < N; ++i) {
            ae_sampler_sample(s, u + 2 * i, &smp);
            acc += smp.pdf;
          }
          tc = cpu_now() - c0;
        } else {
          for (uint32_t i = 0; i < N; ++i) {
            ae_light_grid_sample(g, cells[i], u + 2 * i, &smp);
            acc += smp.pdf;
          }
          tg = cpu_now() - c0;
        }
      }
      rs[r] = tc / tg;
      for (int k = 0; k < 2; ++k) {
        double c0 = cpu_now();
        if ((k + r) % 2 == 0) {
          CHECK(ae_sampler_sample_batch(s, N, &bu, &bs, NULL));
          tc = cpu_now() - c0;
        } else {
          CHECK(ae_light_grid_sample_batch(g, N, cells, 1, &bu, &bs, NULL));
          tg = cpu_now() - c0;
        }
      }
      rbt[r] = tc / tg;
      /* pdfs of the random directions, the same cells */
      for (int k = 0; k < 2; ++k) {
        double c0 = cpu_now();
        if ((k + r) % 2 == 0) {
          for (uint32_t i = 0; i < N; ++i) {
            float p;
            ae_sampler_pdf(s, rnd + 3 * i, &p);
            acc += p;
          }
          tc = cpu_now() - c0;
        } else {
          for (uint32_t i = 0; i < N; ++i) {
            float p;
            ae_light_grid_pdf(g, cells[i], rnd + 3 * i, &p);
            acc += p;
          }
          tg = cpu_now() - c0;
        }
      }
      rps[r] = tc / tg;
      for (int k = 0; k < 2; ++k) {
        double c0 = cpu_now();
        if ((k + r) % 2 == 0) {
          CHECK(ae_sampler_pdf_batch(s, N, &bd_rnd, back, 1, NULL));
          tc = cpu_now() - c0;
        } else {
          CHECK(ae_light_grid_pdf_batch(g, N, cells, 1, &bd_rnd, back, 1, NULL));
          tg = cpu_now() - c0;
        }
      }
      rpb[r] = tc / tg;
      g_sink += acc + back[N / 3];
    }
    ratio_figs("grid_sample_random_cells_over_classical", rs, R);
    ratio_figs("grid_batch_sample_random_cells_over_classical", rbt, R);
    ratio_figs("grid_pdf_random_cells_over_classical", rps, R);
    ratio_figs("grid_batch_pdf_random_cells_over_classical", rpb, R);
    ae_light_grid_release(g);
  }

  ae_sampler_release(s);
  ae_envmap_release(map);
  free(u);
  free(rnd);
  free(adir);
  free(pdir);
  free(bdir);
  free(apdf);
  free(ppdf);
  free(back);
  free(cells);
}

typedef struct size2 {
  uint32_t w, h;
} size2;

static int parse_size(const char *s, size2 *out, const char **rest) {
  char *end = NULL;
  unsigned long w = strtoul(s, &end, 10);
  if (end == s || (*end != 'x' && *end != 'X')) return 0;
  const char *p = end + 1;
  unsigned long h = strtoul(p, &end, 10);
  if (end == p || w == 0 || h == 0 || w > AE_MAX_MAP_DIMENSION || h > AE_MAX_MAP_DIMENSION) return 0;
  out->w = (uint32_t)w;
  out->h = (uint32_t)h;
  if (rest) *rest = end;
  return 1;
}

static void usage(FILE *f) {
  fprintf(f,
          "usage: ae_bench_peers [--sizes WxH[,WxH...]] [--large] [--maps a,b,...]\n"
          "                      [--repeat N] [--samples N] [--no-grid] [--json]\n"
          "       ae_bench_peers --dump-map MAP WxH PATH\n"
          "maps: sun_low sun_mid sun_high noise lights\n");
}

int main(int argc, char **argv) {
  /* Every block of 1 MiB or more is mapped fresh and unmapped on free, so
     each build pays its first-touch page faults as a renderer's first build
     does, at every size (glibc's adaptive threshold would otherwise reuse
     freed blocks below 32 MiB for some builds and not others). */
  mallopt(M_MMAP_THRESHOLD, 1 << 20);
  size2 sizes[MAX_SIZES] = {{1024, 512}, {2048, 1024}, {4096, 2048}};
  int nsizes = 3;
  int sizes_given = 0, large = 0;
  int use_map[NMAPS] = {1, 1, 1, 1, 1};
  opts o = {5, 1u << 20, 1};
  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i];
    if (!strcmp(a, "--dump-map") && i + 3 < argc) {
      size2 sz;
      if (!parse_size(argv[i + 2], &sz, NULL)) {
        usage(stderr);
        return 2;
      }
      float *img = make_map(argv[i + 1], sz.w, sz.h);
      if (!img) {
        fprintf(stderr, "ae_bench_peers: unknown map %s\n", argv[i + 1]);
        return 2;
      }
      int ok = dump_pfm(argv[i + 3], img, sz.w, sz.h);
      free(img);
      if (!ok) {
        fprintf(stderr, "ae_bench_peers: cannot write %s\n", argv[i + 3]);
        return 1;
      }
      return 0;
    } else if (!strcmp(a, "--sizes") && i + 1 < argc) {
      const char *p = argv[++i];
      nsizes = 0;
      sizes_given = 1;
      while (*p) {
        if (nsizes == MAX_SIZES || !parse_size(p, &sizes[nsizes], &p)) {
          usage(stderr);
          return 2;
        }
        ++nsizes;
        if (*p == ',') ++p;
        else if (*p) {
          usage(stderr);
          return 2;
        }
      }
    } else if (!strcmp(a, "--large")) {
      large = 1;
    } else if (!strcmp(a, "--maps") && i + 1 < argc) {
      char buf[256];
      snprintf(buf, sizeof buf, "%s", argv[++i]);
      for (int m = 0; m < NMAPS; ++m) use_map[m] = 0;
      for (char *tok = strtok(buf, ","); tok; tok = strtok(NULL, ",")) {
        int found = 0;
        for (int m = 0; m < NMAPS; ++m)
          if (!strcmp(tok, k_maps[m])) use_map[m] = found = 1;
        if (!found) {
          fprintf(stderr, "ae_bench_peers: unknown map %s\n", tok);
          return 2;
        }
      }
    } else if (!strcmp(a, "--repeat") && i + 1 < argc) {
      o.repeat = atoi(argv[++i]);
      if (o.repeat < 1 || o.repeat > MAX_REPEAT) {
        fprintf(stderr, "ae_bench_peers: --repeat must be in [1, %d]\n", MAX_REPEAT);
        return 2;
      }
    } else if (!strcmp(a, "--samples") && i + 1 < argc) {
      long n = atol(argv[++i]);
      if (n < 1024 || n > (1l << 26)) {
        fprintf(stderr, "ae_bench_peers: --samples must be in [1024, 2^26]\n");
        return 2;
      }
      o.samples = (uint32_t)n;
    } else if (!strcmp(a, "--no-grid")) {
      o.grid = 0;
    } else if (!strcmp(a, "--json")) {
      g_json = 1;
    } else if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage(stdout);
      return 0;
    } else {
      usage(stderr);
      return 2;
    }
  }
  if (large && !sizes_given) {
    sizes[nsizes++] = (size2){8192, 4096};
    sizes[nsizes++] = (size2){15000, 7500};
  }
  emit("isa", 0, 0, 0, 0, ae_isa_name(ae_batch_isa()));
  emit("repeat", o.repeat, 0, 0, 0, NULL);
  emit("samples", o.samples, 0, 0, 0, NULL);
  emit("loadavg_start", loadavg1(), 0, 0, 0, NULL);
  for (int si = 0; si < nsizes; ++si) {
    const uint32_t w = sizes[si].w, h = sizes[si].h;
    /* RGB image and envmap copy (12 B/px each, the image freed before the
       queries), both tables, the floor's buffer, pbrt's temporary array. */
    double need_mib = (double)w * h * (12 + 12 + 4 + 8 + 4 + 4) / 1048576.0 + 256.0;
    double avail = mib_available();
    if (avail >= 0 && avail < need_mib * 1.2) {
      char name[96];
      snprintf(name, sizeof name, "skipped_%ux%u_memory_mib_needed", w, h);
      emit(name, need_mib, 0, 0, 0, NULL);
      continue;
    }
    for (int m = 0; m < NMAPS; ++m)
      if (use_map[m]) bench_map(k_maps[m], w, h, &o);
  }
  emit("loadavg_end", loadavg1(), 0, 0, 0, NULL);
  for (size_t k = 0; k < NWORST; ++k) {
    const worst *w = &g_worst[k];
    if (!w->seen) continue;
    char name[112], text[160];
    snprintf(name, sizeof name, "summary_worst_%s", w->kind);
    if (w->target > 0)
      snprintf(text, sizeof text, "%.3f at %s (target %s %.2f: %s)", w->value, w->where,
               w->higher_is_better ? ">=" : "<=", w->target,
               (w->higher_is_better ? w->value >= w->target : w->value <= w->target) ? "met"
                                                                                      : "not met");
    else
      snprintf(text, sizeof text, "%.3f at %s", w->value, w->where);
    char *copy = (char *)xmalloc(strlen(text) + 1);
    memcpy(copy, text, strlen(text) + 1);
    emit(name, w->value, 0, 0, 0, copy);
  }
  if (g_json) {
    printf("{\n");
    for (int i = 0; i < g_nfigs; ++i) {
      const fig *f = &g_figs[i];
      if (f->text)
        printf("  \"%s\": \"%s\"", f->name, f->text);
      else if (f->has_spread)
        printf("  \"%s\": {\"median\": %.6g, \"min\": %.6g, \"max\": %.6g}", f->name, f->med, f->lo,
               f->hi);
      else
        printf("  \"%s\": %.6g", f->name, f->med);
      printf("%s\n", i + 1 < g_nfigs ? "," : "");
    }
    printf("}\n");
  }
  return 0;
}
