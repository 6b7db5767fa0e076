/* Tiny assertion / reporting helpers shared by the C test programs.

   Every check counts as one pass or one failure; a program ends with
   `return tu_finish();`, which prints the closing line "N passed, M failed"
   and returns non-zero when anything failed. Failure messages go to stdout
   (first TU_MAX_REPORTED in full, the rest only counted), so that ctest's
   output shows them in order with the informational lines.

   Also: status-check macros, a reference implementation of envmap.h's cell
   mapping, and the chi-square survival function used by the statistical tests
   (regularized upper incomplete gamma function, Numerical Recipes style). */
#ifndef AE_TEST_UTIL_H
#define AE_TEST_UTIL_H

#include <adaptenv/adaptenv.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define TU_PI 3.14159265358979323846
#define TU_MAX_REPORTED 40

static int tu_passed = 0;
static int tu_failed = 0;

static inline void tu_report_failure(const char *file, int line, const char *expr,
                                     const char *fmt, ...)
#if defined(__GNUC__) || defined(__clang__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

static inline void tu_report_failure(const char *file, int line, const char *expr,
                                     const char *fmt, ...) {
  tu_failed++;
  if (tu_failed > TU_MAX_REPORTED) {
    if (tu_failed == TU_MAX_REPORTED + 1) printf("  (further failures are only counted)\n");
    return;
  }
  printf("FAIL %s:%d: %s", file, line, expr);
  if (fmt && fmt[0]) {
    va_list ap;
    va_start(ap, fmt);
    printf(" -- ");
    vprintf(fmt, ap);
    va_end(ap);
  }
  printf("\n");
  fflush(stdout);
}

/* TU_CHECK(cond, "format", args...): one pass or one failure. */
#define TU_CHECK(cond, ...)                                                  \
  do {                                                                       \
    if (cond)                                                                \
      tu_passed++;                                                           \
    else                                                                     \
      tu_report_failure(__FILE__, __LINE__, #cond, __VA_ARGS__);             \
  } while (0)

/* Expects `call` to return `expected`. */
#define TU_STATUS(call, expected)                                            \
  do {                                                                       \
    ae_status tu_st_ = (call);                                               \
    ae_status tu_ex_ = (expected);                                           \
    if (tu_st_ == tu_ex_)                                                    \
      tu_passed++;                                                           \
    else                                                                     \
      tu_report_failure(__FILE__, __LINE__, #call, "got %s, expected %s (%s)", \
                        ae_status_string(tu_st_), ae_status_string(tu_ex_),  \
                        ae_last_error_message());                            \
  } while (0)

#define TU_OK(call) TU_STATUS(call, AE_SUCCESS)

/* Like TU_OK but evaluates to 1 on success, for `if (!TU_OK_IF(...)) return;`. */
static inline int tu_ok_if_impl(ae_status st, const char *file, int line, const char *expr) {
  if (st == AE_SUCCESS) {
    tu_passed++;
    return 1;
  }
  tu_report_failure(file, line, expr, "got %s (%s)", ae_status_string(st),
                    ae_last_error_message());
  return 0;
}
#define TU_OK_IF(call) tu_ok_if_impl((call), __FILE__, __LINE__, #call)

static inline void tu_info(const char *fmt, ...)
#if defined(__GNUC__) || defined(__clang__)
    __attribute__((format(printf, 1, 2)))
#endif
    ;
static inline void tu_info(const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  printf("  ");
  vprintf(fmt, ap);
  va_end(ap);
  printf("\n");
  fflush(stdout);
}

static inline int tu_finish(void) {
  printf("%d passed, %d failed\n", tu_passed, tu_failed);
  fflush(stdout);
  return tu_failed ? 1 : 0;
}

static inline double tu_rel_err(double a, double b) {
  double d = fabs(a - b);
  double m = fmax(fabs(a), fabs(b));
  return m > 0 ? d / m : 0.0;
}

static inline int tu_same_float(float a, float b) { return memcmp(&a, &b, sizeof a) == 0; }

/* ---- reference cell mapping (envmap.h, computed in double) ----

   Map-space direction d (need not be unit). Returns the continuous map
   coordinates u in [0, 1], v in [0, 1] and the pixel. Uses
   theta = atan2(hypot(x, z), y), which equals acos(y / |d|) but keeps its
   precision near the poles. */
static inline void tu_ref_uv(const double d[3], double *u, double *v) {
  double phi = atan2(d[0], d[2]);
  double theta = atan2(hypot(d[0], d[2]), d[1]);
  *u = 0.5 - phi / (2.0 * TU_PI);
  *v = theta / TU_PI;
}

static inline void tu_ref_pixel(const double d[3], uint32_t w, uint32_t h, uint32_t *x,
                                uint32_t *y) {
  double u, v;
  tu_ref_uv(d, &u, &v);
  double fx = floor(u * w), fy = floor(v * h);
  /* The seam (u = 0 or u = 1) belongs to column 0; poles to rows 0 and H-1. */
  if (fx >= (double)w || fx < 0) fx = 0;
  if (fy >= (double)h) fy = h - 1;
  if (fy < 0) fy = 0;
  *x = (uint32_t)fx;
  *y = (uint32_t)fy;
}

/* map = R * world, R row-major 3x3; R == NULL means identity. */
static inline void tu_apply_rot(const float *r, const float in[3], double out[3]) {
  if (!r) {
    out[0] = in[0];
    out[1] = in[1];
    out[2] = in[2];
    return;
  }
  for (int i = 0; i < 3; i++)
    out[i] = (double)r[3 * i] * in[0] + (double)r[3 * i + 1] * in[1] + (double)r[3 * i + 2] * in[2];
}

/* Exact solid angle of a row, numerically stable form of
   (2 pi / W) (cos(pi y / H) - cos(pi (y + 1) / H)). */
static inline double tu_row_omega(uint32_t y, uint32_t w, uint32_t h) {
  double a = TU_PI * (2.0 * y + 1.0) / (2.0 * h);
  double b = TU_PI / (2.0 * h);
  return (2.0 * TU_PI / w) * 2.0 * sin(a) * sin(b);
}

/* Tile boundaries (sampler.h): floor(k * n / count). */
static inline uint32_t tu_tile_edge(uint32_t k, uint32_t n, uint32_t count) {
  return (uint32_t)(((uint64_t)k * n) / count);
}
/* Index of the tile (along one axis) containing coordinate p. */
static inline uint32_t tu_tile_of(uint32_t p, uint32_t n, uint32_t count) {
  uint32_t k = (uint32_t)(((uint64_t)p * count) / n);
  while (k + 1 < count && tu_tile_edge(k + 1, n, count) <= p) k++;
  while (k > 0 && tu_tile_edge(k, n, count) > p) k--;
  return k;
}

static inline double tu_luminance(const float rgb[3]) {
  return 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2];
}

