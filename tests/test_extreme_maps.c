/* Extreme maps: 1x1, 1xN, Nx1, one positive pixel, FLT_MAX,
   denormals, contrast 2^100 and 2^277, more than 2^32 weight units, tile
   counts that do not divide the map, rotated maps, directions exactly at the
   poles and the seam, u = 0 and the largest float below 1, too-large sizes.

   For every map: no crash, no NaN, every sample lands on a pixel with weight
   > 0, pdf(sample.direction) == sample.pdf bit for bit, pdf > 0 (and finite)
   wherever the weight is > 0 and 0 where it is 0, pixel probabilities sum to 1.

   `test_extreme_maps --huge` (ctest test_extreme_maps_huge, label "slow"):
   a 32768x16384 one-channel map (about 4.3 GB at peak) builds, or fails
   cleanly with AE_ERROR_OUT_OF_MEMORY; skipped when less than 7 GB of memory
   is available.

   `test_extreme_maps --rotated-pole` (ctest test_extreme_maps_rotated_pole,
   label "slow"): a rotated 24000x12000 map whose only light is the top (pole)
   row, alternating 0 / 1. Pole pixels there are narrower (theta * dphi ~
   1.1e-8 rad at row 0) than the spacing of float directions after the
   rotation (~6e-8): the pixel centre's float direction can fall in the next
   column, and the sampler must find another point of the pixel whose float
   direction lies inside (4% of the samples failed before it did). About
   1.2 GB, 5 s. */
#define _POSIX_C_SOURCE 200809L
#include "test_util.h"
#include "testmaps.h"

#include <adaptenv/opencl/shared_math.h> /* the fixed point of the build */
#include <float.h>
#include <unistd.h>

#define ONE_BELOW_1 0x1.fffffep-1f

static int g_quiet_pixels = 0; /* maps too large to check every pixel */

static int finite3(const float d[3]) {
  return isfinite(d[0]) && isfinite(d[1]) && isfinite(d[2]);
}

static double pixel_weight(const ae_envmap *m, uint32_t x, uint32_t y) {
  double w = -1.0;
  ae_envmap_pixel_weight(m, x, y, &w);
  return w;
}

/* One sample: every invariant. */
static void check_sample(const char *name, const ae_envmap *m, const ae_sampler *s,
                         const float u[2]) {
  ae_sample smp;
  memset(&smp, 0, sizeof smp);
  ae_status st = ae_sampler_sample(s, u, &smp);
  TU_CHECK(st == AE_SUCCESS, "%s: sample(%a, %a): %s (%s)", name, (double)u[0], (double)u[1],
           ae_status_string(st), ae_last_error_message());
  if (st != AE_SUCCESS)
    return;
  TU_CHECK(finite3(smp.direction), "%s: non-finite direction at u=(%a, %a)", name, (double)u[0],
           (double)u[1]);
  double len = sqrt((double)smp.direction[0] * smp.direction[0] +
                    (double)smp.direction[1] * smp.direction[1] +
                    (double)smp.direction[2] * smp.direction[2]);
  TU_CHECK(fabs(len - 1.0) < 1e-5, "%s: |dir| = %.9g", name, len);
  TU_CHECK(isfinite(smp.pdf) && smp.pdf > 0.0f, "%s: sample pdf %g at u=(%a, %a)", name,
           (double)smp.pdf, (double)u[0], (double)u[1]);
  double w = pixel_weight(m, smp.pixel_x, smp.pixel_y);
  TU_CHECK(w > 0.0, "%s: sampled pixel (%u, %u) has weight %g", name, smp.pixel_x, smp.pixel_y,
           w);
  uint32_t px = 0, py = 0;
  if (TU_OK_IF(ae_envmap_direction_to_pixel(m, smp.direction, &px, &py)))
    TU_CHECK(px == smp.pixel_x && py == smp.pixel_y,
             "%s: sample says pixel (%u, %u), its direction is in (%u, %u)", name, smp.pixel_x,
             smp.pixel_y, px, py);
  float pdf = -1.0f;
  if (TU_OK_IF(ae_sampler_pdf(s, smp.direction, &pdf)))
    TU_CHECK(tu_same_float(pdf, smp.pdf), "%s: pdf(sample.direction) %a != sample.pdf %a at "
             "u=(%a, %a), pixel (%u, %u)", name, (double)pdf, (double)smp.pdf, (double)u[0],
             (double)u[1], smp.pixel_x, smp.pixel_y);
}

/* pdf of a direction against the weight of its pixel. */
static void check_direction(const char *name, const ae_envmap *m, const ae_sampler *s,
                            const float d[3]) {
  float pdf = -1.0f;
  uint32_t x = 0, y = 0;
  if (!TU_OK_IF(ae_sampler_pdf(s, d, &pdf)) ||
      !TU_OK_IF(ae_envmap_direction_to_pixel(m, d, &x, &y)))
    return;
  double w = pixel_weight(m, x, y);
  TU_CHECK(isfinite(pdf) && pdf >= 0.0f, "%s: pdf %g at (%a, %a, %a)", name, (double)pdf,
           (double)d[0], (double)d[1], (double)d[2]);
  if (w > 0.0)
    TU_CHECK(pdf > 0.0f, "%s: pdf 0 at (%a, %a, %a), pixel (%u, %u) weight %g", name,
             (double)d[0], (double)d[1], (double)d[2], x, y, w);
  else
    TU_CHECK(pdf == 0.0f, "%s: pdf %g at a zero pixel (%u, %u)", name, (double)pdf, x, y);
  float rgb[3];
  if (TU_OK_IF(ae_envmap_eval(m, d, rgb)))
    TU_CHECK(finite3(rgb), "%s: eval not finite", name);
}

