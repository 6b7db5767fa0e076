/* 64-bit table entries (ae_sampler_config.table_bits = 64): the option's
   checks and reporting, sampling statistics (chi-square, pdf(sample) ==
   sample.pdf, pdf integral), the light grid on a 64-bit sampler, batch ==
   single calls, extreme maps, and the precision the option exists for: a
   tile holding a 1e8 sun and dark sky. Fixed seeds. */
#include "test_light_grid_common.h"
#include "test_util.h"
#include "testmaps.h"

#include <float.h>
#include <stddef.h>

#ifdef AE_TEST_OPENCL
#include <adaptenv/opencl.h>
#endif

typedef struct t64_map {
  float *pixels; /* owned */
  ae_envmap *map;
  ae_sampler *s;
  uint32_t w, h, channels;
} t64_map;

static int t64_open(t64_map *m, float *pixels, uint32_t w, uint32_t h, uint32_t channels,
                    uint32_t tile_rows, uint32_t tile_cols, uint32_t bits) {
  memset(m, 0, sizeof *m);
  m->pixels = pixels;
  m->w = w;
  m->h = h;
  m->channels = channels;
  ae_image_view v = {pixels, w, h, channels, 0};
  if (!TU_OK_IF(ae_envmap_create(&v, NULL, &m->map)))
    return 0;
  ae_sampler_config c;
  ae_sampler_config_init(&c);
  c.tile_rows = tile_rows;
  c.tile_cols = tile_cols;
  c.table_bits = bits;
  return TU_OK_IF(ae_sampler_create(m->map, &c, &m->s));
}

static void t64_close(t64_map *m) {
  ae_sampler_release(m->s);
  ae_envmap_release(m->map);
  free(m->pixels);
  memset(m, 0, sizeof *m);
}

static int same_sample(const ae_sample *a, const ae_sample *b) {
  return memcmp(a->direction, b->direction, sizeof a->direction) == 0 &&
         tu_same_float(a->pdf, b->pdf) && a->tile == b->tile && a->pixel_x == b->pixel_x &&
         a->pixel_y == b->pixel_y;
}

/* ---- the option itself ------------------------------------------------- */

static void test_config(void) {
  ae_sampler_config c;
  ae_sampler_config_init(&c);
  TU_CHECK(c.table_bits == 32, "config_init sets table_bits 32 (%u)", c.table_bits);

  float *px = aet_make_sun_sky(64, 32, 1e4, 0.5, 1.0, 0.1);
  ae_image_view v = {px, 64, 32, 3, 0};
  ae_envmap *map = NULL;
  if (!TU_OK_IF(ae_envmap_create(&v, NULL, &map))) {
    free(px);
    return;
  }
  static const uint32_t bad[] = {1, 16, 31, 33, 48, 63, 65, 128, UINT32_MAX};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
    ae_sampler *s = (ae_sampler *)&c; /* must be reset to NULL */
    c.table_bits = bad[i];
    TU_STATUS(ae_sampler_create(map, &c, &s), AE_ERROR_INVALID_ARGUMENT);
    TU_CHECK(s == NULL, "table_bits %u: out_sampler reset to NULL", bad[i]);
    TU_CHECK(strstr(ae_last_error_message(), "table_bits") != NULL,
             "table_bits %u: message names the field (%s)", bad[i], ae_last_error_message());
  }

  /* 0 means 32: the field fills what was padding, so a caller built before
     it that zeroes the struct passes the same size with 0 there. */
  {
    ae_sampler_config_init(&c);
    c.table_bits = 0;
    ae_sampler *s = NULL;
    TU_OK(ae_sampler_create(map, &c, &s));
    ae_sampler_info si;
    if (s && TU_OK_IF(ae_sampler_get_info(s, &si)))
      TU_CHECK(si.table_bits == 32, "table_bits 0: info says %u", si.table_bits);
    ae_sampler_release(s);
    /* table_bits filled padding; isa, after it, made the config 32 bytes */
    TU_CHECK(sizeof(size_t) != 8 ||
                 (offsetof(ae_sampler_config, isa) == 24 && sizeof(ae_sampler_info) == 48),
             "the fields' places: config %zu bytes, info %zu bytes",
             sizeof(ae_sampler_config), sizeof(ae_sampler_info));
  }
  /* A struct_size below the field (a shorter struct) gets 32 too. */
  {
    unsigned char old[sizeof(ae_sampler_config)];
    ae_sampler_config_init(&c);
    c.table_bits = 12345; /* beyond the old size: must not be read */
    c.struct_size = offsetof(ae_sampler_config, table_bits);
    memcpy(old, &c, sizeof old);
    ae_sampler *s = NULL;
    TU_OK(ae_sampler_create(map, (const ae_sampler_config *)(const void *)old, &s));
    ae_sampler_info si;
    if (s && TU_OK_IF(ae_sampler_get_info(s, &si)))
      TU_CHECK(si.table_bits == 32, "old-size config: table_bits %u", si.table_bits);
    ae_sampler_release(s);
    c.struct_size = offsetof(ae_sampler_config, table_bits) - 1;
    s = NULL;
    TU_STATUS(ae_sampler_create(map, &c, &s), AE_ERROR_INVALID_ARGUMENT);
  }

  /* Info: the width and the bytes of either width. */
  for (uint32_t bits = 32; bits <= 64; bits += 32) {
    ae_sampler_config_init(&c);
    c.table_bits = bits;
    c.tile_rows = 4;
    c.tile_cols = 8;
    ae_sampler *s = NULL;
    if (!TU_OK_IF(ae_sampler_create(map, &c, &s)))
      continue;
    ae_sampler_info si;
    TU_OK(ae_sampler_get_info(s, &si));
    const size_t entry = bits / 8;
    /* every tile of this map has energy: W*H entries plus H per tile column */
    const size_t expect = entry * (64u * 32u + 32u * 8u);
    TU_CHECK(si.table_bits == bits, "info.table_bits %u (expected %u)", si.table_bits, bits);
    TU_CHECK(si.tiles_with_energy == 32 && si.table_bytes == expect,
             "%u-bit: table_bytes %zu, expected %zu (%zu B/px + %zu B per tile row)", bits,
             si.table_bytes, expect, entry, entry);
    /* the rest: per-tile records and the pdfs' per-row and per-column lookups */
    TU_CHECK(si.bytes > si.table_bytes && si.bytes < si.table_bytes + 8192 + 64u * (64u + 32u),
             "%u-bit: bytes %zu = table + O(tiles + width + height)", bits, si.bytes);
    tu_info("%u-bit table on 64x32: %zu table bytes (%.2f B/px), %zu bytes in all", bits,
            si.table_bytes, (double)si.table_bytes / (64.0 * 32.0), si.bytes);
    /* tile info: units saturate on a 64-bit table; the rect call gives Q_t */
    ae_tile_info ti;
    TU_OK(ae_sampler_get_tile_info(s, 9, &ti));
    uint64_t q = 0;
    TU_OK(ae_sampler_tile_rect_units(s, 9, &ti.rect, &q));
    if (bits == 32)
      TU_CHECK(q == ti.units && q > 0, "32-bit: tile units %u == rect units %llu", ti.units,
               (unsigned long long)q);
    else
      TU_CHECK(q > UINT32_MAX && ti.units == UINT32_MAX,
               "64-bit: tile units %u saturated, rect units %llu > 2^32", ti.units,
               (unsigned long long)q);
    ae_sampler_release(s);
  }
  ae_envmap_release(map);
  free(px);
}

