/* The direction -> pixel mapping's fast path (polynomial atan2, libm's only
   near a pixel edge or a pole) against the documented cell mapping computed
   here with libm: the same pixel for random directions, directions on and a
   few float ulps around every column and row edge, the seam, the poles and
   the axes, on plain and rotated maps. The batch pdf of every ISA the CPU
   runs gives the single pdf on all those directions (three layouts) (its SIMD paths map
   directions with their own arithmetic and margins). Sampled directions
   land in their pixel (the sampler's in-pixel check runs only near edges
   and poles). */
#include "test_util.h"

#include <float.h>

static uint64_t rng_state = 0x9e3779b97f4a7c15ull;
static double rnd(void) { /* splitmix64 -> [0, 1) */
  uint64_t z = (rng_state += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return (double)(z >> 11) * 0x1p-53;
}

/* The cell mapping of envmap.h, with libm's atan2, on the map-space
   direction the library computes from a world direction (the float matrix
   applied in double, in the library's order). */
static void ref_pixel(const float R[9], int rotated, const float w[3], uint32_t W, uint32_t H,
                      uint32_t *x, uint32_t *y) {
  double d[3];
  for (int i = 0; i < 3; ++i)
    d[i] = rotated ? (double)R[3 * i] * w[0] + (double)R[3 * i + 1] * w[1] +
                         (double)R[3 * i + 2] * w[2]
                   : (double)w[i];
  double phi = atan2(d[0], d[2]);
  double theta = atan2(sqrt(d[0] * d[0] + d[2] * d[2]), d[1]);
  double fx = floor((0.5 - phi / (2.0 * TU_PI)) * W), fy = floor(theta / TU_PI * H);
  uint32_t ix = fx <= 0.0 ? 0u : (uint32_t)fx, iy = fy <= 0.0 ? 0u : (uint32_t)fy;
  *x = ix >= W ? 0u : ix;
  *y = iy >= H ? H - 1 : iy;
}

static ae_envmap *make_map(uint32_t W, uint32_t H, const float *R) {
  float *p = (float *)malloc((size_t)W * H * sizeof(float));
  for (size_t i = 0; i < (size_t)W * H; ++i)
    p[i] = 1.0f + (float)(i % 7);
  ae_image_view v = {p, W, H, 1, 0};
  ae_envmap_options o;
  ae_envmap_options_init(&o);
  if (R)
    memcpy(o.world_to_map, R, sizeof o.world_to_map);
  ae_envmap *m = NULL;
  ae_status st = ae_envmap_create(&v, &o, &m);
  TU_CHECK(st == AE_SUCCESS, "create %ux%u: %s", W, H, ae_last_error_message());
  free(p);
  return m;
}

static uint64_t checked, differing, batch_checked;

/* The directions check_dir saw on the current map, as xyz triples. */
static float *seen;
static size_t nseen, capseen;

static void remember(const float w[3]) {
  if (nseen == capseen) {
    capseen = capseen ? 2 * capseen : 1u << 16;
    seen = (float *)realloc(seen, sizeof(float) * 3 * capseen);
    TU_CHECK(seen != NULL, "out of memory");
    if (!seen)
      exit(1);
  }
  memcpy(seen + 3 * nseen++, w, sizeof(float) * 3);
}

/* ae_sampler_pdf_batch on every ISA, triples and separate arrays, against
   ae_sampler_pdf, on the directions seen. */
static void check_batch(const ae_envmap *m, uint32_t W, uint32_t H, int rotated) {
  ae_sampler *s = NULL;
  TU_STATUS(ae_sampler_create(m, NULL, &s), AE_SUCCESS);
  if (!s)
    return;
  const size_t n = nseen;
  float *ref = (float *)malloc(sizeof(float) * n), *got = (float *)malloc(sizeof(float) * n);
  float *soa = (float *)malloc(sizeof(float) * 3 * n), *rec = (float *)malloc(sizeof(float) * 7 * n);
  TU_CHECK(ref && got && soa && rec, "out of memory");
  if (!ref || !got || !soa || !rec)
    exit(1);
  for (size_t i = 0; i < n; ++i) {
    ae_sampler_pdf(s, seen + 3 * i, ref + i);
    for (int c = 0; c < 3; ++c) {
      soa[c * n + i] = seen[3 * i + c];
      rec[7 * i + c] = seen[3 * i + c];
    }
  }
  static const ae_isa isas[] = {AE_ISA_SCALAR, AE_ISA_AVX2, AE_ISA_AVX512};
  for (size_t k = 0; k < sizeof isas / sizeof isas[0]; ++k) {
    if (!ae_isa_supported(isas[k]))
      continue;
    ae_batch_options o;
    ae_batch_options_init(&o);
    o.isa = isas[k];
    /* separate arrays, xyz triples, records of 7 floats (ae_sample's) */
    for (int layout = 0; layout < 3; ++layout) {
      const ae_batch_directions d =
          layout == 0   ? (ae_batch_directions){soa, soa + n, soa + 2 * n, 1}
          : layout == 1 ? (ae_batch_directions){seen, seen + 1, seen + 2, 3}
                        : (ae_batch_directions){rec, rec + 1, rec + 2, 7};
      TU_STATUS(ae_sampler_pdf_batch(s, n, &d, got, 1, &o), AE_SUCCESS);
      uint64_t bad = 0;
      for (size_t i = 0; i < n; ++i)
        if (memcmp(got + i, ref + i, sizeof(float)) && bad++ < 3)
          TU_CHECK(0, "%ux%u%s %s batch pdf of (%a, %a, %a): %a, single %a", W, H,
                   rotated ? " rotated" : "", ae_isa_name(isas[k]), (double)seen[3 * i],
                   (double)seen[3 * i + 1], (double)seen[3 * i + 2], (double)got[i],
                   (double)ref[i]);
      TU_CHECK(bad == 0, "%ux%u%s %s: %llu batch pdfs differ from the single pdf", W, H,
               rotated ? " rotated" : "", ae_isa_name(isas[k]), (unsigned long long)bad);
      batch_checked += n;
    }
  }
  free(ref);
  free(got);
  free(soa);
  free(rec);
  ae_sampler_release(s);
}

static void check_dir(const ae_envmap *m, const float R[9], int rotated, uint32_t W, uint32_t H,
                      const float w[3]) {
  if (!(w[0] != 0.0f || w[1] != 0.0f || w[2] != 0.0f))
    return;
  uint32_t x, y, rx, ry;
  if (ae_envmap_direction_to_pixel(m, w, &x, &y) != AE_SUCCESS) {
    TU_CHECK(0, "direction_to_pixel failed: %s", ae_last_error_message());
    return;
  }
  ref_pixel(R, rotated, w, W, H, &rx, &ry);
  remember(w);
  ++checked;
  if (x != rx || y != ry) {
    ++differing;
    TU_CHECK(0, "%ux%u%s dir (%a, %a, %a): pixel (%u, %u), libm (%u, %u)", W, H,
             rotated ? " rotated" : "", (double)w[0], (double)w[1], (double)w[2], x, y, rx, ry);
  }
}

/* The direction at map angles (phi, theta), and its float neighbours up to
   k ulps in every component. */
static void check_around(const ae_envmap *m, const float R[9], int rotated, uint32_t W,
                         uint32_t H, double phi, double theta, int k) {
  double d[3] = {sin(phi) * sin(theta), cos(theta), cos(phi) * sin(theta)};
  float w[3];
  for (int i = 0; i < 3; ++i) /* world = R^T map */
    w[i] = rotated ? (float)((double)R[i] * d[0] + (double)R[3 + i] * d[1] +
                             (double)R[6 + i] * d[2])
                   : (float)d[i];
  check_dir(m, R, rotated, W, H, w);
  for (int c = 0; c < 3; ++c)
    for (int s = -k; s <= k; ++s) {
      float v[3] = {w[0], w[1], w[2]};
      for (int j = 0; j < (s < 0 ? -s : s); ++j)
        v[c] = nextafterf(v[c], s < 0 ? -FLT_MAX : FLT_MAX);
      check_dir(m, R, rotated, W, H, v);
    }
}

static void test_map(uint32_t W, uint32_t H, const float *R) {
  ae_envmap *m = make_map(W, H, R);
  if (!m)
    return;
  static const float I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  const float *M = R ? R : I;
  const int rotated = R != NULL;
  for (int i = 0; i < 200000; ++i) { /* random directions, some short, some long */
    double z = 2.0 * rnd() - 1.0, phi = 2.0 * TU_PI * rnd(), s = sqrt(1.0 - z * z);
    double len = i % 3 == 0 ? ldexp(1.0, (int)(rnd() * 200.0) - 100) : 1.0;
    float w[3] = {(float)(len * s * sin(phi)), (float)(len * z), (float)(len * s * cos(phi))};
    check_dir(m, M, rotated, W, H, w);
  }
  const uint32_t cols = W < 4096 ? W : 4096, rows = H < 2048 ? H : 2048;
  for (uint32_t j = 0; j <= cols; ++j) { /* column edges (the seam at both ends) */
    uint32_t c = (uint32_t)((uint64_t)j * W / cols);
    double phi = TU_PI * (1.0 - 2.0 * c / W);
    check_around(m, M, rotated, W, H, phi, TU_PI * rnd(), 3);
  }
  for (uint32_t j = 0; j <= rows; ++j) { /* row edges, the poles at both ends */
    uint32_t r = (uint32_t)((uint64_t)j * H / rows);
    check_around(m, M, rotated, W, H, 2.0 * TU_PI * rnd() - TU_PI, TU_PI * r / H, 3);
  }
  static const float axes[][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1},
                                  {0, 0, -1}, {0, 0, -0.0f}, {-0.0f, 1, 0}, {FLT_MIN, 1, 0},
                                  {-FLT_MIN, -1, FLT_MIN}, {FLT_TRUE_MIN, 0, -1},
                                  {FLT_MAX, FLT_MAX, -FLT_MAX}, {1e-30f, 1e30f, -1e-30f}};
  for (size_t i = 0; i < sizeof axes / sizeof axes[0]; ++i)
    check_dir(m, M, rotated, W, H, axes[i]);
  check_batch(m, W, H, rotated);
  nseen = 0;
  ae_envmap_release(m);
}

