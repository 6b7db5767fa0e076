/* Environment map: cell mapping (envmap.h), round trips, poles, seam,
   rotation, solid angles, eval, strides, channel counts, weights. */
#define _POSIX_C_SOURCE 200809L
#include "test_util.h"
#include "testmaps.h"

#include <float.h>
#include <time.h>

/* ---- helpers ---- */

static ae_envmap *make_map(const float *pixels, uint32_t w, uint32_t h, uint32_t ch,
                           size_t stride, const ae_envmap_options *opt) {
  ae_image_view v;
  v.pixels = pixels;
  v.width = w;
  v.height = h;
  v.channels = ch;
  v.row_stride = stride;
  ae_envmap *m = NULL;
  ae_status st = ae_envmap_create(&v, opt, &m);
  TU_CHECK(st == AE_SUCCESS && m != NULL, "create %ux%u ch %u stride %zu: %s (%s)", w, h, ch,
           stride, ae_status_string(st), ae_last_error_message());
  return st == AE_SUCCESS ? m : NULL;
}

/* 1-channel map of value 1 (directions only). */
static ae_envmap *make_const1(uint32_t w, uint32_t h) {
  size_t n = (size_t)w * h;
  float *p = (float *)malloc(n * sizeof(float));
  for (size_t i = 0; i < n; i++) p[i] = 1.0f;
  ae_envmap *m = make_map(p, w, h, 1, 0, NULL);
  free(p);
  return m;
}

/* Expected direction of continuous map coordinates (px, py), map space. */
static void ref_direction(double px, double py, uint32_t w, uint32_t h, double d[3]) {
  double u = px / w, v = py / h;
  double phi = TU_PI - 2.0 * TU_PI * u; /* u = 0.5 - phi / (2 pi) */
  double theta = TU_PI * v;
  d[0] = sin(theta) * sin(phi);
  d[1] = cos(theta);
  d[2] = sin(theta) * cos(phi);
}

static uint64_t g_seed = 0x5eed0001;

static void random_dir(aet_rng *rng, float d[3]) {
  double z = 1.0 - 2.0 * aet_rng_double(rng);
  double phi = 2.0 * TU_PI * aet_rng_double(rng);
  double r = sqrt(fmax(0.0, 1.0 - z * z));
  d[0] = (float)(r * cos(phi));
  d[1] = (float)(r * sin(phi));
  d[2] = (float)z;
}

/* Whether a disagreement between (x, y) and the reference pixel (rx, ry) of
   map-space direction d is only float rounding on a cell edge: each differing
   axis must be within 1e-3 pixel of an edge of the reference cell. */
static int near_edge(const double d[3], uint32_t w, uint32_t h, uint32_t x, uint32_t y,
                     uint32_t rx, uint32_t ry) {
  double u, v;
  tu_ref_uv(d, &u, &v);
  double fx = u * w, fy = v * h;
  double ex = fabs(fx - floor(fx + 0.5));
  double ey = fabs(fy - floor(fy + 0.5));
  if (x != rx && ex >= 1e-3) return 0;
  if (y != ry && ey >= 1e-3) return 0;
  return 1;
}

/* ---- 1. pixel centre -> direction -> pixel ---- */

static int check_pixel_roundtrip(const ae_envmap *m, uint32_t w, uint32_t h, uint32_t x,
                                 uint32_t y, double *max_dir_err) {
  float d[3];
  ae_status st = ae_envmap_pixel_to_direction(m, x + 0.5, y + 0.5, d);
  if (st != AE_SUCCESS) return 0;
  double len = sqrt((double)d[0] * d[0] + (double)d[1] * d[1] + (double)d[2] * d[2]);
  if (fabs(len - 1.0) > 1e-6) return 0;
  double e[3];
  ref_direction(x + 0.5, y + 0.5, w, h, e);
  double err = fmax(fabs(d[0] - e[0]), fmax(fabs(d[1] - e[1]), fabs(d[2] - e[2])));
  if (err > *max_dir_err) *max_dir_err = err;
  if (err > 1e-6) return 0;
  uint32_t px = 999, py = 999;
  if (ae_envmap_direction_to_pixel(m, d, &px, &py) != AE_SUCCESS) return 0;
  return px == x && py == y;
}

static void test_roundtrip_all(uint32_t w, uint32_t h) {
  ae_envmap *m = make_const1(w, h);
  if (!m) return;
  uint64_t bad = 0;
  double maxerr = 0;
  uint32_t bx = 0, by = 0;
  for (uint32_t y = 0; y < h; y++)
    for (uint32_t x = 0; x < w; x++)
      if (!check_pixel_roundtrip(m, w, h, x, y, &maxerr)) {
        if (!bad) bx = x, by = y;
        bad++;
      }
  TU_CHECK(bad == 0, "%ux%u: %llu of %llu pixel centres do not round-trip (first (%u, %u))", w,
           h, (unsigned long long)bad, (unsigned long long)w * h, bx, by);
  TU_CHECK(maxerr <= 1e-6, "%ux%u: pixel_to_direction differs from the documented mapping by %g",
           w, h, maxerr);
  ae_envmap_release(m);
}