static void check_sampler(const char *name, const ae_envmap *m, const ae_sampler *s,
                          uint64_t seed) {
  ae_envmap_info mi;
  ae_sampler_info si;
  ae_envmap_get_info(m, &mi);
  ae_sampler_get_info(s, &si);

  /* u at the edges: 0, the smallest positive float, 0.5, the largest below 1, 1. */
  const float edge[] = {0.0f, FLT_TRUE_MIN, FLT_MIN, 0x1p-32f, 0.5f, ONE_BELOW_1, 1.0f};
  const int ne = (int)(sizeof edge / sizeof edge[0]);
  for (int i = 0; i < ne; ++i)
    for (int j = 0; j < ne; ++j) {
      float u[2] = {edge[i], edge[j]};
      check_sample(name, m, s, u);
    }
  /* u = 1 is the largest float below 1. */
  {
    ae_sample a, b;
    float u1[2] = {1.0f, 1.0f}, u2[2] = {ONE_BELOW_1, ONE_BELOW_1};
    if (TU_OK_IF(ae_sampler_sample(s, u1, &a)) && TU_OK_IF(ae_sampler_sample(s, u2, &b)))
      TU_CHECK(memcmp(&a, &b, sizeof a) == 0, "%s: u = 1 and 1 - 2^-24 differ", name);
  }
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  for (int i = 0; i < 3000; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    check_sample(name, m, s, u);
  }

  /* Poles, seam, axes, and directions a hair off them. */
  const float tiny = 1e-30f, small = 1e-7f;
  const float dirs[][3] = {
      {0, 1, 0},       {0, -1, 0},      {0, 0, -1},       {0, 0, 1},         {1, 0, 0},
      {-1, 0, 0},      {tiny, 0, -1},   {-tiny, 0, -1},   {small, 0, -1},    {-small, 0, -1},
      {0, 1, tiny},    {0, -1, -tiny},  {tiny, 1, 0},     {-tiny, -1, 0},    {-0.0f, 0, -1},
      {0, 1, -small},  {0, -1, small},  {0, FLT_MAX, 0},  {FLT_MIN, 0, 0},   {FLT_TRUE_MIN, 0, 0},
      {0, 0, -FLT_MAX}, {-FLT_TRUE_MIN, 0, -FLT_TRUE_MIN}, {1, 1, 1},   {-1, -1, -1},
  };
  for (size_t i = 0; i < sizeof dirs / sizeof dirs[0]; ++i)
    check_direction(name, m, s, dirs[i]);
  /* Centres and corners of pixels near the poles and the seam. */
  const uint32_t W = mi.width, H = mi.height;
  const uint32_t xs[] = {0, W > 1 ? 1 : 0, W / 2, W > 1 ? W - 2 : 0, W - 1};
  const uint32_t ys[] = {0, H > 1 ? 1 : 0, H / 2, H > 1 ? H - 2 : 0, H - 1};
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j) {
      float d[3];
      if (TU_OK_IF(ae_envmap_pixel_to_direction(m, xs[i] + 0.5, ys[j] + 0.5, d)))
        check_direction(name, m, s, d);
      if (TU_OK_IF(ae_envmap_pixel_to_direction(m, xs[i], ys[j], d)) && finite3(d) &&
          (d[0] != 0.0f || d[1] != 0.0f || d[2] != 0.0f))
        check_direction(name, m, s, d);
    }

  /* Every pixel (small maps): probability and pdf against the weight. */
  if (!g_quiet_pixels && (uint64_t)W * H <= (1u << 18)) {
    double sum = 0.0;
    uint64_t bad_p = 0, bad_pdf = 0;
    for (uint32_t y = 0; y < H; ++y)
      for (uint32_t x = 0; x < W; ++x) {
        double p = -1.0, w = pixel_weight(m, x, y);
        ae_sampler_pixel_probability(s, x, y, &p);
        sum += p;
        if (!(isfinite(p) && (w > 0.0 ? p > 0.0 : p == 0.0)))
          bad_p++;
        float d[3], pdf = -1.0f;
        ae_envmap_pixel_to_direction(m, x + 0.5, y + 0.5, d);
        ae_sampler_pdf(s, d, &pdf);
        if (!(isfinite(pdf) && (w > 0.0 ? pdf > 0.0f : pdf == 0.0f)))
          bad_pdf++;
      }
    TU_CHECK(fabs(sum - 1.0) < 1e-9, "%s: pixel probabilities sum to %.17g", name, sum);
    TU_CHECK(bad_p == 0, "%s: %llu pixels with a bad probability", name,
             (unsigned long long)bad_p);
    TU_CHECK(bad_pdf == 0, "%s: %llu pixel centres with a bad pdf", name,
             (unsigned long long)bad_pdf);
  }

  /* Tiles: units of every tile add up through uint64 (more than 2^32 in all). */
  double energy = 0.0;
  for (uint32_t t = 0; t < si.tile_rows * si.tile_cols; ++t) {
    ae_tile_info ti;
    if (!TU_OK_IF(ae_sampler_get_tile_info(s, t, &ti)))
      continue;
    TU_CHECK(isfinite(ti.energy) && ti.energy >= 0.0 && isfinite(ti.probability),
             "%s: tile %u energy %g probability %g", name, t, ti.energy, ti.probability);
    energy += ti.energy;
    if (!si.table_skipped && ti.units > 0) {
      uint64_t units = 0;
      if (TU_OK_IF(ae_sampler_tile_rect_units(s, t, &ti.rect, &units)))
        TU_CHECK(units == ti.units, "%s: tile %u rect units %llu != %u", name, t,
                 (unsigned long long)units, ti.units);
      float u[2] = {0.0f, ONE_BELOW_1};
      ae_sample smp;
      if (TU_OK_IF(ae_sampler_sample_tile(s, t, u, &smp)))
        TU_CHECK(isfinite(smp.pdf) && smp.pdf > 0.0f && smp.tile == t &&
                     pixel_weight(m, smp.pixel_x, smp.pixel_y) > 0.0,
                 "%s: sample_tile %u: pdf %g tile %u", name, t, (double)smp.pdf, smp.tile);
    }
  }
  TU_CHECK(tu_rel_err(energy, mi.total_weight) < 1e-6, "%s: tile energies %.17g, map %.17g",
           name, energy, mi.total_weight);
  ae_rect all = {0, 0, W, H};
  double rw = 0.0;
  if (TU_OK_IF(ae_sampler_rect_weight(s, &all, &rw)))
    TU_CHECK(tu_rel_err(rw, mi.total_weight) < 1e-6, "%s: whole-map weight %.17g, map %.17g",
             name, rw, mi.total_weight);
  for (int i = 0; i < 4; ++i) {
    float u[2] = {i & 1 ? ONE_BELOW_1 : 0.0f, i & 2 ? 1.0f : 0.0f};
    ae_sample smp;
    if (TU_OK_IF(ae_sampler_sample_rect(s, &all, u, &smp)))
      TU_CHECK(isfinite(smp.pdf) && smp.pdf > 0.0f &&
                   pixel_weight(m, smp.pixel_x, smp.pixel_y) > 0.0,
               "%s: sample_rect pdf %g", name, (double)smp.pdf);
  }
}

