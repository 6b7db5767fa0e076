/* Statistical tests of the classical tiled sampler.

   For each map: pixel probabilities sum to 1; the pdf is positive exactly
   where the weight is; the pdf integrates to 1 (quadrature and Monte Carlo);
   every sample is self-consistent (pdf(direction) == sample.pdf bit for bit,
   direction -> pixel == sample pixel, tile index); sampled DIRECTIONS follow
   the pdf (chi-square, binned by the test's own atan2 mapping into unions of
   pixels, expected probabilities from ae_sampler_pixel_probability); positions
   inside pixels are uniform in (cos theta, phi); Monte Carlo estimates of the
   integral of luminance (L / pdf) and of the support's solid angle (1 / pdf)
   are unbiased; edge values of u. Then sample_tile / sample_rect against
   their conditional distributions.

   Fixed seeds. A chi-square test fails when p < 1e-6 (false-failure
   probability 1e-6 per test for a correct sampler); a Monte Carlo mean fails
   outside 4 standard errors (two-sided normal tail 6.3e-5 per test) plus a
   relative floor of 1e-6 for float rounding of pdf and radiance (the
   estimators are nearly zero-variance when pdf ~ L, so the float rounding of
   each pixel's pdf would otherwise exceed 4 sigma). With about 40 such tests
   the chance that a correct library fails with some seed is below 3e-3. */
#define _POSIX_C_SOURCE 200809L
#include "test_util.h"
#include "testmaps.h"

#include <pthread.h>
#include <time.h>

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

typedef struct map_case {
  const char *name;
  float *img; /* RGB, packed; owned */
  uint32_t w, h;
  const float *rot; /* world_to_map or NULL */
  uint32_t tile_rows, tile_cols; /* config; 0 = default */
  uint32_t exp_tr, exp_tc;       /* expected tile counts */
  uint32_t nsamples;
  uint32_t bins_x, bins_y; /* chi-square bins: a bins_x x bins_y grid of pixel blocks */
  int mc_uniform;          /* Monte Carlo integral of the pdf with uniform directions */
  int pooled_uniformity;   /* pooled within-pixel position test */
  uint64_t seed;
  uint32_t channels;       /* of img; 0 = 3 */
  uint32_t imp_channel;    /* 0 = luminance, k + 1 = AE_IMPORTANCE_CHANNEL k */
} map_case;

typedef struct ctx {
  const map_case *c;
  ae_envmap *map;
  ae_sampler *s;
  uint32_t w, h, tr, tc;
  double *weight; /* per pixel */
  double *prob;   /* per pixel */
  double *omega;  /* per row */
  ae_tile_info *tiles;
  double total_weight;
  int table_skipped;
} ctx;

static size_t pix(const ctx *x, uint32_t px, uint32_t py) { return (size_t)py * x->w + px; }

static uint32_t tile_of_pixel(const ctx *x, uint32_t px, uint32_t py) {
  return tu_tile_of(py, x->h, x->tr) * x->tc + tu_tile_of(px, x->w, x->tc);
}

static void ref_pixel_world(const ctx *x, const float d[3], uint32_t *px, uint32_t *py) {
  double md[3];
  tu_apply_rot(x->c->rot, d, md);
  tu_ref_pixel(md, x->w, x->h, px, py);
}

/* Fractional position inside pixel (px, py): fu across the column (in u),
   fc across the row band in cos(theta), both in [0, 1). */
static void frac_in_pixel(const ctx *x, const float d[3], uint32_t px, uint32_t py, double *fu,
                          double *fc) {
  double md[3];
  tu_apply_rot(x->c->rot, d, md);
  double u, v;
  tu_ref_uv(md, &u, &v);
  double f = u * x->w - px;
  if (f >= 1.0) f -= x->w; /* the seam: u = 1 belongs to column 0 */
  if (f < 0.0) f += x->w;
  *fu = f;
  double len = sqrt(md[0] * md[0] + md[1] * md[1] + md[2] * md[2]);
  double cy = md[1] / len;
  double ct = cos(TU_PI * py / x->h), cb = cos(TU_PI * (py + 1.0) / x->h);
  *fc = (ct - cy) / (ct - cb);
}

/* Returns NULL if the sample is valid, else a reason. */
static const char *sample_problem(const ctx *x, const ae_sample *smp) {
  const float *d = smp->direction;
  if (!isfinite(d[0]) || !isfinite(d[1]) || !isfinite(d[2])) return "non-finite direction";
  double len = sqrt((double)d[0] * d[0] + (double)d[1] * d[1] + (double)d[2] * d[2]);
  if (fabs(len - 1.0) > 1e-5) return "direction not unit length";
  if (!(smp->pdf > 0) || !isfinite(smp->pdf)) return "pdf not positive and finite";
  if (smp->pixel_x >= x->w || smp->pixel_y >= x->h) return "pixel outside the map";
  float p2 = -1;
  if (ae_sampler_pdf(x->s, d, &p2) != AE_SUCCESS) return "ae_sampler_pdf failed";
  if (!tu_same_float(p2, smp->pdf)) return "ae_sampler_pdf(direction) != sample.pdf";
  uint32_t px = 0, py = 0;
  if (ae_envmap_direction_to_pixel(x->map, d, &px, &py) != AE_SUCCESS)
    return "direction_to_pixel failed";
  if (px != smp->pixel_x || py != smp->pixel_y)
    return "direction_to_pixel(direction) != sample pixel";
  if (x->weight[pix(x, px, py)] <= 0) return "pixel of weight 0 sampled";
  if (smp->tile != tile_of_pixel(x, px, py)) return "tile index does not match the pixel";
  const ae_rect *r = &x->tiles[smp->tile].rect;
  if (px < r->x0 || px >= r->x1 || py < r->y0 || py >= r->y1) return "pixel outside its tile's rect";
  return NULL;
}

static int same_sample(const ae_sample *a, const ae_sample *b) {
  return tu_same_float(a->direction[0], b->direction[0]) &&
         tu_same_float(a->direction[1], b->direction[1]) &&
         tu_same_float(a->direction[2], b->direction[2]) && tu_same_float(a->pdf, b->pdf) &&
         a->tile == b->tile && a->pixel_x == b->pixel_x && a->pixel_y == b->pixel_y;
}

/* ---- edge values of u ---- */