static void test_roundtrip_large(uint32_t w, uint32_t h, uint32_t nrandom) {
  ae_envmap *m = make_const1(w, h);
  if (!m) return;
  aet_rng rng;
  aet_rng_seed(&rng, g_seed++);
  uint64_t bad = 0, tried = 0;
  double maxerr = 0;
  uint32_t bx = 0, by = 0;
#define TRY(X, Y)                                                         \
  do {                                                                    \
    uint32_t xx_ = (X), yy_ = (Y);                                        \
    tried++;                                                              \
    if (!check_pixel_roundtrip(m, w, h, xx_, yy_, &maxerr)) {             \
      if (!bad) bx = xx_, by = yy_;                                       \
      bad++;                                                              \
    }                                                                     \
  } while (0)
  for (uint32_t i = 0; i < nrandom; i++)
    TRY((uint32_t)(aet_rng_next_u64(&rng) % w), (uint32_t)(aet_rng_next_u64(&rng) % h));
  /* every row at the seam columns and the centre; every column at the pole rows */
  uint32_t cols[4] = {0, w - 1, w / 2, (w - 1) / 2};
  for (uint32_t y = 0; y < h; y++)
    for (int c = 0; c < 4; c++) TRY(cols[c], y);
  uint32_t rows[4] = {0, h - 1, h / 2, 1 % h};
  for (uint32_t x = 0; x < w; x++)
    for (int r = 0; r < 4; r++) TRY(x, rows[r]);
#undef TRY
  TU_CHECK(bad == 0, "%ux%u: %llu of %llu pixel centres do not round-trip (first (%u, %u))", w,
           h, (unsigned long long)bad, (unsigned long long)tried, bx, by);
  tu_info("%ux%u: %llu round trips, max |dir - documented| = %.3g", w, h,
          (unsigned long long)tried, maxerr);
  ae_envmap_release(m);
}

/* ---- 2. random directions against the reference mapping ---- */

static void test_direction_mapping(uint32_t w, uint32_t h, uint32_t n) {
  ae_envmap *m = make_const1(w, h);
  if (!m) return;
  aet_rng rng;
  aet_rng_seed(&rng, g_seed++);
  uint64_t hard = 0, boundary = 0;
  for (uint32_t i = 0; i < n; i++) {
    float d[3];
    random_dir(&rng, d);
    /* also exercise non-unit lengths */
    float s = (i % 3 == 0) ? 1.0f : (i % 3 == 1 ? 0.001f : 1000.0f);
    float ds[3] = {d[0] * s, d[1] * s, d[2] * s};
    uint32_t x = 0, y = 0, rx, ry;
    if (ae_envmap_direction_to_pixel(m, ds, &x, &y) != AE_SUCCESS) {
      hard++;
      continue;
    }
    double dd[3] = {ds[0], ds[1], ds[2]};
    tu_ref_pixel(dd, w, h, &rx, &ry);
    if (x != rx || y != ry) {
      if (near_edge(dd, w, h, x, y, rx, ry))
        boundary++;
      else
        hard++;
    }
  }
  TU_CHECK(hard == 0, "%ux%u: %llu of %u random directions map to another pixel than documented",
           w, h, (unsigned long long)hard, n);
  TU_CHECK(boundary <= n / 1000 + 1, "%ux%u: %llu boundary disagreements", w, h,
           (unsigned long long)boundary);
  if (boundary) tu_info("%ux%u: %llu of %u random directions disagree on a cell edge (float rounding)",
                        w, h, (unsigned long long)boundary, n);
  ae_envmap_release(m);
}

/* ---- 3. poles, seam, centre ---- */

static void pixel_of(const ae_envmap *m, float x, float y, float z, uint32_t *px, uint32_t *py) {
  float d[3] = {x, y, z};
  *px = *py = 0xFFFFFFFFu;
  ae_status st = ae_envmap_direction_to_pixel(m, d, px, py);
  TU_CHECK(st == AE_SUCCESS, "direction_to_pixel(%g, %g, %g): %s", x, y, z,
           ae_status_string(st));
}

