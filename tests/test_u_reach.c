/* Every cell (tile, row) with probability > 0 is reached from float u, and
   the grid of float u reaches each with its stated probability.

   u[0] = a / 2^24 and u[1] = b / 2^24 (a, b < 2^24: the floats of [0.5, 1)
   and what generators of 24 random bits give) choose the tile and the row
   by the 40-bit uniform V = a 2^16 XOR (b mod 2^17) (docs/design.md, the u
   conventions), and the column by b. So with b = c 2^17 + t, t < 2^16, the
   tile and the row depend on V = a 2^16 + t only, increasing with it, and c
   (7 bits) spreads the column over the row. The test walks V over all of
   [0, 2^40) by bisection (the (tile, row) of a sample only grows with V),
   which gives each cell's exact share of the grid, and compares it with the
   cell's probability from the pdf; then, at each cell, it samples every c
   and checks that every pixel with pdf > 0 of the cell is drawn, and that the
   batch call gives the same samples. Maps: a dominant pixel with thin dim
   slits around it (cells of 1e-9 and less: u[0] alone would reach none of
   them), on 32- and 64-bit tables, and many small lights on a dim sky. */
#include "test_util.h"
#include "testmaps.h"

#include <adaptenv/batch.h>

#define V_BITS 40

typedef struct {
  const ae_sampler *s;
  const ae_envmap *map;
  uint32_t w, h;
  /* cells found, in the order of V */
  uint32_t *key;  /* tile * h + y */
  uint64_t *lo, *hi;
  size_t n, cap;
  int order_ok;
  size_t samples;
} walk;

static void u_of(uint64_t V, uint32_t c, float u[2]) {
  u[0] = (float)ldexp((double)(V >> 16), -24);
  u[1] = (float)ldexp((double)(((uint64_t)c << 17) | (V & 0xFFFF)), -24);
}

static uint32_t cell_at(walk *wk, uint64_t V, ae_sample *out) {
  float u[2];
  u_of(V, 0, u);
  ae_sample smp;
  ae_status st = ae_sampler_sample(wk->s, u, &smp);
  ++wk->samples;
  if (st != AE_SUCCESS) {
    TU_CHECK(st == AE_SUCCESS, "sample failed at V = %llu", (unsigned long long)V);
    return 0;
  }
  if (out) *out = smp;
  return smp.tile * wk->h + smp.pixel_y;
}

static void add_range(walk *wk, uint32_t key, uint64_t lo, uint64_t hi) {
  if (wk->n && wk->key[wk->n - 1] == key) {
    if (wk->hi[wk->n - 1] != lo) wk->order_ok = 0;
    wk->hi[wk->n - 1] = hi;
    return;
  }
  if (wk->n && wk->key[wk->n - 1] > key) wk->order_ok = 0;
  if (wk->n == wk->cap) {
    wk->cap = wk->cap ? 2 * wk->cap : 256;
    wk->key = (uint32_t *)realloc(wk->key, wk->cap * sizeof *wk->key);
    wk->lo = (uint64_t *)realloc(wk->lo, wk->cap * sizeof *wk->lo);
    wk->hi = (uint64_t *)realloc(wk->hi, wk->cap * sizeof *wk->hi);
    if (!wk->key || !wk->lo || !wk->hi) abort();
  }
  wk->key[wk->n] = key;
  wk->lo[wk->n] = lo;
  wk->hi[wk->n] = hi;
  ++wk->n;
}

/* [lo, hi) with cell(lo) = klo and cell(hi - 1) = khi: equal ends hold one
   cell throughout (the cells only grow with V); otherwise split. */
static void bisect(walk *wk, uint64_t lo, uint64_t hi, uint32_t klo, uint32_t khi) {
  if (klo == khi) {
    add_range(wk, klo, lo, hi);
    return;
  }
  if (hi - lo == 2) {
    add_range(wk, klo, lo, lo + 1);
    add_range(wk, khi, lo + 1, hi);
    return;
  }
  const uint64_t mid = lo + (hi - lo) / 2;
  const uint32_t a = cell_at(wk, mid - 1, NULL), b = cell_at(wk, mid, NULL);
  bisect(wk, lo, mid, klo, a);
  bisect(wk, mid, hi, b, khi);
}