static void test_edge_u(const ctx *x) {
  const char *name = x->c->name;
  const float one_m = 0x1.fffffep-1f; /* largest float below 1 = 1 - 2^-24 */
  const float den = 0x1p-149f;        /* smallest denormal */
  const float den2 = 1e-40f;
  const float vals[][2] = {{0, 0},         {0, one_m},     {one_m, 0},      {1, 1},
                           {one_m, one_m}, {den, den},     {den2, den},     {den, 1},
                           {1, den},       {0.5f, 1},      {1, 0.5f},       {0, 1},
                           {1, 0},         {0x1p-24f, 0},  {0.5f, 0.5f},    {0x1.fffffcp-1f, 1}};
  ae_sample smp[sizeof vals / sizeof vals[0]];
  for (size_t i = 0; i < sizeof vals / sizeof vals[0]; i++) {
    memset(&smp[i], 0xff, sizeof smp[i]);
    ae_status st = ae_sampler_sample(x->s, vals[i], &smp[i]);
    TU_CHECK(st == AE_SUCCESS, "%s: u = (%a, %a): %s (%s)", name, vals[i][0], vals[i][1],
             ae_status_string(st), ae_last_error_message());
    if (st != AE_SUCCESS) continue;
    const char *why = sample_problem(x, &smp[i]);
    TU_CHECK(why == NULL, "%s: u = (%a, %a): %s", name, vals[i][0], vals[i][1], why);
  }
  /* u = 1 is treated as 1 - 2^-24 */
  TU_CHECK(same_sample(&smp[3], &smp[4]), "%s: u = (1, 1) differs from (1-2^-24, 1-2^-24)", name);
  {
    ae_sample a, b;
    float u1[2] = {0.5f, 1}, u2[2] = {0.5f, one_m}, u3[2] = {1, 0.25f}, u4[2] = {one_m, 0.25f};
    TU_OK(ae_sampler_sample(x->s, u1, &a));
    TU_OK(ae_sampler_sample(x->s, u2, &b));
    TU_CHECK(same_sample(&a, &b), "%s: u = (0.5, 1) differs from (0.5, 1-2^-24)", name);
    TU_OK(ae_sampler_sample(x->s, u3, &a));
    TU_OK(ae_sampler_sample(x->s, u4, &b));
    TU_CHECK(same_sample(&a, &b), "%s: u = (1, 0.25) differs from (1-2^-24, 0.25)", name);
  }
  /* u = (0, 0): the first pixel with q > 0 of the first tile with energy */
  {
    uint32_t ntiles = x->tr * x->tc, t;
    for (t = 0; t < ntiles && x->tiles[t].energy == 0; t++) {
    }
    int found = 0;
    uint32_t fx = 0, fy = 0;
    if (x->table_skipped) {
      /* constant map, no table: the first pixel of the first tile */
      found = t == 0;
    } else if (t < ntiles) {
      const ae_rect *r = &x->tiles[t].rect;
      for (uint32_t py = r->y0; py < r->y1 && !found; py++)
        for (uint32_t px = r->x0; px < r->x1 && !found; px++) {
          ae_rect one = {px, py, px + 1, py + 1};
          uint64_t un = 0;
          if (ae_sampler_tile_rect_units(x->s, t, &one, &un) == AE_SUCCESS && un > 0) {
            found = 1;
            fx = px;
            fy = py;
          }
        }
    }
    TU_CHECK(found, "%s: no tile with energy / no pixel with units", name);
    if (found)
      TU_CHECK(smp[0].tile == t && smp[0].pixel_x == fx && smp[0].pixel_y == fy,
               "%s: u = (0, 0) -> tile %u pixel (%u, %u), expected tile %u pixel (%u, %u)", name,
               smp[0].tile, smp[0].pixel_x, smp[0].pixel_y, t, fx, fy);
  }
  /* out of range */
  const float bad[][2] = {{-1e-7f, 0.5f}, {0.5f, -1e-7f},     {1.0000001f, 0}, {0, 1.0000001f},
                          {NAN, 0.5f},    {0.5f, NAN},        {INFINITY, 0},   {0, -INFINITY},
                          {-den, 0},      {2.0f, 2.0f}};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    ae_sample o;
    ae_status st = ae_sampler_sample(x->s, bad[i], &o);
    TU_CHECK(st == AE_ERROR_OUT_OF_RANGE, "%s: u = (%a, %a) gave %s, expected AE_ERROR_OUT_OF_RANGE",
             name, bad[i][0], bad[i][1], ae_status_string(st));
  }
  /* -0.0: not negative in IEEE terms; the header does not say (reported) */
  {
    ae_sample o, z;
    float u[2] = {-0.0f, -0.0f}, u0[2] = {0, 0};
    ae_status st = ae_sampler_sample(x->s, u, &o);
    ae_sampler_sample(x->s, u0, &z);
    if (x->c == NULL || x->c->seed == 1)
      tu_info("(open) u = (-0, -0) -> %s%s", ae_status_string(st),
              st == AE_SUCCESS ? (same_sample(&o, &z) ? " (same as u = 0)" : " (differs from u = 0!)")
                               : "");
  }
}

/* ---- per-pixel checks: probabilities, pdf ---- */

static void test_pixels(ctx *x) {
  const char *name = x->c->name;
  long double psum = 0, quad = 0;
  uint64_t bad_pos = 0, bad_zero = 0, bad_val = 0, fails = 0;
  double max_rel = 0;
  for (uint32_t py = 0; py < x->h; py++)
    for (uint32_t px = 0; px < x->w; px++) {
      size_t i = pix(x, px, py);
      psum += x->prob[i];
      float d[3], p = -1;
      if (ae_envmap_pixel_to_direction(x->map, px + 0.5, py + 0.5, d) != AE_SUCCESS ||
          ae_sampler_pdf(x->s, d, &p) != AE_SUCCESS) {
        fails++;
        continue;
      }
      quad += (long double)p * x->omega[py];
      if (x->weight[i] > 0) {
        if (!(p > 0)) bad_pos++;
        if (!(x->prob[i] > 0)) bad_pos++;
      } else {
        if (p != 0) bad_zero++;
        if (x->prob[i] != 0) bad_zero++;
      }
      double e = x->prob[i] / x->omega[py];
      double r = tu_rel_err(p, e);
      if (r > max_rel) max_rel = r;
      if (r > 1e-6) bad_val++;
    }
  TU_CHECK(fails == 0, "%s: %llu pixel-centre pdf queries failed", name, (unsigned long long)fails);
  TU_CHECK(fabsl(psum - 1) <= 1e-9, "%s: pixel probabilities sum to 1 + %.3g", name,
           (double)(psum - 1));
  TU_CHECK(bad_pos == 0, "%s: %llu pixels with weight > 0 have pdf or probability 0", name,
           (unsigned long long)bad_pos);
  TU_CHECK(bad_zero == 0, "%s: %llu pixels with weight 0 have pdf or probability > 0", name,
           (unsigned long long)bad_zero);
  TU_CHECK(bad_val == 0, "%s: pdf(pixel centre) != P(pixel)/Omega on %llu pixels (max rel %.3g)",
           name, (unsigned long long)bad_val, max_rel);
  TU_CHECK(fabsl(quad - 1) <= 1e-6, "%s: quadrature of the pdf = 1 + %.3g", name,
           (double)(quad - 1));

  /* tiles: probabilities and units consistent with the pixels */
  uint32_t nt = x->tr * x->tc;
  long double tsum = 0;
  uint64_t tile_bad = 0;
  for (uint32_t t = 0; t < nt; t++) {
    const ae_tile_info *ti = &x->tiles[t];
    tsum += ti->probability;
    long double ps = 0;
    for (uint32_t py = ti->rect.y0; py < ti->rect.y1; py++)
      for (uint32_t px = ti->rect.x0; px < ti->rect.x1; px++) ps += x->prob[pix(x, px, py)];
    if (fabsl(ps - ti->probability) > 1e-12 + 1e-9 * ti->probability) tile_bad++;
    /* (a constant map holds no table: its units are not asserted) */
    if ((!x->table_skipped && (ti->units > 0) != (ti->energy > 0)) ||
        (ti->probability > 0) != (ti->energy > 0))
      tile_bad++;
  }
  TU_CHECK(tile_bad == 0, "%s: %llu tiles whose probability/units disagree with their pixels", name,
           (unsigned long long)tile_bad);
  TU_CHECK(fabsl(tsum - 1) <= 1e-9, "%s: tile probabilities sum to 1 + %.3g", name,
           (double)(tsum - 1));
}

static void test_mc_uniform(const ctx *x) {
  aet_rng rng;
  aet_rng_seed(&rng, x->c->seed * 7919 + 3);
  const int n = 200000;
  double s1 = 0, s2 = 0;
  int fails = 0;
  for (int i = 0; i < n; i++) {
    double z = 1.0 - 2.0 * aet_rng_double(&rng);
    double phi = 2.0 * TU_PI * aet_rng_double(&rng);
    double r = sqrt(fmax(0.0, 1.0 - z * z));
    float d[3] = {(float)(r * cos(phi)), (float)z, (float)(r * sin(phi))};
    float p;
    if (ae_sampler_pdf(x->s, d, &p) != AE_SUCCESS) {
      fails++;
      continue;
    }
    double v = 4.0 * TU_PI * p;
    s1 += v;
    s2 += v * v;
  }
  double mean = s1 / n, var = fmax(0.0, s2 / n - mean * mean);
  double se = sqrt(var / n);
  TU_CHECK(fails == 0, "%s: %d pdf queries failed", x->c->name, fails);
  TU_CHECK(fabs(mean - 1.0) <= 4 * se + 1e-6,
           "%s: Monte Carlo integral of the pdf (uniform directions) = %.6f +- %.2g", x->c->name,
           mean, se);
}