static void test_special_directions(uint32_t w, uint32_t h) {
  ae_envmap *m = make_const1(w, h);
  if (!m) return;
  uint32_t x, y;
  /* poles */
  pixel_of(m, 0, 1, 0, &x, &y);
  TU_CHECK(y == 0, "%ux%u: +Y -> row %u, expected 0", w, h, y);
  pixel_of(m, 0, 7.5f, 0, &x, &y);
  TU_CHECK(y == 0, "%ux%u: 7.5*Y -> row %u, expected 0", w, h, y);
  pixel_of(m, 1e-8f, 1, -1e-8f, &x, &y);
  TU_CHECK(y == 0, "%ux%u: near +Y -> row %u, expected 0", w, h, y);
  pixel_of(m, 0, -1, 0, &x, &y);
  TU_CHECK(y == h - 1, "%ux%u: -Y -> row %u, expected %u", w, h, y, h - 1);
  pixel_of(m, 0, -0.01f, 0, &x, &y);
  TU_CHECK(y == h - 1, "%ux%u: -0.01*Y -> row %u, expected %u", w, h, y, h - 1);
  pixel_of(m, -1e-8f, -1, 1e-8f, &x, &y);
  TU_CHECK(y == h - 1, "%ux%u: near -Y -> row %u, expected %u", w, h, y, h - 1);

  /* seam: -Z is on it (phi = +pi, and -pi with x = -0) -> column 0 */
  pixel_of(m, 0, 0, -1, &x, &y);
  TU_CHECK(x == 0, "%ux%u: -Z -> column %u, expected 0", w, h, x);
  pixel_of(m, -0.0f, 0, -1, &x, &y);
  TU_CHECK(x == 0, "%ux%u: (-0, 0, -1) (phi = -pi) -> column %u, expected 0 (seam)", w, h, x);
  pixel_of(m, 0, 0.5f, -1, &x, &y);
  TU_CHECK(x == 0, "%ux%u: (0, 0.5, -1) -> column %u, expected 0", w, h, x);
  /* just either side of the seam: a quarter pixel, and 1% of a pixel */
  double eps_q = 0.25 * 2.0 * TU_PI / w;
  float e = (float)tan(eps_q);
  pixel_of(m, e, 0, -1, &x, &y);
  TU_CHECK(x == 0, "%ux%u: phi = pi - 1/4 px -> column %u, expected 0", w, h, x);
  pixel_of(m, -e, 0, -1, &x, &y);
  TU_CHECK(x == w - 1, "%ux%u: phi = -pi + 1/4 px -> column %u, expected %u", w, h, x, w - 1);
  pixel_of(m, e, 0.3f, -1, &x, &y);
  TU_CHECK(x == 0, "%ux%u: phi = pi - 1/4 px (y 0.3) -> column %u, expected 0", w, h, x);
  if (w <= 4096) {
    float e2 = (float)tan(0.01 * 2.0 * TU_PI / w);
    pixel_of(m, e2, 0, -1, &x, &y);
    TU_CHECK(x == 0, "%ux%u: phi = pi - 0.01 px -> column %u, expected 0", w, h, x);
    pixel_of(m, -e2, 0, -1, &x, &y);
    TU_CHECK(x == w - 1, "%ux%u: phi = -pi + 0.01 px -> column %u, expected %u", w, h, x, w - 1);
  }

  /* +Z: the map's centre (u = 0.5 exactly, a cell edge when W is even) */
  pixel_of(m, 0, 0, 1, &x, &y);
  if (w % 2 == 0) {
    TU_CHECK(x == w / 2 || x == w / 2 - 1, "%ux%u: +Z -> column %u, expected %u", w, h, x, w / 2);
    if (x != w / 2) tu_info("note: %ux%u: +Z -> column %u; u = 0.5 exactly is column %u", w, h, x,
                            w / 2);
  } else {
    TU_CHECK(x == w / 2, "%ux%u: +Z -> column %u, expected %u", w, h, x, w / 2);
  }
  if (h % 2 == 0)
    TU_CHECK(y == h / 2 || y == h / 2 - 1, "%ux%u: +Z -> row %u, expected %u or %u", w, h, y,
             h / 2 - 1, h / 2);
  else
    TU_CHECK(y == h / 2, "%ux%u: +Z -> row %u, expected %u", w, h, y, h / 2);
  if (w >= 2) {
    /* phi slightly > 0 -> u slightly < 0.5 -> column (W-1)/2 or W/2 - 1 */
    pixel_of(m, e, 0, 1, &x, &y);
    uint32_t left = (w % 2 == 0) ? w / 2 - 1 : w / 2;
    TU_CHECK(x == left, "%ux%u: +Z with phi = +1/4 px -> column %u, expected %u", w, h, x, left);
    pixel_of(m, -e, 0, 1, &x, &y);
    TU_CHECK(x == w / 2, "%ux%u: +Z with phi = -1/4 px -> column %u, expected %u", w, h, x, w / 2);
  }
  /* +X: phi = pi/2 -> u = 0.25; -X: u = 0.75 (a quarter pixel off the edge) */
  if (w >= 4) {
    float dz = (float)tan(0.25 * 2.0 * TU_PI / w);
    pixel_of(m, 1, 0, dz, &x, &y); /* phi slightly < pi/2 -> u slightly > 0.25 */
    uint32_t ex = (uint32_t)floor(0.25 * w + 0.25);
    TU_CHECK(x == ex, "%ux%u: ~+X -> column %u, expected %u", w, h, x, ex);
    pixel_of(m, -1, 0, -dz, &x, &y); /* phi slightly < -pi/2 -> u slightly > 0.75 */
    ex = (uint32_t)floor(0.75 * w + 0.25);
    TU_CHECK(x == ex, "%ux%u: ~-X -> column %u, expected %u", w, h, x, ex);
  }

  /* pixel_to_direction at edges and corners */
  float d[3];
  struct {
    double px, py;
    float e[3];
  } cases[] = {
      {0.0, 0.0, {0, 1, 0}},           {w, 0.0, {0, 1, 0}},         {w * 0.3, 0.0, {0, 1, 0}},
      {0.0, h, {0, -1, 0}},            {w * 0.7, h, {0, -1, 0}},    {0.0, h * 0.5, {0, 0, -1}},
      {w, h * 0.5, {0, 0, -1}},        {w * 0.5, h * 0.5, {0, 0, 1}}, {w * 0.25, h * 0.5, {1, 0, 0}},
      {w * 0.75, h * 0.5, {-1, 0, 0}},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    ae_status st = ae_envmap_pixel_to_direction(m, cases[i].px, cases[i].py, d);
    double err = fmax(fabs(d[0] - cases[i].e[0]),
                      fmax(fabs(d[1] - cases[i].e[1]), fabs(d[2] - cases[i].e[2])));
    TU_CHECK(st == AE_SUCCESS && err < 1e-6,
             "%ux%u: pixel_to_direction(%g, %g) = (%g, %g, %g), expected (%g, %g, %g) [%s]", w, h,
             cases[i].px, cases[i].py, d[0], d[1], d[2], cases[i].e[0], cases[i].e[1],
             cases[i].e[2], ae_status_string(st));
  }
  ae_envmap_release(m);
}

