/* ae_bench_core: build time, memory and sampling throughput of the classical
   tiled sampler on procedural sun-and-sky maps. A benchmark, not a test: it
   prints one `name: value` line per figure (or, with --json, one JSON object).

     ae_bench_core [--sizes WxH[,WxH...]] [--quick] [--repeat N] [--threads N]
                   [--json [PATH]]

   --json alone writes the JSON object to stdout instead of the text lines;
   --json PATH writes it to PATH and keeps the text lines on stdout.

   Per map size:
   - build_ms: wall time of ae_sampler_create (median of N), with --threads
     build threads (0 = all online cores), and build_1t_ms with one thread;
   - floor_ms: the memory-bound floor of a table build, a single pass that reads
     the RGB float image and writes one uint32 per pixel (the luminance's bits)
     into a freshly allocated buffer (page faults included, as the build must
     pay them), with the build's thread count; floor_1t_ms with one thread;
     floor_warm_ms: the same pass into an already-touched buffer;
   - build_over_floor (and build_1t_over_floor_1t);
   - memory: VmHWM / VmRSS from /proc/self/status and ru_maxrss;
     build_rss_growth: peak resident set during one ae_sampler_create minus the
     resident set before it; build_overhead: that growth minus what the
     sampler keeps (transient build memory; page granularity, may be ~0);
   - table and sampler bytes per pixel from ae_sampler_get_info;
   - single-thread ae_sampler_sample and ae_sampler_pdf throughput (M/s) on
     pre-generated uniform numbers (pdf on the sampled directions), median of N.
   Targets: build <= 1.5x floor at 15000x7500; table <= 4 B/px + O(tiles). */
#define _GNU_SOURCE /* sysconf(_SC_NPROCESSORS_ONLN), getrusage */
#include <adaptenv/adaptenv.h>

#include "testmaps.h"

#include <errno.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#define MAX_SIZES 16
#define SAMPLE_COUNT (1u << 20)
#define TARGET_BUILD_OVER_FLOOR 1.5
#define TARGET_TABLE_BYTES_PER_PX 4.0

#include "bench_report.h"

/* Figures named NAME_SUFFIX (the suffix: a map size). */
static void fig_sized(const char *name, const char *suffix, double value, int decimals) {
  char full[96];
  snprintf(full, sizeof full, "%s%s%s", name, suffix ? "_" : "", suffix ? suffix : "");
  fig_add(full, value, decimals);
}

static void fig_sized_text(const char *name, const char *suffix, const char *text) {
  char full[96];
  snprintf(full, sizeof full, "%s%s%s", name, suffix ? "_" : "", suffix ? suffix : "");
  fig_text(full, text);
}

/* A "VmXXX:   1234 kB" field of /proc/self/status in MiB; -1 if unavailable. */
static double proc_status_mib(const char *field) {
  FILE *f = fopen("/proc/self/status", "r");
  if (!f) return -1.0;
  char line[256];
  size_t len = strlen(field);
  double v = -1.0;
  while (fgets(line, sizeof line, f)) {
    if (!strncmp(line, field, len) && line[len] == ':') {
      v = strtod(line + len + 1, NULL) / 1024.0;
      break;
    }
  }
  fclose(f);
  return v;
}

/* Resets VmHWM to the current RSS (Linux >= 4.0); returns 0 on failure. */
static int reset_peak_rss(void) {
  FILE *f = fopen("/proc/self/clear_refs", "w");
  if (!f) return 0;
  int ok = fputs("5", f) >= 0;
  ok = (fclose(f) == 0) && ok;
  return ok;
}

static double ru_maxrss_mib(void) {
  struct rusage ru;
  if (getrusage(RUSAGE_SELF, &ru) != 0) return -1.0;
  return (double)ru.ru_maxrss / 1024.0; /* kB on Linux */
}

static void die_status(const char *what, ae_status st) {
  fprintf(stderr, "ae_bench_core: %s failed: %s (%s)\n", what, ae_status_string(st),
          ae_last_error_message());
  exit(1);
}

