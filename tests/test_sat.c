/* The tile-local integer summed-area tables (docs/design.md section 2):
   exact rectangle sums, unit totals, positive pixels get units, rectangle
   weights, quantization precision, determinism across thread counts, the
   constant-map shortcut and zero-energy tiles. */
#define _POSIX_C_SOURCE 200809L
#include "test_util.h"
#include "testmaps.h"

#include <time.h>

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

#define U32MAX 4294967295.0

typedef struct sat {
  const char *name;
  ae_envmap *map;
  ae_sampler *s;
  ae_sampler_info si;
  ae_envmap_info mi;
  uint32_t w, h, tr, tc;
  double *weight;       /* per pixel */
  double *omega;        /* per row */
  uint64_t *units;      /* per pixel, from 1x1 rects */
  double *prob;         /* per pixel */
  ae_tile_info *tiles;
  uint64_t *uprefix;    /* (w+1) x (h+1) prefix sums of units */
} sat;

static size_t px_i(const sat *x, uint32_t px, uint32_t py) { return (size_t)py * x->w + px; }
static size_t pf_i(const sat *x, uint32_t px, uint32_t py) { return (size_t)py * (x->w + 1) + px; }

static uint32_t tile_of(const sat *x, uint32_t px, uint32_t py) {
  return tu_tile_of(py, x->h, x->tr) * x->tc + tu_tile_of(px, x->w, x->tc);
}

static void sat_close(sat *x) {
  ae_sampler_release(x->s);
  ae_envmap_release(x->map);
  free(x->weight);
  free(x->omega);
  free(x->units);
  free(x->prob);
  free(x->tiles);
  free(x->uprefix);
  memset(x, 0, sizeof *x);
}

/* Creates map and sampler and reads every pixel's weight, units, probability. */
static int sat_open(sat *x, const char *name, const float *img, uint32_t w, uint32_t h,
                    uint32_t tile_rows, uint32_t tile_cols, uint32_t threads) {
  memset(x, 0, sizeof *x);
  x->name = name;
  x->w = w;
  x->h = h;
  if (!img) {
    TU_CHECK(img != NULL, "%s: test map", name);
    return 0;
  }
  ae_image_view v = {img, w, h, 3, 0};
  if (!TU_OK_IF(ae_envmap_create(&v, NULL, &x->map))) return 0;
  ae_sampler_config c;
  ae_sampler_config_init(&c);
  c.tile_rows = tile_rows;
  c.tile_cols = tile_cols;
  c.num_threads = threads;
  if (!TU_OK_IF(ae_sampler_create(x->map, &c, &x->s))) return 0;
  if (!TU_OK_IF(ae_sampler_get_info(x->s, &x->si))) return 0;
  if (!TU_OK_IF(ae_envmap_get_info(x->map, &x->mi))) return 0;
  x->tr = x->si.tile_rows;
  x->tc = x->si.tile_cols;
  size_t np = (size_t)w * h, nt = (size_t)x->tr * x->tc;
  x->weight = (double *)malloc(np * sizeof(double));
  x->units = (uint64_t *)malloc(np * sizeof(uint64_t));
  x->prob = (double *)malloc(np * sizeof(double));
  x->omega = (double *)malloc(h * sizeof(double));
  x->tiles = (ae_tile_info *)calloc(nt, sizeof(ae_tile_info));
  x->uprefix = (uint64_t *)calloc((size_t)(w + 1) * (h + 1), sizeof(uint64_t));
  uint64_t fails = 0;
  for (uint32_t t = 0; t < nt; t++)
    if (ae_sampler_get_tile_info(x->s, t, &x->tiles[t]) != AE_SUCCESS) fails++;
  for (uint32_t py = 0; py < h; py++) {
    if (ae_envmap_row_solid_angle(x->map, py, &x->omega[py]) != AE_SUCCESS) fails++;
    for (uint32_t px = 0; px < w; px++) {
      size_t i = px_i(x, px, py);
      ae_rect one = {px, py, px + 1, py + 1};
      x->units[i] = 0;
      if (ae_envmap_pixel_weight(x->map, px, py, &x->weight[i]) != AE_SUCCESS) fails++;
      if (ae_sampler_pixel_probability(x->s, px, py, &x->prob[i]) != AE_SUCCESS) fails++;
      if (!x->si.table_skipped &&
          ae_sampler_tile_rect_units(x->s, tile_of(x, px, py), &one, &x->units[i]) != AE_SUCCESS)
        fails++;
    }
  }
  TU_CHECK(fails == 0, "%s: %llu queries failed", name, (unsigned long long)fails);
  for (uint32_t py = 0; py < h; py++)
    for (uint32_t px = 0; px < w; px++) {
      x->uprefix[pf_i(x, px + 1, py + 1)] = x->units[px_i(x, px, py)] + x->uprefix[pf_i(x, px, py + 1)] +
                                           x->uprefix[pf_i(x, px + 1, py)] - x->uprefix[pf_i(x, px, py)];
    }
  return fails == 0;
}