/* ---- 4. rotation ---- */

static void random_rotation(aet_rng *rng, float r[9]) {
  /* uniform random unit quaternion */
  double q[4], n = 0;
  for (;;) {
    n = 0;
    for (int i = 0; i < 4; i++) {
      q[i] = 2.0 * aet_rng_double(rng) - 1.0;
      n += q[i] * q[i];
    }
    if (n > 0.01 && n <= 1.0) break;
  }
  n = sqrt(n);
  double a = q[0] / n, b = q[1] / n, c = q[2] / n, d = q[3] / n;
  double m[9] = {a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c),
                 2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b),
                 2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d};
  for (int i = 0; i < 9; i++) r[i] = (float)m[i];
}

static void test_rotation_case(const float r[9], const char *name) {
  const uint32_t w = 64, h = 32;
  float *img = aet_make_noise(w, h, 77, 0.1f, 10.0f);
  if (!img) {
    TU_CHECK(img != NULL, "aet_make_noise");
    return;
  }
  ae_envmap_options oi, orot;
  ae_envmap_options_init(&oi);
  ae_envmap_options_init(&orot);
  memcpy(orot.world_to_map, r, 9 * sizeof(float));
  /* default is identity */
  int ident = 1;
  for (int i = 0; i < 9; i++) ident &= oi.world_to_map[i] == ((i % 4 == 0) ? 1.0f : 0.0f);
  TU_CHECK(ident, "ae_envmap_options_init: world_to_map is not the identity");

  ae_envmap *mi = make_map(img, w, h, 3, 0, &oi);
  ae_envmap *mr = make_map(img, w, h, 3, 0, &orot);
  free(img);
  if (!mi || !mr) {
    ae_envmap_release(mi);
    ae_envmap_release(mr);
    return;
  }
  aet_rng rng;
  aet_rng_seed(&rng, g_seed++);
  const int n = 20000;
  int hard = 0, boundary = 0, evalbad = 0;
  for (int i = 0; i < n; i++) {
    float d[3], rd[3];
    random_dir(&rng, d);
    double md[3];
    tu_apply_rot(r, d, md);
    for (int k = 0; k < 3; k++) rd[k] = (float)md[k];
    uint32_t x1 = 0, y1 = 0, x2 = 0, y2 = 0;
    ae_status s1 = ae_envmap_direction_to_pixel(mr, d, &x1, &y1);
    ae_status s2 = ae_envmap_direction_to_pixel(mi, rd, &x2, &y2);
    float c1[3] = {-1, -1, -1}, c2[3] = {-2, -2, -2};
    ae_status s3 = ae_envmap_eval(mr, d, c1);
    ae_status s4 = ae_envmap_eval(mi, rd, c2);
    if (s1 || s2 || s3 || s4) {
      hard++;
      continue;
    }
    if (x1 != x2 || y1 != y2) {
      if (near_edge(md, w, h, x1, y1, x2, y2))
        boundary++;
      else
        hard++;
      continue;
    }
    if (memcmp(c1, c2, sizeof c1) != 0) evalbad++;
  }
  TU_CHECK(hard == 0, "%s: %d of %d directions: pixel with rotation R != pixel of R*dir", name,
           hard, n);
  TU_CHECK(boundary <= 3, "%s: %d boundary disagreements", name, boundary);
  TU_CHECK(evalbad == 0, "%s: %d evals with rotation differ from eval(R*dir) without", name,
           evalbad);

  /* pixel centres round-trip through the rotated map; world dir = R^T map dir */
  int rt_bad = 0;
  double maxerr = 0;
  for (uint32_t y = 0; y < h; y++)
    for (uint32_t x = 0; x < w; x++) {
      float dw[3], dm[3];
      if (ae_envmap_pixel_to_direction(mr, x + 0.5, y + 0.5, dw) != AE_SUCCESS ||
          ae_envmap_pixel_to_direction(mi, x + 0.5, y + 0.5, dm) != AE_SUCCESS) {
        rt_bad++;
        continue;
      }
      uint32_t px, py;
      if (ae_envmap_direction_to_pixel(mr, dw, &px, &py) != AE_SUCCESS || px != x || py != y)
        rt_bad++;
      double md[3];
      tu_apply_rot(r, dw, md);
      for (int k = 0; k < 3; k++) maxerr = fmax(maxerr, fabs(md[k] - dm[k]));
    }
  TU_CHECK(rt_bad == 0, "%s: %d pixel centres do not round-trip with rotation", name, rt_bad);
  TU_CHECK(maxerr < 1e-5, "%s: R * pixel_to_direction(rotated) differs from unrotated by %g", name,
           maxerr);
  ae_envmap_release(mi);
  ae_envmap_release(mr);
}

