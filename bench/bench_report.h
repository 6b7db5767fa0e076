/* What every benchmark prints: one `name: value` line per figure, or with
   --json one JSON object of the same figures; plus the timing helpers they
   share. Included once per benchmark program. */
#ifndef AE_BENCH_REPORT_H
#define AE_BENCH_REPORT_H

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define AE_BENCH_MAX_FIGURES 512

typedef struct figure {
  char name[96];
  double value;
  const char *text; /* non-NULL: a string figure */
  int decimals;
} figure;

static figure g_fig[AE_BENCH_MAX_FIGURES];
static int g_nfig;
static int g_json; /* 1: JSON to stdout instead of the text lines */

static inline void fig_add(const char *name, double value, int decimals) {
  if (g_nfig >= AE_BENCH_MAX_FIGURES) return;
  figure *f = &g_fig[g_nfig++];
  snprintf(f->name, sizeof f->name, "%s", name);
  f->value = value;
  f->text = NULL;
  f->decimals = decimals;
  if (!g_json) {
    printf("%s: %.*f\n", f->name, decimals, value);
    fflush(stdout);
  }
}

static inline void fig_text(const char *name, const char *text) {
  if (g_nfig >= AE_BENCH_MAX_FIGURES) return;
  figure *f = &g_fig[g_nfig++];
  snprintf(f->name, sizeof f->name, "%s", name);
  f->text = text;
  f->value = 0.0;
  f->decimals = 0;
  if (!g_json) {
    printf("%s: %s\n", f->name, text);
    fflush(stdout);
  }
}

static inline void write_json(FILE *out) {
  fprintf(out, "{\n");
  for (int i = 0; i < g_nfig; ++i) {
    const figure *f = &g_fig[i];
    if (f->text)
      fprintf(out, "  \"%s\": \"%s\"", f->name, f->text);
    else
      fprintf(out, "  \"%s\": %.*f", f->name, f->decimals, f->value);
    fprintf(out, "%s\n", i + 1 < g_nfig ? "," : "");
  }
  fprintf(out, "}\n");
}

static inline double now_seconds(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static inline int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

static inline double median(double *v, int n) {
  qsort(v, (size_t)n, sizeof *v, cmp_double);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

#endif