/* ---- statistics ---------------------------------------------------------- */

/* Pixel probabilities (exact, from the library) and pdf integral. */
static double *pixel_probs(const t64_map *m, double *sum) {
  double *p = (double *)malloc(sizeof(double) * m->w * m->h);
  *sum = 0.0;
  for (uint32_t y = 0; y < m->h; ++y)
    for (uint32_t x = 0; x < m->w; ++x) {
      double v = 0.0;
      ae_sampler_pixel_probability(m->s, x, y, &v);
      p[(size_t)y * m->w + x] = v;
      *sum += v;
    }
  return p;
}

static void check_sampling(const t64_map *m, const char *name, uint32_t n, uint64_t seed) {
  double psum = 0.0;
  double *prob = pixel_probs(m, &psum);
  TU_CHECK(fabs(psum - 1.0) < 1e-12, "%s: pixel probabilities sum to 1 (%.15f)", name, psum);
  /* pdf integrates to 1: sum of pdf(pixel centre) * Omega. */
  double integral = 0.0;
  int positive = 1;
  for (uint32_t y = 0; y < m->h; ++y) {
    double omega = 0.0;
    ae_envmap_row_solid_angle(m->map, y, &omega);
    for (uint32_t x = 0; x < m->w; ++x) {
      float d[3], p = 0.0f;
      double wgt = 0.0;
      ae_envmap_pixel_to_direction(m->map, x + 0.5, y + 0.5, d);
      ae_sampler_pdf(m->s, d, &p);
      ae_envmap_pixel_weight(m->map, x, y, &wgt);
      if ((wgt > 0.0) != (p > 0.0f) || (wgt > 0.0) != (prob[(size_t)y * m->w + x] > 0.0))
        positive = 0;
      integral += (double)p * omega;
    }
  }
  TU_CHECK(fabs(integral - 1.0) < 1e-5, "%s: pdf integrates to %.9f", name, integral);
  TU_CHECK(positive, "%s: pdf > 0 exactly where the weight is > 0", name);

  uint64_t *count = (uint64_t *)calloc((size_t)m->w * m->h, sizeof(uint64_t));
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  uint32_t bad = 0;
  for (uint32_t i = 0; i < n; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample smp;
    float p = -1.0f;
    uint32_t px = 0, py = 0;
    if (ae_sampler_sample(m->s, u, &smp) != AE_SUCCESS ||
        ae_sampler_pdf(m->s, smp.direction, &p) != AE_SUCCESS ||
        ae_envmap_direction_to_pixel(m->map, smp.direction, &px, &py) != AE_SUCCESS) {
      ++bad;
      continue;
    }
    if (!tu_same_float(p, smp.pdf) || !(smp.pdf > 0.0f) || px != smp.pixel_x ||
        py != smp.pixel_y)
      ++bad;
    count[(size_t)smp.pixel_y * m->w + smp.pixel_x]++;
  }
  TU_CHECK(bad == 0, "%s: %u samples with pdf(sample) != sample.pdf, pdf <= 0 or outside "
           "their pixel", name, bad);
  tu_chi2_result r = tu_chi2(prob, count, (size_t)m->w * m->h, n, 20.0);
  TU_CHECK(r.impossible == 0 && r.p >= TU_CHI2_ALPHA,
           "%s: chi-square %.1f df %d p %.3g impossible %llu", name, r.chi2, r.df, r.p,
           (unsigned long long)r.impossible);
  tu_info("%-34s %u samples, %d bins, chi2 %.1f, df %d, p %.3f, pdf integral %.9f", name, n,
          r.bins, r.chi2, r.df, r.p, integral);
  free(count);
  free(prob);
}