static void test_rotation(void) {
  /* 90 degrees about +Y: map = R * world with R mapping world -X to map +Z */
  const float ry[9] = {0, 0, 1, 0, 1, 0, -1, 0, 0};
  test_rotation_case(ry, "rot90 about Y");
  /* Check the convention directly: world -X must land at the map centre. */
  {
    float *p = (float *)malloc(64 * 32 * sizeof(float));
    for (int i = 0; i < 64 * 32; i++) p[i] = 1.0f;
    ae_envmap_options o;
    ae_envmap_options_init(&o);
    memcpy(o.world_to_map, ry, sizeof ry);
    ae_envmap *m = make_map(p, 64, 32, 1, 0, &o);
    free(p);
    if (m) {
      uint32_t x, y;
      float e = (float)tan(0.25 * 2.0 * TU_PI / 64);
      /* world (-1, 0, -e) -> map (-e, 0, 1): phi slightly < 0 -> column 32 */
      pixel_of(m, -1, 0, -e, &x, &y);
      TU_CHECK(x == 32, "rot90: world -X -> column %u, expected 32 (map = R * world)", x);
      /* world +Y stays the pole */
      pixel_of(m, 0, 1, 0, &x, &y);
      TU_CHECK(y == 0, "rot90: world +Y -> row %u", y);
      ae_envmap_release(m);
    }
  }
  /* Y up -> Z up style permutation (det +1) */
  const float rx[9] = {1, 0, 0, 0, 0, 1, 0, -1, 0};
  test_rotation_case(rx, "rot -90 about X");
  aet_rng rng;
  aet_rng_seed(&rng, 4242);
  for (int i = 0; i < 3; i++) {
    float r[9];
    random_rotation(&rng, r);
    char name[32];
    snprintf(name, sizeof name, "random rotation %d", i);
    test_rotation_case(r, name);
  }
}

/* ---- 5. solid angles ---- */

static void test_solid_angles(uint32_t w, uint32_t h, double tol) {
  ae_envmap *m = make_const1(w, h);
  if (!m) return;
  long double sum = 0;
  double maxrel = 0;
  int bad = 0;
  for (uint32_t y = 0; y < h; y++) {
    double om = -1;
    if (ae_envmap_row_solid_angle(m, y, &om) != AE_SUCCESS) {
      bad++;
      continue;
    }
    sum += (long double)om * w;
    maxrel = fmax(maxrel, tu_rel_err(om, tu_row_omega(y, w, h)));
  }
  TU_CHECK(bad == 0, "%ux%u: row_solid_angle failed on %d rows", w, h, bad);
  TU_CHECK(fabs((double)sum - 4 * TU_PI) < 1e-9 * 4 * TU_PI,
           "%ux%u: sum of solid angles = %.15g, expected 4 pi = %.15g", w, h, (double)sum,
           4 * TU_PI);
  TU_CHECK(maxrel < tol, "%ux%u: row solid angle max relative error %.3g (tolerance %g)", w, h,
           maxrel, tol);
  if (h > 4096) tu_info("%ux%u: row solid angle max relative error %.3g", w, h, maxrel);
  ae_envmap_release(m);
}