static uint64_t brute_units(const sat *x, ae_rect r) {
  return x->uprefix[pf_i(x, r.x1, r.y1)] - x->uprefix[pf_i(x, r.x0, r.y1)] -
         x->uprefix[pf_i(x, r.x1, r.y0)] + x->uprefix[pf_i(x, r.x0, r.y0)];
}
/* Direct summation (a prefix-sum difference would cancel badly on maps with
   20 decades of range, and leave -1e-20 where the map is black). */
static long double brute_weight(const sat *x, ae_rect r) {
  long double s = 0;
  for (uint32_t py = r.y0; py < r.y1; py++)
    for (uint32_t px = r.x0; px < r.x1; px++) s += x->weight[px_i(x, px, py)];
  return s;
}
static ae_rect clip(ae_rect a, ae_rect b) {
  ae_rect r;
  r.x0 = a.x0 > b.x0 ? a.x0 : b.x0;
  r.y0 = a.y0 > b.y0 ? a.y0 : b.y0;
  r.x1 = a.x1 < b.x1 ? a.x1 : b.x1;
  r.y1 = a.y1 < b.y1 ? a.y1 : b.y1;
  if (r.x1 < r.x0) r.x1 = r.x0;
  if (r.y1 < r.y0) r.y1 = r.y0;
  return r;
}

/* ---- per-tile structure ---- */

static void test_tiles(const sat *x) {
  const char *name = x->name;
  uint32_t nt = x->tr * x->tc;
  uint64_t bad_rect = 0, bad_sum = 0, bad_whole = 0, bad_pix_gt = 0, bad_pos = 0, bad_zero = 0,
           bad_energy = 0, bad_sa = 0, bad_tprob = 0, bad_pprob = 0, with_energy = 0;
  double min_q = U32MAX + 1.0;
  double max_tprob_err = 0;
  long double tp_sum = 0;
  for (uint32_t t = 0; t < nt; t++) {
    const ae_tile_info *ti = &x->tiles[t];
    uint32_t r = t / x->tc, c = t % x->tc;
    ae_rect er = {tu_tile_edge(c, x->w, x->tc), tu_tile_edge(r, x->h, x->tr),
                  tu_tile_edge(c + 1, x->w, x->tc), tu_tile_edge(r + 1, x->h, x->tr)};
    if (memcmp(&er, &ti->rect, sizeof er) != 0) {
      if (!bad_rect)
        tu_info("%s: tile %u rect [%u,%u)x[%u,%u), expected [%u,%u)x[%u,%u)", name, t, ti->rect.x0,
                ti->rect.x1, ti->rect.y0, ti->rect.y1, er.x0, er.x1, er.y0, er.y1);
      bad_rect++;
      continue;
    }
    long double e = brute_weight(x, er), sa = 0;
    for (uint32_t py = er.y0; py < er.y1; py++) sa += (long double)x->omega[py] * (er.x1 - er.x0);
    if (tu_rel_err(ti->energy, (double)e) > 1e-9) {
      if (!bad_energy)
        tu_info("%s: tile %u energy %.17g, sum of pixel weights %.17g", name, t, ti->energy,
                (double)e);
      bad_energy++;
    }
    if (tu_rel_err(ti->solid_angle, (double)sa) > 1e-9) bad_sa++;
    tp_sum += ti->probability;
    double pe = x->mi.total_weight > 0 ? ti->energy / x->mi.total_weight : 0;
    double perr = fabs(ti->probability - pe);
    if (perr > max_tprob_err) max_tprob_err = perr;
    /* the tile CDF is quantized like a tile: <= ~3 units of 2^32 off, plus
       the units handed to tiles too dim for any (at most one per tile), which
       scale every other tile down by (#forced / 2^32) */
    if (perr > (4.0 + (double)nt * pe) / 4294967296.0 + 1e-9 * pe) bad_tprob++;
    if ((ti->probability > 0) != (ti->energy > 0)) bad_tprob++;
    if (x->si.table_skipped) continue;
    if (ti->energy > 0) {
      with_energy++;
      if (ti->units < min_q) min_q = ti->units;
    }
    uint64_t s = brute_units(x, er);
    if (s != ti->units) bad_sum++;
    uint64_t whole = ~0ull;
    if (ae_sampler_tile_rect_units(x->s, t, &er, &whole) != AE_SUCCESS || whole != ti->units)
      bad_whole++;
    for (uint32_t py = er.y0; py < er.y1; py++)
      for (uint32_t px = er.x0; px < er.x1; px++) {
        size_t i = px_i(x, px, py);
        if (x->units[i] > ti->units) bad_pix_gt++;
        if (x->weight[i] > 0 && x->units[i] < 1) bad_pos++;
        if (x->weight[i] == 0 && x->units[i] != 0) bad_zero++;
        double ep = ti->units ? ti->probability * (double)x->units[i] / ti->units : 0.0;
        if (tu_rel_err(x->prob[i], ep) > 1e-12) bad_pprob++;
      }
  }
  TU_CHECK(bad_rect == 0, "%s: %llu tile rects not at floor(k*n/count)", name,
           (unsigned long long)bad_rect);
  TU_CHECK(bad_energy == 0, "%s: %llu tiles with energy != sum of pixel weights", name,
           (unsigned long long)bad_energy);
  TU_CHECK(bad_sa == 0, "%s: %llu tiles with solid_angle != sum of pixel solid angles", name,
           (unsigned long long)bad_sa);
  TU_CHECK(bad_tprob == 0, "%s: %llu tile probabilities off E_t/E by > (4 + ntiles P)/2^32 (max %.3g)", name,
           (unsigned long long)bad_tprob, max_tprob_err);
  TU_CHECK(fabsl(tp_sum - 1) < 1e-12, "%s: tile probabilities sum to 1 + %.3g", name,
           (double)(tp_sum - 1));
  if (x->si.table_skipped) return;
  TU_CHECK(bad_sum == 0, "%s: %llu tiles where the pixels' units do not sum to tile units", name,
           (unsigned long long)bad_sum);
  TU_CHECK(bad_whole == 0, "%s: %llu tiles where the whole-tile rect != tile units", name,
           (unsigned long long)bad_whole);
  TU_CHECK(bad_pix_gt == 0, "%s: %llu pixels with units > their tile's (wrapped)", name,
           (unsigned long long)bad_pix_gt);
  TU_CHECK(bad_pos == 0, "%s: %llu pixels with weight > 0 and 0 units", name,
           (unsigned long long)bad_pos);
  TU_CHECK(bad_zero == 0, "%s: %llu pixels with weight 0 and units > 0", name,
           (unsigned long long)bad_zero);
  TU_CHECK(bad_pprob == 0, "%s: %llu pixels with probability != P(tile) q / Q", name,
           (unsigned long long)bad_pprob);
  /* the table uses the 32-bit range (Q <= 2^32 - 1 by type; at least 2^31) */
  if (with_energy)
    TU_CHECK(min_q >= 2147483648.0, "%s: smallest tile total %.0f units: the 32-bit range is not used",
             name, min_q);
  TU_CHECK(x->si.tiles_with_energy == with_energy, "%s: tiles_with_energy %u, counted %llu", name,
           x->si.tiles_with_energy, (unsigned long long)with_energy);
}