/* ---- sampling ---- */

static void bin_setup(const ctx *x, uint32_t *bx, uint32_t *by) {
  *bx = x->c->bins_x ? x->c->bins_x : x->w;
  *by = x->c->bins_y ? x->c->bins_y : x->h;
  if (*bx > x->w) *bx = x->w;
  if (*by > x->h) *by = x->h;
}

static size_t bin_of(const ctx *x, uint32_t bx, uint32_t by, uint32_t px, uint32_t py) {
  return (size_t)((uint64_t)py * by / x->h) * bx + (size_t)((uint64_t)px * bx / x->w);
}

static void test_sampling(const ctx *x) {
  const char *name = x->c->name;
  uint32_t bx, by;
  bin_setup(x, &bx, &by);
  size_t nb = (size_t)bx * by;
  double *bprob = (double *)calloc(nb, sizeof(double));
  uint64_t *bobs = (uint64_t *)calloc(nb, sizeof(uint64_t));
  for (uint32_t py = 0; py < x->h; py++)
    for (uint32_t px = 0; px < x->w; px++) bprob[bin_of(x, bx, by, px, py)] += x->prob[pix(x, px, py)];

  enum { UB = 8 };
  uint64_t ucount[UB * UB];
  memset(ucount, 0, sizeof ucount);
  uint64_t uobs_n = 0;

  aet_rng rng;
  aet_rng_seed(&rng, x->c->seed);
  const uint32_t n = x->c->nsamples;
  uint64_t fails = 0, problems = 0, ref_mismatch = 0, pdf_bad = 0;
  const char *first_problem = NULL;
  double max_pdf_rel = 0;
  double l1 = 0, l2 = 0, o1 = 0, o2 = 0; /* L/pdf and 1/pdf */
  double t0 = now_s();
  for (uint32_t i = 0; i < n; i++) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample smp;
    if (ae_sampler_sample(x->s, u, &smp) != AE_SUCCESS) {
      fails++;
      continue;
    }
    const char *why = sample_problem(x, &smp);
    if (why) {
      if (!first_problem) first_problem = why;
      problems++;
      continue;
    }
    double e = x->prob[pix(x, smp.pixel_x, smp.pixel_y)] / x->omega[smp.pixel_y];
    double r = tu_rel_err(smp.pdf, e);
    if (r > max_pdf_rel) max_pdf_rel = r;
    if (r > 1e-6) pdf_bad++;
    /* bin by the direction, with the test's own mapping */
    uint32_t rx, ry;
    ref_pixel_world(x, smp.direction, &rx, &ry);
    if (rx != smp.pixel_x || ry != smp.pixel_y) ref_mismatch++;
    bobs[bin_of(x, bx, by, rx, ry)]++;
    if (x->c->pooled_uniformity && rx == smp.pixel_x && ry == smp.pixel_y) {
      double fu, fc;
      frac_in_pixel(x, smp.direction, rx, ry, &fu, &fc);
      int iu = (int)floor(fu * UB), ic = (int)floor(fc * UB);
      if (iu < 0) iu = 0;
      if (iu >= UB) iu = UB - 1;
      if (ic < 0) ic = 0;
      if (ic >= UB) ic = UB - 1;
      ucount[ic * UB + iu]++;
      uobs_n++;
    }
    /* unbiasedness */
    float rgb[3];
    if (ae_envmap_eval(x->map, smp.direction, rgb) != AE_SUCCESS) {
      fails++;
      continue;
    }
    double imp = x->c->imp_channel ? rgb[x->c->imp_channel - 1] : tu_luminance(rgb);
    double lv = imp / smp.pdf;
    l1 += lv;
    l2 += lv * lv;
    double ov = 1.0 / smp.pdf;
    o1 += ov;
    o2 += ov * ov;
  }
  double dt = now_s() - t0;
  TU_CHECK(fails == 0, "%s: %llu of %u sample/eval calls failed", name, (unsigned long long)fails,
           n);
  TU_CHECK(problems == 0, "%s: %llu of %u samples invalid (first: %s)", name,
           (unsigned long long)problems, n, first_problem ? first_problem : "");
  TU_CHECK(pdf_bad == 0, "%s: %llu samples with pdf != P(pixel)/Omega (max rel %.3g)", name,
           (unsigned long long)pdf_bad, max_pdf_rel);
  /* the library's float direction and the test's double mapping may disagree
     on a cell edge; 1e-4 of the samples is far above float rounding */
  TU_CHECK(ref_mismatch <= n / 10000 + 1,
           "%s: %llu samples whose direction maps (test's atan2 mapping) to another pixel", name,
           (unsigned long long)ref_mismatch);

  tu_chi2_result c = tu_chi2(bprob, bobs, nb, n - fails - problems, 5.0);
  TU_CHECK(c.impossible == 0, "%s: %llu samples in bins of probability 0", name,
           (unsigned long long)c.impossible);
  TU_CHECK(c.p >= TU_CHI2_ALPHA, "%s: chi-square %.1f, df %d, p = %.3g", name, c.chi2, c.df, c.p);
  tu_info("%-28s %7u samples, %5d bins, chi2 %9.1f, df %5d, p %.3f, %.2f us/sample (+checks)",
          name, n, c.bins, c.chi2, c.df, c.p, 1e6 * dt / n);

  if (x->c->pooled_uniformity) {
    double up[UB * UB];
    for (int i = 0; i < UB * UB; i++) up[i] = 1.0 / (UB * UB);
    tu_chi2_result cu = tu_chi2(up, ucount, UB * UB, uobs_n, 5.0);
    TU_CHECK(cu.p >= TU_CHI2_ALPHA,
             "%s: pooled position inside pixels not uniform in (cos theta, phi): chi2 %.1f df %d p %.3g",
             name, cu.chi2, cu.df, cu.p);
    tu_info("%-28s pooled in-pixel uniformity: chi2 %.1f, df %d, p %.3f", name, cu.chi2, cu.df, cu.p);
  }

  /* unbiasedness: E[L/pdf] = total weight; E[1/pdf] = solid angle of the support */
  long double support = 0;
  for (uint32_t py = 0; py < x->h; py++)
    for (uint32_t px = 0; px < x->w; px++)
      if (x->prob[pix(x, px, py)] > 0) support += x->omega[py];
  uint64_t m = n - fails - problems;
  if (m > 1) {
    double lm = l1 / m, lse = sqrt(fmax(0.0, l2 / m - lm * lm) / m);
    double om = o1 / m, ose = sqrt(fmax(0.0, o2 / m - om * om) / m);
    TU_CHECK(fabs(lm - x->total_weight) <= 4 * lse + 1e-6 * x->total_weight,
             "%s: E[importance/pdf] = %.9g +- %.2g, total weight %.9g (%.1f sigma)", name, lm, lse,
             x->total_weight, lse > 0 ? fabs(lm - x->total_weight) / lse : 0.0);
    TU_CHECK(fabs(om - (double)support) <= 4 * ose + 1e-6 * (double)support,
             "%s: E[1/pdf] = %.9g +- %.2g, support solid angle %.9g", name, om, ose,
             (double)support);
  }
  free(bprob);
  free(bobs);
}

/* ---- within-pixel uniformity on a hot-pixel map ---- */