/* ---- 6. eval, weights, info ---- */

static float *random_rgb(uint32_t w, uint32_t h, uint32_t ch, uint64_t seed) {
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  size_t n = (size_t)w * h * ch;
  float *p = (float *)malloc(n * sizeof(float));
  for (size_t i = 0; i < n; i++) p[i] = (float)(0.01 + 20.0 * aet_rng_double(&rng));
  return p;
}

static void check_eval_against(const ae_envmap *m, const float *pix, uint32_t w, uint32_t h,
                               uint32_t ch, size_t stride_floats, const char *name) {
  int bad = 0, first_x = -1, first_y = -1;
  for (uint32_t y = 0; y < h; y++)
    for (uint32_t x = 0; x < w; x++) {
      float d[3], c[3] = {-1, -1, -1};
      if (ae_envmap_pixel_to_direction(m, x + 0.5, y + 0.5, d) != AE_SUCCESS ||
          ae_envmap_eval(m, d, c) != AE_SUCCESS) {
        bad++;
        continue;
      }
      const float *p = pix + (size_t)y * stride_floats + (size_t)x * ch;
      float e[3];
      if (ch == 1)
        e[0] = e[1] = e[2] = p[0];
      else
        e[0] = p[0], e[1] = p[1], e[2] = p[2];
      if (!tu_same_float(c[0], e[0]) || !tu_same_float(c[1], e[1]) || !tu_same_float(c[2], e[2])) {
        if (bad == 0) first_x = (int)x, first_y = (int)y;
        bad++;
      }
      /* non-unit direction gives the same */
      float d2[3] = {d[0] * 3.5f, d[1] * 3.5f, d[2] * 3.5f}, c2[3];
      if (ae_envmap_eval(m, d2, c2) != AE_SUCCESS || memcmp(c, c2, sizeof c) != 0) bad++;
    }
  TU_CHECK(bad == 0, "%s: eval differs from the input on %d pixels (first (%d, %d))", name, bad,
           first_x, first_y);
}

static void check_weights(const ae_envmap *m, const float *pix, uint32_t w, uint32_t h, uint32_t ch,
                          size_t stride_floats, int channel_mode, uint32_t channel,
                          const char *name) {
  long double sum = 0;
  double maxrel = 0;
  int bad = 0;
  uint64_t positive = 0;
  for (uint32_t y = 0; y < h; y++) {
    double om;
    if (ae_envmap_row_solid_angle(m, y, &om) != AE_SUCCESS) {
      bad++;
      continue;
    }
    for (uint32_t x = 0; x < w; x++) {
      const float *p = pix + (size_t)y * stride_floats + (size_t)x * ch;
      double imp;
      if (channel_mode)
        imp = p[channel];
      else if (ch == 1)
        imp = p[0];
      else
        imp = tu_luminance(p);
      double ew = fmax(0.0, imp) * om;
      double wt = -1;
      if (ae_envmap_pixel_weight(m, x, y, &wt) != AE_SUCCESS) {
        bad++;
        continue;
      }
      maxrel = fmax(maxrel, tu_rel_err(wt, ew));
      if ((wt > 0) != (ew > 0)) bad++;
      if (wt > 0) positive++;
      sum += wt;
    }
  }
  ae_envmap_info info;
  memset(&info, 0, sizeof info);
  TU_OK(ae_envmap_get_info(m, &info));
  TU_CHECK(bad == 0, "%s: %d weight failures", name, bad);
  TU_CHECK(maxrel < 1e-6, "%s: pixel weight vs importance*Omega max relative error %.3g", name,
           maxrel);
  TU_CHECK(tu_rel_err(info.total_weight, (double)sum) < 1e-9,
           "%s: info.total_weight %.17g vs sum of pixel weights %.17g", name, info.total_weight,
           (double)sum);
  TU_CHECK(info.positive_pixels == positive, "%s: positive_pixels %llu, counted %llu", name,
           (unsigned long long)info.positive_pixels, (unsigned long long)positive);
  TU_CHECK(info.width == w && info.height == h, "%s: info size %ux%u", name, info.width,
           info.height);
  TU_CHECK(info.bytes > 0, "%s: info.bytes == 0", name);
}

