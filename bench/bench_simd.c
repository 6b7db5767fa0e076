/* ae_bench_simd: the batch API on every ISA this CPU has against the scalar
   path, measured in the same run. A benchmark, not a test: one
   `name: value` line per figure, or with --json one JSON object.

     ae_bench_simd [--size WxH] [--map sunsky|sky|noise] [--samples N] [--repeat N]
                   [--no-build] [--json [PATH]]

   Maps (aet_* in testmaps.h): sunsky (default) a sun of contrast 1e5 over a
   sky, most samples in the sun's few tiles; sky, smooth, samples spread over
   the whole sphere (the upper half brighter); noise, random pixels, samples
   and pdfs all over the map.

   Figures (M/s = million queries per second, median of --repeat):
   - sample_<isa>_1t_mps / _2t_mps: ae_sampler_sample_batch on pre-generated
     uniforms, one thread / one thread per online core (each thread its own
     share of the batch, wall time of the whole);
   - pdf_<isa>_1t_mps / _2t_mps: ae_sampler_pdf_batch on the sampled directions;
   - <query>_<isa>_over_scalar_<1t|2t>: ratio to the scalar batch path, the
     median of per-repeat ratios (each repeat runs every ISA back to back);
   - the same with _1t_cpu: one thread timed by its own CPU time
     (CLOCK_THREAD_CPUTIME_ID), far less disturbed on a shared machine; the
     build figures also come as build_<isa>_1t_cpu_ms / _over_floor_1t_cpu;
   - sample_single_1t_mps, pdf_single_1t_mps: the one-at-a-time API;
   - grid_sample_*, grid_pdf_*, cell_lookup_*: the light grid's batch calls
     (ae_light_grid_sample_batch / _pdf_batch on uniformly random cells of a
     100 x 50 grid whose every other cell learned its own distribution, and
     ae_light_grid_cell_of_point_batch on random points), same figures and
     ratios as above; grid_*_single_1t_mps: the one-at-a-time calls;
   - build_<isa>_<1t|2t>_ms, build_<isa>_over_floor_<1t|2t>: the SAT build
     (ae_sampler_create with ae_sampler_config.isa) against the memory-bound floor of bench_core.c (a
     pass reading the RGB image and writing 4 bytes per pixel into a fresh
     buffer, same threads), measured interleaved with each ISA's builds;
     "2t" means one thread per online core.
   Targets: batch sample and pdf >= 3x scalar per core; build <= 1.5x floor. */
#define _GNU_SOURCE
#include <adaptenv/adaptenv.h>

#include "testmaps.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "bench_report.h"

/* CPU time of the calling thread: the one-thread figures are also given in
   it, which other processes on a shared machine disturb far less. */
static double cpu_seconds(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}


static void *xmalloc(size_t n) {
  void *p = malloc(n);
  if (!p) {
    fprintf(stderr, "ae_bench_simd: out of memory (%zu bytes)\n", n);
    exit(1);
  }
  return p;
}

static void die_status(const char *what, ae_status st) {
  fprintf(stderr, "ae_bench_simd: %s failed: %s (%s)\n", what, ae_status_string(st),
          ae_last_error_message());
  exit(1);
}

/* ---- the memory-bound floor: bench_core.c's definition ---- */
typedef struct {
  const float *rgb;
  uint32_t *out;
  size_t begin, end;
} floor_job;

static void floor_range(const float *restrict rgb, uint32_t *restrict out, size_t begin,
                        size_t end) {
  for (size_t i = begin; i < end; ++i) {
    float l = 0.2126f * rgb[3 * i] + 0.7152f * rgb[3 * i + 1] + 0.0722f * rgb[3 * i + 2];
    uint32_t bits;
    memcpy(&bits, &l, sizeof bits);
    out[i] = bits;
  }
}

static void *floor_thread(void *arg) {
  floor_job *j = (floor_job *)arg;
  floor_range(j->rgb, j->out, j->begin, j->end);
  return NULL;
}

