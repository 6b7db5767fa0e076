/* Split tiles (ae_light_grid_config.split_tiles / split_size): a cell whose
   reports show visibility changing inside its heavy tiles samples them by a
   learned distribution over sub-rectangles. Checked here: samples against
   the per-pixel pdf (chi-square), the pdf summing to 1 over the sphere,
   pdf(sample) bit-equal, pdf > 0 wherever the classical pdf is, the
   estimator unbiased and with less variance than the same grid unsplit,
   results independent of thread count and report order, batch (every ISA
   this CPU has) equal to single calls, the blob refusing a split grid, and
   the config checks. The OpenCL upload's refusal is in test_opencl. */
#include "test_light_grid_common.h"

#include <adaptenv/batch.h>

#define W 128u
#define H 64u
#define PASSES 4u

/* Visibility above the horizon: in cell 0 through blinds-like slits, half
   of every 1 / 16 turn in azimuth (two per tile); cell 1 sees only the
   half-space x > 0.2 (an edge through tiles). */
static float split_visibility(uint32_t cell, const float d[3]) {
  if (d[1] <= 0.0f)
    return 0.0f;
  if (cell == 1)
    return d[0] > 0.2f ? 1.0f : 0.0f;
  const double phi = atan2((double)d[0], (double)d[2]) / (2.0 * TU_PI) + 0.5;
  const double f = phi * 16.0 - floor(phi * 16.0);
  return f < 0.5 ? 1.0f : 0.0f;
}

static ae_light_grid *split_grid(const ae_sampler *s, uint32_t split_tiles, uint32_t threads) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.split_size = 4;
  c.cells_x = 2;
  c.cells_y = 1;
  c.pool_points = 0.0f;
  c.num_threads = threads;
  c.split_tiles = split_tiles;
  ae_light_grid *g = NULL;
  return ae_light_grid_create(s, &c, &g) == AE_SUCCESS ? g : NULL;
}

static void fill_report(const ae_envmap *map, uint32_t cell, const ae_sample *sm, uint32_t i,
                        ae_light_report *r) {
  float rgb[3];
  ae_envmap_eval(map, sm->direction, rgb);
  memset(r, 0, sizeof *r);
  memcpy(r->direction, sm->direction, 12);
  r->pdf = sm->pdf;
  r->visibility = split_visibility(cell, sm->direction);
  r->cosine = sm->direction[1];
  r->contribution = (float)tu_luminance(rgb);
  r->cell = cell;
  r->tile = (i & 1) ? sm->tile : AE_REPORT_TILE_UNKNOWN;
}

/* Progressive learning: a commit of nothing (chooses the tiles to track
   after a first pass), then passes of 2000 k reports per cell drawn from the
   current commit, each followed by a commit. reverse: each pass's reports
   in reverse order. */
static int learn(ae_light_grid *g, const ae_envmap *map, int reverse) {
  const uint32_t per = 2000u << (PASSES - 1);
  ae_light_report *buf = (ae_light_report *)malloc(sizeof(ae_light_report) * per);
  int ok = buf != NULL;
  for (uint32_t k = 0; ok && k < PASSES; ++k) {
    const uint32_t n = 2000u << k;
    for (uint32_t cell = 0; ok && cell < 2; ++cell) {
      for (uint32_t i = 0; ok && i < n; ++i) {
        const uint64_t key = ((uint64_t)k << 40) ^ ((uint64_t)cell << 32) ^ i;
        const float u[2] = {tg_uniform(2 * key), tg_uniform(2 * key + 1)};
        ae_sample sm;
        ok = ae_light_grid_sample(g, cell, u, &sm) == AE_SUCCESS;
        fill_report(map, cell, &sm, i, &buf[reverse ? n - 1 - i : i]);
      }
      ok = ok && ae_light_grid_report_samples(g, buf, n) == AE_SUCCESS;
    }
    ok = ok && ae_light_grid_commit(g) == AE_SUCCESS;
  }
  free(buf);
  return ok;
}

typedef struct {
  float *pixels;
  ae_envmap *map;
  ae_sampler *sampler;
} split_env;

/* A sky with a gradient and a small bright disc; 4 x 8 tiles of 16 x 16
   pixels. */
static int env_create(split_env *e) {
  memset(e, 0, sizeof *e);
  e->pixels = aet_make_sun_sky(W, H, 200.0, 0.35, 0.9, 0.08);
  ae_image_view v = {e->pixels, W, H, 3, 0};
  if (!e->pixels || ae_envmap_create(&v, NULL, &e->map) != AE_SUCCESS)
    return 0;
  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  sc.tile_rows = 4;
  sc.tile_cols = 8;
  return ae_sampler_create(e->map, &sc, &e->sampler) == AE_SUCCESS;
}