static void test_hot_pixel_uniformity(uint32_t w, uint32_t h, uint32_t hx, uint32_t hy,
                                      uint64_t seed) {
  char name[64];
  snprintf(name, sizeof name, "hot pixel (%u,%u) of %ux%u", hx, hy, w, h);
  float *img = aet_make_hot_pixel(w, h, hx, hy, 1000.0f);
  if (!img) {
    TU_CHECK(img != NULL, "aet_make_hot_pixel");
    return;
  }
  ae_image_view v = {img, w, h, 3, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  if (!TU_OK_IF(ae_envmap_create(&v, NULL, &m))) {
    free(img);
    return;
  }
  free(img);
  if (!TU_OK_IF(ae_sampler_create(m, NULL, &s))) {
    ae_envmap_release(m);
    return;
  }
  enum { K = 8, KM = 32 };
  uint64_t joint[K * K], mu[KM], mc[KM];
  memset(joint, 0, sizeof joint);
  memset(mu, 0, sizeof mu);
  memset(mc, 0, sizeof mc);
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  const uint32_t n = 100000;
  uint64_t wrong = 0;
  double ct = cos(TU_PI * hy / h), cb = cos(TU_PI * (hy + 1.0) / h);
  double omega = tu_row_omega(hy, w, h);
  float pdf0 = 0;
  uint64_t pdf_differs = 0;
  for (uint32_t i = 0; i < n; i++) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample smp;
    if (ae_sampler_sample(s, u, &smp) != AE_SUCCESS) {
      wrong++;
      continue;
    }
    double d[3] = {smp.direction[0], smp.direction[1], smp.direction[2]};
    uint32_t rx, ry;
    tu_ref_pixel(d, w, h, &rx, &ry);
    if (rx != hx || ry != hy || smp.pixel_x != hx || smp.pixel_y != hy) {
      wrong++;
      continue;
    }
    if (i == 0) pdf0 = smp.pdf;
    if (!tu_same_float(smp.pdf, pdf0)) pdf_differs++;
    double uu, vv;
    tu_ref_uv(d, &uu, &vv);
    double fu = uu * w - hx;
    double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    double fc = (ct - d[1] / len) / (ct - cb);
    int iu = (int)floor(fu * K), ic = (int)floor(fc * K);
    int ju = (int)floor(fu * KM), jc = (int)floor(fc * KM);
    if (iu < 0 || iu >= K || ic < 0 || ic >= K || ju < 0 || ju >= KM || jc < 0 || jc >= KM) {
      wrong++;
      continue;
    }
    joint[ic * K + iu]++;
    mu[ju]++;
    mc[jc]++;
  }
  TU_CHECK(wrong == 0, "%s: %llu samples outside the hot pixel or failed", name,
           (unsigned long long)wrong);
  TU_CHECK(pdf_differs == 0, "%s: pdf varies inside the pixel", name);
  TU_CHECK(tu_rel_err(pdf0, 1.0 / omega) < 1e-6, "%s: pdf %.9g, expected 1/Omega = %.9g", name,
           pdf0, 1.0 / omega);
  double pj[K * K], pm[KM];
  for (int i = 0; i < K * K; i++) pj[i] = 1.0 / (K * K);
  for (int i = 0; i < KM; i++) pm[i] = 1.0 / KM;
  uint64_t nn = n - wrong;
  tu_chi2_result a = tu_chi2(pj, joint, K * K, nn, 5.0);
  tu_chi2_result b = tu_chi2(pm, mu, KM, nn, 5.0);
  tu_chi2_result c = tu_chi2(pm, mc, KM, nn, 5.0);
  TU_CHECK(a.p >= TU_CHI2_ALPHA, "%s: joint (cos theta, phi) 8x8: chi2 %.1f df %d p %.3g", name,
           a.chi2, a.df, a.p);
  TU_CHECK(b.p >= TU_CHI2_ALPHA, "%s: phi marginal (32 bins): chi2 %.1f df %d p %.3g", name, b.chi2,
           b.df, b.p);
  TU_CHECK(c.p >= TU_CHI2_ALPHA, "%s: cos(theta) marginal (32 bins): chi2 %.1f df %d p %.3g", name,
           c.chi2, c.df, c.p);
  tu_info("%-28s in-pixel: joint p %.3f, phi p %.3f, cos p %.3f", name, a.p, b.p, c.p);
  ae_sampler_release(s);
  ae_envmap_release(m);
}

/* ---- sample_tile / sample_rect on every map ----

   Conditional pixel probabilities from the whole-map ones:
     P(pixel | tile) = P(pixel) / P(tile)  (= q / Q_t),
     P(pixel | rect) = (P(pixel) / P(tile) * E_t) / rect_weight
   (which also holds for a constant map without a table). */
static void check_restricted(const ctx *x, int is_rect, uint32_t tile, ae_rect r, uint64_t seed) {
  const char *name = x->c->name;
  uint32_t rw = r.x1 - r.x0, rh = r.y1 - r.y0;
  double *p = (double *)calloc((size_t)rw * rh, sizeof(double));
  uint64_t *obs = (uint64_t *)calloc((size_t)rw * rh, sizeof(uint64_t));
  double rect_w = 0;
  if (is_rect) TU_OK(ae_sampler_rect_weight(x->s, &r, &rect_w));
  long double sum = 0;
  for (uint32_t py = r.y0; py < r.y1; py++)
    for (uint32_t px = r.x0; px < r.x1; px++) {
      uint32_t t = tile_of_pixel(x, px, py);
      const ae_tile_info *ti = &x->tiles[t];
      double c = ti->probability > 0 ? x->prob[pix(x, px, py)] / ti->probability : 0.0;
      if (is_rect) c = c * ti->energy / rect_w;
      p[(py - r.y0) * rw + (px - r.x0)] = c;
      sum += c;
    }
  TU_CHECK(fabsl(sum - 1) < 1e-6, "%s: %s conditional probabilities sum to 1 + %.3g", name,
           is_rect ? "rect" : "tile", (double)(sum - 1));
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  const uint32_t n = 20000;
  uint64_t bad = 0, pdfbad = 0, fails = 0;
  const char *why = NULL;
  for (uint32_t i = 0; i < n; i++) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    if (i < 4) u[0] = u[1] = (i == 0) ? 0.0f : (i == 1 ? 1.0f : (i == 2 ? 0x1.fffffep-1f : 0x1p-149f));
    ae_sample smp;
    ae_status st = is_rect ? ae_sampler_sample_rect(x->s, &r, u, &smp)
                           : ae_sampler_sample_tile(x->s, tile, u, &smp);
    if (st != AE_SUCCESS) {
      fails++;
      continue;
    }
    const float *d = smp.direction;
    double len = sqrt((double)d[0] * d[0] + (double)d[1] * d[1] + (double)d[2] * d[2]);
    uint32_t px = 0, py = 0, rx, ry;
    if (!(fabs(len - 1) < 1e-5)) {
      why = "direction not unit length";
      bad++;
      continue;
    }
    if (ae_envmap_direction_to_pixel(x->map, d, &px, &py) != AE_SUCCESS || px != smp.pixel_x ||
        py != smp.pixel_y) {
      why = "direction_to_pixel != sample pixel";
      bad++;
      continue;
    }
    if (px < r.x0 || px >= r.x1 || py < r.y0 || py >= r.y1) {
      why = "sample outside the tile/rect";
      bad++;
      continue;
    }
    if (smp.tile != tile_of_pixel(x, px, py) || (!is_rect && smp.tile != tile)) {
      why = "tile index";
      bad++;
      continue;
    }
    double c = p[(py - r.y0) * rw + (px - r.x0)];
    if (!(c > 0)) {
      why = "pixel of conditional probability 0";
      bad++;
      continue;
    }
    if (tu_rel_err(smp.pdf, c / x->omega[py]) > 1e-5) pdfbad++;
    ref_pixel_world(x, d, &rx, &ry);
    if (rx >= r.x0 && rx < r.x1 && ry >= r.y0 && ry < r.y1) obs[(ry - r.y0) * rw + (rx - r.x0)]++;
  }
  tu_chi2_result cr = tu_chi2(p, obs, (size_t)rw * rh, n - fails - bad, 5.0);
  TU_CHECK(fails == 0, "%s: %llu %s calls failed (%s)", name, (unsigned long long)fails,
           is_rect ? "sample_rect" : "sample_tile", ae_last_error_message());
  TU_CHECK(bad == 0, "%s: %llu bad %s samples (%s)", name, (unsigned long long)bad,
           is_rect ? "sample_rect" : "sample_tile", why ? why : "");
  TU_CHECK(pdfbad == 0, "%s: %llu %s samples whose pdf is not the conditional density", name,
           (unsigned long long)pdfbad, is_rect ? "sample_rect" : "sample_tile");
  TU_CHECK(cr.impossible == 0 && cr.p >= TU_CHI2_ALPHA, "%s: %s [%u,%u)x[%u,%u): chi2 %.1f df %d p %.3g",
           name, is_rect ? "sample_rect" : "sample_tile", r.x0, r.x1, r.y0, r.y1, cr.chi2, cr.df,
           cr.p);
  free(p);
  free(obs);
}

