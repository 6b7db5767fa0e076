/* Tests of the pbrt-v4 baseline (pwc2d) the peer benchmark compares against:
   its solid-angle pdf integrates to 1, its samples follow its pixel
   probabilities (chi-square), zero pixels and rows are never drawn, and how
   often pdf(sample direction) differs from the sample's pdf (measured and
   printed; bounded loosely, since pbrt does not promise equality). */
#include "pwc2d.h"
#include "testmaps.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#define PI 3.14159265358979323846

static int g_failures;

#define EXPECT(cond, ...)                                    \
  do {                                                       \
    if (!(cond)) {                                           \
      fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);   \
      fprintf(stderr, __VA_ARGS__);                          \
      fprintf(stderr, "\n");                                 \
      ++g_failures;                                          \
    }                                                        \
  } while (0)

/* Pixel of a direction in adaptenv's lat-long frame, in double. */
static void dir_to_pixel(const float d[3], uint32_t w, uint32_t h, uint32_t *x, uint32_t *y) {
  double u = 0.5 - atan2((double)d[0], (double)d[2]) / (2 * PI);
  u -= floor(u);
  double c = d[1] > 1 ? 1 : (d[1] < -1 ? -1 : (double)d[1]);
  double v = acos(c) / PI;
  double fx = floor(u * w), fy = floor(v * h);
  *x = fx >= w ? w - 1 : (uint32_t)fx;
  *y = fy >= h ? h - 1 : (uint32_t)fy;
}

/* Midpoint rule over a (phi, theta) grid of the sphere, d omega = sin theta
   d theta d phi (the pdf's 1 / sin theta is then integrated without the
   pole's singularity). */
static double sphere_integral(const pwc2d *d, uint32_t nphi, uint32_t ntheta) {
  double sum = 0.0;
  for (uint32_t j = 0; j < ntheta; ++j) {
    double theta = PI * (j + 0.5) / ntheta, s = sin(theta), row = 0.0;
    for (uint32_t i = 0; i < nphi; ++i) {
      double phi = 2 * PI * (i + 0.5) / nphi;
      float dir[3] = {(float)(s * cos(phi)), (float)cos(theta), (float)(s * sin(phi))};
      row += pwc2d_pdf_direction(d, dir);
    }
    sum += row * s;
  }
  return sum * (PI / ntheta) * (2 * PI / nphi);
}

/* Upper-tail z score of a chi-square statistic (Wilson-Hilferty). */
static double chi2_z(double x, double k) {
  double a = 2.0 / (9.0 * k);
  return (cbrt(x / k) - (1.0 - a)) / sqrt(a);
}

static void check_map(const char *name, const float *rgb, uint32_t w, uint32_t h, uint32_t n) {
  pwc2d d;
  EXPECT(pwc2d_latlong_create(&d, rgb, w, h) == 0, "%s: create", name);
  double integral = sphere_integral(&d, 2048, 1024);
  printf("%s: pdf integral over the sphere %.6f\n", name, integral);
  EXPECT(fabs(integral - 1.0) < 2e-3, "%s: pdf integrates to %.6f", name, integral);

  double total = 0.0;
  for (size_t i = 0; i < (size_t)w * h; ++i) total += d.func[i];
  uint64_t *count = (uint64_t *)calloc((size_t)w * h, sizeof(uint64_t));
  aet_rng rng;
  aet_rng_seed(&rng, 12345);
  uint64_t mismatch = 0, unequal = 0, offset_differs = 0, zero_hits = 0, map_pdf_unequal = 0;
  for (uint32_t s = 0; s < n; ++s) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    float dir[3], pdf, uv[2], map_pdf;
    uint32_t ox, oy, px, py;
    pwc2d_sample(&d, u, uv, &map_pdf, &ox, &oy);
    pwc2d_sample_direction(&d, u, dir, &pdf);
    if (pwc2d_pdf(&d, uv) != map_pdf) ++map_pdf_unequal;
    double len = sqrt((double)dir[0] * dir[0] + (double)dir[1] * dir[1] + (double)dir[2] * dir[2]);
    EXPECT(fabs(len - 1.0) < 1e-5, "%s: |dir| = %.8f", name, len);
    dir_to_pixel(dir, w, h, &px, &py);
    if (px != ox || py != oy) ++offset_differs;
    if (d.func[(size_t)oy * w + ox] <= 0) ++zero_hits;
    ++count[(size_t)oy * w + ox];
    float back = pwc2d_pdf_direction(&d, dir);
    if (back != pdf) ++unequal;
    if (!(fabsf(back - pdf) <= 1e-3f * pdf)) ++mismatch;
  }
  double chi2 = 0.0;
  uint32_t cells = 0;
  for (size_t i = 0; i < (size_t)w * h; ++i) {
    double e = (double)n * d.func[i] / total;
    if (e <= 0) continue;
    double diff = (double)count[i] - e;
    chi2 += diff * diff / e;
    ++cells;
  }
  double z = chi2_z(chi2, cells - 1);
  printf("%s: chi2 %.1f over %u cells (z %.2f); per million samples: pdf(dir) off by > 1e-3 "
         "relative %.1f, not bit-equal %.1f, direction's pixel not the sampled one %.1f, "
         "map pdf at the point not the sample's (float products) %.1f\n",
         name, chi2, cells, z, 1e6 * mismatch / n, 1e6 * unequal / n, 1e6 * offset_differs / n,
         1e6 * map_pdf_unequal / n);
  EXPECT(z < 4.5, "%s: chi-square z %.2f", name, z);
  EXPECT(zero_hits == 0, "%s: %llu samples in zero pixels", name, (unsigned long long)zero_hits);
  EXPECT(mismatch < n / 100, "%s: %llu pdf mismatches", name, (unsigned long long)mismatch);
  free(count);
  pwc2d_release(&d);
}