static void *xmalloc(size_t n) {
  void *p = malloc(n);
  if (!p) {
    fprintf(stderr, "ae_bench_core: out of memory (%zu bytes)\n", n);
    exit(1);
  }
  return p;
}

/* ------------------------------------------------------ the memory floor */

typedef struct floor_job {
  const float *rgb;
  uint32_t *out;
  size_t begin, end; /* pixel range */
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

/* One pass over n pixels with `threads` threads (the calling thread takes
   the first share). Returns the wall time in seconds. If out is NULL, a fresh
   buffer is allocated (and freed) inside the timed region. */
static double floor_pass(const float *rgb, uint32_t *out, size_t n, uint32_t threads) {
  enum { MAX_T = 256 };
  if (threads < 1) threads = 1;
  if (threads > MAX_T) threads = MAX_T;
  pthread_t tid[MAX_T];
  floor_job job[MAX_T];
  double t0 = now_seconds();
  uint32_t *buf = out ? out : (uint32_t *)malloc(n * sizeof(uint32_t));
  if (!buf) {
    fprintf(stderr, "ae_bench_core: out of memory in the floor pass\n");
    exit(1);
  }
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
  /* Threads that could not start: their share runs here. */
  floor_range(rgb, buf, job[0].begin, job[0].end);
  for (uint32_t t = started; t < threads; ++t) floor_range(rgb, buf, job[t].begin, job[t].end);
  for (uint32_t t = 1; t < started; ++t) pthread_join(tid[t], NULL);
  /* Keep the stores observable. */
  volatile uint32_t sink = buf[n / 2];
  (void)sink;
  if (!out) free(buf);
  return now_seconds() - t0;
}

/* ------------------------------------------------------------------ main */

typedef struct map_size {
  uint32_t w, h;
} map_size;

static int parse_sizes(const char *s, map_size *sizes, int *count) {
  int n = 0;
  while (*s) {
    char *end = NULL;
    unsigned long w = strtoul(s, &end, 10);
    if (end == s || (*end != 'x' && *end != 'X')) return 0;
    s = end + 1;
    unsigned long h = strtoul(s, &end, 10);
    if (end == s || w == 0 || h == 0 || w > AE_MAX_MAP_DIMENSION || h > AE_MAX_MAP_DIMENSION)
      return 0;
    if (n == MAX_SIZES) return 0;
    sizes[n].w = (uint32_t)w;
    sizes[n].h = (uint32_t)h;
    ++n;
    s = end;
    if (*s == ',') ++s;
    else if (*s) return 0;
  }
  *count = n;
  return n > 0;
}

static void usage(FILE *f) {
  fprintf(f,
          "usage: ae_bench_core [--sizes WxH[,WxH...]] [--quick] [--repeat N] [--threads N]\n"
          "                     [--json [PATH]]\n"
          "  --sizes    map sizes (default 2048x1024,8192x4096,15000x7500)\n"
          "  --quick    only the first two sizes\n"
          "  --repeat   repetitions per figure, medians reported (default 5)\n"
          "  --threads  build threads (default 0 = all online cores)\n"
          "  --json     write the figures as one JSON object to stdout or PATH\n");
}

int main(int argc, char **argv) {
  map_size sizes[MAX_SIZES] = {{2048, 1024}, {8192, 4096}, {15000, 7500}};
  int nsizes = 3, quick = 0, repeat = 5;
  uint32_t threads_opt = 0;
  const char *json_path = NULL;

  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i];
    const char *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage(stdout);
      return 0;
    } else if (!strcmp(a, "--quick")) {
      quick = 1;
    } else if (!strcmp(a, "--sizes") && v) {
      if (!parse_sizes(v, sizes, &nsizes)) {
        fprintf(stderr, "ae_bench_core: bad --sizes '%s'\n", v);
        return 2;
      }
      ++i;
    } else if (!strcmp(a, "--repeat") && v) {
      repeat = atoi(v);
      if (repeat < 1 || repeat > 1000) {
        fprintf(stderr, "ae_bench_core: bad --repeat '%s'\n", v);
        return 2;
      }
      ++i;
    } else if (!strcmp(a, "--threads") && v) {
      int t = atoi(v);
      if (t < 0 || t > 256) {
        fprintf(stderr, "ae_bench_core: bad --threads '%s'\n", v);
        return 2;
      }
      threads_opt = (uint32_t)t;
      ++i;
    } else if (!strcmp(a, "--json")) {
      /* --json: JSON on stdout instead of the text lines;
         --json PATH: text lines on stdout and JSON into PATH. */
      if (v && v[0] != '-') {
        json_path = v;
        ++i;
      } else {
        g_json = 1;
      }
    } else {
      fprintf(stderr, "ae_bench_core: bad argument '%s'\n", a);
      usage(stderr);
      return 2;
    }
  }
  if (quick && nsizes > 2) nsizes = 2;

  long online = sysconf(_SC_NPROCESSORS_ONLN);
  if (online < 1) online = 1;
  uint32_t threads = threads_opt ? threads_opt : (uint32_t)online;

  fig_sized_text("library_version", NULL, ae_version_string());
  fig_sized("online_cores", NULL, (double)online, 0);
  fig_sized("build_threads", NULL, (double)threads, 0);
  fig_sized("repeat", NULL, (double)repeat, 0);
  fig_sized("samples_per_repeat", NULL, (double)SAMPLE_COUNT, 0);
  fig_sized("target_build_over_floor_15000x7500", NULL, TARGET_BUILD_OVER_FLOOR, 2);
  fig_sized_text("target_table_bytes_per_px", NULL, "4 + O(tiles)");

  double *times = (double *)xmalloc((size_t)repeat * sizeof(double));
  double *times2 = (double *)xmalloc((size_t)repeat * sizeof(double));
  static char names[MAX_SIZES][32];
  int hwm_resettable = 1;

  for (int si = 0; si < nsizes; ++si) {
    uint32_t w = sizes[si].w, h = sizes[si].h;
    char *tag = names[si];
    snprintf(tag, sizeof names[si], "%ux%u", w, h);
    size_t npx = (size_t)w * h;
    if (!reset_peak_rss()) hwm_resettable = 0;

    /* ---- map ---- */
    double t0 = now_seconds();
    float *rgb = aet_make_sun_sky(w, h, 1e5, 0.5, 1.0, 0.0);
    if (!rgb) {
      fprintf(stderr, "ae_bench_core: cannot make a %s map\n", tag);
      return 1;
    }
    double t_make = now_seconds() - t0;
    ae_image_view view;
    memset(&view, 0, sizeof view);
    view.pixels = rgb;
    view.width = w;
    view.height = h;
    view.channels = 3;
    ae_envmap *map = NULL;
    t0 = now_seconds();
    ae_status st = ae_envmap_create(&view, NULL, &map);
    double t_envmap = now_seconds() - t0;
    if (st != AE_SUCCESS) die_status("ae_envmap_create", st);
    ae_envmap_info minfo;
    if ((st = ae_envmap_get_info(map, &minfo)) != AE_SUCCESS) die_status("ae_envmap_get_info", st);
    fig_sized("make_map_ms", tag, t_make * 1e3, 1);
    fig_sized("envmap_create_ms", tag, t_envmap * 1e3, 1);

    ae_sampler_config cfg, cfg1;
    ae_sampler_config_init(&cfg);
    cfg.num_threads = threads_opt;
    ae_sampler_config_init(&cfg1);
    cfg1.num_threads = 1;

    /* ---- build vs floor, interleaved so both see the same machine state ---- */
    double *b_all = (double *)xmalloc((size_t)repeat * sizeof(double));
    double *b_one = (double *)xmalloc((size_t)repeat * sizeof(double));
    double *b_int = (double *)xmalloc((size_t)repeat * sizeof(double));
    double *f_all = (double *)xmalloc((size_t)repeat * sizeof(double));
    double *f_one = (double *)xmalloc((size_t)repeat * sizeof(double));
    double *f_warm = (double *)xmalloc((size_t)repeat * sizeof(double));
    double build_extra_mib = -1.0, rss_before_build = -1.0, hwm_build = -1.0;
    ae_sampler_info sinfo;
    memset(&sinfo, 0, sizeof sinfo);
    uint32_t *warm = (uint32_t *)xmalloc(npx * sizeof(uint32_t));
    memset(warm, 0, npx * sizeof(uint32_t));

    for (int r = 0; r < repeat; ++r) {
      ae_sampler *s = NULL;
      if (r == 0) {
        rss_before_build = proc_status_mib("VmRSS");
        if (!reset_peak_rss()) hwm_resettable = 0;
      }
      t0 = now_seconds();
      st = ae_sampler_create(map, &cfg, &s);
      b_all[r] = now_seconds() - t0;
      if (st != AE_SUCCESS) die_status("ae_sampler_create", st);
      if (r == 0) {
        hwm_build = proc_status_mib("VmHWM");
        if (hwm_resettable && hwm_build >= 0 && rss_before_build >= 0)
          build_extra_mib = hwm_build - rss_before_build;
      }
      if ((st = ae_sampler_get_info(s, &sinfo)) != AE_SUCCESS) die_status("ae_sampler_get_info", st);
      b_int[r] = sinfo.build_seconds;
      ae_sampler_release(s);

      f_all[r] = floor_pass(rgb, NULL, npx, threads);
      f_one[r] = floor_pass(rgb, NULL, npx, 1);
      f_warm[r] = floor_pass(rgb, warm, npx, threads);

      s = NULL;
      t0 = now_seconds();
      st = ae_sampler_create(map, &cfg1, &s);
      b_one[r] = now_seconds() - t0;
      if (st != AE_SUCCESS) die_status("ae_sampler_create (1 thread)", st);
      ae_sampler_release(s);
    }
    free(warm);
    double build_ms = median(b_all, repeat) * 1e3;
    double build_1t_ms = median(b_one, repeat) * 1e3;
    double build_int_ms = median(b_int, repeat) * 1e3;
    double floor_ms = median(f_all, repeat) * 1e3;
    double floor_1t_ms = median(f_one, repeat) * 1e3;
    double floor_warm_ms = median(f_warm, repeat) * 1e3;
    fig_sized("build_ms", tag, build_ms, 1);
    fig_sized("build_reported_ms", tag, build_int_ms, 1);
    fig_sized("build_1t_ms", tag, build_1t_ms, 1);
    fig_sized("floor_ms", tag, floor_ms, 1);
    fig_sized("floor_1t_ms", tag, floor_1t_ms, 1);
    fig_sized("floor_warm_ms", tag, floor_warm_ms, 1);
    fig_sized("build_over_floor", tag, build_ms / floor_ms, 2);
    fig_sized("build_1t_over_floor_1t", tag, build_1t_ms / floor_1t_ms, 2);
    fig_sized("build_over_floor_warm", tag, build_ms / floor_warm_ms, 2);
    fig_sized("build_mpix_per_s", tag, (double)npx / (build_ms * 1e-3) * 1e-6, 1);
    if (w == 15000 && h == 7500)
      fig_sized_text("build_target_met", tag, build_ms / floor_ms <= TARGET_BUILD_OVER_FLOOR ? "yes" : "no");
    free(b_all);
    free(b_one);
    free(b_int);
    free(f_all);
    free(f_one);
    free(f_warm);

    /* The generated image is no longer needed: only the library's copy stays. */
    free(rgb);
    rgb = NULL;

    /* ---- the sampler used for the throughput figures ---- */
    ae_sampler *sampler = NULL;
    if ((st = ae_sampler_create(map, &cfg, &sampler)) != AE_SUCCESS) die_status("ae_sampler_create", st);
    if ((st = ae_sampler_get_info(sampler, &sinfo)) != AE_SUCCESS) die_status("ae_sampler_get_info", st);
    fig_sized("tiles", tag, (double)sinfo.tile_rows * sinfo.tile_cols, 0);
    fig_sized("tiles_with_energy", tag, (double)sinfo.tiles_with_energy, 0);
    fig_sized("table_bytes", tag, (double)sinfo.table_bytes, 0);
    fig_sized("table_bytes_per_px", tag, (double)sinfo.table_bytes / (double)npx, 4);
    fig_sized("sampler_bytes_per_px", tag, (double)sinfo.bytes / (double)npx, 4);
    fig_sized("envmap_bytes_per_px", tag, (double)minfo.bytes / (double)npx, 4);
    {
      /* 4 B/px plus a generous O(tiles) allowance: 4 KiB per tile. */
      double allowance = 4096.0 * (double)sinfo.tile_rows * sinfo.tile_cols;
      fig_sized_text("table_target_met", tag,
               (double)sinfo.table_bytes <= TARGET_TABLE_BYTES_PER_PX * (double)npx + allowance
                   ? "yes" : "no");
    }

    float *u = (float *)xmalloc((size_t)SAMPLE_COUNT * 2 * sizeof(float));
    float *dirs = (float *)xmalloc((size_t)SAMPLE_COUNT * 3 * sizeof(float));
    float *pdfs = (float *)xmalloc((size_t)SAMPLE_COUNT * sizeof(float));
    aet_rng rng;
    aet_rng_seed(&rng, 0xAE5EEDull + si);
    for (size_t i = 0; i < (size_t)SAMPLE_COUNT * 2; ++i) u[i] = aet_rng_float(&rng);
    uint64_t pdf_mismatch = 0;
    double sink = 0.0;
    for (int r = 0; r < repeat; ++r) {
      t0 = now_seconds();
      for (uint32_t i = 0; i < SAMPLE_COUNT; ++i) {
        ae_sample smp;
        st = ae_sampler_sample(sampler, u + 2 * i, &smp);
        if (st != AE_SUCCESS) die_status("ae_sampler_sample", st);
        memcpy(dirs + 3 * i, smp.direction, sizeof smp.direction);
        pdfs[i] = smp.pdf;
      }
      times[r] = now_seconds() - t0;
      t0 = now_seconds();
      for (uint32_t i = 0; i < SAMPLE_COUNT; ++i) {
        float p = 0.0f;
        st = ae_sampler_pdf(sampler, dirs + 3 * i, &p);
        if (st != AE_SUCCESS) die_status("ae_sampler_pdf", st);
        sink += p;
        if (r == 0 && p != pdfs[i]) ++pdf_mismatch;
      }
      times2[r] = now_seconds() - t0;
    }
    fig_sized("sample_mps", tag, SAMPLE_COUNT / median(times, repeat) * 1e-6, 2);
    fig_sized("pdf_mps", tag, SAMPLE_COUNT / median(times2, repeat) * 1e-6, 2);
    fig_sized("pdf_mismatches", tag, (double)pdf_mismatch, 0);
    if (sink < 0.0) fprintf(stderr, "impossible\n");
    free(u);
    free(dirs);
    free(pdfs);

    fig_sized("peak_rss_mib", tag, proc_status_mib("VmHWM"), 1);
    fig_sized("ru_maxrss_mib", tag, ru_maxrss_mib(), 1);
    fig_sized("rss_before_build_mib", tag, rss_before_build, 1);
    fig_sized("build_rss_growth_mib", tag, build_extra_mib, 1);
    fig_sized("build_overhead_mib", tag,
            build_extra_mib >= 0.0 ? build_extra_mib - (double)sinfo.bytes / 1048576.0 : -1.0, 1);
    ae_sampler_release(sampler);
    ae_envmap_release(map);
  }
  fig_sized("ru_maxrss_mib", NULL, ru_maxrss_mib(), 1);
  fig_sized_text("vmhwm_per_size", NULL, hwm_resettable ? "reset before each size" : "process lifetime peak");
  free(times);
  free(times2);

  if (g_json || json_path) {
    FILE *out = stdout;
    if (json_path) {
      out = fopen(json_path, "w");
      if (!out) {
        fprintf(stderr, "ae_bench_core: cannot write %s: %s\n", json_path, strerror(errno));
        return 1;
      }
    }
    write_json(out);
    if (out != stdout) fclose(out);
  }
  return 0;
}