static void test_restricted(const ctx *x) {
  uint32_t nt = x->tr * x->tc, best = 0;
  for (uint32_t t = 0; t < nt; t++)
    if (x->tiles[t].probability > x->tiles[best].probability) best = t;
  check_restricted(x, 0, best, x->tiles[best].rect, x->c->seed * 31 + 1);
  aet_rng rng;
  aet_rng_seed(&rng, x->c->seed * 31 + 2);
  for (int k = 0; k < 100; k++) {
    uint32_t t = (uint32_t)(aet_rng_next_u64(&rng) % nt);
    if (x->tiles[t].probability > 0) {
      check_restricted(x, 0, t, x->tiles[t].rect, x->c->seed * 31 + 3);
      break;
    }
  }
  for (int k = 0; k < 100; k++) {
    uint32_t a = (uint32_t)(aet_rng_next_u64(&rng) % x->w), b = (uint32_t)(aet_rng_next_u64(&rng) % x->w);
    uint32_t c = (uint32_t)(aet_rng_next_u64(&rng) % x->h), d = (uint32_t)(aet_rng_next_u64(&rng) % x->h);
    ae_rect r = {a < b ? a : b, c < d ? c : d, (a < b ? b : a) + 1, (c < d ? d : c) + 1};
    if ((uint64_t)(r.x1 - r.x0) * (r.y1 - r.y0) > 20000) continue;
    double wgt = 0;
    if (ae_sampler_rect_weight(x->s, &r, &wgt) == AE_SUCCESS && wgt > 0) {
      check_restricted(x, 1, 0, r, x->c->seed * 31 + 4);
      break;
    }
  }
}

/* pdf at special directions: poles, seam, axes */
static void test_special_pdf(const ctx *x) {
  const float dirs[][3] = {{0, 1, 0}, {0, -1, 0}, {0, 0, -1}, {-0.0f, 0, -1}, {0, 0, 1},
                           {1, 0, 0}, {-1, 0, 0}, {1e-7f, 1, 0}, {0, -1, 1e-7f}, {3, 4, 5}};
  int bad = 0;
  for (size_t i = 0; i < sizeof dirs / sizeof dirs[0]; i++) {
    uint32_t px, py;
    float p = -1;
    if (ae_envmap_direction_to_pixel(x->map, dirs[i], &px, &py) != AE_SUCCESS ||
        ae_sampler_pdf(x->s, dirs[i], &p) != AE_SUCCESS ||
        tu_rel_err(p, x->prob[pix(x, px, py)] / x->omega[py]) > 1e-6) {
      if (!bad)
        tu_info("%s: pdf(%g, %g, %g) = %g, pixel (%u, %u) P/Omega %g", x->c->name, dirs[i][0],
                dirs[i][1], dirs[i][2], p, px, py, x->prob[pix(x, px, py)] / x->omega[py]);
      bad++;
    }
  }
  TU_CHECK(bad == 0, "%s: pdf at %d special directions != P(pixel)/Omega", x->c->name, bad);
}

/* ---- u at the edges of the tile / row / column intervals ----

   For chosen tiles, u[0] at the middle of each row's interval and u[1] just
   below and above every column boundary of that row (cumulative units / row
   units), then u[0] just either side of the row boundaries: positions at the
   very edges of pixels, where a float direction can round into the
   neighbouring pixel. Every sample must stay self-consistent. */
static void test_interval_edges(const ctx *x) {
  if (x->table_skipped) return;
  const char *name = x->c->name;
  uint32_t nt = x->tr * x->tc;
  double *cum = (double *)malloc((nt + 1) * sizeof(double));
  cum[0] = 0;
  uint32_t best = 0;
  for (uint32_t t = 0; t < nt; t++) {
    cum[t + 1] = cum[t] + x->tiles[t].probability;
    if (x->tiles[t].probability > x->tiles[best].probability) best = t;
  }
  uint32_t chosen[40], nch = 0;
  if (nt <= 40) {
    for (uint32_t t = 0; t < nt; t++) chosen[nch++] = t;
  } else {
    chosen[nch++] = 0;
    chosen[nch++] = nt - 1;
    chosen[nch++] = best;
    chosen[nch++] = x->tc - 1;
    chosen[nch++] = nt - x->tc;
    aet_rng rng;
    aet_rng_seed(&rng, x->c->seed + 17);
    while (nch < 24) chosen[nch++] = (uint32_t)(aet_rng_next_u64(&rng) % nt);
  }
  uint64_t tried = 0, problems = 0, wrong_row = 0, fails = 0;
  const char *first = NULL;
  const float one_m = 0x1.fffffep-1f;
  for (uint32_t k = 0; k < nch; k++) {
    uint32_t t = chosen[k];
    const ae_tile_info *ti = &x->tiles[t];
    if (!ti->units) continue;
    const ae_rect *r = &ti->rect;
    uint32_t tw = r->x1 - r->x0, th = r->y1 - r->y0;
    uint64_t *un = (uint64_t *)calloc((size_t)tw * th, sizeof(uint64_t));
    for (uint32_t py = 0; py < th; py++)
      for (uint32_t px = 0; px < tw; px++) {
        ae_rect one = {r->x0 + px, r->y0 + py, r->x0 + px + 1, r->y0 + py + 1};
        if (ae_sampler_tile_rect_units(x->s, t, &one, &un[py * tw + px]) != AE_SUCCESS) fails++;
      }
    uint64_t rowcum = 0;
    for (uint32_t py = 0; py < th; py++) {
      uint64_t ru = 0;
      for (uint32_t px = 0; px < tw; px++) ru += un[py * tw + px];
      if (!ru) continue;
      double r0 = cum[t] + ti->probability * (double)rowcum / ti->units;
      double r1 = cum[t] + ti->probability * (double)(rowcum + ru) / ti->units;
      rowcum += ru;
      float mid = (float)(0.5 * (r0 + r1));
      int resolved = (r1 - r0) > 4e-7 && mid > 0 && mid < 1;
      /* u[1] around every column boundary, u[0] mid-row */
      uint64_t cc = 0;
      for (uint32_t px = 0; px <= tw; px++) {
        float b = (float)((double)cc / ru);
        if (px < tw) cc += un[py * tw + px];
        float u1s[3] = {nextafterf(b, -1.0f), b, nextafterf(b, 2.0f)};
        for (int j = 0; j < 3; j++) {
          float u[2] = {mid, u1s[j] < 0 ? 0 : (u1s[j] > 1 ? 1 : u1s[j])};
          ae_sample smp;
          tried++;
          if (ae_sampler_sample(x->s, u, &smp) != AE_SUCCESS) {
            fails++;
            continue;
          }
          const char *why = sample_problem(x, &smp);
          if (why) {
            if (!first) first = why;
            problems++;
          } else if (resolved && (smp.tile != t || smp.pixel_y != r->y0 + py)) {
            wrong_row++;
          }
        }
      }
      /* u[0] either side of the row's boundaries */
      float eu[6] = {nextafterf((float)r0, -1.0f), (float)r0, nextafterf((float)r0, 2.0f),
                     nextafterf((float)r1, -1.0f), (float)r1, nextafterf((float)r1, 2.0f)};
      float u1v[4] = {0, 0x1p-24f, 0.5f, one_m};
      for (int i = 0; i < 6; i++)
        for (int j = 0; j < 4; j++) {
          float u[2] = {eu[i] < 0 ? 0 : (eu[i] > 1 ? 1 : eu[i]), u1v[j]};
          ae_sample smp;
          tried++;
          if (ae_sampler_sample(x->s, u, &smp) != AE_SUCCESS) {
            fails++;
            continue;
          }
          const char *why = sample_problem(x, &smp);
          if (why) {
            if (!first) first = why;
            problems++;
          }
        }
    }
    free(un);
  }
  TU_CHECK(fails == 0, "%s: %llu failed calls in the interval-edge sweep", name,
           (unsigned long long)fails);
  TU_CHECK(problems == 0, "%s: %llu of %llu interval-edge samples invalid (first: %s)", name,
           (unsigned long long)problems, (unsigned long long)tried, first ? first : "");
  TU_CHECK(wrong_row == 0, "%s: %llu interval-edge samples left the row u[0] points at", name,
           (unsigned long long)wrong_row);
  free(cum);
}