/* ---- rectangles ---- */

static uint32_t rnd(aet_rng *r, uint32_t n) { return (uint32_t)(aet_rng_next_u64(r) % n); }

/* A non-empty rect inside [x0, x1) x [y0, y1): corners drawn uniformly. */
static ae_rect rnd_rect(aet_rng *rng, uint32_t x0, uint32_t x1, uint32_t y0, uint32_t y1) {
  uint32_t a = x0 + rnd(rng, x1 - x0), b = x0 + rnd(rng, x1 - x0);
  uint32_t c = y0 + rnd(rng, y1 - y0), d = y0 + rnd(rng, y1 - y0);
  ae_rect r = {a < b ? a : b, c < d ? c : d, (a < b ? b : a) + 1, (c < d ? d : c) + 1};
  return r;
}

/* Empty rectangles inside the map: the headers give no code. sampler.h says
   a rect with no weight gives AE_ERROR_ZERO_ENERGY (sample_rect) and that
   tile_rect_units counts "the part of rect that overlaps the tile", which
   for an empty rect is 0 units; so: 0 units and weight 0. */
static void test_empty_rects(const sat *x) {
  ae_rect e1 = {1, 1, 1, 2}, e2 = {0, 2, x->w, 2};
  uint64_t u = 7;
  double wt = 7;
  ae_status st = ae_sampler_tile_rect_units(x->s, 0, &e1, &u);
  TU_CHECK(st == AE_SUCCESS && u == 0, "%s: tile_rect_units(empty rect) -> %s, %llu units", x->name,
           ae_status_string(st), (unsigned long long)u);
  st = ae_sampler_rect_weight(x->s, &e2, &wt);
  TU_CHECK(st == AE_SUCCESS && wt == 0.0, "%s: rect_weight(empty rect) -> %s, %g", x->name,
           ae_status_string(st), wt);
}