static void check_edges(void) {
  /* Rows 0 and 3 and column 2 zero: u = 0 skips to the first positive pixel,
     and the largest float below 1 picks the last positive one (its point may
     round to 1, as in pbrt). */
  enum { W = 6, H = 4 };
  float f[W * H];
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) f[y * W + x] = (y == 0 || y == 3 || x == 2) ? 0.0f : 1.0f + x + y;
  pwc2d d;
  EXPECT(pwc2d_init(&d, f, W, H) == 0, "edges: init");
  float uv[2], pdf;
  uint32_t x, y;
  const float u0[2] = {0.0f, 0.0f};
  pwc2d_sample(&d, u0, uv, &pdf, &x, &y);
  EXPECT(x == 0 && y == 1 && pdf > 0, "edges: u = 0 gives (%u, %u) pdf %g", x, y, pdf);
  const float u1[2] = {0x1.fffffep-1f, 0x1.fffffep-1f};
  pwc2d_sample(&d, u1, uv, &pdf, &x, &y);
  EXPECT(x == W - 1 && y == 2 && pdf > 0 && uv[0] <= 1.0f && uv[1] <= 1.0f,
         "edges: u -> 1 gives (%u, %u) at (%g, %g)", x, y, uv[0], uv[1]);
  aet_rng rng;
  aet_rng_seed(&rng, 3);
  for (int i = 0; i < 100000; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    pwc2d_sample(&d, u, uv, &pdf, &x, &y);
    if (f[y * W + x] <= 0) {
      EXPECT(0, "edges: sample in zero pixel (%u, %u)", x, y);
      break;
    }
  }
  /* pdf over [0, 1]^2 integrates to 1 (piecewise constant: exact cell sum). */
  double s = 0.0;
  for (int yy = 0; yy < H; ++yy)
    for (int xx = 0; xx < W; ++xx) {
      float p[2] = {(xx + 0.5f) / W, (yy + 0.5f) / H};
      s += pwc2d_pdf(&d, p) / (double)(W * H);
    }
  EXPECT(fabs(s - 1.0) < 1e-6, "edges: map pdf sums to %.8f", s);
  pwc2d_release(&d);
  EXPECT(pwc2d_init(&d, f, 0, H) == -1, "edges: zero width accepted");
}

int main(void) {
  check_edges();
  {
    enum { W = 16, H = 8 };
    float *m = aet_make_sun_sky(W, H, 50.0, 0.4, 1.0, 0.0);
    check_map("sun-sky 16x8", m, W, H, 2000000);
    free(m);
  }
  {
    enum { W = 64, H = 32 };
    float *m = aet_make_noise(W, H, 9, 0.1f, 10.0f);
    for (int x = 0; x < W; ++x) /* a black band: never sampled */
      for (int y = 10; y < 14; ++y) m[3 * (y * W + x)] = m[3 * (y * W + x) + 1] = m[3 * (y * W + x) + 2] = 0.0f;
    check_map("noise 64x32 with a black band", m, W, H, 4000000);
    free(m);
  }
  if (g_failures) {
    fprintf(stderr, "%d failure(s)\n", g_failures);
    return 1;
  }
  printf("all pwc2d tests passed\n");
  return 0;
}