/* sample_rect over a rectangle spanning tiles, against rect weights. */
static void check_rect(const t64_map *m, ae_rect r, uint32_t n) {
  double total = 0.0;
  TU_OK(ae_sampler_rect_weight(m->s, &r, &total));
  const uint32_t rw = r.x1 - r.x0, rh = r.y1 - r.y0;
  double *prob = (double *)malloc(sizeof(double) * rw * rh);
  uint64_t *count = (uint64_t *)calloc((size_t)rw * rh, sizeof(uint64_t));
  for (uint32_t y = r.y0; y < r.y1; ++y)
    for (uint32_t x = r.x0; x < r.x1; ++x) {
      ae_rect one = {x, y, x + 1, y + 1};
      double wgt = 0.0;
      ae_sampler_rect_weight(m->s, &one, &wgt);
      prob[(size_t)(y - r.y0) * rw + (x - r.x0)] = wgt / total;
    }
  aet_rng rng;
  aet_rng_seed(&rng, 77);
  uint32_t bad = 0;
  for (uint32_t i = 0; i < n; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample smp;
    if (ae_sampler_sample_rect(m->s, &r, u, &smp) != AE_SUCCESS || smp.pixel_x < r.x0 ||
        smp.pixel_x >= r.x1 || smp.pixel_y < r.y0 || smp.pixel_y >= r.y1 || !(smp.pdf > 0.0f)) {
      ++bad;
      continue;
    }
    count[(size_t)(smp.pixel_y - r.y0) * rw + (smp.pixel_x - r.x0)]++;
  }
  TU_CHECK(bad == 0, "sample_rect: %u bad samples", bad);
  tu_chi2_result c = tu_chi2(prob, count, (size_t)rw * rh, n, 20.0);
  TU_CHECK(c.impossible == 0 && c.p >= TU_CHI2_ALPHA,
           "sample_rect [%u,%u)x[%u,%u): chi-square %.1f df %d p %.3g", r.x0, r.x1, r.y0, r.y1,
           c.chi2, c.df, c.p);
  tu_info("sample_rect [%u,%u)x[%u,%u) (spans tiles): chi2 %.1f, df %d, p %.3f", r.x0, r.x1,
          r.y0, r.y1, c.chi2, c.df, c.p);
  free(prob);
  free(count);
}

static void test_statistics(void) {
  t64_map m;
  if (t64_open(&m, aet_make_sun_sky(128, 64, 1e6, 0.5, 1.0, 0.08), 128, 64, 3, 4, 8, 64)) {
    check_sampling(&m, "64-bit sun 1e6 and sky 128x64", 400000, 11);
    ae_rect r = {20, 10, 50, 30}; /* 4 tiles of 16x16 */
    check_rect(&m, r, 200000);
    /* sample_tile: conditional pdf, pixel inside the tile */
    ae_tile_info ti;
    TU_OK(ae_sampler_get_tile_info(m.s, 10, &ti));
    aet_rng rng;
    aet_rng_seed(&rng, 3);
    uint32_t bad = 0;
    for (int i = 0; i < 2000; ++i) {
      float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample smp;
      double pp = 0.0, omega = 0.0;
      if (ae_sampler_sample_tile(m.s, 10, u, &smp) != AE_SUCCESS) {
        ++bad;
        continue;
      }
      ae_sampler_pixel_probability(m.s, smp.pixel_x, smp.pixel_y, &pp);
      ae_envmap_row_solid_angle(m.map, smp.pixel_y, &omega);
      if (smp.tile != 10 || smp.pixel_x < ti.rect.x0 || smp.pixel_x >= ti.rect.x1 ||
          smp.pixel_y < ti.rect.y0 || smp.pixel_y >= ti.rect.y1 ||
          tu_rel_err(smp.pdf, pp / ti.probability / omega) > 1e-6)
        ++bad;
    }
    TU_CHECK(bad == 0, "sample_tile on 64-bit: %u bad samples", bad);
  }
  t64_close(&m);
  /* Tiles that do not divide the map, and a one-channel map. */
  if (t64_open(&m, aet_make_noise(97, 61, 5, 0.01f, 10.0f), 97, 61, 3, 7, 9, 64))
    check_sampling(&m, "64-bit noise 97x61, 7x9 tiles", 300000, 12);
  t64_close(&m);
}

/* ---- the light grid on a 64-bit sampler ------------------------------- */

#define T64_CAP 4096
static ae_learning_ray g_rays[T64_CAP];
static float g_values[T64_CAP];