static void test_rects_in_tiles(const sat *x, uint64_t seed, int n) {
  if (x->si.table_skipped) return;
  const char *name = x->name;
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  uint32_t nt = x->tr * x->tc;
  int bad = 0, wrapped = 0, fails = 0, bad_clip = 0, bad_out = 0;
  for (int i = 0; i < n; i++) {
    uint32_t t = rnd(&rng, nt);
    const ae_tile_info *ti = &x->tiles[t];
    ae_rect tr = ti->rect;
    uint32_t tw = tr.x1 - tr.x0, th = tr.y1 - tr.y0;
    /* a non-empty rect inside the tile */
    ae_rect r = rnd_rect(&rng, tr.x0, tr.x0 + tw, tr.y0, tr.y0 + th);
    uint64_t u = 0;
    if (ae_sampler_tile_rect_units(x->s, t, &r, &u) != AE_SUCCESS) {
      fails++;
      continue;
    }
    if (u != brute_units(x, r)) {
      if (!bad)
        tu_info("%s: tile %u rect [%u,%u)x[%u,%u): %llu units, brute force %llu", name, t, r.x0,
                r.x1, r.y0, r.y1, (unsigned long long)u, (unsigned long long)brute_units(x, r));
      bad++;
    }
    if (u > ti->units) wrapped++;
    /* a rect anywhere in the map: the part overlapping the tile */
    ae_rect g = rnd_rect(&rng, 0, x->w, 0, x->h);
    if (ae_sampler_tile_rect_units(x->s, t, &g, &u) != AE_SUCCESS) {
      fails++;
      continue;
    }
    if (u != brute_units(x, clip(g, tr))) bad_clip++;
    if (u > ti->units) wrapped++;
    /* a rect not touching the tile: 0 */
    if (tr.x1 < x->w) {
      ae_rect o = {tr.x1, 0, x->w, x->h};
      if (ae_sampler_tile_rect_units(x->s, t, &o, &u) != AE_SUCCESS || u != 0) bad_out++;
    }
  }
  TU_CHECK(fails == 0, "%s: %d tile_rect_units calls failed", name, fails);
  TU_CHECK(bad == 0, "%s: %d of %d in-tile rects differ from the brute-force sum", name, bad, n);
  TU_CHECK(bad_clip == 0, "%s: %d of %d overlapping rects differ from the clipped brute-force sum",
           name, bad_clip, n);
  TU_CHECK(bad_out == 0, "%s: %d rects outside the tile did not give 0 units", name, bad_out);
  TU_CHECK(wrapped == 0, "%s: %d rect sums exceed their tile's units (negative / wrapped)", name,
           wrapped);
}

/* Rect weights: whole map ~ total weight; spanning rects ~ brute-force sum of
   pixel weights within the quantization bound. Per tile piece P of a tile t
   with n_t pixels, |q - s w| <= 3 units per pixel (the cumulative rule's
   difference of two floors, or the one unit of a weight worth less than
   about one), and the tile total differs from s E_t by <= n_t + 1 units, so
     |error| <= (3 n_P + n_t + 2) * E_t / Q_t   (+ 1e-10 relative slack for
   summation order). */
static void test_rect_weights(const sat *x, uint64_t seed, int n) {
  const char *name = x->name;
  ae_rect whole = {0, 0, x->w, x->h};
  double ww = -1;
  TU_OK(ae_sampler_rect_weight(x->s, &whole, &ww));
  TU_CHECK(tu_rel_err(ww, x->mi.total_weight) < 1e-6, "%s: rect_weight(whole map) %.12g, total %.12g",
           name, ww, x->mi.total_weight);
  if (x->si.table_skipped) return;
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  int bad = 0, fails = 0;
  double worst_ratio = 0, worst_rel = 0;
  for (int i = 0; i < n; i++) {
    ae_rect r = rnd_rect(&rng, 0, x->w, 0, x->h);
    if (i == 0) r = whole;
    double got = -1;
    if (ae_sampler_rect_weight(x->s, &r, &got) != AE_SUCCESS) {
      fails++;
      continue;
    }
    long double exact = brute_weight(x, r);
    double bound = 0;
    for (uint32_t t = 0; t < x->tr * x->tc; t++) {
      const ae_tile_info *ti = &x->tiles[t];
      if (!ti->units) continue;
      ae_rect p = clip(r, ti->rect);
      uint64_t np = (uint64_t)(p.x1 - p.x0) * (p.y1 - p.y0);
      if (!np) continue;
      uint64_t nt = (uint64_t)(ti->rect.x1 - ti->rect.x0) * (ti->rect.y1 - ti->rect.y0);
      bound += (3.0 * np + nt + 2.0) * ti->energy / ti->units;
    }
    bound += 1e-10 * (double)exact;
    double err = fabs(got - (double)exact);
    if (bound > 0 && err / bound > worst_ratio) worst_ratio = err / bound;
    if (exact > 0 && err / (double)exact > worst_rel) worst_rel = err / (double)exact;
    if (err > bound) bad++;
  }
  TU_CHECK(fails == 0, "%s: %d rect_weight calls failed", name, fails);
  TU_CHECK(bad == 0, "%s: %d of %d rect weights outside the quantization bound (worst %.2fx)", name,
           bad, n, worst_ratio);
  tu_info("%-30s rect_weight: worst error %.3f of the bound, max relative error %.3g", name,
          worst_ratio, worst_rel);
}

/* ---- quantization precision (docs/precision.md, Table 2) ---- */