/* Every sample's direction lies in the sample's pixel, and its pdf is the
   sample's. */
static void test_samples(uint32_t W, uint32_t H, const float *R) {
  ae_envmap *m = make_map(W, H, R);
  if (!m)
    return;
  ae_sampler *s = NULL;
  TU_STATUS(ae_sampler_create(m, NULL, &s), AE_SUCCESS);
  if (s) {
    uint64_t bad = 0, badpdf = 0;
    for (int i = 0; i < 200000; ++i) {
      float u[2] = {(float)rnd(), (float)rnd()};
      if (i % 50 == 0) /* u on the grid of 2^-24: pixel edges */
        u[1] = (float)((double)(i % 7) / 7.0);
      ae_sample smp;
      if (ae_sampler_sample(s, u, &smp) != AE_SUCCESS) {
        ++bad;
        continue;
      }
      uint32_t x, y;
      ae_envmap_direction_to_pixel(m, smp.direction, &x, &y);
      bad += x != smp.pixel_x || y != smp.pixel_y;
      float p = -1.0f;
      ae_sampler_pdf(s, smp.direction, &p);
      badpdf += p != smp.pdf;
    }
    TU_CHECK(bad == 0, "%ux%u%s: %llu samples outside their pixel", W, H, R ? " rotated" : "",
             (unsigned long long)bad);
    TU_CHECK(badpdf == 0, "%ux%u%s: %llu pdfs differ from the sample's", W, H,
             R ? " rotated" : "", (unsigned long long)badpdf);
    ae_sampler_release(s);
  }
  ae_envmap_release(m);
}

