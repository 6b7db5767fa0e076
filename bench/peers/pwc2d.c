/* pwc2d: pbrt-v4's PiecewiseConstant1D / 2D and pbrt's lat-long light's
   Sample_Li / Pdf_Li, in C with the same float expressions in the same order
   (see pwc2d.h). Comments name the pbrt function each part mirrors. */
#include "pwc2d.h"

#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

/* pbrt's Float constants (float). */
#define PBRT_PI 3.14159265358979323846f
#define PBRT_INV_PI 0.31830988618379067154f
#define PBRT_INV_2PI 0.15915494309189533577f

/* pbrt's domain of both 1D distributions and of the 2D one: [0, 1]. Kept as
   data, as pbrt keeps min / max and the Bounds2f, so the Lerp and Offset
   arithmetic is the same (bit-identical either way). */
static const float k_min = 0.0f, k_max = 1.0f;

/* FindInterval(sz, [&](i) { return cdf[i] <= u; }): the last index i in
   [0, sz - 2] with cdf[i] <= u. */
static inline size_t find_interval(const float *cdf, size_t sz, float u) {
  ptrdiff_t size = (ptrdiff_t)sz - 2, first = 1;
  while (size > 0) {
    size_t half = (size_t)size >> 1, middle = (size_t)first + half;
    int pred = cdf[middle] <= u;
    first = pred ? (ptrdiff_t)middle + 1 : first;
    size = pred ? size - (ptrdiff_t)(half + 1) : (ptrdiff_t)half;
  }
  ptrdiff_t r = first - 1;
  ptrdiff_t hi = (ptrdiff_t)sz - 2;
  return (size_t)(r < 0 ? 0 : (r > hi ? hi : r));
}

/* PiecewiseConstant1D's constructor over func[0..n) (already |f|); writes
   cdf[0..n] and returns funcInt. */
static float build_1d(const float *func, size_t n, float *cdf) {
  cdf[0] = 0;
  for (size_t i = 1; i < n + 1; ++i) cdf[i] = cdf[i - 1] + func[i - 1] * (k_max - k_min) / (float)n;
  float func_int = cdf[n];
  if (func_int == 0)
    for (size_t i = 1; i < n + 1; ++i) cdf[i] = (float)i / (float)n;
  else
    for (size_t i = 1; i < n + 1; ++i) cdf[i] /= func_int;
  return func_int;
}

/* PiecewiseConstant1D::Sample. */
static inline float sample_1d(const float *func, const float *cdf, size_t n, float func_int,
                              float u, float *pdf, size_t *offset) {
  size_t o = find_interval(cdf, n + 1, u);
  *offset = o;
  float du = u - cdf[o];
  if (cdf[o + 1] - cdf[o] > 0) du /= cdf[o + 1] - cdf[o];
  *pdf = (func_int > 0) ? func[o] / func_int : 0;
  float t = ((float)(int)o + du) / (float)n;
  return (1 - t) * k_min + t * k_max; /* Lerp(t, min, max) */
}

int pwc2d_init(pwc2d *d, const float *func, uint32_t nu, uint32_t nv) {
  memset(d, 0, sizeof *d);
  if (nu == 0 || nv == 0 || nu > (1u << 30) || nv > (1u << 30)) return -1;
  size_t n = (size_t)nu * nv;
  d->nu = nu;
  d->nv = nv;
  d->func = (float *)malloc(n * sizeof(float));
  d->cdf = (float *)malloc((n + nv) * sizeof(float));
  d->row_integral = (float *)malloc((size_t)nv * sizeof(float));
  d->marg_func = (float *)malloc((size_t)nv * sizeof(float));
  d->marg_cdf = (float *)malloc(((size_t)nv + 1) * sizeof(float));
  if (!d->func || !d->cdf || !d->row_integral || !d->marg_func || !d->marg_cdf) {
    pwc2d_release(d);
    return -1;
  }
  for (size_t i = 0; i < n; ++i) d->func[i] = fabsf(func[i]);
  /* pConditionalV: one 1D distribution per row. */
  for (uint32_t v = 0; v < nv; ++v)
    d->row_integral[v] = build_1d(d->func + (size_t)v * nu, nu, d->cdf + (size_t)v * (nu + 1));
  /* pMarginal over the rows' integrals. */
  for (uint32_t v = 0; v < nv; ++v) d->marg_func[v] = fabsf(d->row_integral[v]);
  d->marg_integral = build_1d(d->marg_func, nv, d->marg_cdf);
  return 0;
}