static void test_eval_and_weights(void) {
  const uint32_t w = 37, h = 19;
  /* RGB */
  float *rgb = random_rgb(w, h, 3, 11);
  ae_envmap *m = make_map(rgb, w, h, 3, 0, NULL);
  if (m) {
    check_eval_against(m, rgb, w, h, 3, (size_t)w * 3, "RGB 37x19");
    check_weights(m, rgb, w, h, 3, (size_t)w * 3, 0, 0, "RGB 37x19");
    ae_envmap_info info;
    TU_OK(ae_envmap_get_info(m, &info));
    TU_CHECK(info.channels == 3, "RGB: info.channels %u", info.channels);
    TU_CHECK(info.is_constant == 0, "RGB noise map reported constant");
    TU_CHECK(info.negative_clamped == 0 && info.nonfinite_zeroed == 0, "RGB: clamp counters %llu %llu",
             (unsigned long long)info.negative_clamped, (unsigned long long)info.nonfinite_zeroed);
    ae_envmap_release(m);
  }
  /* importance = one channel */
  for (uint32_t c = 0; c < 3; c++) {
    ae_envmap_options o;
    ae_envmap_options_init(&o);
    o.importance = AE_IMPORTANCE_CHANNEL;
    o.importance_channel = c;
    m = make_map(rgb, w, h, 3, 0, &o);
    if (m) {
      char name[40];
      snprintf(name, sizeof name, "RGB importance channel %u", c);
      check_weights(m, rgb, w, h, 3, (size_t)w * 3, 1, c, name);
      check_eval_against(m, rgb, w, h, 3, (size_t)w * 3, name);
      ae_envmap_release(m);
    }
  }

  /* the copy: the caller's buffer may be freed right after create */
  {
    float *tmp = (float *)malloc((size_t)w * h * 3 * sizeof(float));
    memcpy(tmp, rgb, (size_t)w * h * 3 * sizeof(float));
    m = make_map(tmp, w, h, 3, 0, NULL);
    memset(tmp, 0, (size_t)w * h * 3 * sizeof(float));
    free(tmp);
    if (m) {
      check_eval_against(m, rgb, w, h, 3, (size_t)w * 3, "RGB, buffer freed after create");
      ae_envmap_release(m);
    }
  }

  /* row stride larger than packed, NaN in the padding (must never be read) */
  {
    const size_t pad = 5;
    size_t sf = (size_t)w * 3 + pad;
    float *p = (float *)malloc(sf * h * sizeof(float));
    for (uint32_t y = 0; y < h; y++) {
      memcpy(p + y * sf, rgb + (size_t)y * w * 3, (size_t)w * 3 * sizeof(float));
      for (size_t k = 0; k < pad; k++) p[y * sf + w * 3 + k] = NAN;
    }
    m = make_map(p, w, h, 3, sf * sizeof(float), NULL);
    if (m) {
      check_eval_against(m, rgb, w, h, 3, (size_t)w * 3, "RGB padded stride");
      check_weights(m, rgb, w, h, 3, (size_t)w * 3, 0, 0, "RGB padded stride");
      ae_envmap_info info;
      TU_OK(ae_envmap_get_info(m, &info));
      TU_CHECK(info.nonfinite_zeroed == 0, "padded stride: padding was read");
      ae_envmap_release(m);
    }
    /* the last row may end right after its pixels: allocate exactly */
    size_t exact = sf * (h - 1) + (size_t)w * 3;
    float *q = (float *)malloc(exact * sizeof(float));
    memcpy(q, p, exact * sizeof(float));
    m = make_map(q, w, h, 3, sf * sizeof(float), NULL);
    if (m) ae_envmap_release(m);
    free(q);
    free(p);
  }

  /* RGBA: alpha ignored (benign alpha, then NaN / negative alpha) */
  for (int variant = 0; variant < 2; variant++) {
    float *p = (float *)malloc((size_t)w * h * 4 * sizeof(float));
    for (size_t i = 0; i < (size_t)w * h; i++) {
      memcpy(p + 4 * i, rgb + 3 * i, 3 * sizeof(float));
      p[4 * i + 3] = variant == 0 ? 0.5f : ((i % 2) ? NAN : -3.0f);
    }
    const char *name = variant == 0 ? "RGBA (alpha 0.5)" : "RGBA (alpha NaN / -3: ignored)";
    m = make_map(p, w, h, 4, 0, NULL);
    if (m) {
      check_eval_against(m, rgb, w, h, 3, (size_t)w * 3, name);
      check_weights(m, rgb, w, h, 3, (size_t)w * 3, 0, 0, name);
      ae_envmap_info info;
      TU_OK(ae_envmap_get_info(m, &info));
      TU_CHECK(info.channels == 3, "%s: info.channels %u, expected 3", name, info.channels);
      TU_CHECK(info.negative_clamped == 0 && info.nonfinite_zeroed == 0,
               "%s: alpha counted (negative %llu, nonfinite %llu)", name,
               (unsigned long long)info.negative_clamped, (unsigned long long)info.nonfinite_zeroed);
      ae_envmap_release(m);
    }
    /* RGBA with a padded stride */
    if (variant == 0) {
      size_t sf = (size_t)w * 4 + 3;
      float *q = (float *)malloc(sf * h * sizeof(float));
      for (uint32_t y = 0; y < h; y++) {
        memcpy(q + y * sf, p + (size_t)y * w * 4, (size_t)w * 4 * sizeof(float));
        for (int k = 0; k < 3; k++) q[y * sf + w * 4 + k] = NAN;
      }
      m = make_map(q, w, h, 4, sf * sizeof(float), NULL);
      if (m) {
        check_eval_against(m, rgb, w, h, 3, (size_t)w * 3, "RGBA padded stride");
        ae_envmap_release(m);
      }
      free(q);
    }
    free(p);
  }

  /* 1 channel, packed and padded */
  {
    float *one = random_rgb(w, h, 1, 12);
    m = make_map(one, w, h, 1, 0, NULL);
    if (m) {
      check_eval_against(m, one, w, h, 1, w, "1-channel");
      check_weights(m, one, w, h, 1, w, 0, 0, "1-channel");
      ae_envmap_info info;
      TU_OK(ae_envmap_get_info(m, &info));
      TU_CHECK(info.channels == 1, "1-channel: info.channels %u", info.channels);
      ae_envmap_release(m);
    }
    size_t sf = w + 9;
    float *p = (float *)malloc(sf * h * sizeof(float));
    for (uint32_t y = 0; y < h; y++) {
      memcpy(p + y * sf, one + (size_t)y * w, w * sizeof(float));
      for (size_t k = w; k < sf; k++) p[y * sf + k] = NAN;
    }
    m = make_map(p, w, h, 1, sf * sizeof(float), NULL);
    if (m) {
      check_eval_against(m, one, w, h, 1, w, "1-channel padded stride");
      ae_envmap_release(m);
    }
    free(p);
    free(one);
  }

  /* constant map */
  {
    float *c = aet_make_constant(16, 8, 2.0f);
    if (c) {
      m = make_map(c, 16, 8, 3, 0, NULL);
      if (m) {
        ae_envmap_info info;
        TU_OK(ae_envmap_get_info(m, &info));
        TU_CHECK(info.is_constant == 1, "constant map: is_constant %d", info.is_constant);
        TU_CHECK(tu_rel_err(info.total_weight, 2.0 * 4 * TU_PI) < 1e-6,
                 "constant map: total weight %.9g, expected %.9g", info.total_weight,
                 2.0 * 4 * TU_PI);
        TU_CHECK(info.positive_pixels == 16 * 8, "constant map: positive_pixels %llu",
                 (unsigned long long)info.positive_pixels);
        ae_envmap_release(m);
      }
      free(c);
    }
  }
  free(rgb);
}