/* Builds map + sampler from RGB (channels 3) or Y (1) pixels and checks them. */
/* The tile tables' rounding (lib/tables/quantize.h, the cumulative rule),
   recomputed from the map's own weights in 128-bit integers: the fixed
   point f_k of each pixel (row-major in its tile), F, the small weights
   (0 < f < min(ceil(F / (2^32 - 1 - n)), max f)), their count P,
   B = 2^32 - 1 - P, the others' sum F', C_k = floor(S_k B / F') + P_k (S_k
   over the others). Every pixel must hold C_k - C_(k-1) units exactly; so
   the tile holds 2^32 - 1, a small pixel 1 unit, any other positive one at
   least 1 and within one unit of f_k B / F', a zero pixel none;
   E_t = F / scale. */
static void check_rounding(const char *name, const ae_envmap *m, const ae_sampler *s) {
  ae_sampler_info si;
  ae_sampler_get_info(s, &si);
  if (si.table_skipped)
    return;
  uint64_t bad_total = 0, bad_px = 0, bad_pos = 0, bad_bound = 0, bad_energy = 0, tiles = 0;
  long double worst = 0.0L;
  for (uint32_t t = 0; t < si.tile_rows * si.tile_cols; ++t) {
    ae_tile_info ti;
    ae_sampler_get_tile_info(s, t, &ti);
    const ae_rect r = ti.rect;
    const uint64_t n = (uint64_t)(r.x1 - r.x0) * (r.y1 - r.y0);
    double max = 0.0;
    for (uint32_t y = r.y0; y < r.y1; ++y)
      for (uint32_t x = r.x0; x < r.x1; ++x)
        max = fmax(max, pixel_weight(m, x, y));
    if (!(max > 0.0)) {
      bad_total += ti.units != 0;
      continue;
    }
    ++tiles;
    const double scale = ae__fixed_scale(max, ae__fixed_bits(n));
    uint64_t F = 0, P = 0, F2 = 0, top = 0;
    for (uint32_t y = r.y0; y < r.y1; ++y)
      for (uint32_t x = r.x0; x < r.x1; ++x) {
        const uint64_t f = ae__to_fixed(pixel_weight(m, x, y), scale);
        F += f;
        top = f > top ? f : top;
      }
    uint64_t c = (F + (0xFFFFFFFFull - n) - 1) / (0xFFFFFFFFull - n);
    c = c < top ? c : top;
    for (uint32_t y = r.y0; y < r.y1; ++y)
      for (uint32_t x = r.x0; x < r.x1; ++x) {
        const uint64_t f = ae__to_fixed(pixel_weight(m, x, y), scale);
        const int small = f != 0 && f < c;
        P += (uint64_t)small;
        F2 += small ? 0 : f;
      }
    const uint64_t B = 0xFFFFFFFFull - P;
    bad_energy += ti.energy != (double)F / scale;
    uint64_t S = 0, Pk = 0, prev = 0;
    for (uint32_t y = r.y0; y < r.y1; ++y)
      for (uint32_t x = r.x0; x < r.x1; ++x) {
        const uint64_t f = ae__to_fixed(pixel_weight(m, x, y), scale);
        const int small = f != 0 && f < c;
        S += small ? 0 : f;
        Pk += (uint64_t)small;
        const uint64_t C = (uint64_t)(((unsigned __int128)S * B) / F2) + Pk;
        const uint64_t want = C - prev;
        prev = C;
        const ae_rect px = {x, y, x + 1, y + 1};
        uint64_t q = ~0ull;
        ae_sampler_tile_rect_units(s, t, &px, &q);
        bad_px += q != want;
        if (f == 0) {
          bad_pos += q != 0;
          continue;
        }
        bad_pos += q < 1;
        if (small) {
          bad_bound += q != 1;
          continue;
        }
        const long double dev = fabsl((long double)q - (long double)f * B / F2);
        worst = dev > worst ? dev : worst;
        bad_bound += !(dev < 1.0L);
      }
    bad_total += prev != 0xFFFFFFFFull || ti.units != 0xFFFFFFFFull;
  }
  TU_CHECK(bad_total == 0, "%s: %llu tiles whose units are not 2^32 - 1 (or 0 without energy)",
           name, (unsigned long long)bad_total);
  TU_CHECK(bad_px == 0, "%s: %llu pixels off the cumulative rule", name,
           (unsigned long long)bad_px);
  TU_CHECK(bad_pos == 0, "%s: %llu pixels with 0 units and weight > 0, or units and weight 0",
           name, (unsigned long long)bad_pos);
  TU_CHECK(bad_bound == 0, "%s: %llu pixels off 1 unit (small) or f B / F' by 1 or more (worst %.3Lg)", name,
           (unsigned long long)bad_bound, worst);
  TU_CHECK(bad_energy == 0, "%s: %llu tiles with E_t != F / scale", name,
           (unsigned long long)bad_energy);
  (void)tiles;
}