static void test_precision(void) {
  const uint32_t w = 1000, h = 500;
  float *img = aet_make_sun_sky(w, h, 1e6, 0.4, 0.7, 0.0);
  sat x;
  if (!sat_open(&x, "sun-sky 1e6 1000x500", img, w, h, 0, 0, 0)) {
    sat_close(&x);
    free(img);
    return;
  }
  test_tiles(&x);
  size_t np = (size_t)w * h;
  double total = x.mi.total_weight, mean = total / np;
  /* MNE / MSE here: the max and mean square of the relative
     error |P_implied - w/total| / (w/total) over all positive pixels; also the
     absolute max error in units of the mean pixel weight */
  double max_rel = 0, mne = 0, mse = 0, abs_max = 0;
  size_t counted = 0, npos = 0, imax = 0;
  for (size_t i = 0; i < np; i++) {
    if (x.weight[i] > x.weight[imax]) imax = i;
    if (!(x.weight[i] > 0)) continue;
    npos++;
    double pe = x.weight[i] / total;
    double r = fabs(x.prob[i] - pe) / pe;
    if (r > mne) mne = r;
    mse += r * r;
    abs_max = fmax(abs_max, fabs(x.prob[i] - pe) * total / mean);
    uint32_t t = tile_of(&x, (uint32_t)(i % w), (uint32_t)(i / w));
    if (x.weight[i] >= 1e-6 * x.tiles[t].energy) {
      counted++;
      if (r > max_rel) max_rel = r;
    }
  }
  mse /= npos;
  double rel_sun = fabs(x.prob[imax] - x.weight[imax] / total) / (x.weight[imax] / total);

  /* the same measures for one global uint32 range (running-sum construction,
     emulated here) to compare against */
  double g_mne = 0, g_mse = 0, g_abs = 0;
  {
    double s = (U32MAX - (double)npos) / total;
    double c = 0, prev = 0;
    uint64_t qsum = 0;
    uint64_t *q = (uint64_t *)malloc(np * sizeof(uint64_t));
    for (size_t i = 0; i < np; i++) {
      c += x.weight[i];
      double cur = nearbyint(s * c);
      q[i] = (uint64_t)(cur - prev);
      prev = cur;
      if (x.weight[i] > 0 && q[i] == 0) q[i] = 1;
      qsum += q[i];
    }
    for (size_t i = 0; i < np; i++) {
      if (!(x.weight[i] > 0)) continue;
      double pe = x.weight[i] / total;
      double r = fabs((double)q[i] / qsum - pe) / pe;
      if (r > g_mne) g_mne = r;
      g_mse += r * r;
      g_abs = fmax(g_abs, fabs((double)q[i] / qsum - pe) * total / mean);
    }
    g_mse /= npos;
    free(q);
  }
  tu_info("precision, sun-sky 1e6 1000x500: relative error of each positive pixel's implied "
          "probability (MNE = max, MSE = mean square), and max absolute error in mean pixel weights:");
  tu_info("  tile-local (library):        MNE %.3g, MSE %.3g, abs %.3g", mne, mse, abs_max);
  tu_info("  global uint32 (test's emulation): MNE %.3g, MSE %.3g, abs %.3g", g_mne, g_mse, g_abs);
  tu_info("  max relative error over the %zu pixels with >= 1e-6 of their tile's energy: %.3g; "
          "brightest pixel: %.3g", counted, max_rel, rel_sun);
  TU_CHECK(max_rel < 1e-3, "per-pixel probability max relative error %.3g >= 1e-3", max_rel);
  TU_CHECK(rel_sun < 1e-6, "brightest pixel relative error %.3g", rel_sun);
  TU_CHECK(mne * 5 <= g_mne, "tile-local MNE %.3g is not 5x better than global uint32 %.3g", mne,
           g_mne);
  test_rects_in_tiles(&x, 31, 3000);
  test_rect_weights(&x, 32, 300);
  sat_close(&x);
  free(img);
}

/* ---- determinism across thread counts ---- */

static int same_tile(const ae_tile_info *a, const ae_tile_info *b) {
  return memcmp(&a->rect, &b->rect, sizeof a->rect) == 0 && a->units == b->units &&
         memcmp(&a->energy, &b->energy, sizeof(double)) == 0 &&
         memcmp(&a->probability, &b->probability, sizeof(double)) == 0 &&
         memcmp(&a->solid_angle, &b->solid_angle, sizeof(double)) == 0;
}

static void test_determinism(const char *name, const float *img, uint32_t w, uint32_t h,
                             uint32_t tr, uint32_t tc) {
  const uint32_t threads[4] = {1, 2, 3, 0};
  sat ref;
  char nm[96];
  snprintf(nm, sizeof nm, "%s, 1 thread", name);
  if (!sat_open(&ref, nm, img, w, h, tr, tc, 1)) {
    sat_close(&ref);
    return;
  }
  for (int k = 1; k < 4; k++) {
    sat o;
    snprintf(nm, sizeof nm, "%s, %u threads", name, threads[k]);
    if (!sat_open(&o, nm, img, w, h, tr, tc, threads[k])) {
      sat_close(&o);
      continue;
    }
    size_t np = (size_t)w * h;
    uint64_t du = 0, dp = 0, dt = 0, ds = 0, dpdf = 0;
    for (size_t i = 0; i < np; i++) {
      if (o.units[i] != ref.units[i]) du++;
      if (memcmp(&o.prob[i], &ref.prob[i], sizeof(double)) != 0) dp++;
    }
    for (uint32_t t = 0; t < ref.tr * ref.tc; t++)
      if (!same_tile(&o.tiles[t], &ref.tiles[t])) dt++;
    aet_rng rng;
    aet_rng_seed(&rng, 555);
    for (int i = 0; i < 5000; i++) {
      float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample a, b;
      memset(&a, 0, sizeof a);
      memset(&b, 0, sizeof b);
      ae_sampler_sample(ref.s, u, &a);
      ae_sampler_sample(o.s, u, &b);
      if (memcmp(&a, &b, sizeof a) != 0) ds++;
      float pa = -1, pb = -2;
      ae_sampler_pdf(ref.s, a.direction, &pa);
      ae_sampler_pdf(o.s, a.direction, &pb);
      if (!tu_same_float(pa, pb)) dpdf++;
    }
    TU_CHECK(o.tr == ref.tr && o.tc == ref.tc, "%s: tile counts differ", nm);
    TU_CHECK(du == 0, "%s: %llu pixels' units differ from 1 thread", nm, (unsigned long long)du);
    TU_CHECK(dp == 0, "%s: %llu pixel probabilities differ from 1 thread", nm,
             (unsigned long long)dp);
    TU_CHECK(dt == 0, "%s: %llu tile infos differ from 1 thread", nm, (unsigned long long)dt);
    TU_CHECK(ds == 0, "%s: %llu of 5000 samples differ from 1 thread", nm, (unsigned long long)ds);
    TU_CHECK(dpdf == 0, "%s: %llu pdfs differ from 1 thread", nm, (unsigned long long)dpdf);
    TU_CHECK(memcmp(&o.si.table_bytes, &ref.si.table_bytes, sizeof(size_t)) == 0,
             "%s: table_bytes differ", nm);
    sat_close(&o);
  }
  sat_close(&ref);
}