static void test_light_grid(int mis) {
  t64_map m;
  if (!t64_open(&m, aet_make_sun_sky(128, 64, 1e3, 0.6, 1.0, 0.05), 128, 64, 3, 0, 0, 64)) {
    t64_close(&m);
    return;
  }
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = 8;
  c.cells_y = 4;
  c.num_threads = 2;
  c.mis_compensation = mis;
  ae_light_grid *g = NULL;
  if (!TU_OK_IF(ae_light_grid_create(m.s, &c, &g))) {
    t64_close(&m);
    return;
  }
  int ok = 1;
  for (uint32_t cell = 8; cell < 24; ++cell)
    ok &= tg_learn_cell(g, cell, 40, 1.0f, 7, g_rays, g_values, T64_CAP);
  TU_CHECK(ok, "learning on a 64-bit sampler");
  TU_OK(ae_light_grid_commit(g));
  ae_light_grid_info info = {.struct_size = sizeof info};
  TU_OK(ae_light_grid_get_info(g, &info));
  TU_CHECK(info.cells_adaptive >= 8, "%s: %u cells adapt", mis ? "MIS" : "plain",
           info.cells_adaptive);
  if (mis) {
    /* its own map copy (4 B/px) and tables of the caller's width (8 B/px) */
    size_t own = info.bytes - info.committed_bytes - info.learning_bytes;
    TU_CHECK(info.mis_compensated && own >= (size_t)12 * m.w * m.h,
             "MIS grid keeps 64-bit tables: %zu bytes of its own for %u pixels", own, m.w * m.h);
  }
  ae_sampler_info si;
  ae_sampler_get_info(m.s, &si);
  const uint32_t nt = si.tile_rows * si.tile_cols;
  double *tp = (double *)malloc(sizeof(double) * nt);
  size_t np = (size_t)m.w * m.h;
  double *prob = (double *)malloc(sizeof(double) * np);
  uint64_t *count = (uint64_t *)calloc(np, sizeof(uint64_t));
  uint32_t tested = 0;
  for (uint32_t cell = 9; cell < 24 && tested < 2; cell += 6) {
    ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
    TU_OK(ae_light_grid_get_cell_info(g, cell, &ci));
    if (ci.state != AE_CELL_ADAPTIVE)
      continue;
    ++tested;
    /* Expected pixel probabilities: P_c(t) * (pdf of the pixel inside t),
       the in-tile part read from the grid's own pdf at P_c(t) > 0. */
    TU_OK(ae_light_grid_tile_probabilities(g, cell, tp, nt));
    double integral = 0.0;
    for (uint32_t y = 0; y < m.h; ++y) {
      double omega = 0.0;
      ae_envmap_row_solid_angle(m.map, y, &omega);
      for (uint32_t x = 0; x < m.w; ++x) {
        float d[3], p = 0.0f;
        ae_envmap_pixel_to_direction(m.map, x + 0.5, y + 0.5, d);
        ae_light_grid_pdf(g, cell, d, &p);
        prob[(size_t)y * m.w + x] = (double)p * omega;
        integral += (double)p * omega;
      }
    }
    TU_CHECK(fabs(integral - 1.0) < 1e-5, "cell %u: grid pdf integrates to %.9f", cell,
             integral);
    if (!mis) {
      /* the plain grid's pixel probabilities: P_c(t) / P(t) * P(pixel) */
      double worst = 0.0;
      for (uint32_t y = 0; y < m.h; ++y)
        for (uint32_t x = 0; x < m.w; ++x) {
          double pb = 0.0;
          ae_sampler_pixel_probability(m.s, x, y, &pb);
          uint32_t t = tu_tile_of(y, m.h, si.tile_rows) * si.tile_cols +
                       tu_tile_of(x, m.w, si.tile_cols);
          ae_tile_info ti;
          ae_sampler_get_tile_info(m.s, t, &ti);
          double e = ti.probability > 0 ? pb * tp[t] / ti.probability : 0.0;
          double got = prob[(size_t)y * m.w + x];
          double err = e > 0 ? fabs(got - e) / e : got;
          worst = err > worst ? err : worst;
        }
      TU_CHECK(worst < 1e-6, "cell %u: grid pdf = P_c(t) / P(t) * P(pixel) (worst rel. %.3g)",
               cell, worst);
    }
    memset(count, 0, sizeof(uint64_t) * np);
    aet_rng rng;
    aet_rng_seed(&rng, 500 + cell);
    const uint32_t n = 300000;
    uint32_t bad = 0;
    for (uint32_t i = 0; i < n; ++i) {
      float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample smp;
      float p = -1.0f;
      if (ae_light_grid_sample(g, cell, u, &smp) != AE_SUCCESS ||
          ae_light_grid_pdf(g, cell, smp.direction, &p) != AE_SUCCESS) {
        ++bad;
        continue;
      }
      if (!tu_same_float(p, smp.pdf) || !(p > 0.0f))
        ++bad;
      count[(size_t)smp.pixel_y * m.w + smp.pixel_x]++;
    }
    TU_CHECK(bad == 0, "cell %u: %u grid samples with pdf(sample) != sample.pdf", cell, bad);
    tu_chi2_result r = tu_chi2(prob, count, np, n, 20.0);
    TU_CHECK(r.impossible == 0 && r.p >= TU_CHI2_ALPHA,
             "%s grid cell %u: chi-square %.1f df %d p %.3g impossible %llu",
             mis ? "MIS" : "plain", cell, r.chi2, r.df, r.p, (unsigned long long)r.impossible);
    tu_info("64-bit sampler, %s grid, cell %u: chi2 %.1f, df %d, p %.3f, pdf integral %.9f",
            mis ? "MIS" : "plain", cell, r.chi2, r.df, r.p, integral);

    /* batch == single for the grid, on every ISA this CPU has */
    enum { NB = 1000 };
    static float u0[NB], u1[NB], bx[NB], by[NB], bz[NB], bp[NB], pp[NB];
    static uint32_t cells[NB], bt[NB], bpx[NB], bpy[NB];
    for (uint32_t i = 0; i < NB; ++i) {
      u0[i] = aet_rng_float(&rng);
      u1[i] = aet_rng_float(&rng);
      cells[i] = (cell + i) % 32;
    }
    for (int isa = AE_ISA_AUTO; isa <= AE_ISA_AVX512; ++isa) {
      if (!ae_isa_supported((ae_isa)isa))
        continue;
      ae_batch_options o;
      ae_batch_options_init(&o);
      o.isa = (ae_isa)isa;
      ae_batch_uniforms bu = {u0, u1, 0};
      ae_batch_samples bs = {bx, by, bz, 0, bp, bt, bpx, bpy, 0};
      TU_OK(ae_light_grid_sample_batch(g, NB, cells, 0, &bu, &bs, &o));
      ae_batch_directions bd = {bx, by, bz, 0};
      TU_OK(ae_light_grid_pdf_batch(g, NB, cells, 0, &bd, pp, 0, &o));
      uint32_t diff = 0;
      for (uint32_t i = 0; i < NB; ++i) {
        const float uu[2] = {u0[i], u1[i]};
        ae_sample a;
        float p = 0.0f;
        ae_light_grid_sample(g, cells[i], uu, &a);
        ae_light_grid_pdf(g, cells[i], a.direction, &p);
        ae_sample b = {{bx[i], by[i], bz[i]}, bp[i], bt[i], bpx[i], bpy[i]};
        diff += !same_sample(&a, &b) || !tu_same_float(p, pp[i]);
      }
      TU_CHECK(diff == 0, "%s grid batch (%s) == single calls: %u differ", mis ? "MIS" : "plain",
               ae_isa_name((ae_isa)isa), diff);
    }
  }
  TU_CHECK(tested == 2, "two adaptive cells tested (%u)", tested);

  /* The committed grid round-trips through a blob onto a fresh grid of the
     same 64-bit sampler, and samples the same afterwards. */
  {
    size_t size = 0;
    ae_light_grid_save(g, NULL, 0, &size);
    void *blob = malloc(size ? size : 1);
    ae_light_grid *g2 = NULL;
    if (TU_OK_IF(ae_light_grid_save(g, blob, size, &size)) &&
        TU_OK_IF(ae_light_grid_create(m.s, &c, &g2)) && TU_OK_IF(ae_light_grid_load(g2, blob, size))) {
      aet_rng rng;
      aet_rng_seed(&rng, 31);
      uint32_t diff = 0;
      for (int i = 0; i < 2000; ++i) {
        const float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
        const uint32_t cell = (uint32_t)i % 32;
        ae_sample a, b;
        ae_light_grid_sample(g, cell, u, &a);
        ae_light_grid_sample(g2, cell, u, &b);
        diff += !same_sample(&a, &b);
      }
      TU_CHECK(diff == 0, "%s grid loaded from its blob samples the same: %u differ",
               mis ? "MIS" : "plain", diff);
    }
    ae_light_grid_release(g2);
    free(blob);
  }
  free(tp);
  free(prob);
  free(count);
  ae_light_grid_release(g);
  t64_close(&m);
}