int main(void) {
  /* a rotation by 0.3 rad about (1, 2, 3) / |(1, 2, 3)|, rounded to float */
  float R[9];
  {
    double ax[3] = {1.0 / sqrt(14.0), 2.0 / sqrt(14.0), 3.0 / sqrt(14.0)}, a = 0.3;
    double c = cos(a), s = sin(a), t = 1.0 - c;
    double M[9] = {t * ax[0] * ax[0] + c,         t * ax[0] * ax[1] - s * ax[2],
                   t * ax[0] * ax[2] + s * ax[1], t * ax[0] * ax[1] + s * ax[2],
                   t * ax[1] * ax[1] + c,         t * ax[1] * ax[2] - s * ax[0],
                   t * ax[0] * ax[2] - s * ax[1], t * ax[1] * ax[2] + s * ax[0],
                   t * ax[2] * ax[2] + c};
    for (int i = 0; i < 9; ++i)
      R[i] = (float)M[i];
  }
  const uint32_t sizes[][2] = {{1, 1}, {3, 2}, {64, 32}, {1000, 499}, {2048, 1024},
                               {15000, 7500}, {1u << 20, 4}, {4, 1u << 20}};
  for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; ++i) {
    test_map(sizes[i][0], sizes[i][1], NULL);
    test_map(sizes[i][0], sizes[i][1], R);
  }
  printf("pixel map: %llu directions checked, %llu differ from libm's mapping; %llu batch "
         "pdfs compared\n",
         (unsigned long long)checked, (unsigned long long)differing,
         (unsigned long long)batch_checked);
  free(seen);
  const uint32_t ss[][2] = {{7, 3}, {64, 32}, {2048, 1024}, {24000, 64}};
  for (size_t i = 0; i < sizeof ss / sizeof ss[0]; ++i) {
    test_samples(ss[i][0], ss[i][1], NULL);
    test_samples(ss[i][0], ss[i][1], R);
  }
  return tu_finish();
}