static void env_destroy(split_env *e) {
  ae_sampler_release(e->sampler);
  ae_envmap_release(e->map);
  free(e->pixels);
}

static int has_splits(const ae_light_grid *g) {
  size_t size = 0;
  return ae_light_grid_save(g, NULL, 0, &size) == AE_ERROR_UNSUPPORTED;
}

/* Per-pixel probabilities of a cell: pdf at the pixel centre times the
   pixel's solid angle (the pdf is constant over a pixel). */
static void pixel_probs(const ae_light_grid *g, const ae_envmap *m, uint32_t cell, double *prob) {
  for (uint32_t y = 0; y < H; ++y) {
    double omega = 0.0;
    ae_envmap_row_solid_angle(m, y, &omega);
    for (uint32_t x = 0; x < W; ++x) {
      float d[3], pdf = 0.0f;
      ae_envmap_pixel_to_direction(m, x + 0.5, y + 0.5, d);
      ae_light_grid_pdf(g, cell, d, &pdf);
      prob[y * W + x] = (double)pdf * omega;
    }
  }
}

static void test_sampling(const split_env *e, const ae_light_grid *g, uint32_t cell) {
  double *prob = (double *)malloc(sizeof(double) * W * H);
  double *cprob = (double *)malloc(sizeof(double) * W * H);
  uint64_t *counts = (uint64_t *)calloc(W * H, sizeof(uint64_t));
  TU_CHECK(prob && cprob && counts, "alloc");
  if (!prob || !cprob || !counts)
    goto done;
  pixel_probs(g, e->map, cell, prob);
  double sum = 0.0;
  uint32_t lost = 0;
  for (uint32_t i = 0; i < W * H; ++i) {
    sum += prob[i];
    float d[3], cp = 0.0f;
    ae_envmap_pixel_to_direction(e->map, i % W + 0.5, i / W + 0.5, d);
    ae_sampler_pdf(e->sampler, d, &cp);
    lost += cp > 0.0f && !(prob[i] > 0.0);
    cprob[i] = cp;
  }
  TU_CHECK(fabs(sum - 1.0) < 1e-5, "cell %u: pdf sums to %.9f over the sphere", cell, sum);
  TU_CHECK(lost == 0, "cell %u: %u pixels with radiance have pdf 0", cell, lost);
  const uint32_t n = 1000000;
  uint32_t mismatched = 0, outside = 0;
  for (uint32_t i = 0; i < n; ++i) {
    const float u[2] = {tg_uniform((9ull << 40) + 2 * i), tg_uniform((9ull << 40) + 2 * i + 1)};
    ae_sample s;
    float pdf = -1.0f;
    TU_OK_IF(ae_light_grid_sample(g, cell, u, &s));
    TU_OK_IF(ae_light_grid_pdf(g, cell, s.direction, &pdf));
    mismatched += !tu_same_float(pdf, s.pdf);
    uint32_t px = 0, py = 0;
    ae_envmap_direction_to_pixel(e->map, s.direction, &px, &py);
    outside += px != s.pixel_x || py != s.pixel_y;
    counts[s.pixel_y * W + s.pixel_x]++;
  }
  TU_CHECK(mismatched == 0, "cell %u: %u samples whose pdf is not bit-equal", cell, mismatched);
  TU_CHECK(outside == 0, "cell %u: %u samples outside their pixel", cell, outside);
  tu_chi2_result r = tu_chi2(prob, counts, W * H, n, 20.0);
  TU_CHECK(r.p > TU_CHI2_ALPHA && r.impossible == 0, "cell %u: chi2 %.1f, df %d, p %.3g", cell,
           r.chi2, r.df, r.p);
  tu_info("cell %u: chi2 %.1f df %d p %.3g, pdf sum %.9f", cell, r.chi2, r.df, r.p, sum);
done:
  free(prob);
  free(cprob);
  free(counts);
}

/* The renderer's estimator V cos Y / pdf of a cell: mean and variance. */
static void estimate(const ae_light_grid *g, const ae_envmap *m, uint32_t cell, double *mean,
                     double *var) {
  const uint32_t n = 400000;
  double s1 = 0.0, s2 = 0.0;
  for (uint32_t i = 0; i < n; ++i) {
    const float u[2] = {tg_uniform((7ull << 40) + 2 * i), tg_uniform((7ull << 40) + 2 * i + 1)};
    ae_sample sm;
    float rgb[3];
    ae_light_grid_sample(g, cell, u, &sm);
    ae_envmap_eval(m, sm.direction, rgb);
    const double f =
        split_visibility(cell, sm.direction) * sm.direction[1] * tu_luminance(rgb) / sm.pdf;
    s1 += f;
    s2 += f * f;
  }
  *mean = s1 / n;
  *var = s2 / n - *mean * *mean;
}