/* ---- concurrent queries give the same results as one thread ---- */

typedef struct conc_job {
  const ctx *x;
  const float *u; /* 2n */
  const ae_sample *ref;
  const float *ref_pdf;
  int n;
  int mismatches;
} conc_job;

static void *conc_thread(void *arg) {
  conc_job *j = (conc_job *)arg;
  for (int i = 0; i < j->n; i++) {
    ae_sample smp;
    memset(&smp, 0, sizeof smp);
    float p = -1;
    if (ae_sampler_sample(j->x->s, j->u + 2 * i, &smp) != AE_SUCCESS ||
        ae_sampler_pdf(j->x->s, smp.direction, &p) != AE_SUCCESS ||
        memcmp(&smp, &j->ref[i], sizeof smp) != 0 || !tu_same_float(p, j->ref_pdf[i]))
      j->mismatches++;
  }
  return NULL;
}

static void test_concurrency(const ctx *x) {
  enum { NT = 4, N = 20000 };
  float *u = (float *)malloc(2 * N * sizeof(float));
  ae_sample *ref = (ae_sample *)calloc(N, sizeof(ae_sample));
  float *ref_pdf = (float *)malloc(N * sizeof(float));
  aet_rng rng;
  aet_rng_seed(&rng, 4711);
  for (int i = 0; i < 2 * N; i++) u[i] = aet_rng_float(&rng);
  for (int i = 0; i < N; i++) {
    ae_sampler_sample(x->s, u + 2 * i, &ref[i]);
    ae_sampler_pdf(x->s, ref[i].direction, &ref_pdf[i]);
  }
  pthread_t th[NT];
  conc_job jobs[NT];
  int started = 0;
  for (int k = 0; k < NT; k++) {
    jobs[k] = (conc_job){x, u, ref, ref_pdf, N, 0};
    if (pthread_create(&th[k], NULL, conc_thread, &jobs[k]) == 0) started++;
    else jobs[k].mismatches = -1;
  }
  int mism = 0;
  for (int k = 0; k < NT; k++) {
    if (jobs[k].mismatches >= 0 || k < started) pthread_join(th[k], NULL);
    mism += jobs[k].mismatches;
  }
  TU_CHECK(started == NT, "%s: pthread_create failed", x->c->name);
  TU_CHECK(mism == 0, "%s: %d samples/pdfs from %d concurrent threads differ from one thread",
           x->c->name, mism, NT);
  free(u);
  free(ref);
  free(ref_pdf);
}

/* ---- one map ---- */

static int ctx_open(ctx *x, const map_case *c) {
  memset(x, 0, sizeof *x);
  x->c = c;
  x->w = c->w;
  x->h = c->h;
  ae_envmap_options o;
  ae_envmap_options_init(&o);
  if (c->rot) memcpy(o.world_to_map, c->rot, sizeof o.world_to_map);
  if (c->imp_channel) {
    o.importance = AE_IMPORTANCE_CHANNEL;
    o.importance_channel = c->imp_channel - 1;
  }
  ae_image_view v = {c->img, c->w, c->h, c->channels ? c->channels : 3, 0};
  if (!TU_OK_IF(ae_envmap_create(&v, &o, &x->map))) return 0;
  ae_sampler_config cfg;
  ae_sampler_config_init(&cfg);
  cfg.tile_rows = c->tile_rows;
  cfg.tile_cols = c->tile_cols;
  if (!TU_OK_IF(ae_sampler_create(x->map, &cfg, &x->s))) return 0;
  ae_sampler_info si;
  if (!TU_OK_IF(ae_sampler_get_info(x->s, &si))) return 0;
  TU_CHECK(si.tile_rows == c->exp_tr && si.tile_cols == c->exp_tc,
           "%s: tiles %ux%u, expected %ux%u", c->name, si.tile_rows, si.tile_cols, c->exp_tr,
           c->exp_tc);
  x->tr = si.tile_rows;
  x->tc = si.tile_cols;
  x->table_skipped = si.table_skipped;
  TU_CHECK(si.bytes >= si.table_bytes && si.build_seconds >= 0 && si.build_seconds < 60,
           "%s: sampler info bytes %zu table_bytes %zu build_seconds %g", c->name, si.bytes,
           si.table_bytes, si.build_seconds);
  TU_CHECK(si.tiles_with_energy + si.tiles_skipped == x->tr * x->tc,
           "%s: tiles_with_energy %u + skipped %u != %u", c->name, si.tiles_with_energy,
           si.tiles_skipped, x->tr * x->tc);
  ae_envmap_info mi;
  if (!TU_OK_IF(ae_envmap_get_info(x->map, &mi))) return 0;
  x->total_weight = mi.total_weight;
  size_t np = (size_t)x->w * x->h;
  x->weight = (double *)malloc(np * sizeof(double));
  x->prob = (double *)malloc(np * sizeof(double));
  x->omega = (double *)malloc(x->h * sizeof(double));
  x->tiles = (ae_tile_info *)calloc((size_t)x->tr * x->tc, sizeof(ae_tile_info));
  uint64_t fails = 0;
  for (uint32_t py = 0; py < x->h; py++) {
    if (ae_envmap_row_solid_angle(x->map, py, &x->omega[py]) != AE_SUCCESS) fails++;
    for (uint32_t px = 0; px < x->w; px++) {
      if (ae_envmap_pixel_weight(x->map, px, py, &x->weight[pix(x, px, py)]) != AE_SUCCESS) fails++;
      if (ae_sampler_pixel_probability(x->s, px, py, &x->prob[pix(x, px, py)]) != AE_SUCCESS)
        fails++;
    }
  }
  for (uint32_t t = 0; t < x->tr * x->tc; t++)
    if (ae_sampler_get_tile_info(x->s, t, &x->tiles[t]) != AE_SUCCESS) fails++;
  TU_CHECK(fails == 0, "%s: %llu per-pixel/tile queries failed", c->name, (unsigned long long)fails);
  return fails == 0;
}

static void ctx_close(ctx *x) {
  ae_sampler_release(x->s);
  ae_envmap_release(x->map);
  free(x->weight);
  free(x->prob);
  free(x->omega);
  free(x->tiles);
}

static void run_case(const map_case *c) {
  if (!c->img) {
    TU_CHECK(c->img != NULL, "%s: test map allocation", c->name);
    return;
  }
  double t0 = now_s();
  ctx x;
  if (ctx_open(&x, c)) {
    test_pixels(&x);
    if (c->mc_uniform) test_mc_uniform(&x);
    test_edge_u(&x);
    test_interval_edges(&x);
    test_special_pdf(&x);
    test_restricted(&x);
    test_sampling(&x);
    if (c->seed == 6) test_concurrency(&x);
  }
  ctx_close(&x);
  tu_info("%-28s done in %.2f s", c->name, now_s() - t0);
}

/* ---- sample_tile and sample_rect ---- */