/* check_rounding on the tables of every ISA this CPU runs. */
static void check_rounding_isas(const char *name, const ae_envmap *m, uint32_t tile_rows,
                                uint32_t tile_cols) {
  for (int isa = AE_ISA_SCALAR; isa <= AE_ISA_AVX512; ++isa) {
    if (!ae_isa_supported((ae_isa)isa))
      continue;
    ae_sampler_config cfg;
    ae_sampler_config_init(&cfg);
    cfg.tile_rows = tile_rows;
    cfg.tile_cols = tile_cols;
    cfg.isa = (ae_isa)isa;
    ae_sampler *s = NULL;
    char label[160];
    snprintf(label, sizeof label, "%s (%s)", name, ae_isa_name((ae_isa)isa));
    if (TU_OK_IF(ae_sampler_create(m, &cfg, &s)))
      check_rounding(label, m, s);
    ae_sampler_release(s);
  }
}

static void run_map(const char *name, const float *pixels, uint32_t W, uint32_t H,
                    uint32_t channels, uint32_t tile_rows, uint32_t tile_cols,
                    const float *rotation) {
  ae_image_view view = {pixels, W, H, channels, 0};
  ae_envmap_options opt;
  ae_envmap_options_init(&opt);
  if (rotation)
    memcpy(opt.world_to_map, rotation, sizeof opt.world_to_map);
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  if (!TU_OK_IF(ae_envmap_create(&view, &opt, &m)))
    return;
  ae_sampler_config cfg;
  ae_sampler_config_init(&cfg);
  cfg.tile_rows = tile_rows;
  cfg.tile_cols = tile_cols;
  cfg.num_threads = 2;
  if (TU_OK_IF(ae_sampler_create(m, &cfg, &s))) {
    ae_sampler_info si;
    ae_sampler_get_info(s, &si);
    tu_info("%-34s %ux%u tiles %ux%u%s", name, W, H, si.tile_rows, si.tile_cols,
            si.table_skipped ? " (constant: no table)" : "");
    check_sampler(name, m, s, (uint64_t)W * 7919u + H);
    check_rounding_isas(name, m, tile_rows, tile_cols);
  }
  ae_sampler_release(s);
  ae_envmap_release(m);
}

static float *gray(uint32_t W, uint32_t H, float value) {
  float *p = (float *)malloc(sizeof(float) * (size_t)W * H);
  for (size_t i = 0; i < (size_t)W * H; ++i)
    p[i] = value;
  return p;
}