/* ---- batch == single ------------------------------------------------- */

static void test_batch(void) {
  t64_map m;
  if (!t64_open(&m, aet_make_sun_sky(256, 128, 1e5, 0.4, 2.0, 0.05), 256, 128, 3, 0, 0, 64)) {
    t64_close(&m);
    return;
  }
  enum { N = 3000 };
  static float u0[N], u1[N], dx[N], dy[N], dz[N], pdf[N], pdf2[N], rx[N], ry[N], rz[N];
  static uint32_t tile[N], pxs[N], pys[N];
  aet_rng rng;
  aet_rng_seed(&rng, 42);
  for (uint32_t i = 0; i < N; ++i) {
    u0[i] = aet_rng_float(&rng);
    u1[i] = aet_rng_float(&rng);
    /* random directions, some exactly on poles and the seam */
    rx[i] = 2.0f * aet_rng_float(&rng) - 1.0f;
    ry[i] = 2.0f * aet_rng_float(&rng) - 1.0f;
    rz[i] = 2.0f * aet_rng_float(&rng) - 1.0f;
    if (rx[i] == 0.0f && ry[i] == 0.0f && rz[i] == 0.0f)
      rz[i] = 1.0f;
  }
  u0[0] = 0.0f; u1[0] = 0.0f;
  u0[1] = 1.0f; u1[1] = 1.0f;
  u0[2] = nextafterf(1.0f, 0.0f); u1[2] = nextafterf(1.0f, 0.0f);
  rx[0] = 0.0f; ry[0] = 1.0f; rz[0] = 0.0f;
  rx[1] = 0.0f; ry[1] = -1.0f; rz[1] = 0.0f;
  rx[2] = 0.0f; ry[2] = 0.0f; rz[2] = -1.0f;
  for (int isa = AE_ISA_AUTO; isa <= AE_ISA_AVX512; ++isa) {
    if (!ae_isa_supported((ae_isa)isa))
      continue;
    ae_batch_options o;
    ae_batch_options_init(&o);
    o.isa = (ae_isa)isa;
    ae_batch_uniforms bu = {u0, u1, 0};
    ae_batch_samples bs = {dx, dy, dz, 0, pdf, tile, pxs, pys, 0};
    TU_OK(ae_sampler_sample_batch(m.s, N, &bu, &bs, &o));
    ae_batch_directions bd = {rx, ry, rz, 0};
    TU_OK(ae_sampler_pdf_batch(m.s, N, &bd, pdf2, 0, &o));
    uint32_t diff = 0, pdiff = 0;
    for (uint32_t i = 0; i < N; ++i) {
      const float u[2] = {u0[i], u1[i]};
      ae_sample a;
      ae_sampler_sample(m.s, u, &a);
      ae_sample b = {{dx[i], dy[i], dz[i]}, pdf[i], tile[i], pxs[i], pys[i]};
      diff += !same_sample(&a, &b);
      const float d[3] = {rx[i], ry[i], rz[i]};
      float p = 0.0f;
      ae_sampler_pdf(m.s, d, &p);
      pdiff += !tu_same_float(p, pdf2[i]);
    }
    TU_CHECK(diff == 0 && pdiff == 0, "64-bit batch (%s) == single: %u samples, %u pdfs differ",
             ae_isa_name((ae_isa)isa), diff, pdiff);
  }
  /* u = 1 acts as the largest float below 1 */
  {
    ae_sample a, b;
    const float one[2] = {1.0f, 1.0f}, below[2] = {nextafterf(1.0f, 0.0f), nextafterf(1.0f, 0.0f)};
    TU_OK(ae_sampler_sample(m.s, one, &a));
    TU_OK(ae_sampler_sample(m.s, below, &b));
    TU_CHECK(same_sample(&a, &b), "u = 1 gives the sample of 1 - 2^-24");
  }
  t64_close(&m);
}

