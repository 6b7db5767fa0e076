/* libFuzzer target: map and SAT building from arbitrary pixels, sizes,
   strides, channels, options, rotations, tilings and table widths (32 or 64
   bits). On success every invariant of the tables is checked: pixel
   probabilities are > 0 exactly where the weight is > 0 and sum to 1, tile
   units read back exactly, samples land on positive pixels with
   pdf(sample.direction) == sample.pdf.

   Input: 12 header bytes (size, channels, stride, tiles, options, rotation),
   then pixel floats as raw bits (repeated cyclically when short). */
#include "fuzz_common.h"

static const float k_rotations[3][9] = {
    {1, 0, 0, 0, 1, 0, 0, 0, 1},
    {1, 0, 0, 0, 0, -1, 0, 1, 0},
    {0.36f, 0.48f, -0.8f, -0.8f, 0.6f, 0.0f, 0.48f, 0.64f, 0.6f},
};

static void check_sample(const ae_envmap *m, const ae_sampler *s, const float u[2]) {
  ae_sample smp;
  ae_status st = ae_sampler_sample(s, u, &smp);
  FZ_CHECK(st == AE_SUCCESS, "sample: %s", ae_last_error_message());
  FZ_CHECK(isfinite(smp.direction[0]) && isfinite(smp.direction[1]) && isfinite(smp.direction[2]),
           "direction");
  FZ_CHECK(isfinite(smp.pdf) && smp.pdf > 0.0f, "pdf %g", (double)smp.pdf);
  double w = -1.0;
  FZ_CHECK(ae_envmap_pixel_weight(m, smp.pixel_x, smp.pixel_y, &w) == AE_SUCCESS && w > 0.0,
           "sampled pixel (%u, %u) weight %g", smp.pixel_x, smp.pixel_y, w);
  float pdf = -1.0f;
  FZ_CHECK(ae_sampler_pdf(s, smp.direction, &pdf) == AE_SUCCESS, "pdf call");
  FZ_CHECK(fz_same_float(pdf, smp.pdf), "pdf(sample) %a != sample.pdf %a at u (%a, %a)",
           (double)pdf, (double)smp.pdf, (double)u[0], (double)u[1]);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  fz_reader r = {data, size, 0};
  const uint32_t W = 1 + fz_u8(&r) % 48, H = 1 + fz_u8(&r) % 24;
  const uint32_t channels = (const uint32_t[]){1, 3, 4}[fz_u8(&r) % 3];
  const uint32_t extra = fz_u8(&r) % 3;
  const uint32_t tile_rows = fz_u8(&r) % (H + 2), tile_cols = fz_u8(&r) % (W + 2);
  const uint8_t flags = fz_u8(&r);
  const uint8_t rot = fz_u8(&r);
  const uint8_t seed_u = fz_u8(&r);
  r.at += 3; /* reserved */
  const size_t row_floats = (size_t)W * channels + extra;
  float *px = (float *)malloc(sizeof(float) * row_floats * H);
  if (!px)
    return 0;
  const size_t body = r.at < size ? size - r.at : 0;
  for (size_t i = 0; i < row_floats * H; ++i) {
    if (body >= 4) {
      size_t off = r.at + (i * 4) % (body - body % 4);
      uint32_t b = (uint32_t)data[off] | (uint32_t)data[off + 1] << 8 |
                   (uint32_t)data[off + 2] << 16 | (uint32_t)data[off + 3] << 24;
      memcpy(&px[i], &b, 4);
    } else {
      px[i] = (float)(i % 5);
    }
  }
  ae_image_view view = {px, W, H, channels, row_floats * sizeof(float)};
  ae_envmap_options opt;
  ae_envmap_options_init(&opt);
  opt.nonfinite = (flags & 1) ? AE_NONFINITE_ZERO : AE_NONFINITE_ERROR;
  if (flags & 2) {
    opt.importance = AE_IMPORTANCE_CHANNEL;
    opt.importance_channel = (flags >> 2) & 3;
  }
  opt.num_threads = 1 + ((flags >> 4) & 1);
  if ((rot & 3) < 3)
    memcpy(opt.world_to_map, k_rotations[rot & 3], sizeof opt.world_to_map);
  else
    for (int i = 0; i < 9; ++i)
      opt.world_to_map[i] = (float)((int)((rot >> 2) + i * 7) % 3 - 1);
  ae_envmap *m = NULL;
  ae_status st = ae_envmap_create(&view, &opt, &m);
  free(px);
  if (st != AE_SUCCESS) {
    FZ_CHECK(m == NULL, "handle on failure");
    FZ_CHECK(st == AE_ERROR_INVALID_PIXEL || st == AE_ERROR_INVALID_ARGUMENT,
             "envmap status %s: %s", ae_status_string(st), ae_last_error_message());
    return 0;
  }
  ae_envmap_info mi;
  ae_envmap_get_info(m, &mi);
  FZ_CHECK(isfinite(mi.total_weight) && mi.total_weight >= 0.0, "total weight %g",
           mi.total_weight);
  uint64_t positive = 0;
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x) {
      double w = -1.0;
      ae_envmap_pixel_weight(m, x, y, &w);
      FZ_CHECK(isfinite(w) && w >= 0.0, "weight %g", w);
      positive += w > 0.0;
    }
  FZ_CHECK(positive == mi.positive_pixels, "positive %llu != info %llu",
           (unsigned long long)positive, (unsigned long long)mi.positive_pixels);

  ae_sampler_config cfg;
  ae_sampler_config_init(&cfg);
  cfg.tile_rows = tile_rows;
  cfg.tile_cols = tile_cols;
  cfg.num_threads = opt.num_threads;
  cfg.table_bits = (flags >> 5) & 1 ? 64u : 32u;
  ae_sampler *s = NULL;
  st = ae_sampler_create(m, &cfg, &s);
  if (st != AE_SUCCESS) {
    FZ_CHECK(s == NULL, "handle on failure");
    FZ_CHECK((st == AE_ERROR_ZERO_ENERGY && positive == 0) ||
                 (st == AE_ERROR_INVALID_ARGUMENT && (tile_rows > H || tile_cols > W)),
             "sampler status %s: %s", ae_status_string(st), ae_last_error_message());
    ae_envmap_release(m);
    return 0;
  }
  ae_sampler_info si;
  ae_sampler_get_info(s, &si);
  double sum = 0.0;
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x) {
      double w = 0.0, p = -1.0;
      ae_envmap_pixel_weight(m, x, y, &w);
      FZ_CHECK(ae_sampler_pixel_probability(s, x, y, &p) == AE_SUCCESS, "probability");
      FZ_CHECK(isfinite(p) && (w > 0.0 ? p > 0.0 : p == 0.0), "pixel (%u, %u) w %g p %g", x, y,
               w, p);
      sum += p;
      float d[3], pdf = -1.0f;
      ae_envmap_pixel_to_direction(m, x + 0.5, y + 0.5, d);
      FZ_CHECK(ae_sampler_pdf(s, d, &pdf) == AE_SUCCESS, "pdf");
      uint32_t qx, qy;
      ae_envmap_direction_to_pixel(m, d, &qx, &qy);
      if (qx == x && qy == y)
        FZ_CHECK(isfinite(pdf) && (w > 0.0 ? pdf > 0.0f : pdf == 0.0f),
                 "pixel (%u, %u) w %g pdf %g", x, y, w, (double)pdf);
    }
  FZ_CHECK(fabs(sum - 1.0) < 1e-9, "probabilities sum to %.17g", sum);
  for (uint32_t t = 0; t < si.tile_rows * si.tile_cols; ++t) {
    ae_tile_info ti;
    FZ_CHECK(ae_sampler_get_tile_info(s, t, &ti) == AE_SUCCESS, "tile info");
    FZ_CHECK(isfinite(ti.energy) && ti.energy >= 0.0 && isfinite(ti.probability), "tile %u", t);
    if (!si.table_skipped) {
      uint64_t units = 0;
      FZ_CHECK(ae_sampler_tile_rect_units(s, t, &ti.rect, &units) == AE_SUCCESS, "units");
      /* tile info saturates a 64-bit table's total (sampler.h) */
      const uint64_t shown = units > UINT32_MAX ? UINT32_MAX : units;
      FZ_CHECK(shown == ti.units, "tile %u units %llu != %u", t, (unsigned long long)units,
               ti.units);
    }
  }
  const float edges[4] = {0.0f, 0x1.fffffep-1f, 1.0f, 0.5f};
  for (int i = 0; i < 16; ++i) {
    float u[2] = {edges[i & 3], edges[i >> 2]};
    check_sample(m, s, u);
  }
  fz_reader ur = {data, size, seed_u % (size ? size : 1)};
  for (int i = 0; i < 16; ++i) {
    float u[2] = {fz_unit(&ur), fz_unit(&ur)};
    check_sample(m, s, u);
  }
  ae_sampler_release(s);
  ae_envmap_release(m);
  return 0;
}