static void test_tiny_maps(void) {
  float one[3] = {1.0f, 2.0f, 3.0f};
  run_map("1x1", one, 1, 1, 3, 0, 0, NULL);
  float big[3] = {FLT_MAX, FLT_MAX, FLT_MAX};
  run_map("1x1 FLT_MAX", big, 1, 1, 3, 0, 0, NULL);
  float den[1] = {FLT_TRUE_MIN};
  run_map("1x1 denormal", den, 1, 1, 1, 0, 0, NULL);
  float *n = aet_make_noise(1, 37, 5, 0.0f, 2.0f);
  run_map("1xN", n, 1, 37, 3, 0, 0, NULL);
  run_map("1xN one tile", n, 1, 37, 3, 1, 1, NULL);
  run_map("1xN tile per pixel", n, 1, 37, 3, 37, 1, NULL);
  free(n);
  n = aet_make_noise(53, 1, 6, 0.0f, 2.0f);
  run_map("Nx1", n, 53, 1, 3, 0, 0, NULL);
  run_map("Nx1 tile per pixel", n, 53, 1, 3, 1, 53, NULL);
  free(n);
  /* rows longer than the SIMD cumulative pass's 2048-pixel chunks */
  n = aet_make_noise(5003, 3, 8, 0.5f, 1.0f);
  run_map("5003x3 one tile", n, 5003, 3, 3, 1, 1, NULL);
  free(n);
  float two[2] = {0.0f, 1.0f};
  run_map("2x1 half zero", two, 2, 1, 1, 0, 0, NULL);
  run_map("1x2 half zero", two, 1, 2, 1, 0, 0, NULL);
}

static void test_one_pixel(void) {
  const uint32_t W = 64, H = 32;
  const uint32_t spots[][2] = {{5, 3}, {0, 0}, {W - 1, H - 1}, {0, H - 1}, {W - 1, 0}, {32, 16}};
  for (size_t i = 0; i < sizeof spots / sizeof spots[0]; ++i) {
    char name[64];
    snprintf(name, sizeof name, "one pixel at (%u, %u)", spots[i][0], spots[i][1]);
    float *p = aet_make_hot_pixel(W, H, spots[i][0], spots[i][1], 3.0f);
    run_map(name, p, W, H, 3, 0, 0, NULL);
    run_map(name, p, W, H, 3, 1, 1, NULL);
    free(p);
  }
  float *p = aet_make_hot_pixel(W, H, 7, 9, FLT_TRUE_MIN);
  run_map("one denormal pixel", p, W, H, 3, 0, 0, NULL);
  free(p);
  p = aet_make_hot_pixel(W, H, 7, 0, FLT_MAX);
  run_map("one FLT_MAX pixel at the pole", p, W, H, 3, 0, 0, NULL);
  free(p);
  /* All zero: refused cleanly. */
  float *z = gray(W, H, 0.0f);
  ae_image_view view = {z, W, H, 1, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  if (TU_OK_IF(ae_envmap_create(&view, NULL, &m)))
    TU_STATUS(ae_sampler_create(m, NULL, &s), AE_ERROR_ZERO_ENERGY);
  TU_CHECK(s == NULL, "zero map: sampler handle not NULL");
  ae_envmap_release(m);
  free(z);
}

static void test_range(void) {
  const uint32_t W = 96, H = 48;
  /* FLT_MAX pixels in a sky. */
  float *p = aet_make_sun_sky(W, H, 1e4, 0.3, 1.0, 0.0);
  p[3 * (5 * W + 17)] = p[3 * (5 * W + 17) + 1] = p[3 * (5 * W + 17) + 2] = FLT_MAX;
  p[0] = p[1] = p[2] = FLT_MAX;
  run_map("sky with FLT_MAX pixels", p, W, H, 3, 0, 0, NULL);
  free(p);
  /* Every pixel FLT_MAX but one. */
  float *g = gray(W, H, FLT_MAX);
  g[W * 20 + 3] = 1.0f;
  run_map("FLT_MAX everywhere but one", g, W, H, 1, 0, 0, NULL);
  free(g);
  /* Denormals only, and denormals beside 1. */
  g = gray(W, H, 0.0f);
  for (uint32_t i = 0; i < W * H; ++i)
    g[i] = (float)ldexp(1.0, -149 + (int)(i % 20));
  run_map("denormals only", g, W, H, 1, 0, 0, NULL);
  for (uint32_t i = 0; i < W * H; i += 7)
    g[i] = 1.0f;
  run_map("denormals and 1", g, W, H, 1, 0, 0, NULL);
  run_map("denormals and 1, one tile", g, W, H, 1, 1, 1, NULL);
  /* Contrast 2^100 (2^50 against 2^-50), and FLT_MAX against the smallest denormal (2^277). */
  for (uint32_t i = 0; i < W * H; ++i)
    g[i] = (i * 2654435761u) % 97 == 0 ? 0x1p50f : 0x1p-50f;
  run_map("contrast 2^100", g, W, H, 1, 0, 0, NULL);
  run_map("contrast 2^100, one tile", g, W, H, 1, 1, 1, NULL);
  for (uint32_t i = 0; i < W * H; ++i)
    g[i] = (i * 2654435761u) % 89 == 0 ? FLT_MAX : FLT_TRUE_MIN;
  run_map("contrast 2^277", g, W, H, 1, 0, 0, NULL);
  run_map("contrast 2^277, one tile", g, W, H, 1, 1, 1, NULL);
  /* Half the tiles FLT_MAX, half denormal: the tile CDF spans 2^277 too. */
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x)
      g[y * W + x] = x < W / 2 ? FLT_MAX : FLT_TRUE_MIN;
  run_map("FLT_MAX tiles beside denormal tiles", g, W, H, 1, 0, 0, NULL);
  /* A tile's maximum that grows row after row, towards and away from the
     equator (the build's fixed-point scale moves while it goes: rows made
     again, then the whole tile again), and one bright row late in a tile
     of tiny weights, some of them small (one unit each). */
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x)
      g[y * W + x] = (float)ldexp(1.0 + (double)(x % 5) / 5.0, (int)(y % 24) * 3 - 30);
  run_map("maximum doubling by rows", g, W, H, 1, 2, 3, NULL);
  run_map("maximum doubling by rows, one tile", g, W, H, 1, 1, 1, NULL);
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x)
      g[y * W + x] = (float)ldexp(1.0 + (double)(x % 5) / 5.0, 30 - (int)(y % 24) * 3);
  run_map("maximum halving by rows", g, W, H, 1, 2, 3, NULL);
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x)
      g[y * W + x] = y % 24 == 17 ? 1e6f : (x + y) % 3 ? 1e-3f : 1e-9f * (float)(x % 4);
  run_map("one bright row late in a tile", g, W, H, 1, 2, 3, NULL);
  free(g);
  /* Negative, NaN and Inf pixels under AE_NONFINITE_ZERO around one positive pixel. */
  g = gray(W, H, -1.0f);
  for (uint32_t i = 0; i < W * H; i += 3)
    g[i] = i % 2 ? NAN : INFINITY;
  g[W * 10 + 10] = 0.25f;
  {
    ae_image_view view = {g, W, H, 1, 0};
    ae_envmap_options opt;
    ae_envmap_options_init(&opt);
    opt.nonfinite = AE_NONFINITE_ZERO;
    ae_envmap *m = NULL;
    ae_sampler *s = NULL;
    if (TU_OK_IF(ae_envmap_create(&view, &opt, &m)) && TU_OK_IF(ae_sampler_create(m, NULL, &s)))
      check_sampler("NaN/Inf/negative zeroed", m, s, 99);
    ae_sampler_release(s);
    ae_envmap_release(m);
  }
  free(g);
}