/* ---- precision: a 1e8 sun and dark sky in one tile --------------------- */

/* In-tile probabilities of the pixels of tile `t` from the library (P(pixel)
   / P(tile)) against the exact ones (weights summed in long double). Returns
   the largest relative error; *sun_err and *dark_err: the largest over the
   sun and the dark pixels; *over64: the largest error over the 64-bit
   table's bound from its construction (<= 1 when that bound holds): the
   fixed-point unit is 2^(e - bits) for a tile maximum below 2^e, bits = 62 -
   ceil(log2 n) (at most 51), and a pixel's error is at most half a unit,
   plus half a unit per pixel in the total. */
static double in_tile_error(const t64_map *m, uint32_t t, double *sun_err, double *dark_err,
                            double *over64) {
  ae_tile_info ti;
  ae_sampler_get_tile_info(m->s, t, &ti);
  long double total = 0.0L;
  double maxw = 0.0;
  uint64_t n = 0;
  for (uint32_t y = ti.rect.y0; y < ti.rect.y1; ++y)
    for (uint32_t x = ti.rect.x0; x < ti.rect.x1; ++x) {
      double w = 0.0;
      ae_envmap_pixel_weight(m->map, x, y, &w);
      total += (long double)w;
      maxw = w > maxw ? w : maxw;
      ++n;
    }
  int log2n = 0;
  while ((1ull << log2n) < n)
    ++log2n;
  int bits = 62 - log2n < 51 ? 62 - log2n : 51, e = 0;
  (void)frexp(maxw, &e);
  const double unit = ldexp(1.0, e - bits);
  double worst = 0.0, worst_sun = 0.0, worst_dark = 0.0, worst_over = 0.0;
  for (uint32_t y = ti.rect.y0; y < ti.rect.y1; ++y)
    for (uint32_t x = ti.rect.x0; x < ti.rect.x1; ++x) {
      double w = 0.0, p = 0.0;
      ae_envmap_pixel_weight(m->map, x, y, &w);
      ae_sampler_pixel_probability(m->s, x, y, &p);
      double exact = (double)((long double)w / total);
      double got = p / ti.probability;
      double err = fabs(got - exact) / exact;
      double bound = 0.5 * unit / w + 0.5 * (double)n * unit / (double)total + 1e-14;
      worst = err > worst ? err : worst;
      worst_over = err / bound > worst_over ? err / bound : worst_over;
      if (m->pixels[(size_t)y * m->w + x] > 1e6f)
        worst_sun = err > worst_sun ? err : worst_sun;
      else
        worst_dark = err > worst_dark ? err : worst_dark;
    }
  *sun_err = worst_sun;
  *dark_err = worst_dark;
  *over64 = worst_over;
  return worst;
}

static void test_precision(void) {
  /* One-channel 256x128 map, 2x4 tiles of 64x64 pixels: dark sky with
     values in [0.5, 1.5) and, in tile 1, a 2x2-pixel sun of 1e8 (rows 30-31;
     the tile reaches the pole, whose pixels' solid angle is 55x smaller). */
  const uint32_t W = 256, H = 128;
  double err[2][4], sky[2];
  for (int k = 0; k < 2; ++k) {
    float *px = (float *)malloc(sizeof(float) * W * H);
    aet_rng rng;
    aet_rng_seed(&rng, 2024);
    for (uint32_t i = 0; i < W * H; ++i)
      px[i] = 0.5f + aet_rng_float(&rng);
    for (uint32_t y = 30; y < 32; ++y)
      for (uint32_t x = 90; x < 92; ++x)
        px[(size_t)y * W + x] = 1e8f;
    t64_map m;
    if (!t64_open(&m, px, W, H, 1, 2, 4, k ? 64 : 32)) {
      t64_close(&m);
      return;
    }
    err[k][0] = in_tile_error(&m, 1, &err[k][1], &err[k][2], &err[k][3]);
    tu_info("%d-bit table, sun 1e8 and dark sky in one 64x64 tile: in-tile probability "
            "relative error max %.3g (sun pixels %.3g, dark pixels %.3g; %.6f of the 64-bit "
            "bound)",
            k ? 64 : 32, err[k][0], err[k][1], err[k][2], err[k][3]);
    /* a tile of sky only: both widths are fine there */
    double s2, d2, o2;
    sky[k] = in_tile_error(&m, 6, &s2, &d2, &o2);
    tu_info("%d-bit table, sky-only tile: max relative error %.3g", k ? 64 : 32, sky[k]);
    if (k)
      TU_CHECK(o2 <= 1.0, "64-bit sky-only tile within its bound (%.3g of it)", o2);
    t64_close(&m);
  }
  /* 32-bit: a dark pixel holds w / W_t * 2^32 ~ 0.2 to 11 units
     (W_t ~ 4e8 sky pixels' worth), rounded to whole units (at least 1): its
     density is off by far more than 1e-2. */
  TU_CHECK(err[0][2] > 1e-2, "32-bit dark-pixel error %.3g shows the units' rounding",
           err[0][2]);
  TU_CHECK(sky[0] < 1e-3, "32-bit sky-only tile error %.3g", sky[0]);
  /* 64-bit: the construction's bound holds for every pixel, and the worst
     pixel is far better than the 32-bit table's. */
  TU_CHECK(err[1][3] <= 1.0, "64-bit in-tile errors within the fixed-point bound (%.3g of it)",
           err[1][3]);
  TU_CHECK(err[1][2] < 1e-4, "64-bit dark-pixel error %.3g", err[1][2]);
  TU_CHECK(err[1][0] * 1e4 < err[0][0], "64-bit error %.3g is >1e4x below 32-bit's %.3g",
           err[1][0], err[0][0]);
}