static void test_gain(const split_env *e, const ae_light_grid *g, const ae_light_grid *plain) {
  for (uint32_t cell = 0; cell < 2; ++cell) {
    double ms, vs, mp, vp, mc = 0.0, vc = 0.0;
    estimate(g, e->map, cell, &ms, &vs);
    estimate(plain, e->map, cell, &mp, &vp);
    /* classical: the same estimator with the sampler itself */
    const uint32_t n = 400000;
    for (uint32_t i = 0; i < n; ++i) {
      const float u[2] = {tg_uniform((5ull << 40) + 2 * i), tg_uniform((5ull << 40) + 2 * i + 1)};
      ae_sample sm;
      float rgb[3];
      ae_sampler_sample(e->sampler, u, &sm);
      ae_envmap_eval(e->map, sm.direction, rgb);
      const double f =
          split_visibility(cell, sm.direction) * sm.direction[1] * tu_luminance(rgb) / sm.pdf;
      mc += f;
      vc += f * f;
    }
    mc /= n;
    vc = vc / n - mc * mc;
    const double se = sqrt(vs / n + vc / n);
    TU_CHECK(fabs(ms - mc) < 5.0 * se, "cell %u: split estimate %.6f vs classical %.6f (se %.6f)",
             cell, ms, mc, se);
    /* the slits (two per tile, on the rects' edges) gain most; the edge
       crosses few tiles */
    TU_CHECK(vs < (cell == 0 ? 0.85 : 0.98) * vp,
             "cell %u: split variance %.5g not below the unsplit grid's %.5g", cell, vs, vp);
    tu_info("cell %u: variance classical %.5g, adaptive %.5g, adaptive split %.5g", cell, vc, vp,
            vs);
  }
}

/* The same samples from grids learned with another thread count and report
   order. */
static void test_determinism(const split_env *e, const ae_light_grid *g) {
  ae_light_grid *h = split_grid(e->sampler, 4, 2);
  TU_CHECK(h && learn(h, e->map, 1), "second grid");
  if (!h)
    return;
  uint32_t differ = 0;
  for (uint32_t cell = 0; cell < 2; ++cell)
    for (uint32_t i = 0; i < 100000; ++i) {
      const float u[2] = {tg_uniform((3ull << 40) + 2 * i), tg_uniform((3ull << 40) + 2 * i + 1)};
      ae_sample a, b;
      ae_light_grid_sample(g, cell, u, &a);
      ae_light_grid_sample(h, cell, u, &b);
      differ += a.tile != b.tile || a.pixel_x != b.pixel_x || a.pixel_y != b.pixel_y ||
                !tu_same_float(a.pdf, b.pdf) || memcmp(a.direction, b.direction, 12) != 0;
    }
  TU_CHECK(differ == 0, "%u samples differ between 1 thread / forward and 2 threads / reverse",
           differ);
  ae_light_grid_release(h);
}