int pwc2d_latlong_create(pwc2d *d, const float *rgb, uint32_t width, uint32_t height) {
  memset(d, 0, sizeof *d);
  if (width == 0 || height == 0) return -1;
  size_t n = (size_t)width * height;
  float *img = (float *)malloc(n * sizeof(float));
  if (!img) return -1;
  for (uint32_t v = 0; v < height; ++v) {
    float sin_theta = sinf(PBRT_PI * ((float)v + .5f) / (float)height);
    const float *row = rgb + (size_t)v * width * 3;
    float *out = img + (size_t)v * width;
    for (uint32_t u = 0; u < width; ++u) {
      float y = 0.2126f * row[3 * u] + 0.7152f * row[3 * u + 1] + 0.0722f * row[3 * u + 2];
      out[u] = y * sin_theta;
    }
  }
  int rc = pwc2d_init(d, img, width, height);
  free(img);
  return rc;
}

void pwc2d_release(pwc2d *d) {
  if (!d) return;
  free(d->func);
  free(d->cdf);
  free(d->row_integral);
  free(d->marg_func);
  free(d->marg_cdf);
  memset(d, 0, sizeof *d);
}

void pwc2d_sample(const pwc2d *d, const float u[2], float out_uv[2], float *out_pdf,
                  uint32_t *out_x, uint32_t *out_y) {
  float pdfs[2];
  size_t ox, oy;
  float d1 = sample_1d(d->marg_func, d->marg_cdf, d->nv, d->marg_integral, u[1], &pdfs[1], &oy);
  const size_t nu = d->nu;
  float d0 = sample_1d(d->func + oy * nu, d->cdf + oy * (nu + 1), nu, d->row_integral[oy], u[0],
                       &pdfs[0], &ox);
  *out_pdf = pdfs[0] * pdfs[1];
  out_uv[0] = d0;
  out_uv[1] = d1;
  if (out_x) *out_x = (uint32_t)ox;
  if (out_y) *out_y = (uint32_t)oy;
}

float pwc2d_pdf(const pwc2d *d, const float uv[2]) {
  /* domain.Offset(p) */
  float p0 = uv[0] - k_min, p1 = uv[1] - k_min;
  if (k_max > k_min) p0 /= k_max - k_min;
  if (k_max > k_min) p1 /= k_max - k_min;
  int iu = (int)(p0 * (float)d->nu);
  int iv = (int)(p1 * (float)d->nv);
  iu = iu < 0 ? 0 : (iu > (int)d->nu - 1 ? (int)d->nu - 1 : iu);
  iv = iv < 0 ? 0 : (iv > (int)d->nv - 1 ? (int)d->nv - 1 : iv);
  return d->func[(size_t)iv * d->nu + (size_t)iu] / d->marg_integral;
}

void pwc2d_sample_direction(const pwc2d *d, const float u[2], float out_dir[3], float *out_pdf) {
  float map_pdf, uv[2];
  pwc2d_sample(d, u, uv, &map_pdf, NULL, NULL);
  float theta = uv[1] * PBRT_PI, phi = uv[0] * 2 * PBRT_PI;
  float cos_theta = cosf(theta), sin_theta = sinf(theta);
  float sin_phi = sinf(phi), cos_phi = cosf(phi);
  /* pbrt's light frame (sin t cos p, sin t sin p, cos t) = (-z, x, y) here. */
  out_dir[0] = sin_theta * sin_phi;
  out_dir[1] = cos_theta;
  out_dir[2] = -(sin_theta * cos_phi);
  float pdf = map_pdf / (2 * PBRT_PI * PBRT_PI * sin_theta);
  if (sin_theta == 0 || map_pdf == 0) pdf = 0;
  *out_pdf = pdf;
}

float pwc2d_pdf_direction(const pwc2d *d, const float dir[3]) {
  float lx = -dir[2], ly = dir[0], lz = dir[1];
  /* SphericalTheta (SafeACos) and SphericalPhi */
  float theta = acosf(lz < -1 ? -1 : (lz > 1 ? 1 : lz));
  float phi = atan2f(ly, lx);
  if (phi < 0) phi += 2 * PBRT_PI;
  float sin_theta = sinf(theta);
  if (sin_theta == 0) return 0;
  float uv[2] = {phi * PBRT_INV_2PI, theta * PBRT_INV_PI};
  return pwc2d_pdf(d, uv) / (2 * PBRT_PI * PBRT_PI * sin_theta);
}

uint64_t pwc2d_bytes(const pwc2d *d) {
  uint64_t n = (uint64_t)d->nu * d->nv;
  return 4 * (n + n + d->nv) + 4 * ((uint64_t)d->nv * 2 + d->nv + 1);
}