/* One tile holding more pixels than units could give each pixel 1 of a
   2^32 range evenly, and a map whose tiles together hold far more than 2^32
   units: sums over tiles must go through 64 bits. */
static void test_many_units(void) {
  const uint32_t W = 2048, H = 1024;
  float *p = aet_make_sun_sky(W, H, 1e7, 0.2, -2.0, 0.0);
  g_quiet_pixels = 1;
  run_map("2048x1024 sun 1e7, 16x32 tiles", p, W, H, 3, 0, 0, NULL);
  run_map("2048x1024 sun 1e7, one tile", p, W, H, 3, 1, 1, NULL);
  g_quiet_pixels = 0;
  ae_image_view view = {p, W, H, 3, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  if (TU_OK_IF(ae_envmap_create(&view, NULL, &m)) && TU_OK_IF(ae_sampler_create(m, NULL, &s))) {
    ae_sampler_info si;
    ae_sampler_get_info(s, &si);
    uint64_t total = 0;
    for (uint32_t t = 0; t < si.tile_rows * si.tile_cols; ++t) {
      ae_tile_info ti;
      ae_sampler_get_tile_info(s, t, &ti);
      total += ti.units;
    }
    TU_CHECK(total > (1ull << 32) * 100, "tiles hold %llu units in all", (unsigned long long)total);
    /* Rectangles spanning many tiles: weight against the exact sum, within
       the cumulative rule's bound. In a tile (Q = 2^32 - 1 units for E) a
       pixel that is not small holds w B / E' + d units, |d| < 1, a small one
       1 unit (B = Q - P, E' the others' weight, E - E' < P c E / F), so
       a piece with n pixels and exact weight X is off by less than
       (2 n E + 2 P X) / Q, plus the fixed point's 2^-40 relative. */
    const ae_rect rects[] = {{0, 0, W, H}, {1, 1, W - 1, H - 1}, {W - 700, 3, W, 900},
                             {100, 60, 1900, 70}, {0, 0, 1, H}, {0, H - 1, W, H}};
    for (size_t i = 0; i < sizeof rects / sizeof rects[0]; ++i) {
      const ae_rect *r = &rects[i];
      double exact = 0.0, got = 0.0, bound = 0.0;
      for (uint32_t t = 0; t < si.tile_rows * si.tile_cols; ++t) {
        ae_tile_info ti;
        ae_sampler_get_tile_info(s, t, &ti);
        const uint32_t x0 = r->x0 > ti.rect.x0 ? r->x0 : ti.rect.x0;
        const uint32_t x1 = r->x1 < ti.rect.x1 ? r->x1 : ti.rect.x1;
        const uint32_t y0 = r->y0 > ti.rect.y0 ? r->y0 : ti.rect.y0;
        const uint32_t y1 = r->y1 < ti.rect.y1 ? r->y1 : ti.rect.y1;
        if (x0 >= x1 || y0 >= y1 || ti.units == 0)
          continue;
        double piece = 0.0;
        for (uint32_t y = y0; y < y1; ++y)
          for (uint32_t x = x0; x < x1; ++x)
            piece += pixel_weight(m, x, y);
        const double n = (double)(x1 - x0) * (y1 - y0);
        const double nt = (double)(ti.rect.x1 - ti.rect.x0) * (ti.rect.y1 - ti.rect.y0);
        bound += (2.0 * n * ti.energy + 2.0 * nt * piece) / (double)ti.units;
        exact += piece;
      }
      bound += 1e-10 * exact;
      if (TU_OK_IF(ae_sampler_rect_weight(s, r, &got)))
        TU_CHECK(fabs(got - exact) <= bound, "rect %zu: weight %.17g, exact %.17g, bound %.3g", i,
                 got, exact, bound);
      aet_rng rng;
      aet_rng_seed(&rng, i);
      for (int k = 0; k < 200; ++k) {
        float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
        ae_sample smp;
        if (TU_OK_IF(ae_sampler_sample_rect(s, r, u, &smp)))
          TU_CHECK(smp.pixel_x >= r->x0 && smp.pixel_x < r->x1 && smp.pixel_y >= r->y0 &&
                       smp.pixel_y < r->y1 && isfinite(smp.pdf) && smp.pdf > 0.0f,
                   "rect %zu: sample (%u, %u) pdf %g", i, smp.pixel_x, smp.pixel_y,
                   (double)smp.pdf);
      }
    }
  }
  ae_sampler_release(s);
  ae_envmap_release(m);
  free(p);
}

static void test_odd_tilings(void) {
  const uint32_t W = 37, H = 19;
  float *p = aet_make_sun_sky(W, H, 1e5, 0.4, 2.5, 0.0);
  const uint32_t tilings[][2] = {{5, 7}, {1, 1}, {19, 37}, {3, 37}, {19, 1}, {7, 36}, {0, 0}, {2, 3}};
  for (size_t i = 0; i < sizeof tilings / sizeof tilings[0]; ++i) {
    char name[64];
    snprintf(name, sizeof name, "37x19 tiles %ux%u", tilings[i][0], tilings[i][1]);
    run_map(name, p, W, H, 3, tilings[i][0], tilings[i][1], NULL);
  }
  free(p);
  p = aet_make_sun_sky(101, 53, 1e6, -0.3, 3.1, 0.0);
  run_map("101x53 default tiles", p, 101, 53, 3, 0, 0, NULL);
  run_map("101x53 tiles 13x17", p, 101, 53, 3, 13, 17, NULL);
  free(p);
  /* A tiling that does not fit: refused. */
  float q[6] = {1, 2, 3, 4, 5, 6};
  ae_image_view view = {q, 3, 2, 1, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  if (TU_OK_IF(ae_envmap_create(&view, NULL, &m))) {
    ae_sampler_config cfg;
    ae_sampler_config_init(&cfg);
    cfg.tile_rows = 3;
    cfg.tile_cols = 1;
    TU_STATUS(ae_sampler_create(m, &cfg, &s), AE_ERROR_INVALID_ARGUMENT);
  }
  ae_envmap_release(m);
}

/* Rotations put the map's poles and seam on other world directions. */
static void test_rotated(void) {
  const float quarter_x[9] = {1, 0, 0, 0, 0, -1, 0, 1, 0};
  const float quarter_z[9] = {0, -1, 0, 1, 0, 0, 0, 0, 1};
  const float odd[9] = {0.36f, 0.48f, -0.8f, -0.8f, 0.6f, 0.0f, 0.48f, 0.64f, 0.6f};
  const float *rots[3] = {quarter_x, quarter_z, odd};
  float *p = aet_make_sun_sky(512, 256, 1e6, 1.5, 0.0, 0.0); /* sun near the pole */
  float *h = aet_make_hot_pixel(4096, 2048, 0, 0, 1.0f);    /* a pole pixel, tiny solid angle */
  for (int i = 0; i < 3; ++i) {
    char name[64];
    snprintf(name, sizeof name, "rotated %d, sun at the pole", i);
    run_map(name, p, 512, 256, 3, 0, 0, rots[i]);
    snprintf(name, sizeof name, "rotated %d, one pole pixel 4096x2048", i);
    g_quiet_pixels = 1;
    run_map(name, h, 4096, 2048, 3, 0, 0, rots[i]);
    g_quiet_pixels = 0;
  }
  g_quiet_pixels = 1;
  run_map("one pole pixel 4096x2048", h, 4096, 2048, 3, 0, 0, NULL);
  g_quiet_pixels = 0;
  free(p);
  free(h);
}

static void test_too_large(void) {
  float dummy[4] = {1, 1, 1, 1};
  ae_envmap *m = NULL;
  ae_image_view v1 = {dummy, AE_MAX_MAP_DIMENSION + 1, 1, 1, 0};
  TU_STATUS(ae_envmap_create(&v1, NULL, &m), AE_ERROR_TOO_LARGE);
  ae_image_view v2 = {dummy, 1, AE_MAX_MAP_DIMENSION + 1, 1, 0};
  TU_STATUS(ae_envmap_create(&v2, NULL, &m), AE_ERROR_TOO_LARGE);
  ae_image_view v3 = {dummy, AE_MAX_MAP_DIMENSION, AE_MAX_MAP_DIMENSION, 1, 0};
  TU_STATUS(ae_envmap_create(&v3, NULL, &m), AE_ERROR_TOO_LARGE);
  ae_image_view v4 = {dummy, 0xFFFFFFFFu, 0xFFFFFFFFu, 4, 0};
  TU_STATUS(ae_envmap_create(&v4, NULL, &m), AE_ERROR_TOO_LARGE);
  TU_CHECK(m == NULL, "too large: handle not NULL");
}

/* 32768 x 16384, one channel: builds, or fails cleanly. */
static void test_huge(void) {
  const uint32_t W = 32768, H = 16384;
  long pages = sysconf(_SC_AVPHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  double avail = pages > 0 && page > 0 ? (double)pages * (double)page : 0.0;
  if (avail < 7e9) {
    tu_info("32768x16384: skipped, only %.1f GB available", avail / 1e9);
    TU_CHECK(1, "skipped");
    return;
  }
  size_t n = (size_t)W * H;
  float *px = (float *)malloc(sizeof(float) * n);
  if (!px) {
    tu_info("32768x16384: skipped, cannot allocate the input");
    return;
  }
  /* Sky gradient with a 1e8 sun disc and a dark band; built row by row. */
  for (uint32_t y = 0; y < H; ++y) {
    float base = y < H / 2 ? 0.3f + 0.7f * (float)(H / 2 - y) / (float)(H / 2) : 0.1f;
    float *row = px + (size_t)y * W;
    for (uint32_t x = 0; x < W; ++x)
      row[x] = base;
  }
  for (uint32_t y = 5000; y < 5090; ++y)
    for (uint32_t x = 20000; x < 20090; ++x)
      px[(size_t)y * W + x] = 1e8f;
  for (uint32_t x = 0; x < W; ++x)
    px[x] = 0.0f; /* the pole row dark */
  ae_image_view view = {px, W, H, 1, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  ae_status st = ae_envmap_create(&view, NULL, &m);
  free(px);
  if (st == AE_ERROR_OUT_OF_MEMORY) {
    tu_info("32768x16384: envmap failed cleanly: %s", ae_last_error_message());
    TU_CHECK(m == NULL, "handle set on failure");
    return;
  }
  if (!TU_OK_IF(st))
    return;
  st = ae_sampler_create(m, NULL, &s);
  if (st == AE_ERROR_OUT_OF_MEMORY) {
    tu_info("32768x16384: sampler failed cleanly: %s", ae_last_error_message());
    TU_CHECK(s == NULL, "handle set on failure");
  } else if (TU_OK_IF(st)) {
    ae_sampler_info si;
    ae_sampler_get_info(s, &si);
    tu_info("32768x16384 built in %.2f s, table %.2f GB", si.build_seconds,
            (double)si.table_bytes / 1e9);
    TU_CHECK(si.table_bytes < (size_t)W * H * 4 + (64u << 20), "table %zu bytes",
             si.table_bytes);
    g_quiet_pixels = 1;
    check_sampler("32768x16384", m, s, 4242);
    /* The sun takes almost every sample; its pixels' pdf is exact. */
    float d[3];
    if (TU_OK_IF(ae_envmap_pixel_to_direction(m, 20045.5, 5045.5, d)))
      check_direction("32768x16384 sun", m, s, d);
  }
  ae_sampler_release(s);
  ae_envmap_release(m);
}

/* Pole pixels narrower than float directions can resolve (see the top). */
static void test_rotated_pole(void) {
  const uint32_t W = 24000, H = 12000;
  float *px = (float *)calloc((size_t)W * H, sizeof(float));
  if (!px) {
    tu_info("rotated pole: skipped, cannot allocate");
    return;
  }
  for (uint32_t x = 0; x < W; ++x)
    px[x] = (float)(x % 2);
  const float odd[9] = {0.36f, 0.48f, -0.8f, -0.8f, 0.6f, 0.0f, 0.48f, 0.64f, 0.6f};
  ae_envmap_options opt;
  ae_envmap_options_init(&opt);
  memcpy(opt.world_to_map, odd, sizeof odd);
  ae_image_view view = {px, W, H, 1, 0};
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  if (TU_OK_IF(ae_envmap_create(&view, &opt, &m)) && TU_OK_IF(ae_sampler_create(m, NULL, &s))) {
    uint32_t bad = 0, zero = 0, n = 20000;
    for (uint32_t i = 0; i < n; ++i) {
      float u[2] = {(float)i / (float)n, (float)((i * 7919u) % n) / (float)n};
      ae_sample smp;
      float pdf = -1.0f;
      if (ae_sampler_sample(s, u, &smp) != AE_SUCCESS ||
          ae_sampler_pdf(s, smp.direction, &pdf) != AE_SUCCESS)
        continue;
      bad += !tu_same_float(pdf, smp.pdf);
      zero += pdf == 0.0f;
    }
    TU_CHECK(bad == 0, "%u of %u samples: pdf(sample.direction) != sample.pdf", bad, n);
    TU_CHECK(zero == 0, "%u of %u sampled directions have pdf 0", zero, n);
  }
  ae_sampler_release(s);
  ae_envmap_release(m);
  free(px);
}

int main(int argc, char **argv) {
  if (argc > 1 && strcmp(argv[1], "--rotated-pole") == 0) {
    test_rotated_pole();
    return tu_finish();
  }
  if (argc > 1 && strcmp(argv[1], "--huge") == 0) {
    test_huge();
    return tu_finish();
  }
  test_tiny_maps();
  test_one_pixel();
  test_range();
  test_many_units();
  test_odd_tilings();
  test_rotated();
  test_too_large();
  return tu_finish();
}