int main(void) {
  clock_t t0 = clock();
  /* round trips: every pixel of small maps */
  const uint32_t small[][2] = {{1, 1}, {2, 1}, {1, 2}, {3, 7}, {7, 3}, {4, 2}, {64, 32},
                               {37, 19}, {1000, 499}, {360, 180}};
  for (size_t i = 0; i < sizeof small / sizeof small[0]; i++)
    test_roundtrip_all(small[i][0], small[i][1]);
  /* random pixels, seam columns and pole rows of large maps */
  test_roundtrip_large(4096, 2048, 100000);
  test_roundtrip_large(1u << 20, 4, 100000);
  test_roundtrip_large(4, 1u << 20, 100000);

  const uint32_t dm[][2] = {{64, 32}, {3, 7}, {1000, 499}, {1, 1}};
  for (size_t i = 0; i < sizeof dm / sizeof dm[0]; i++) test_direction_mapping(dm[i][0], dm[i][1], 100000);

  const uint32_t sp[][2] = {{64, 32}, {3, 7}, {1, 1}, {2, 2}, {1000, 499}, {4096, 2048},
                            {1u << 20, 2}, {5, 1u << 20}};
  for (size_t i = 0; i < sizeof sp / sizeof sp[0]; i++) test_special_directions(sp[i][0], sp[i][1]);

  test_rotation();

  test_solid_angles(64, 32, 1e-9);
  test_solid_angles(3, 7, 1e-9);
  test_solid_angles(1, 1, 1e-9);
  test_solid_angles(1000, 499, 1e-9);
  test_solid_angles(4096, 2048, 1e-8);
  /* A literal cos difference loses ~2.5e-5 relative at the poles at this
     height; the tolerance allows that, the info line shows what we got. */
  test_solid_angles(2, 1u << 20, 1e-4);

  test_eval_and_weights();

  tu_info("time %.2f s (CPU)", (double)(clock() - t0) / CLOCKS_PER_SEC);
  return tu_finish();
}