static double floor_pass(const float *rgb, size_t n, uint32_t threads) {
  enum { MAX_T = 64 };
  if (threads < 1) threads = 1;
  if (threads > MAX_T) threads = MAX_T;
  pthread_t tid[MAX_T];
  floor_job job[MAX_T];
  double t0 = now_seconds();
  uint32_t *buf = (uint32_t *)xmalloc(n * sizeof(uint32_t));
  for (uint32_t t = 0; t < threads; ++t) {
    job[t].rgb = rgb;
    job[t].out = buf;
    job[t].begin = n * t / threads;
    job[t].end = n * (t + 1) / threads;
  }
  uint32_t started = 1;
  for (uint32_t t = 1; t < threads; ++t) {
    if (pthread_create(&tid[t], NULL, floor_thread, &job[t]) != 0) break;
    ++started;
  }
  floor_range(rgb, buf, job[0].begin, job[0].end);
  for (uint32_t t = started; t < threads; ++t) floor_range(rgb, buf, job[t].begin, job[t].end);
  for (uint32_t t = 1; t < started; ++t) pthread_join(tid[t], NULL);
  volatile uint32_t sink = buf[n / 2];
  (void)sink;
  free(buf);
  return now_seconds() - t0;
}

/* ---- batch runs split over threads ---- */
typedef struct {
  const ae_sampler *s;
  const ae_light_grid *g;
  const uint32_t *cells;
  int pdf; /* 0: sample, 1: pdf, 2: grid sample, 3: grid pdf, 4: cell of point */
  size_t begin, end;
  const float *u0, *u1;
  float *dir, *pdfs;
  uint32_t *tile, *px, *py;
  ae_batch_options opt;
} run_job;

static void run_range(run_job *j) {
  size_t n = j->end - j->begin;
  ae_status st;
  if (j->pdf >= 2) {
    if (j->pdf == 2) {
      ae_batch_uniforms u = {j->u0 + j->begin, j->u1 + j->begin, 1};
      ae_batch_samples o;
      memset(&o, 0, sizeof o);
      o.dir_x = j->dir + 3 * j->begin;
      o.dir_y = o.dir_x + 1;
      o.dir_z = o.dir_x + 2;
      o.dir_stride = 3;
      o.pdf = j->pdfs + j->begin;
      o.tile = j->tile + j->begin;
      o.pixel_x = j->px + j->begin;
      o.pixel_y = j->py + j->begin;
      st = ae_light_grid_sample_batch(j->g, n, j->cells + j->begin, 1, &u, &o, &j->opt);
    } else {
      const float *d = j->dir + 3 * j->begin;
      ae_batch_directions dd = {d, d + 1, d + 2, 3};
      if (j->pdf == 3)
        st = ae_light_grid_pdf_batch(j->g, n, j->cells + j->begin, 1, &dd, j->pdfs + j->begin, 1,
                                     &j->opt);
      else
        st = ae_light_grid_cell_of_point_batch(j->g, n, &dd, j->tile + j->begin, 1, &j->opt);
    }
    if (st != AE_SUCCESS) die_status("light grid batch call", st);
    return;
  }
  if (!j->pdf) {
    ae_batch_uniforms u = {j->u0 + j->begin, j->u1 + j->begin, 1};
    ae_batch_samples o;
    memset(&o, 0, sizeof o);
    o.dir_x = j->dir + 3 * j->begin;
    o.dir_y = o.dir_x + 1;
    o.dir_z = o.dir_x + 2;
    o.dir_stride = 3;
    o.pdf = j->pdfs + j->begin;
    o.tile = j->tile + j->begin;
    o.pixel_x = j->px + j->begin;
    o.pixel_y = j->py + j->begin;
    st = ae_sampler_sample_batch(j->s, n, &u, &o, &j->opt);
  } else {
    const float *d = j->dir + 3 * j->begin;
    ae_batch_directions dd = {d, d + 1, d + 2, 3};
    st = ae_sampler_pdf_batch(j->s, n, &dd, j->pdfs + j->begin, 1, &j->opt);
  }
  if (st != AE_SUCCESS) die_status(j->pdf ? "ae_sampler_pdf_batch" : "ae_sampler_sample_batch", st);
}

static void *run_thread(void *arg) {
  run_job *j = (run_job *)arg;
  /* chunks of 4096 so that both threads' working sets interleave like a renderer's */
  size_t b = j->begin, e = j->end;
  for (size_t i = b; i < e; i += 4096) {
    j->begin = i;
    j->end = i + 4096 < e ? i + 4096 : e;
    run_range(j);
  }
  j->begin = b;
  j->end = e;
  return NULL;
}