static void test_batch(const ae_light_grid *g) {
  const size_t n = 20000;
  float *u0 = (float *)malloc(sizeof(float) * n), *u1 = (float *)malloc(sizeof(float) * n);
  uint32_t *cells = (uint32_t *)malloc(sizeof(uint32_t) * n);
  float *dx = (float *)malloc(sizeof(float) * n), *dy = (float *)malloc(sizeof(float) * n);
  float *dz = (float *)malloc(sizeof(float) * n), *pdf = (float *)malloc(sizeof(float) * n);
  float *pdf2 = (float *)malloc(sizeof(float) * n);
  uint32_t *tile = (uint32_t *)malloc(sizeof(uint32_t) * n);
  uint32_t *px = (uint32_t *)malloc(sizeof(uint32_t) * n), *py = (uint32_t *)malloc(sizeof(uint32_t) * n);
  TU_CHECK(u0 && u1 && cells && dx && dy && dz && pdf && pdf2 && tile && px && py, "alloc");
  if (!(u0 && u1 && cells && dx && dy && dz && pdf && pdf2 && tile && px && py))
    goto done;
  for (size_t i = 0; i < n; ++i) {
    u0[i] = tg_uniform((11ull << 40) + 2 * i);
    u1[i] = tg_uniform((11ull << 40) + 2 * i + 1);
    cells[i] = (uint32_t)(i % 3 != 0);
  }
  const ae_isa isas[3] = {AE_ISA_SCALAR, AE_ISA_AVX2, AE_ISA_AVX512};
  for (int k = 0; k < 3; ++k) {
    ae_batch_options opt;
    ae_batch_options_init(&opt);
    opt.isa = isas[k];
    ae_batch_uniforms U = {u0, u1, 1};
    ae_batch_samples O;
    memset(&O, 0, sizeof O);
    O.dir_x = dx;
    O.dir_y = dy;
    O.dir_z = dz;
    O.pdf = pdf;
    O.tile = tile;
    O.pixel_x = px;
    O.pixel_y = py;
    O.dir_stride = 1;
    O.stride = 1;
    ae_status st = ae_light_grid_sample_batch(g, n, cells, 1, &U, &O, &opt);
    if (st == AE_ERROR_UNSUPPORTED)
      continue; /* an ISA this CPU lacks */
    TU_OK(st);
    ae_batch_directions D = {dx, dy, dz, 1};
    TU_OK(ae_light_grid_pdf_batch(g, n, cells, 1, &D, pdf2, 1, &opt));
    uint32_t bad = 0, bad_pdf = 0;
    for (size_t i = 0; i < n; ++i) {
      const float uu[2] = {u0[i], u1[i]};
      ae_sample r;
      float rp = -1.0f;
      ae_light_grid_sample(g, cells[i], uu, &r);
      const float d[3] = {dx[i], dy[i], dz[i]};
      ae_light_grid_pdf(g, cells[i], d, &rp);
      bad += r.tile != tile[i] || r.pixel_x != px[i] || r.pixel_y != py[i] ||
             !tu_same_float(r.pdf, pdf[i]);
      bad_pdf += !tu_same_float(rp, pdf2[i]);
    }
    TU_CHECK(bad == 0, "%s: %u batch samples differ from single calls", ae_isa_name(isas[k]), bad);
    TU_CHECK(bad_pdf == 0, "%s: %u batch pdfs differ from single calls", ae_isa_name(isas[k]),
             bad_pdf);
  }
done:
  free(u0); free(u1); free(cells); free(dx); free(dy); free(dz); free(pdf); free(pdf2);
  free(tile); free(px); free(py);
}

static void test_config(const split_env *e) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  TU_CHECK(c.split_tiles == 0 && c.split_size == 2, "defaults %u %u", c.split_tiles,
           c.split_size);
  ae_light_grid *g = NULL;
  c.split_size = 3;
  TU_STATUS(ae_light_grid_create(e->sampler, &c, &g), AE_ERROR_INVALID_ARGUMENT);
  c.split_size = 2;
  c.split_tiles = 17;
  TU_STATUS(ae_light_grid_create(e->sampler, &c, &g), AE_ERROR_INVALID_ARGUMENT);
  /* a caller built before the split fields: accepted, with their defaults */
  ae_light_grid_config_init(&c);
  c.struct_size = offsetof(ae_light_grid_config, split_tiles);
  TU_OK(ae_light_grid_create(e->sampler, &c, &g));
  ae_light_grid_release(g);
  g = NULL;
  c.struct_size = offsetof(ae_light_grid_config, split_tiles) - 4;
  TU_STATUS(ae_light_grid_create(e->sampler, &c, &g), AE_ERROR_INVALID_ARGUMENT);
}

int main(void) {
  split_env e;
  TU_CHECK(env_create(&e), "setup");
  test_config(&e);
  ae_light_grid *g = split_grid(e.sampler, 4, 1), *plain = split_grid(e.sampler, 0, 1);
  TU_CHECK(g && plain && learn(g, e.map, 0) && learn(plain, e.map, 0), "learning");
  if (g && plain) {
    TU_CHECK(has_splits(g), "the learned grid has split tiles");
    size_t size = 0;
    TU_OK(ae_light_grid_save(plain, NULL, 0, &size)); /* no splits: saves */
    TU_CHECK(!has_splits(plain), "split_tiles 0: no split");
    for (uint32_t cell = 0; cell < 2; ++cell)
      test_sampling(&e, g, cell);
    test_gain(&e, g, plain);
    test_determinism(&e, g);
    test_batch(g);
    /* 2 x 2 rects, pooled (each cell lends the other its rect sums) */
    ae_light_grid_config c;
    ae_light_grid_config_init(&c);
    c.cells_x = 2;
    c.cells_y = 1;
    c.split_tiles = 4;
    c.split_size = 2;
    ae_light_grid *g2 = NULL;
    TU_OK(ae_light_grid_create(e.sampler, &c, &g2));
    TU_CHECK(g2 && learn(g2, e.map, 0) && has_splits(g2), "2 x 2 grid learned with splits");
    if (g2)
      test_sampling(&e, g2, 0);
    ae_light_grid_release(g2);
    /* reset drops them */
    TU_OK(ae_light_grid_reset(g));
    TU_CHECK(!has_splits(g), "reset drops the split tiles");
  }
  ae_light_grid_release(g);
  ae_light_grid_release(plain);
  env_destroy(&e);
  return tu_finish();
}