/* ---- constant map: no table, uniform sphere ---- */

static void test_constant(uint32_t w, uint32_t h) {
  char name[64];
  snprintf(name, sizeof name, "constant %ux%u", w, h);
  float *img = aet_make_constant(w, h, 0.75f);
  sat x;
  if (!sat_open(&x, name, img, w, h, 0, 0, 0)) {
    sat_close(&x);
    free(img);
    return;
  }
  TU_CHECK(x.mi.is_constant == 1, "%s: envmap is_constant %d", name, x.mi.is_constant);
  TU_CHECK(x.si.table_skipped == 1, "%s: table_skipped %d", name, x.si.table_skipped);
  TU_CHECK(x.si.tiles_skipped == 0 && x.si.tiles_with_energy == x.tr * x.tc,
           "%s: tiles_skipped %u, with energy %u", name, x.si.tiles_skipped, x.si.tiles_with_energy);
  TU_CHECK(x.si.table_bytes == 0, "%s: table_bytes %zu for a map without a table", name,
           x.si.table_bytes);
  test_tiles(&x);
  test_rect_weights(&x, 5, 10);
  /* probabilities = Omega / 4 pi; pdf = 1 / 4 pi everywhere */
  double maxrel = 0;
  for (uint32_t py = 0; py < h; py++)
    for (uint32_t px = 0; px < w; px++)
      maxrel = fmax(maxrel, tu_rel_err(x.prob[px_i(&x, px, py)], x.omega[py] / (4 * TU_PI)));
  TU_CHECK(maxrel < 1e-9, "%s: pixel probability vs Omega/4pi max relative error %.3g", name,
           maxrel);
  for (uint32_t t = 0; t < x.tr * x.tc; t++)
    maxrel = fmax(maxrel, tu_rel_err(x.tiles[t].probability, x.tiles[t].solid_angle / (4 * TU_PI)));
  TU_CHECK(maxrel < 1e-9, "%s: tile probability vs solid angle/4pi max relative error %.3g", name,
           maxrel);
  /* samples: uniform in (cos theta, phi) over the whole sphere */
  enum { NZ = 16, NP = 32 };
  uint64_t cnt[NZ * NP];
  memset(cnt, 0, sizeof cnt);
  aet_rng rng;
  aet_rng_seed(&rng, 8080);
  const int n = 100000;
  int bad = 0, badpdf = 0;
  for (int i = 0; i < n; i++) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample smp;
    if (ae_sampler_sample(x.s, u, &smp) != AE_SUCCESS) {
      bad++;
      continue;
    }
    uint32_t px, py;
    float p2 = -1;
    if (ae_envmap_direction_to_pixel(x.map, smp.direction, &px, &py) != AE_SUCCESS ||
        px != smp.pixel_x || py != smp.pixel_y || ae_sampler_pdf(x.s, smp.direction, &p2) ||
        !tu_same_float(p2, smp.pdf) || smp.tile != tile_of(&x, px, py))
      bad++;
    if (tu_rel_err(smp.pdf, 1.0 / (4 * TU_PI)) > 1e-6) badpdf++;
    double d[3] = {smp.direction[0], smp.direction[1], smp.direction[2]};
    double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    double z = d[1] / len, phi = atan2(d[0], d[2]);
    int iz = (int)floor((z + 1) * 0.5 * NZ), ip = (int)floor((phi + TU_PI) / (2 * TU_PI) * NP);
    if (iz < 0) iz = 0;
    if (iz >= NZ) iz = NZ - 1;
    if (ip < 0) ip = 0;
    if (ip >= NP) ip = NP - 1;
    cnt[iz * NP + ip]++;
  }
  double pr[NZ * NP];
  for (int i = 0; i < NZ * NP; i++) pr[i] = 1.0 / (NZ * NP);
  tu_chi2_result c = tu_chi2(pr, cnt, NZ * NP, (uint64_t)(n - bad), 5.0);
  TU_CHECK(bad == 0, "%s: %d inconsistent samples", name, bad);
  TU_CHECK(badpdf == 0, "%s: %d samples with pdf != 1/(4 pi)", name, badpdf);
  TU_CHECK(c.p >= TU_CHI2_ALPHA, "%s: samples not uniform on the sphere: chi2 %.1f df %d p %.3g",
           name, c.chi2, c.df, c.p);
  tu_info("%-30s uniform sphere: chi2 %.1f, df %d, p %.3f", name, c.chi2, c.df, c.p);
  /* pdf at random directions */
  int pdfbad = 0;
  for (int i = 0; i < 10000; i++) {
    float d[3] = {aet_rng_float(&rng) - 0.5f, aet_rng_float(&rng) - 0.5f, aet_rng_float(&rng) - 0.5f};
    float p;
    if (ae_sampler_pdf(x.s, d, &p) != AE_SUCCESS || tu_rel_err(p, 1.0 / (4 * TU_PI)) > 1e-6) pdfbad++;
  }
  TU_CHECK(pdfbad == 0, "%s: %d pdf queries != 1/(4 pi)", name, pdfbad);
  /* tile_rect_units without a table: the header does not say; reported */
  {
    ae_rect one = {0, 0, 1, 1};
    uint64_t u = 12345;
    ae_status st = ae_sampler_tile_rect_units(x.s, 0, &one, &u);
    if (w == 64)
      tu_info("(open) constant map: tile_rect_units(tile 0, pixel (0,0)) -> %s, %llu units; tile 0 "
              "units %u",
              ae_status_string(st), (unsigned long long)u, x.tiles[0].units);
  }
  sat_close(&x);
  free(img);
}