static void test_tile_and_rect(void) {
  const uint32_t w = 1000, h = 499;
  map_case c;
  memset(&c, 0, sizeof c);
  c.name = "sun-sky 1000x499 (tile/rect)";
  c.img = aet_make_sun_sky(w, h, 1e4, 0.3, 2.0, 0.1);
  c.w = w;
  c.h = h;
  c.exp_tr = 16;
  c.exp_tc = 32;
  c.seed = 99;
  if (!c.img) {
    TU_CHECK(c.img != NULL, "aet_make_sun_sky");
    return;
  }
  ctx x;
  if (!ctx_open(&x, &c)) {
    ctx_close(&x);
    free(c.img);
    return;
  }
  /* per-pixel units */
  size_t np = (size_t)w * h;
  uint64_t *units = (uint64_t *)malloc(np * sizeof(uint64_t));
  uint64_t fails = 0;
  for (uint32_t py = 0; py < h; py++)
    for (uint32_t px = 0; px < w; px++) {
      ae_rect one = {px, py, px + 1, py + 1};
      if (ae_sampler_tile_rect_units(x.s, tile_of_pixel(&x, px, py), &one, &units[pix(&x, px, py)]) !=
          AE_SUCCESS)
        fails++;
    }
  TU_CHECK(fails == 0, "tile_rect_units of single pixels failed %llu times", (unsigned long long)fails);

  /* tiles: the one holding the sun's brightest pixel, a polar tile, a dim ground tile */
  uint32_t bestx = 0, besty = 0;
  for (size_t i = 0; i < np; i++)
    if (x.weight[i] > x.weight[pix(&x, bestx, besty)]) bestx = (uint32_t)(i % w), besty = (uint32_t)(i / w);
  uint32_t tiles[3] = {tile_of_pixel(&x, bestx, besty), 0, 14 * 32 + 20};
  for (int k = 0; k < 3; k++) {
    uint32_t t = tiles[k];
    const ae_tile_info *ti = &x.tiles[t];
    const ae_rect *r = &ti->rect;
    uint32_t rw = r->x1 - r->x0, rh = r->y1 - r->y0;
    double *p = (double *)calloc((size_t)rw * rh, sizeof(double));
    uint64_t *obs = (uint64_t *)calloc((size_t)rw * rh, sizeof(uint64_t));
    for (uint32_t py = r->y0; py < r->y1; py++)
      for (uint32_t px = r->x0; px < r->x1; px++)
        p[(py - r->y0) * rw + (px - r->x0)] = (double)units[pix(&x, px, py)] / ti->units;
    aet_rng rng;
    aet_rng_seed(&rng, 1000 + k);
    const uint32_t n = 100000;
    uint64_t bad = 0, pdfbad = 0;
    const char *why = NULL;
    for (uint32_t i = 0; i < n; i++) {
      float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample smp;
      if (ae_sampler_sample_tile(x.s, t, u, &smp) != AE_SUCCESS) {
        bad++;
        why = "sample_tile failed";
        continue;
      }
      uint32_t px, py, rx, ry;
      if (ae_envmap_direction_to_pixel(x.map, smp.direction, &px, &py) != AE_SUCCESS ||
          px != smp.pixel_x || py != smp.pixel_y) {
        bad++;
        why = "direction_to_pixel != sample pixel";
        continue;
      }
      if (smp.tile != t || px < r->x0 || px >= r->x1 || py < r->y0 || py >= r->y1) {
        bad++;
        why = "sample outside the tile";
        continue;
      }
      double e = (double)units[pix(&x, px, py)] / ti->units / x.omega[py];
      if (tu_rel_err(smp.pdf, e) > 1e-6) pdfbad++;
      ref_pixel_world(&x, smp.direction, &rx, &ry);
      if (rx < r->x0 || rx >= r->x1 || ry < r->y0 || ry >= r->y1) {
        bad++;
        why = "direction outside the tile (test mapping)";
        continue;
      }
      obs[(ry - r->y0) * rw + (rx - r->x0)]++;
    }
    TU_CHECK(bad == 0, "sample_tile(%u): %llu bad samples (%s)", t, (unsigned long long)bad,
             why ? why : "");
    TU_CHECK(pdfbad == 0, "sample_tile(%u): %llu samples whose pdf != q/Q/Omega", t,
             (unsigned long long)pdfbad);
    tu_chi2_result cr = tu_chi2(p, obs, (size_t)rw * rh, n - bad, 5.0);
    TU_CHECK(cr.impossible == 0, "sample_tile(%u): %llu samples on pixels with q = 0", t,
             (unsigned long long)cr.impossible);
    TU_CHECK(cr.p >= TU_CHI2_ALPHA, "sample_tile(%u): chi2 %.1f df %d p %.3g", t, cr.chi2, cr.df,
             cr.p);
    tu_info("sample_tile(%3u) %ux%u px:   %u samples, chi2 %.1f, df %d, p %.3f", t, rw, rh, n,
            cr.chi2, cr.df, cr.p);
    free(p);
    free(obs);
  }

  /* rectangles spanning several tiles (one around the sun, one dim), in 2x2 pixel bins */
  ae_rect rects[3] = {{bestx > 70 ? bestx - 70 : 0, besty > 55 ? besty - 55 : 0, 0, 0},
                      {500, 300, 900, 480},
                      {3, 0, 997, 499}};
  rects[0].x1 = rects[0].x0 + 140;
  rects[0].y1 = rects[0].y0 + 110;
  for (int k = 0; k < 3; k++) {
    const ae_rect *r = &rects[k];
    uint32_t rw = r->x1 - r->x0, rh = r->y1 - r->y0;
    const uint32_t bs = (k == 2) ? 8 : 2;
    uint32_t nbx = (rw + bs - 1) / bs, nby = (rh + bs - 1) / bs;
    double *p = (double *)calloc((size_t)nbx * nby, sizeof(double));
    uint64_t *obs = (uint64_t *)calloc((size_t)nbx * nby, sizeof(uint64_t));
    double rw_total = 0;
    TU_OK(ae_sampler_rect_weight(x.s, r, &rw_total));
    /* expected: per pixel units * E_t / Q_t, normalised by the rect's weight */
    long double sum = 0;
    for (uint32_t py = r->y0; py < r->y1; py++)
      for (uint32_t px = r->x0; px < r->x1; px++) {
        uint32_t t = tile_of_pixel(&x, px, py);
        double wp = x.tiles[t].units ? (double)units[pix(&x, px, py)] * x.tiles[t].energy / x.tiles[t].units
                                     : 0.0;
        sum += wp;
        p[((py - r->y0) / bs) * nbx + (px - r->x0) / bs] += wp;
      }
    TU_CHECK(tu_rel_err(rw_total, (double)sum) < 1e-9,
             "rect_weight %.12g vs sum of units*E/Q %.12g", rw_total, (double)sum);
    aet_rng rng;
    aet_rng_seed(&rng, 2000 + k);
    const uint32_t n = (k == 2) ? 100000 : 150000;
    uint64_t bad = 0, pdfbad = 0;
    double maxrel = 0;
    const char *why = NULL;
    for (uint32_t i = 0; i < n; i++) {
      float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample smp;
      if (ae_sampler_sample_rect(x.s, r, u, &smp) != AE_SUCCESS) {
        bad++;
        why = "sample_rect failed";
        continue;
      }
      uint32_t px, py, rx, ry;
      if (ae_envmap_direction_to_pixel(x.map, smp.direction, &px, &py) != AE_SUCCESS ||
          px != smp.pixel_x || py != smp.pixel_y) {
        bad++;
        why = "direction_to_pixel != sample pixel";
        continue;
      }
      if (px < r->x0 || px >= r->x1 || py < r->y0 || py >= r->y1) {
        bad++;
        why = "sample outside the rect";
        continue;
      }
      uint32_t t = tile_of_pixel(&x, px, py);
      if (smp.tile != t) {
        bad++;
        why = "tile index does not match the pixel";
        continue;
      }
      double e = (double)units[pix(&x, px, py)] * x.tiles[t].energy / x.tiles[t].units /
                 (double)sum / x.omega[py];
      double rel = tu_rel_err(smp.pdf, e);
      if (rel > maxrel) maxrel = rel;
      if (rel > 1e-5) pdfbad++;
      ref_pixel_world(&x, smp.direction, &rx, &ry);
      if (rx < r->x0 || rx >= r->x1 || ry < r->y0 || ry >= r->y1) {
        bad++;
        why = "direction outside the rect (test mapping)";
        continue;
      }
      obs[((ry - r->y0) / bs) * nbx + (rx - r->x0) / bs]++;
    }
    TU_CHECK(bad == 0, "sample_rect %d: %llu bad samples (%s)", k, (unsigned long long)bad,
             why ? why : "");
    TU_CHECK(pdfbad == 0,
             "sample_rect %d: %llu samples whose pdf != (q E_t/Q_t)/rect weight/Omega (max rel %.3g)",
             k, (unsigned long long)pdfbad, maxrel);
    tu_chi2_result cr = tu_chi2(p, obs, (size_t)nbx * nby, n - bad, 5.0);
    TU_CHECK(cr.impossible == 0, "sample_rect %d: %llu samples in zero bins", k,
             (unsigned long long)cr.impossible);
    TU_CHECK(cr.p >= TU_CHI2_ALPHA, "sample_rect %d [%u,%u)x[%u,%u): chi2 %.1f df %d p %.3g", k,
             r->x0, r->x1, r->y0, r->y1, cr.chi2, cr.df, cr.p);
    tu_info("sample_rect [%u,%u)x[%u,%u): %u samples, %d bins, chi2 %.1f, df %d, p %.3f", r->x0,
            r->x1, r->y0, r->y1, n, cr.bins, cr.chi2, cr.df, cr.p);
    free(p);
    free(obs);
  }

  /* a one-pixel rect: always that pixel, pdf 1/Omega; a rect inside one tile */
  {
    ae_rect one = {bestx, besty, bestx + 1, besty + 1};
    aet_rng rng;
    aet_rng_seed(&rng, 77);
    int bad = 0;
    for (int i = 0; i < 1000; i++) {
      float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample smp;
      if (ae_sampler_sample_rect(x.s, &one, u, &smp) != AE_SUCCESS || smp.pixel_x != bestx ||
          smp.pixel_y != besty || tu_rel_err(smp.pdf, 1.0 / x.omega[besty]) > 1e-6)
        bad++;
    }
    TU_CHECK(bad == 0, "sample_rect of one pixel: %d bad samples", bad);
  }
  /* edge u for sample_tile / sample_rect */
  {
    const float vals[][2] = {{0, 0}, {1, 1}, {0x1.fffffep-1f, 0x1.fffffep-1f}, {0x1p-149f, 1}};
    ae_sample a[4], b[4];
    ae_rect r = {100, 100, 300, 200};
    for (int i = 0; i < 4; i++) {
      TU_OK(ae_sampler_sample_tile(x.s, tiles[0], vals[i], &a[i]));
      TU_OK(ae_sampler_sample_rect(x.s, &r, vals[i], &b[i]));
      TU_CHECK(b[i].pixel_x >= r.x0 && b[i].pixel_x < r.x1 && b[i].pixel_y >= r.y0 &&
                   b[i].pixel_y < r.y1,
               "sample_rect edge u %d outside", i);
      TU_CHECK(a[i].tile == tiles[0], "sample_tile edge u %d: tile %u", i, a[i].tile);
    }
    TU_CHECK(same_sample(&a[1], &a[2]), "sample_tile: u = 1 differs from 1 - 2^-24");
    TU_CHECK(same_sample(&b[1], &b[2]), "sample_rect: u = 1 differs from 1 - 2^-24");
  }
  free(units);
  ctx_close(&x);
  free(c.img);
}