/* ---- chi-square ---- */

/* Regularized upper incomplete gamma Q(a, x). */
static inline double tu_gamma_q(double a, double x) {
  if (x <= 0) return 1.0;
  double gln = lgamma(a);
  if (x < a + 1.0) {
    /* series for P(a, x) */
    double ap = a, sum = 1.0 / a, del = sum;
    for (int n = 0; n < 10000000; n++) {
      ap += 1.0;
      del *= x / ap;
      sum += del;
      if (fabs(del) < fabs(sum) * 1e-15) break;
    }
    double p = sum * exp(-x + a * log(x) - gln);
    return 1.0 - p;
  } else {
    /* continued fraction (modified Lentz) for Q(a, x) */
    const double fpmin = 1e-300;
    double b = x + 1.0 - a, c = 1.0 / fpmin, d = 1.0 / b, hh = d;
    for (int i = 1; i < 10000000; i++) {
      double an = -i * (i - a);
      b += 2.0;
      d = an * d + b;
      if (fabs(d) < fpmin) d = fpmin;
      c = b + an / c;
      if (fabs(c) < fpmin) c = fpmin;
      d = 1.0 / d;
      double del = d * c;
      hh *= del;
      if (fabs(del - 1.0) < 1e-15) break;
    }
    return exp(-x + a * log(x) - gln) * hh;
  }
}

/* P(chi2_df >= x). */
static inline double tu_chi2_sf(double x, int df) { return tu_gamma_q(0.5 * df, 0.5 * x); }

typedef struct tu_chi2_result {
  double chi2;
  int df;
  double p;
  int bins;            /* bins after merging */
  uint64_t impossible; /* samples in bins of expected probability exactly 0 */
} tu_chi2_result;

/* Pearson chi-square of `observed` counts (n samples in all) against the
   probabilities `prob` (summing to about 1). Bins of probability exactly 0 are
   left out (any sample there is counted in `impossible`); consecutive bins are
   merged, in index order, until each merged bin expects at least
   `min_expected` samples (a trailing remainder joins the last merged bin). */
static inline tu_chi2_result tu_chi2(const double *prob, const uint64_t *observed, size_t nbins,
                                     uint64_t n, double min_expected) {
  tu_chi2_result r = {0, 0, 1.0, 0, 0};
  double psum = 0;
  for (size_t i = 0; i < nbins; i++) psum += prob[i];
  double acc_e = 0, acc_o = 0, last_e = 0, last_o = 0;
  int have_last = 0;
  double chi2 = 0;
  int bins = 0;
  for (size_t i = 0; i < nbins; i++) {
    if (prob[i] == 0.0) {
      r.impossible += observed[i];
      continue;
    }
    acc_e += prob[i] / psum * (double)n;
    acc_o += (double)observed[i];
    if (acc_e >= min_expected) {
      if (have_last) {
        chi2 += (last_o - last_e) * (last_o - last_e) / last_e;
        bins++;
      }
      last_e = acc_e;
      last_o = acc_o;
      have_last = 1;
      acc_e = acc_o = 0;
    }
  }
  if (have_last) {
    last_e += acc_e;
    last_o += acc_o;
    chi2 += (last_o - last_e) * (last_o - last_e) / last_e;
    bins++;
  }
  r.chi2 = chi2;
  r.bins = bins;
  r.df = bins > 1 ? bins - 1 : 0;
  r.p = r.df > 0 ? tu_chi2_sf(chi2, r.df) : 1.0;
  return r;
}

/* Fails when p < TU_CHI2_ALPHA. With fixed seeds each such test either always
   passes or always fails; for a correct sampler the probability that a given
   seed produces a false failure is TU_CHI2_ALPHA per test. */
#define TU_CHI2_ALPHA 1e-6

#endif