/* ---- extreme maps on 64-bit --------------------------------------------- */

static void check_extreme(const char *name, float *px, uint32_t w, uint32_t h) {
  t64_map m;
  if (!t64_open(&m, px, w, h, 3, 0, 0, 64)) {
    tu_info("%s: %s", name, ae_last_error_message());
    t64_close(&m);
    return;
  }
  ae_sampler_info si;
  TU_OK(ae_sampler_get_info(m.s, &si));
  double psum = 0.0;
  double *prob = pixel_probs(&m, &psum);
  int positive = 1, finite = 1;
  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x) {
      double wgt = 0.0;
      ae_envmap_pixel_weight(m.map, x, y, &wgt);
      double p = prob[(size_t)y * w + x];
      finite &= isfinite(p) && p >= 0.0;
      if ((wgt > 0.0) != (p > 0.0))
        positive = 0;
    }
  TU_CHECK(finite && positive && fabs(psum - 1.0) < 1e-12,
           "%s: probabilities finite, > 0 exactly where the weight is > 0, sum %.15f", name,
           psum);
  /* tiles: rect units of the whole tile = the sum of its pixels' units */
  int units_ok = 1;
  for (uint32_t t = 0; t < si.tile_rows * si.tile_cols && !si.table_skipped; ++t) {
    ae_tile_info ti;
    ae_sampler_get_tile_info(m.s, t, &ti);
    uint64_t q = 0, sum = 0;
    ae_sampler_tile_rect_units(m.s, t, &ti.rect, &q);
    for (uint32_t y = ti.rect.y0; y < ti.rect.y1; ++y)
      for (uint32_t x = ti.rect.x0; x < ti.rect.x1; ++x) {
        ae_rect one = {x, y, x + 1, y + 1};
        uint64_t u = 0;
        ae_sampler_tile_rect_units(m.s, t, &one, &u);
        sum += u;
      }
    units_ok &= q == sum && (q > 0) == (ti.energy > 0) && q < (1ull << 62);
  }
  TU_CHECK(units_ok, "%s: tile units = sum of pixel units, < 2^62", name);
  aet_rng rng;
  aet_rng_seed(&rng, 9);
  uint32_t bad = 0;
  const float top = nextafterf(1.0f, 0.0f);
  for (int i = 0; i < 3000; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    if (i < 6) {
      static const float e[6][2] = {{0, 0}, {1, 1}, {0, 1}, {1, 0}, {-0.0f, 0.5f}, {0.5f, 0.5f}};
      u[0] = e[i][0];
      u[1] = e[i][1];
    } else if (i == 6) {
      u[0] = top;
      u[1] = top;
    }
    ae_sample smp;
    float p = -1.0f;
    double wgt = 0.0;
    if (ae_sampler_sample(m.s, u, &smp) != AE_SUCCESS ||
        ae_sampler_pdf(m.s, smp.direction, &p) != AE_SUCCESS) {
      ++bad;
      continue;
    }
    ae_envmap_pixel_weight(m.map, smp.pixel_x, smp.pixel_y, &wgt);
    if (!isfinite(smp.pdf) || !(smp.pdf > 0.0f) || !tu_same_float(p, smp.pdf) ||
        !(wgt > 0.0) || !isfinite(smp.direction[0] + smp.direction[1] + smp.direction[2]))
      ++bad;
  }
  TU_CHECK(bad == 0, "%s: %u bad samples (NaN, pdf <= 0, pdf mismatch, zero-weight pixel)",
           name, bad);
  tu_info("%-30s %ux%u: %u tiles with energy, %zu table bytes", name, w, h, si.tiles_with_energy,
          si.table_bytes);
  free(prob);
  t64_close(&m);
}

static float *rgb_fill(uint32_t w, uint32_t h, float v) {
  float *p = (float *)malloc(sizeof(float) * 3 * w * h);
  for (size_t i = 0; i < (size_t)3 * w * h; ++i)
    p[i] = v;
  return p;
}

static void set_px(float *p, uint32_t w, uint32_t x, uint32_t y, float v) {
  for (int c = 0; c < 3; ++c)
    p[((size_t)y * w + x) * 3 + c] = v;
}