int main(void) {
  double t0 = now_s();
  static const float rot[9] = {0.36f, 0.48f, -0.8f, -0.8f, 0.6f, 0.0f, 0.48f, 0.64f, 0.6f};

  map_case cases[16];
  int nc = 0;
  memset(cases, 0, sizeof cases);
#define CASE(...) cases[nc++] = (map_case){__VA_ARGS__, 0, 0}
#define CASE_CH(...) cases[nc++] = (map_case){__VA_ARGS__}
  /*    name                        img                                         w     h    rot  tr tc  etr etc  n      bx  by  mc pool seed */
  CASE("sky 128x64", aet_make_sky(128, 64), 128, 64, NULL, 0, 0, 16, 32, 200000, 0, 0, 1, 1, 1);
  CASE("sun-sky 1e6 256x128", aet_make_sun_sky(256, 128, 1e6, 0.5, 1.0, 0.05), 256, 128, NULL, 0, 0,
       16, 32, 200000, 0, 0, 1, 0, 2);
  CASE("hot pixel 64x32", aet_make_hot_pixel(64, 32, 20, 11, 50.0f), 64, 32, NULL, 0, 0, 16, 32,
       20000, 0, 0, 0, 0, 3);
  CASE("constant 64x32", aet_make_constant(64, 32, 1.5f), 64, 32, NULL, 0, 0, 16, 32, 100000, 0, 0,
       1, 1, 4);
  CASE("noise 3x7", aet_make_noise(3, 7, 5, 0.1f, 10.0f), 3, 7, NULL, 0, 0, 7, 3, 100000, 0, 0, 1,
       1, 5);
  CASE("sun-sky 1e3 1000x499", aet_make_sun_sky(1000, 499, 1e3, 0.2, -2.5, 0.08), 1000, 499, NULL,
       0, 0, 16, 32, 300000, 100, 50, 1, 1, 6);
  CASE("noise 97x53 tiles 5x9", aet_make_noise(97, 53, 7, 0.01f, 5.0f), 97, 53, NULL, 5, 9, 5, 9,
       200000, 0, 0, 1, 1, 7);
  CASE("sky 128x64 rotated", aet_make_sky(128, 64), 128, 64, rot, 0, 0, 16, 32, 100000, 0, 0, 1, 1,
       8);
  CASE("sky 40x20 one pixel per tile", aet_make_sky(40, 20), 40, 20, NULL, 20, 40, 20, 40, 100000,
       0, 0, 1, 0, 9);
  {
    /* 1 channel (the noise map's red channel) */
    float *rgb = aet_make_noise(48, 24, 21, 0.05f, 3.0f);
    float *one = (float *)malloc(48 * 24 * sizeof(float));
    for (int i = 0; i < 48 * 24; i++) one[i] = rgb ? rgb[3 * i] : 1.0f;
    free(rgb);
    CASE_CH("noise 48x24, 1 channel", one, 48, 24, NULL, 0, 0, 16, 32, 100000, 0, 0, 1, 1, 10, 1, 0);
  }
  {
    /* importance = green only; green is 0 in a band where red/blue are not */
    float *rgb = aet_make_noise(64, 32, 22, 0.1f, 4.0f);
    if (rgb)
      for (int y = 10; y < 14; y++)
        for (int xx = 0; xx < 64; xx++) rgb[3 * (y * 64 + xx) + 1] = 0.0f;
    CASE_CH("noise 64x32, importance = G", rgb, 64, 32, NULL, 0, 0, 16, 32, 100000, 0, 0, 1, 1, 11,
            3, 2);
  }
  CASE("noise 2x1", aet_make_noise(2, 1, 23, 0.5f, 3.0f), 2, 1, NULL, 0, 0, 1, 2, 50000, 0, 0, 1, 1,
       12);
  CASE("noise 1x5", aet_make_noise(1, 5, 24, 0.5f, 3.0f), 1, 5, NULL, 0, 0, 5, 1, 50000, 0, 0, 1, 1,
       13);
#undef CASE
#undef CASE_CH
  for (int i = 0; i < nc; i++) {
    run_case(&cases[i]);
    free(cases[i].img);
  }

  test_hot_pixel_uniformity(64, 32, 20, 11, 101);
  test_hot_pixel_uniformity(64, 32, 5, 0, 102);   /* at the north pole */
  test_hot_pixel_uniformity(64, 32, 63, 31, 103); /* south pole, at the seam */
  test_hot_pixel_uniformity(1000, 500, 0, 250, 104);

  test_tile_and_rect();

  tu_info("total %.2f s", now_s() - t0);
  return tu_finish();
}