/* ---- zero-energy tiles ---- */

static void test_zero_tiles(void) {
  const uint32_t w = 128, h = 64;
  float *full = aet_make_sky(w, h);
  if (!full) return;
  float *half = (float *)malloc((size_t)w * h * 3 * sizeof(float));
  memcpy(half, full, (size_t)w * h * 3 * sizeof(float));
  for (size_t i = (size_t)w * (h / 2) * 3; i < (size_t)w * h * 3; i++) half[i] = 0.0f;
  sat f, x;
  int ok_f = sat_open(&f, "sky 128x64", full, w, h, 0, 0, 0);
  int ok_x = sat_open(&x, "sky 128x64, lower half black", half, w, h, 0, 0, 0);
  if (ok_f && ok_x) {
    test_tiles(&x);
    test_rects_in_tiles(&x, 41, 1000);
    test_rect_weights(&x, 42, 100);
    TU_CHECK(x.si.tiles_skipped == 256 && x.si.tiles_with_energy == 256,
             "lower half black: tiles_skipped %u, with energy %u (expected 256, 256)",
             x.si.tiles_skipped, x.si.tiles_with_energy);
    TU_CHECK(f.si.tiles_skipped == 0, "full sky: tiles_skipped %u", f.si.tiles_skipped);
    TU_CHECK(x.si.table_bytes * 10 <= f.si.table_bytes * 6,
             "lower half black: table_bytes %zu vs %zu for the full map (skipped tiles hold no table)",
             x.si.table_bytes, f.si.table_bytes);
    tu_info("table_bytes: full sky 128x64 %zu (%.2f B/px), lower half black %zu; bytes %zu / %zu",
            f.si.table_bytes, (double)f.si.table_bytes / (w * h), x.si.table_bytes, f.si.bytes,
            x.si.bytes);
    TU_CHECK(f.si.table_bytes <= (size_t)(4.0 * w * h * 1.3) + 4096,
             "full sky: table_bytes %zu is far above 4 B/px", f.si.table_bytes);
    TU_CHECK(f.si.bytes >= f.si.table_bytes, "bytes < table_bytes");
    uint64_t bad = 0;
    for (uint32_t t = 256; t < 512; t++) {
      const ae_tile_info *ti = &x.tiles[t];
      if (ti->energy != 0 || ti->units != 0 || ti->probability != 0) bad++;
      ae_sample smp;
      float u[2] = {0.5f, 0.5f};
      if (ae_sampler_sample_tile(x.s, t, u, &smp) != AE_ERROR_ZERO_ENERGY) bad++;
      uint64_t un = 1;
      if (ae_sampler_tile_rect_units(x.s, t, &ti->rect, &un) != AE_SUCCESS || un != 0) bad++;
    }
    TU_CHECK(bad == 0, "lower half black: %llu checks of the skipped tiles failed",
             (unsigned long long)bad);
    for (uint32_t py = h / 2; py < h; py++)
      for (uint32_t px = 0; px < w; px++)
        if (x.prob[px_i(&x, px, py)] != 0) bad++;
    TU_CHECK(bad == 0, "lower half black: %llu black pixels with probability > 0",
             (unsigned long long)bad);
    float down[3] = {0.1f, -1.0f, 0.2f}, p = -1;
    TU_OK(ae_sampler_pdf(x.s, down, &p));
    TU_CHECK(p == 0.0f, "lower half black: pdf(down) = %g", p);
    aet_rng rng;
    aet_rng_seed(&rng, 9);
    int lower = 0;
    for (int i = 0; i < 20000; i++) {
      float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample smp;
      if (ae_sampler_sample(x.s, u, &smp) != AE_SUCCESS || smp.pixel_y >= h / 2 ||
          smp.direction[1] < 0 || smp.tile >= 256)
        lower++;
    }
    TU_CHECK(lower == 0, "lower half black: %d samples failed or landed in the black half", lower);
    ae_rect lr = {0, h / 2, w, h};
    double wt = -1;
    TU_OK(ae_sampler_rect_weight(x.s, &lr, &wt));
    TU_CHECK(wt == 0.0, "lower half black: rect_weight(lower half) = %g", wt);
  }
  sat_close(&f);
  sat_close(&x);
  free(full);
  free(half);
}