static double run_batch(const run_job *proto, size_t n, uint32_t threads) {
  enum { MAX_T = 64 };
  run_job jobs[MAX_T];
  pthread_t tid[MAX_T];
  if (threads > MAX_T) threads = MAX_T;
  for (uint32_t t = 0; t < threads; ++t) {
    jobs[t] = *proto;
    jobs[t].begin = n * t / threads;
    jobs[t].end = n * (t + 1) / threads;
  }
  double t0 = now_seconds();
  uint32_t started = 1;
  for (uint32_t t = 1; t < threads; ++t) {
    if (pthread_create(&tid[t], NULL, run_thread, &jobs[t]) != 0) break;
    ++started;
  }
  run_thread(&jobs[0]);
  for (uint32_t t = started; t < threads; ++t) run_thread(&jobs[t]);
  for (uint32_t t = 1; t < started; ++t) pthread_join(tid[t], NULL);
  return now_seconds() - t0;
}

int main(int argc, char **argv) {
  uint32_t w = 15000, h = 7500;
  size_t n = 1u << 20;
  int repeat = 5;
  const char *json_path = NULL;
  int no_build = 0;
  const char *map_kind = "sunsky";
  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--size") && v) {
      if (sscanf(v, "%ux%u", &w, &h) != 2 || !w || !h) {
        fprintf(stderr, "ae_bench_simd: bad --size '%s'\n", v);
        return 2;
      }
      ++i;
    } else if (!strcmp(a, "--samples") && v) {
      n = (size_t)strtoull(v, NULL, 10);
      if (n < 1) n = 1;
      ++i;
    } else if (!strcmp(a, "--repeat") && v) {
      repeat = atoi(v);
      if (repeat < 1 || repeat > 1000) repeat = 5;
      ++i;
    } else if (!strcmp(a, "--map") && v) {
      if (strcmp(v, "sunsky") && strcmp(v, "sky") && strcmp(v, "noise")) {
        fprintf(stderr, "ae_bench_simd: bad --map '%s' (sunsky, sky or noise)\n", v);
        return 2;
      }
      map_kind = v;
      ++i;
    } else if (!strcmp(a, "--no-build")) {
      no_build = 1;
    } else if (!strcmp(a, "--json")) {
      if (v && v[0] != '-') {
        json_path = v;
        ++i;
      } else {
        g_json = 1;
      }
    } else if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      printf("usage: ae_bench_simd [--size WxH] [--map sunsky|sky|noise] [--samples N] "
             "[--repeat N] [--no-build] [--json [PATH]]\n");
      return 0;
    } else {
      fprintf(stderr, "ae_bench_simd: bad argument '%s'\n", a);
      return 2;
    }
  }
  long online = sysconf(_SC_NPROCESSORS_ONLN);
  uint32_t cores = online > 0 ? (uint32_t)online : 1u;
  static char size_tag[32];
  snprintf(size_tag, sizeof size_tag, "%ux%u", w, h);
  fig_text("library_version", ae_version_string());
  fig_text("map", size_tag);
  fig_text("map_kind", map_kind);
  fig_text("default_isa", ae_isa_name(ae_batch_isa()));
  fig_add("online_cores", (double)cores, 0);
  fig_add("samples_per_repeat", (double)n, 0);
  fig_add("repeat", (double)repeat, 0);

  float *rgb = !strcmp(map_kind, "sky")     ? aet_make_sky(w, h)
               : !strcmp(map_kind, "noise") ? aet_make_noise(w, h, 7, 0.1f, 10.0f)
                                            : aet_make_sun_sky(w, h, 1e5, 0.5, 1.0, 0.0);
  if (!rgb) {
    fprintf(stderr, "ae_bench_simd: cannot make the map\n");
    return 1;
  }
  ae_image_view view;
  memset(&view, 0, sizeof view);
  view.pixels = rgb;
  view.width = w;
  view.height = h;
  view.channels = 3;
  ae_envmap *map = NULL;
  ae_status st = ae_envmap_create(&view, NULL, &map);
  if (st != AE_SUCCESS) die_status("ae_envmap_create", st);

  /* ---- SAT build on each ISA against the floor, interleaved ---- */
  for (int isa = AE_ISA_SCALAR; isa <= AE_ISA_AVX512; ++isa) {
    if (!ae_isa_supported((ae_isa)isa) || no_build) continue;
    double *b = (double *)xmalloc(sizeof(double) * (size_t)repeat * 6);
    double *b1 = b + repeat, *f = b + 2 * repeat, *f1 = b + 3 * repeat;
    double *b1c = b + 4 * repeat, *f1c = b + 5 * repeat;
    ae_sampler_config cfg, cfg1;
    ae_sampler_config_init(&cfg);
    ae_sampler_config_init(&cfg1);
    cfg.isa = cfg1.isa = (ae_isa)isa;
    cfg1.num_threads = 1;
    size_t npx = (size_t)w * h;
    for (int r = 0; r < repeat; ++r) {
      ae_sampler *s = NULL;
      double t0 = now_seconds();
      if ((st = ae_sampler_create(map, &cfg, &s)) != AE_SUCCESS)
        die_status("ae_sampler_create", st);
      b[r] = now_seconds() - t0;
      ae_sampler_release(s);
      f[r] = floor_pass(rgb, npx, cores);
      double c0 = cpu_seconds();
      f1[r] = floor_pass(rgb, npx, 1);
      f1c[r] = cpu_seconds() - c0;
      c0 = cpu_seconds();
      t0 = now_seconds();
      if ((st = ae_sampler_create(map, &cfg1, &s)) != AE_SUCCESS)
        die_status("ae_sampler_create", st);
      b1[r] = now_seconds() - t0;
      b1c[r] = cpu_seconds() - c0;
      ae_sampler_release(s);
    }
    double bm = median(b, repeat) * 1e3, b1m = median(b1, repeat) * 1e3;
    double fm = median(f, repeat) * 1e3, f1m = median(f1, repeat) * 1e3;
    const char *in = ae_isa_name((ae_isa)isa);
    char nm[96];
    snprintf(nm, sizeof nm, "build_%s_2t_ms", in);
    fig_add(nm, bm, 1);
    snprintf(nm, sizeof nm, "build_%s_1t_ms", in);
    fig_add(nm, b1m, 1);
    snprintf(nm, sizeof nm, "floor_%s_run_2t_ms", in);
    fig_add(nm, fm, 1);
    snprintf(nm, sizeof nm, "floor_%s_run_1t_ms", in);
    fig_add(nm, f1m, 1);
    snprintf(nm, sizeof nm, "build_%s_over_floor_2t", in);
    fig_add(nm, bm / fm, 2);
    snprintf(nm, sizeof nm, "build_%s_over_floor_1t", in);
    fig_add(nm, b1m / f1m, 2);
    const double b1cm = median(b1c, repeat) * 1e3, f1cm = median(f1c, repeat) * 1e3;
    snprintf(nm, sizeof nm, "build_%s_1t_cpu_ms", in);
    fig_add(nm, b1cm, 1);
    snprintf(nm, sizeof nm, "floor_%s_run_1t_cpu_ms", in);
    fig_add(nm, f1cm, 1);
    snprintf(nm, sizeof nm, "build_%s_over_floor_1t_cpu", in);
    fig_add(nm, b1cm / f1cm, 2);
    snprintf(nm, sizeof nm, "build_%s_mpix_per_s_2t", in);
    fig_add(nm, (double)npx / (bm * 1e-3) * 1e-6, 1);
    snprintf(nm, sizeof nm, "build_%s_target_met", in);
    fig_text(nm, bm / fm <= 1.5 ? "yes" : "no");
    free(b);
  }
  free(rgb);

  ae_sampler *s = NULL;
  if ((st = ae_sampler_create(map, NULL, &s)) != AE_SUCCESS) die_status("ae_sampler_create", st);
  float *u0 = (float *)xmalloc(n * sizeof(float)), *u1 = (float *)xmalloc(n * sizeof(float));
  float *dir = (float *)xmalloc(3 * n * sizeof(float)), *pdfs = (float *)xmalloc(n * sizeof(float));
  uint32_t *tile = (uint32_t *)xmalloc(3 * n * sizeof(uint32_t));
  aet_rng rng;
  aet_rng_seed(&rng, 0xBA7C4ull);
  for (size_t i = 0; i < n; ++i) {
    u0[i] = aet_rng_float(&rng);
    u1[i] = aet_rng_float(&rng);
  }
  double *t = (double *)xmalloc(sizeof(double) * (size_t)repeat);

  /* one-at-a-time API, for reference */
  {
    double sink = 0.0;
    for (int r = 0; r < repeat; ++r) {
      double t0 = now_seconds();
      for (size_t i = 0; i < n; ++i) {
        float uu[2] = {u0[i], u1[i]};
        ae_sample smp;
        ae_sampler_sample(s, uu, &smp);
        memcpy(dir + 3 * i, smp.direction, sizeof smp.direction);
      }
      t[r] = now_seconds() - t0;
    }
    fig_add("sample_single_1t_mps", (double)n / median(t, repeat) * 1e-6, 2);
    for (int r = 0; r < repeat; ++r) {
      double t0 = now_seconds();
      for (size_t i = 0; i < n; ++i) {
        float p = 0.0f;
        ae_sampler_pdf(s, dir + 3 * i, &p);
        sink += p;
      }
      t[r] = now_seconds() - t0;
    }
    fig_add("pdf_single_1t_mps", (double)n / median(t, repeat) * 1e-6, 2);
    if (sink < 0.0) printf("impossible\n");
  }

  /* the light grid: 100 x 50 cells, every other cell learned (a synthetic
     visibility per cell), uniformly random cells */
  ae_light_grid *grid = NULL;
  uint32_t *cells = (uint32_t *)xmalloc(n * sizeof(uint32_t));
  float *points = (float *)xmalloc(3 * n * sizeof(float));
  {
    if ((st = ae_light_grid_create(s, NULL, &grid)) != AE_SUCCESS)
      die_status("ae_light_grid_create", st);
    ae_light_grid_info gi = {.struct_size = sizeof gi};
    ae_light_grid_get_info(grid, &gi);
    ae_learning_ray *rays = (ae_learning_ray *)xmalloc(sizeof *rays * gi.rays_per_point);
    float *vals = (float *)xmalloc(sizeof(float) * gi.rays_per_point);
    for (uint32_t c = 0; c < gi.num_cells; c += 2)
      for (uint32_t p = 0; p < 2; ++p) {
        uint32_t cnt = 0;
        if ((st = ae_light_grid_learning_rays(grid, (uint64_t)c * 7 + p, rays, gi.rays_per_point,
                                              &cnt)) != AE_SUCCESS)
          die_status("ae_light_grid_learning_rays", st);
        const double thr = -0.6 + 0.15 * (double)(c % 9);
        for (uint32_t k = 0; k < cnt; ++k)
          vals[k] = rays[k].direction[0] < thr ? 0.0f
                                                : (rays[k].direction[1] > 0.0f ? rays[k].direction[1] : 0.0f);
        if ((st = ae_light_grid_report(grid, c, rays, vals, cnt)) != AE_SUCCESS)
          die_status("ae_light_grid_report", st);
      }
    if ((st = ae_light_grid_commit(grid)) != AE_SUCCESS) die_status("ae_light_grid_commit", st);
    ae_light_grid_get_info(grid, &gi);
    fig_add("grid_cells_adaptive", (double)gi.cells_adaptive, 0);
    fig_add("grid_cells", (double)gi.num_cells, 0);
    free(rays);
    free(vals);
    for (size_t i = 0; i < n; ++i) {
      cells[i] = (uint32_t)(aet_rng_next_u64(&rng) % gi.num_cells);
      double zz = 2.0 * aet_rng_double(&rng) - 1.0, ph = 6.283185307179586 * aet_rng_double(&rng);
      double r = sqrt(1.0 - zz * zz), sc = 1.0 + 100.0 * aet_rng_double(&rng);
      points[3 * i] = (float)(sc * r * cos(ph));
      points[3 * i + 1] = (float)(sc * zz);
      points[3 * i + 2] = (float)(sc * r * sin(ph));
    }
    double sink = 0.0;
    for (int r = 0; r < repeat; ++r) {
      double c0 = cpu_seconds();
      for (size_t i = 0; i < n; ++i) {
        float uu[2] = {u0[i], u1[i]};
        ae_sample smp;
        ae_light_grid_sample(grid, cells[i], uu, &smp);
        memcpy(dir + 3 * i, smp.direction, sizeof smp.direction);
      }
      t[r] = cpu_seconds() - c0;
    }
    fig_add("grid_sample_single_1t_cpu_mps", (double)n / median(t, repeat) * 1e-6, 2);
    for (int r = 0; r < repeat; ++r) {
      double c0 = cpu_seconds();
      for (size_t i = 0; i < n; ++i) {
        float p = 0.0f;
        ae_light_grid_pdf(grid, cells[i], dir + 3 * i, &p);
        sink += p;
      }
      t[r] = cpu_seconds() - c0;
    }
    fig_add("grid_pdf_single_1t_cpu_mps", (double)n / median(t, repeat) * 1e-6, 2);
    for (int r = 0; r < repeat; ++r) {
      double c0 = cpu_seconds();
      for (size_t i = 0; i < n; ++i) {
        uint32_t c = 0;
        ae_light_grid_cell_of_point(grid, points + 3 * i, &c);
        sink += c;
      }
      t[r] = cpu_seconds() - c0;
    }
    fig_add("cell_lookup_single_1t_cpu_mps", (double)n / median(t, repeat) * 1e-6, 2);
    if (sink < 0.0) printf("impossible\n");
  }

  /* Each repeat runs the scalar path and every ISA back to back, and a
     ratio is the median of the per-repeat ratios: a shared machine's load
     changes over seconds, which would otherwise favour whichever ISA ran
     when it was lighter. */
  static const char *qname[5] = {"sample", "pdf", "grid_sample", "grid_pdf", "cell_lookup"};
  enum { NISA = AE_ISA_AVX512 + 1 };
  for (int isa = AE_ISA_SCALAR; isa <= AE_ISA_AVX512; ++isa)
    if (!ae_isa_supported((ae_isa)isa)) {
      char nm[96];
      snprintf(nm, sizeof nm, "%s_supported", ae_isa_name((ae_isa)isa));
      fig_text(nm, "no");
    }
  double *ti = (double *)xmalloc(sizeof(double) * (size_t)repeat * NISA);
  double *rr = (double *)xmalloc(sizeof(double) * (size_t)repeat);
  for (int q = 0; q < 5; ++q) {
    run_job job;
    memset(&job, 0, sizeof job);
    job.s = s;
    job.g = grid;
    job.cells = cells;
    job.pdf = q;
    job.u0 = u0;
    job.u1 = u1;
    job.dir = dir;
    job.pdfs = pdfs;
    job.tile = tile;
    job.px = tile + n;
    job.py = tile + 2 * n;
    ae_batch_options_init(&job.opt);
    if (q == 1 || q == 3) /* pdf on sampled directions (every ISA gives the same ones) */
      run_batch(&(run_job){.s = s, .g = grid, .cells = cells, .pdf = q - 1, .u0 = u0, .u1 = u1,
                           .dir = dir, .pdfs = pdfs, .tile = tile, .px = tile + n,
                           .py = tile + 2 * n, .opt = job.opt},
                n, 1);
    if (q == 4) { /* the points, in the direction buffer */
      memcpy(dir, points, 3 * n * sizeof(float));
      job.tile = tile + n; /* keep tiles apart from cells written */
    }
    /* th: 0 = one thread (wall), 1 = all cores (wall), 2 = one thread (CPU time) */
    for (int th = 0; th < 3; ++th) {
      const uint32_t threads = th == 1 ? cores : 1;
      for (int r = 0; r < repeat; ++r)
        for (int isa = AE_ISA_SCALAR; isa <= AE_ISA_AVX512; ++isa) {
          if (!ae_isa_supported((ae_isa)isa)) continue;
          job.opt.isa = (ae_isa)isa;
          if (th == 2) {
            double c0 = cpu_seconds();
            run_batch(&job, n, 1);
            ti[isa * repeat + r] = cpu_seconds() - c0;
          } else {
            ti[isa * repeat + r] = run_batch(&job, n, threads);
          }
        }
      static const char *tag[3] = {"1t", "2t", "1t_cpu"};
      for (int isa = AE_ISA_SCALAR; isa <= AE_ISA_AVX512; ++isa) {
        if (!ae_isa_supported((ae_isa)isa)) continue;
        char nm[96];
        snprintf(nm, sizeof nm, "%s_%s_%s_mps", qname[q], ae_isa_name((ae_isa)isa), tag[th]);
        /* median() sorts: on a copy, the ratios below pair runs by repeat */
        memcpy(rr, ti + isa * repeat, sizeof(double) * (size_t)repeat);
        fig_add(nm, (double)n / median(rr, repeat) * 1e-6, 2);
        if (isa == AE_ISA_SCALAR) continue;
        for (int r = 0; r < repeat; ++r) rr[r] = ti[AE_ISA_SCALAR * repeat + r] / ti[isa * repeat + r];
        snprintf(nm, sizeof nm, "%s_%s_over_scalar_%s", qname[q], ae_isa_name((ae_isa)isa),
                 tag[th]);
        fig_add(nm, median(rr, repeat), 2);
      }
    }
  }
  free(ti);
  free(rr);
  free(t);
  free(cells);
  free(points);
  ae_light_grid_release(grid);
  free(u0);
  free(u1);
  free(dir);
  free(pdfs);
  free(tile);
  ae_sampler_release(s);
  ae_envmap_release(map);
  if (g_json || json_path) {
    FILE *out = stdout;
    if (json_path) {
      out = fopen(json_path, "w");
      if (!out) {
        fprintf(stderr, "ae_bench_simd: cannot write %s: %s\n", json_path, strerror(errno));
        return 1;
      }
    }
    write_json(out);
    if (out != stdout) fclose(out);
  }
  return 0;
}