static void test_extreme(void) {
  check_extreme("1x1", rgb_fill(1, 1, 2.0f), 1, 1);
  check_extreme("1x37", rgb_fill(1, 37, 1.0f), 1, 37);
  {
    float *p = aet_make_noise(41, 1, 3, 0.0f, 1.0f);
    check_extreme("41x1 noise", p, 41, 1);
  }
  {
    float *p = rgb_fill(64, 32, 1e-3f);
    set_px(p, 64, 17, 9, FLT_MAX);
    check_extreme("FLT_MAX pixel in a dim map", p, 64, 32);
  }
  {
    float *p = rgb_fill(64, 32, 0.0f);
    set_px(p, 64, 63, 31, FLT_MAX);
    set_px(p, 64, 0, 0, FLT_MIN);
    check_extreme("FLT_MAX and FLT_MIN, rest 0", p, 64, 32);
  }
  {
    float *p = aet_make_noise(48, 24, 8, 0.0f, 1.0f);
    for (size_t i = 0; i < (size_t)3 * 48 * 24; ++i)
      p[i] *= 1e-39f; /* denormals */
    check_extreme("all denormal", p, 48, 24);
  }
  {
    float *p = rgb_fill(48, 24, 1.4e-45f); /* the smallest denormal */
    set_px(p, 48, 5, 20, 1e30f);
    check_extreme("denormal sky, 1e30 sun (contrast 2^249)", p, 48, 24);
  }
  {
    float *p = rgb_fill(40, 20, 0.0f);
    set_px(p, 40, 13, 7, 3.0f);
    check_extreme("one hot pixel", p, 40, 20);
  }
  {
    float *p = aet_make_noise(40, 20, 4, 1.0f, 2.0f);
    set_px(p, 40, 3, 3, 0x1p100f);
    check_extreme("contrast 2^100", p, 40, 20);
  }
  /* u = (0, 0): the first pixel with units of the first tile with energy */
  {
    float *p = rgb_fill(32, 16, 0.0f);
    set_px(p, 32, 21, 0, 1.0f);
    set_px(p, 32, 5, 12, 1.0f);
    t64_map m;
    if (t64_open(&m, p, 32, 16, 3, 2, 2, 64)) {
      ae_sample smp;
      const float u[2] = {0.0f, 0.0f};
      TU_OK(ae_sampler_sample(m.s, u, &smp));
      TU_CHECK(smp.pixel_x == 21 && smp.pixel_y == 0 && smp.tile == 1,
               "u = (0, 0) on 64-bit: pixel (%u, %u) tile %u, expected (21, 0) tile 1",
               smp.pixel_x, smp.pixel_y, smp.tile);
    }
    t64_close(&m);
  }
  /* a constant map has no table at either width */
  {
    t64_map m;
    if (t64_open(&m, rgb_fill(16, 8, 0.5f), 16, 8, 3, 0, 0, 64)) {
      ae_sampler_info si;
      TU_OK(ae_sampler_get_info(m.s, &si));
      TU_CHECK(si.table_skipped && si.table_bytes == 0 && si.table_bits == 64,
               "constant map at 64 bits: no table (skipped %d, %zu bytes, bits %u)",
               si.table_skipped, si.table_bytes, si.table_bits);
    }
    t64_close(&m);
  }
}

/* ---- OpenCL refuses 64-bit tables --------------------------------------- */

static void test_opencl(void) {
#ifdef AE_TEST_OPENCL
  if (ae_opencl_platform_count() == 0) {
    tu_info("OpenCL: no platform, skipped");
    return;
  }
  ae_opencl *cl = NULL;
  if (ae_opencl_create(NULL, &cl) != AE_SUCCESS) {
    tu_info("OpenCL: no device (%s), skipped", ae_last_error_message());
    return;
  }
  t64_map m;
  if (t64_open(&m, aet_make_sun_sky(64, 32, 1e4, 0.5, 1.0, 0.1), 64, 32, 3, 0, 0, 64)) {
    ae_opencl_sampler *d = NULL;
    TU_STATUS(ae_opencl_sampler_upload(cl, m.s, &d), AE_ERROR_UNSUPPORTED);
    TU_CHECK(d == NULL && strstr(ae_last_error_message(), "64-bit") != NULL,
             "upload of a 64-bit sampler: %s", ae_last_error_message());
    ae_light_grid *g = NULL;
    if (TU_OK_IF(ae_light_grid_create(m.s, NULL, &g))) {
      ae_opencl_grid *dg = NULL;
      TU_STATUS(ae_opencl_grid_create(cl, g, &dg), AE_ERROR_UNSUPPORTED);
      TU_CHECK(dg == NULL, "grid of a 64-bit sampler not uploaded");
    }
    ae_light_grid_release(g);
    ae_sampler_config c;
    ae_sampler_config_init(&c);
    c.table_bits = 64;
    TU_STATUS(ae_opencl_sampler_build(cl, m.map, &c, &d), AE_ERROR_UNSUPPORTED);
    c.table_bits = 16;
    TU_STATUS(ae_opencl_sampler_build(cl, m.map, &c, &d), AE_ERROR_INVALID_ARGUMENT);
    tu_info("OpenCL (%s): 64-bit sampler, its grid and a 64-bit device build refused",
            ae_opencl_device_name(cl));
  }
  t64_close(&m);
  ae_opencl_release(cl);
#else
  tu_info("OpenCL: not built, skipped");
#endif
}

int main(void) {
  test_config();
  test_statistics();
  test_light_grid(0);
  test_light_grid(1);
  test_batch();
  test_precision();
  test_extreme();
  test_opencl();
  return tu_finish();
}