/* Probability of each pixel: pdf at its centre times its solid angle. */
static double *pixel_probs(const ae_sampler *s, const ae_envmap *map, uint32_t w, uint32_t h) {
  double *p = (double *)malloc((size_t)w * h * sizeof *p);
  if (!p) abort();
  for (uint32_t y = 0; y < h; ++y) {
    double omega = 0;
    TU_OK(ae_envmap_row_solid_angle(map, y, &omega));
    for (uint32_t x = 0; x < w; ++x) {
      float dir[3], pdf = 0;
      TU_OK(ae_envmap_pixel_to_direction(map, x + 0.5, y + 0.5, dir));
      TU_OK(ae_sampler_pdf(s, dir, &pdf));
      p[(size_t)y * w + x] = (double)pdf * omega;
    }
  }
  return p;
}

static void run_map(const char *name, const float *rgb, uint32_t w, uint32_t h, uint32_t tr,
                    uint32_t tc, uint32_t table_bits) {
  ae_envmap_options eo;
  ae_envmap_options_init(&eo);
  ae_image_view view = {rgb, w, h, 3, 0};
  ae_envmap *map = NULL;
  if (!TU_OK_IF(ae_envmap_create(&view, &eo, &map))) return;
  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  sc.tile_rows = tr;
  sc.tile_cols = tc;
  sc.table_bits = table_bits;
  ae_sampler *s = NULL;
  if (!TU_OK_IF(ae_sampler_create(map, &sc, &s))) {
    ae_envmap_release(map);
    return;
  }
  const uint32_t tw = w / tc, th = h / tr; /* the test's maps divide evenly */

  walk wk = {s, map, w, h, NULL, NULL, NULL, 0, 0, 1, 0};
  const uint64_t top = (uint64_t)1 << V_BITS;
  bisect(&wk, 0, top, cell_at(&wk, 0, NULL), cell_at(&wk, top - 1, NULL));
  TU_CHECK(wk.order_ok, "%s: cells do not grow with V", name);

  /* stated probability of each cell, from the pdf */
  double *pp = pixel_probs(s, map, w, h);
  const size_t ncell = (size_t)tr * tc * h;
  double *stated = (double *)calloc(ncell, sizeof *stated);
  double *reached = (double *)calloc(ncell, sizeof *reached);
  if (!stated || !reached) abort();
  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x) {
      const uint32_t tile = (y / th) * tc + x / tw;
      stated[(size_t)tile * h + y] += pp[(size_t)y * w + x];
    }
  for (size_t i = 0; i < wk.n; ++i)
    reached[wk.key[i]] += ldexp((double)(wk.hi[i] - wk.lo[i]), -V_BITS);

  size_t positive = 0, missed = 0, off = 0, below24 = 0;
  double tv = 0, tv_bound = 0;
  for (size_t k = 0; k < ncell; ++k) {
    /* the grid's share: within 2^-40 at either end, plus the row's rest of
       32 bits (2^-32 of the tile); the pdf's: within 2^-24 relative (a
       float) */
    ae_tile_info ti;
    TU_OK(ae_sampler_get_tile_info(s, (uint32_t)(k / h), &ti));
    const double tol =
        stated[k] * ldexp(1.0, -23) + ti.probability * ldexp(1.0, -32) + ldexp(1.0, -39);
    tv += fabs(reached[k] - stated[k]);
    tv_bound += tol;
    if (stated[k] > 0) {
      ++positive;
      if (stated[k] < ldexp(1.0, -24)) ++below24;
      if (reached[k] == 0) ++missed;
    }
    if (fabs(reached[k] - stated[k]) > tol) {
      if (off < 5)
        printf("  %s: cell tile %zu row %zu: reached %.6g, stated %.6g\n", name, k / h, k % h,
               reached[k], stated[k]);
      ++off;
    }
  }
  tv *= 0.5;
  printf("%s: %zu cells with p > 0 (%zu below 2^-24), %zu missed, %zu off their share; "
         "TV %.3g (bound %.3g); %zu samples\n",
         name, positive, below24, missed, off, tv, 0.5 * tv_bound, wk.samples);
  TU_CHECK(missed == 0, "%s: %zu cells with p > 0 never reached", name, missed);
  TU_CHECK(off == 0, "%s: %zu cells off their stated probability", name, off);
  TU_CHECK(tv <= 0.5 * tv_bound, "%s: TV %.3g", name, tv);

  /* The pixels of each cell, by u[1]. A cell holding an aligned block of
     2^17 values of V (a 2^16 up to (a + 2) 2^16, a even) takes every b at
     that a: a bisection over b (the column only grows with it) finds every
     pixel whose share of the cell's row draws a 24-bit u[1] (2^-24 and up).
     Other cells take every c at up to 4 values of V across them: pixels of
     2^-7 of the row and up. The batch call gives the same samples. */
  const size_t nu = wk.n * 128 * 4;
  float *u0 = (float *)malloc(nu * sizeof *u0), *u1 = (float *)malloc(nu * sizeof *u1);
  ae_sample *ref = (ae_sample *)malloc(nu * sizeof *ref);
  unsigned char *hit = (unsigned char *)calloc((size_t)w * h, 1);
  double *floor_share = (double *)calloc((size_t)w * h, sizeof *floor_share);
  if (!u0 || !u1 || !ref || !hit || !floor_share) abort();
  size_t wrong_cell = 0, pdf_unequal = 0, m = 0, failed = 0;
  for (size_t i = 0; i < wk.n; ++i) {
    const uint64_t block = (wk.lo[i] + 0x1FFFF) >> 17 << 17;
    const uint32_t tile = wk.key[i] / h, y = wk.key[i] % h;
    const uint32_t x0 = (tile % tc) * tw;
    const int wide = block + 0x20000 <= wk.hi[i];
    for (uint32_t x = x0; x < x0 + tw; ++x)
      floor_share[(size_t)y * w + x] = wide ? ldexp(1.0, -24) : ldexp(1.0, -7);
    if (wide) {
      /* b over [0, 2^24) at a = block >> 16: by bisection on the column */
      const float a = (float)ldexp((double)(block >> 16), -24);
      uint32_t stack_lo[64], stack_hi[64], sx_lo[64], sx_hi[64];
      int sp = 0;
      ae_sample e0, e1;
      float u[2] = {a, 0.0f};
      if (ae_sampler_sample(s, u, &e0) != AE_SUCCESS) ++failed;
      u[1] = (float)ldexp((double)((1u << 24) - 1), -24);
      if (ae_sampler_sample(s, u, &e1) != AE_SUCCESS) ++failed;
      hit[(size_t)e0.pixel_y * w + e0.pixel_x] = hit[(size_t)e1.pixel_y * w + e1.pixel_x] = 1;
      if (e0.tile * h + e0.pixel_y != wk.key[i] || e1.tile * h + e1.pixel_y != wk.key[i])
        ++wrong_cell;
      stack_lo[sp] = 0;
      stack_hi[sp] = (1u << 24) - 1;
      sx_lo[sp] = e0.pixel_x;
      sx_hi[sp] = e1.pixel_x;
      ++sp;
      while (sp > 0) {
        --sp;
        const uint32_t blo = stack_lo[sp], bhi = stack_hi[sp], xl = sx_lo[sp], xh = sx_hi[sp];
        if (xl == xh || bhi - blo < 2) continue;
        const uint32_t bm = blo + (bhi - blo) / 2;
        ae_sample e;
        u[1] = (float)ldexp((double)bm, -24);
        if (ae_sampler_sample(s, u, &e) != AE_SUCCESS) ++failed;
        ++wk.samples;
        hit[(size_t)e.pixel_y * w + e.pixel_x] = 1;
        if (e.tile * h + e.pixel_y != wk.key[i]) ++wrong_cell;
        stack_lo[sp] = blo, stack_hi[sp] = bm, sx_lo[sp] = xl, sx_hi[sp] = e.pixel_x, ++sp;
        stack_lo[sp] = bm, stack_hi[sp] = bhi, sx_lo[sp] = e.pixel_x, sx_hi[sp] = xh, ++sp;
      }
    }
    const uint64_t span = wk.hi[i] - wk.lo[i];
    const uint32_t nv = wide ? 1 : (span < 4 ? (uint32_t)span : 4);
    for (uint32_t k = 0; k < nv; ++k) {
      const uint64_t V = wk.lo[i] + span * k / nv;
      for (uint32_t c = 0; c < 128; ++c) {
        const size_t j = m++;
        float u[2];
        u_of(V, c, u);
        u0[j] = u[0];
        u1[j] = u[1];
        if (ae_sampler_sample(s, u, &ref[j]) != AE_SUCCESS) ++failed;
        if (ref[j].tile * h + ref[j].pixel_y != wk.key[i]) ++wrong_cell;
        hit[(size_t)ref[j].pixel_y * w + ref[j].pixel_x] = 1;
        float pdf = 0;
        if (ae_sampler_pdf(s, ref[j].direction, &pdf) != AE_SUCCESS) ++failed;
        if (memcmp(&pdf, &ref[j].pdf, sizeof pdf) != 0) ++pdf_unequal;
      }
    }
  }
  /* the share of a pixel in its cell's row: its probability over the cell's */
  size_t pix_pos = 0, pix_missed = 0, pix_small = 0;
  for (size_t i = 0; i < (size_t)w * h; ++i)
    if (pp[i] > 0) {
      ++pix_pos;
      const uint32_t x = (uint32_t)(i % w), y = (uint32_t)(i / w);
      const double cellp = stated[(size_t)((y / th) * tc + x / tw) * h + y];
      if (pp[i] < floor_share[i] * cellp * (1.0 + 1e-6)) {
        pix_small += !hit[i];
        continue;
      }
      if (!hit[i]) {
        if (pix_missed < 5)
          printf("  %s: pixel (%zu, %zu) p %.3g never drawn\n", name, i % w, i / w, pp[i]);
        ++pix_missed;
      }
    }
  printf("%s: %zu pixels with p > 0, %zu never drawn (and %zu below the share u[1] resolves "
         "in their cell)\n",
         name, pix_pos, pix_missed, pix_small);
  TU_CHECK(failed == 0, "%s: %zu calls failed", name, failed);
  TU_CHECK(wrong_cell == 0, "%s: %zu samples left their cell with the column bits", name,
           wrong_cell);
  TU_CHECK(pix_missed == 0, "%s: %zu pixels with p > 0 never drawn", name, pix_missed);
  TU_CHECK(pdf_unequal == 0, "%s: %zu pdf(sample) not bit-equal", name, pdf_unequal);

  float *bd = (float *)malloc(nu * 4 * sizeof *bd);
  uint32_t *bi = (uint32_t *)malloc(nu * 3 * sizeof *bi);
  if (!bd || !bi) abort();
  ae_batch_uniforms bu = {u0, u1, 0};
  ae_batch_samples bs = {bd, bd + nu, bd + 2 * nu, 0, bd + 3 * nu, bi, bi + nu, bi + 2 * nu, 0};
  size_t batch_diff = 0;
  if (TU_OK_IF(ae_sampler_sample_batch(s, m, &bu, &bs, NULL)))
    for (size_t j = 0; j < m; ++j) {
      const float d[3] = {bs.dir_x[j], bs.dir_y[j], bs.dir_z[j]};
      if (memcmp(d, ref[j].direction, sizeof d) != 0 || memcmp(&bs.pdf[j], &ref[j].pdf, 4) != 0 ||
          bs.tile[j] != ref[j].tile || bs.pixel_x[j] != ref[j].pixel_x ||
          bs.pixel_y[j] != ref[j].pixel_y)
        ++batch_diff;
    }
  TU_CHECK(batch_diff == 0, "%s: %zu of %zu batch samples differ from single calls (ISA %s)",
           name, batch_diff, m, ae_isa_name(ae_batch_isa()));

  free(bd);
  free(bi);
  free(u0);
  free(u1);
  free(ref);
  free(hit);
  free(floor_share);
  free(pp);
  free(stated);
  free(reached);
  free(wk.key);
  free(wk.lo);
  free(wk.hi);
  ae_sampler_release(s);
  ae_envmap_release(map);
}

static void set(float *rgb, uint32_t w, uint32_t x, uint32_t y, float v) {
  float *p = rgb + ((size_t)y * w + x) * 3;
  p[0] = p[1] = p[2] = v;
}

int main(void) {
  {
    /* a dominant pixel; a one-pixel-wide vertical slit, pole to pole, and a
       one-row horizontal slit, both 1e-9 of it */
    const uint32_t w = 32, h = 16;
    float *rgb = aet_make_constant(w, h, 0.0f);
    if (!rgb) abort();
    set(rgb, w, 6, 5, 1e9f);
    for (uint32_t y = 0; y < h; ++y) set(rgb, w, 21, y, 1.0f);
    for (uint32_t x = 0; x < 14; ++x) set(rgb, w, x, 10, 1.0f);
    run_map("slit", rgb, w, h, 4, 8, 32);
    run_map("slit_table64", rgb, w, h, 4, 8, 64);
    free(rgb);
  }
  {
    float *rgb = aet_make_lights(256, 128);
    if (!rgb) abort();
    run_map("lights_256x128", rgb, 256, 128, 16, 32, 32);
    free(rgb);
  }
  return tu_finish();
}