/* ---- maps with extreme dynamic range inside tiles ---- */

static float *make_extreme(uint32_t w, uint32_t h, uint64_t seed) {
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  float *p = (float *)malloc((size_t)w * h * 3 * sizeof(float));
  for (size_t i = 0; i < (size_t)w * h; i++) {
    double e = -20.0 + 40.0 * aet_rng_double(&rng);
    float v = (float)pow(10.0, e);
    uint64_t k = aet_rng_next_u64(&rng) % 16;
    if (k == 0) v = 0.0f;
    if (k == 1) v = 1e-45f; /* denormal */
    p[3 * i] = p[3 * i + 1] = p[3 * i + 2] = v;
  }
  return p;
}

int main(void) {
  double t0 = now_s();
  struct {
    const char *name;
    float *img;
    uint32_t w, h, tr, tc;
  } maps[] = {
      {"sky 128x64", aet_make_sky(128, 64), 128, 64, 0, 0},
      {"noise 97x53 tiles 5x9", aet_make_noise(97, 53, 3, 0.01f, 5.0f), 97, 53, 5, 9},
      {"hot pixel 64x32", aet_make_hot_pixel(64, 32, 40, 20, 7.0f), 64, 32, 0, 0},
      {"sun-sky 1e4 1000x499", aet_make_sun_sky(1000, 499, 1e4, 0.3, 2.0, 0.1), 1000, 499, 0, 0},
      {"extreme range 64x32 (1e-20..1e20)", make_extreme(64, 32, 1), 64, 32, 0, 0},
      {"extreme range 200x100 tiles 2x3", make_extreme(200, 100, 2), 200, 100, 2, 3},
      {"noise 3x7", aet_make_noise(3, 7, 4, 0.5f, 2.0f), 3, 7, 0, 0},
  };
  for (size_t i = 0; i < sizeof maps / sizeof maps[0]; i++) {
    double t1 = now_s();
    sat x;
    if (sat_open(&x, maps[i].name, maps[i].img, maps[i].w, maps[i].h, maps[i].tr, maps[i].tc, 0)) {
      test_tiles(&x);
      test_rects_in_tiles(&x, 100 + i, 2000);
      test_rect_weights(&x, 200 + i, 200);
      if (i == 0) test_empty_rects(&x);
    }
    sat_close(&x);
    tu_info("%-34s done in %.2f s", maps[i].name, now_s() - t1);
  }
  /* partially black tiles: black from row 30 (tile rows of 4) */
  {
    float *p = aet_make_sky(128, 64);
    if (p) {
      for (size_t i = (size_t)128 * 30 * 3; i < (size_t)128 * 64 * 3; i++) p[i] = 0.0f;
      sat x;
      if (sat_open(&x, "sky black from row 30", p, 128, 64, 0, 0, 0)) {
        test_tiles(&x);
        test_rects_in_tiles(&x, 51, 1000);
        TU_CHECK(x.si.tiles_skipped == 256 && x.si.tiles_with_energy == 256,
                 "black from row 30: tiles_skipped %u, with energy %u", x.si.tiles_skipped,
                 x.si.tiles_with_energy);
      }
      sat_close(&x);
      free(p);
    }
  }
  double t1 = now_s();
  test_precision();
  tu_info("precision test done in %.2f s", now_s() - t1);

  t1 = now_s();
  {
    float *p = aet_make_sun_sky(1000, 500, 1e6, 0.4, 0.7, 0.0);
    if (p) test_determinism("sun-sky 1e6 1000x500", p, 1000, 500, 0, 0);
    free(p);
    p = aet_make_noise(97, 53, 3, 0.01f, 5.0f);
    if (p) test_determinism("noise 97x53 tiles 5x9", p, 97, 53, 5, 9);
    free(p);
    p = make_extreme(300, 150, 3);
    if (p) test_determinism("extreme range 300x150", p, 300, 150, 0, 0);
    free(p);
  }
  tu_info("determinism done in %.2f s", now_s() - t1);

  test_constant(64, 32);
  test_constant(37, 19);
  test_zero_tiles();
  for (size_t i = 0; i < sizeof maps / sizeof maps[0]; i++) free(maps[i].img);
  tu_info("total %.2f s", now_s() - t0);
  return tu_finish();
}
