/* libFuzzer target: ae_light_grid_load with arbitrary blobs. Half the
   inputs get a valid checksum (FNV-1a over all but the last 8 bytes, stored
   little-endian at the end, as the format has it) so that the fuzzer reaches
   the parser behind the checksum. A refused blob must leave the grid as it
   was; an accepted one must sample with pdf(sample) == sample.pdf, and save
   again.

   Input: one flag byte (bit 0: reseal the checksum), then the blob. */
#include "fuzz_common.h"

static ae_envmap *g_map;
static ae_sampler *g_sampler;
static ae_light_grid *g_grid;
static uint32_t g_cells;

static void init(void) {
  float *sky = fz_make_sky(64, 32, 1e5f);
  ae_image_view v = {sky, 64, 32, 3, 0};
  FZ_CHECK(ae_envmap_create(&v, NULL, &g_map) == AE_SUCCESS, "map");
  free(sky);
  ae_sampler_config c;
  ae_sampler_config_init(&c);
  c.tile_rows = 4;
  c.tile_cols = 8;
  c.num_threads = 1;
  FZ_CHECK(ae_sampler_create(g_map, &c, &g_sampler) == AE_SUCCESS, "sampler");
  ae_light_grid_config gc;
  ae_light_grid_config_init(&gc);
  gc.cells_x = 4;
  gc.cells_y = 2;
  gc.min_points = 1;
  gc.pool_points = 0.0f; /* cells learn different tiles: keep them apart */
  gc.num_threads = 1;
  FZ_CHECK(ae_light_grid_create(g_sampler, &gc, &g_grid) == AE_SUCCESS, "grid");
  ae_light_grid_info gi = {.struct_size = sizeof gi};
  ae_light_grid_get_info(g_grid, &gi);
  g_cells = gi.num_cells;
}

/* The state the fuzzer starts every input from: a fixed committed grid. */
static void learn_and_commit(void) {
  ae_light_grid_reset(g_grid);
  ae_learning_ray rays[64];
  float vals[64];
  for (uint32_t cell = 0; cell < g_cells; ++cell)
    for (uint32_t k = 0; k < 6; ++k) {
      uint32_t n = 0;
      FZ_CHECK(ae_light_grid_learning_rays(g_grid, cell * 8u + k, rays, 64, &n) == AE_SUCCESS,
               "rays");
      for (uint32_t i = 0; i < n; ++i)
        vals[i] = (rays[i].tile + cell) % 5 == 0 ? 1.0f : 0.0f; /* most tiles occluded */
      FZ_CHECK(ae_light_grid_report(g_grid, cell, rays, vals, n) == AE_SUCCESS, "report");
    }
  FZ_CHECK(ae_light_grid_commit(g_grid) == AE_SUCCESS, "commit: %s", ae_last_error_message());
}

static uint64_t fnv(const unsigned char *p, size_t n) {
  uint64_t h = 0xCBF29CE484222325ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 0x100000001B3ull;
  }
  return h;
}

/* Samples a few fixed u in every cell: a fingerprint of the grid. */
static uint64_t fingerprint(void) {
  uint64_t h = 0xCBF29CE484222325ull;
  for (uint32_t cell = 0; cell < g_cells; ++cell)
    for (int i = 0; i < 6; ++i) {
      float u[2] = {(float)i / 6.0f, (float)((i * 5) % 6) / 6.0f + 0.01f};
      ae_sample smp;
      FZ_CHECK(ae_light_grid_sample(g_grid, cell, u, &smp) == AE_SUCCESS, "sample: %s",
               ae_last_error_message());
      float pdf = -1.0f;
      FZ_CHECK(ae_light_grid_pdf(g_grid, cell, smp.direction, &pdf) == AE_SUCCESS, "pdf");
      FZ_CHECK(isfinite(smp.pdf) && smp.pdf > 0.0f && fz_same_float(pdf, smp.pdf),
               "cell %u: pdf(sample) %a, sample.pdf %a", cell, (double)pdf, (double)smp.pdf);
      double w = 0.0;
      ae_envmap_pixel_weight(g_map, smp.pixel_x, smp.pixel_y, &w);
      FZ_CHECK(w > 0.0, "cell %u: sampled a zero pixel", cell);
      h = (h ^ fnv((const unsigned char *)&smp, sizeof smp)) * 0x100000001B3ull;
    }
  return h;
}

/* For replay_main --write-seeds: the committed grid's own blob. */
size_t ae_fuzz_light_grid_seed(void *buffer, size_t capacity);
size_t ae_fuzz_light_grid_seed(void *buffer, size_t capacity) {
  if (!g_grid)
    init();
  learn_and_commit();
  size_t size = 0;
  ae_light_grid_save(g_grid, NULL, 0, &size);
  if (size + 1 > capacity)
    return 0;
  unsigned char *b = (unsigned char *)buffer;
  b[0] = 0;
  FZ_CHECK(ae_light_grid_save(g_grid, b + 1, size, &size) == AE_SUCCESS, "save");
  return size + 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (!g_grid)
    init();
  if (size < 1)
    return 0;
  learn_and_commit();
  const uint64_t before = fingerprint();
  size_t n = size - 1;
  unsigned char *blob = (unsigned char *)malloc(n ? n : 1);
  if (!blob)
    return 0;
  memcpy(blob, data + 1, n);
  if ((data[0] & 1) && n >= 8) {
    uint64_t h = fnv(blob, n - 8);
    for (int i = 0; i < 8; ++i)
      blob[n - 8 + i] = (unsigned char)(h >> (8 * i));
  }
  ae_status st = ae_light_grid_load(g_grid, blob, n);
  if (st != AE_SUCCESS) {
    FZ_CHECK(st == AE_ERROR_CORRUPT_DATA || st == AE_ERROR_MISMATCH ||
                 st == AE_ERROR_INVALID_ARGUMENT,
             "load status %s: %s", ae_status_string(st), ae_last_error_message());
    FZ_CHECK(fingerprint() == before, "a refused blob (%s) changed the grid",
             ae_status_string(st));
  } else {
    (void)fingerprint();
    size_t again = 0;
    FZ_CHECK(ae_light_grid_save(g_grid, NULL, 0, &again) == AE_SUCCESS && again > 0,
             "save after load: %s", ae_last_error_message());
    ae_light_grid_info gi = {.struct_size = sizeof gi};
    FZ_CHECK(ae_light_grid_get_info(g_grid, &gi) == AE_SUCCESS, "info");
    for (uint32_t cell = 0; cell < g_cells; ++cell) {
      double p[64];
      if (gi.num_tiles <= 64) {
        FZ_CHECK(ae_light_grid_tile_probabilities(g_grid, cell, p, 64) == AE_SUCCESS, "probs");
        double sum = 0.0;
        for (uint32_t t = 0; t < gi.num_tiles; ++t) {
          FZ_CHECK(isfinite(p[t]) && p[t] >= 0.0, "cell %u tile %u p %g", cell, t, p[t]);
          sum += p[t];
        }
        FZ_CHECK(fabs(sum - 1.0) < 1e-9, "cell %u: tile probabilities sum to %.17g", cell, sum);
      }
    }
  }
  free(blob);
  return 0;
}
