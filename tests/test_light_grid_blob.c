/* Light grid save / load: a round trip reproduces every sample bit for bit
   (and the search hints that commit builds: guide and cell totals), also
   with report-decided cells (their defensive shares and states); version 1
   blobs still load; corrupt, truncated and mismatched blobs (other map,
   other grid size, other camera, unknown format version) are refused with
   the documented status and leave the grid unchanged. */
#include "test_light_grid_common.h"

#include "grid/light_grid_internal.h"

#define CAP 1024

static ae_learning_ray g_rays[CAP];
static float g_values[CAP];

static uint64_t fnv(const unsigned char *p, size_t n) {
  uint64_t h = 0xCBF29CE484222325ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 0x100000001B3ull;
  }
  return h;
}

static void reseal(unsigned char *b, size_t n) {
  uint64_t h = fnv(b, n - 8);
  for (int i = 0; i < 8; ++i)
    b[n - 8 + i] = (unsigned char)(h >> (8 * i));
}

static ae_light_grid *make_grid(const tg_env *e, uint32_t cx, uint32_t cy, float cam_y) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = cx;
  c.cells_y = cy;
  c.camera_position[1] = cam_y;
  ae_light_grid *g = NULL;
  if (ae_light_grid_create(e->sampler, &c, &g) != AE_SUCCESS)
    return NULL;
  return g;
}

static int same_cells(const ae_light_grid *a, const ae_light_grid *b, uint32_t cells) {
  aet_rng rng;
  aet_rng_seed(&rng, 3);
  for (int i = 0; i < 4000; ++i) {
    uint32_t cell = (uint32_t)(aet_rng_next_u64(&rng) % cells);
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample x, y;
    if (ae_light_grid_sample(a, cell, u, &x) != AE_SUCCESS ||
        ae_light_grid_sample(b, cell, u, &y) != AE_SUCCESS ||
        memcmp(x.direction, y.direction, sizeof x.direction) != 0 || !tu_same_float(x.pdf, y.pdf))
      return 0;
  }
  return 1;
}

/* Every adaptive cell's guide brackets the block its search finds: bin k's
   entry is the block of U = k 2^32 / BINS, and any U in bin k lands between
   it and the next bin's (the last block for the last bin). The guide is only
   a prefetch hint, so a wrong one would cost speed silently: hence this. */
static int guide_brackets(const ae_light_grid *g) {
  if (!g->guide)
    return 0;
  const uint32_t nt = g->num_tiles, nb = ae__lg_nblocks(nt);
  const uint32_t bin = AE_LG_GUIDE_SPAN;
  aet_rng rng;
  aet_rng_seed(&rng, 11);
  for (uint32_t a = 0; a < g->num_active; ++a) {
    const uint32_t *L = g->cdf + ae__lg_layout_offset(nt, a);
    const uint8_t *gd = g->guide + (size_t)a * AE_LG_GUIDE_BINS;
    for (uint32_t k = 0; k < AE_LG_GUIDE_BINS; ++k) {
      const uint32_t hi = k + 1 < AE_LG_GUIDE_BINS ? gd[k + 1] : nb - 1;
      uint32_t rest;
      if (ae__lg_pick_layout(L, nt, k * bin, &rest) / AE_LG_BLOCK != gd[k])
        return 0;
      for (int i = 0; i < 64; ++i) {
        const uint32_t U = k * bin + (uint32_t)(aet_rng_next_u64(&rng) % bin);
        const uint32_t b = ae__lg_pick_layout(L, nt, i ? U : k * bin + bin - 1, &rest) / AE_LG_BLOCK;
        if (b < gd[k] || b > hi)
          return 0;
      }
    }
  }
  return 1;
}

/* Every adaptive cell's stored total is its layout's own (the pdf paths
   read it instead of the layout's last top entry). */
static int totals_match(const ae_light_grid *g) {
  if (!g->cell_total)
    return 0;
  const uint32_t nt = g->num_tiles, nb = ae__lg_nblocks(nt);
  for (uint32_t a = 0; a < g->num_active; ++a)
    if (g->cell_total[a] != g->cdf[ae__lg_layout_offset(nt, a) + nb - 1])
      return 0;
  return 1;
}

/* Report-decided cells (their own defensive shares) and the report states
   (stopped learning, few reports, not paying) survive a round trip: a
   fresh grid loaded from the blob samples every cell bit for bit like the
   saved one (direction, pdf, tile, pixel), gives the same pdf of every
   sample and of random directions, the same tile probabilities, and the
   same committed cell infos (state, gain, defensive share). */
static void test_round_trip_reports(const tg_env *e) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = 8;
  c.cells_y = 4;
  c.num_threads = 1;
  c.alpha = 0.3f; /* not one of the report-decided cells' candidates */
  ae_light_grid *g = NULL, *h = NULL;
  TU_OK(ae_light_grid_create(e->sampler, &c, &g));
  TU_OK(ae_light_grid_create(e->sampler, &c, &h));
  ae_light_report *buf = (ae_light_report *)malloc(sizeof(ae_light_report) * 1600);
  if (!g || !h || !buf) {
    TU_CHECK(0, "setup");
    goto done;
  }
  int ok = 1;
  for (uint32_t cell = 8; cell < 16; ++cell) /* learning points: alpha = config's */
    ok &= tg_learn_cell(g, cell, 20, 1.0f, 3, g_rays, g_values, CAP);
  TU_CHECK(ok, "learning");
  TU_OK(ae_light_grid_commit(g));
  for (int pass = 0; pass < 3; ++pass) {
    for (uint32_t cell = 16; cell < 32; ++cell) {
      const uint32_t n = cell == 31 ? 10 : 1600; /* cell 31: few reports */
      TU_CHECK(tg_make_reports(g, e->map, cell, n, 40 + (uint64_t)pass, buf), "reports");
      if (cell == 30) /* sees everything: stops learning */
        for (uint32_t i = 0; i < n; ++i) {
          buf[i].visibility = 1.0f;
          buf[i].cosine = 0.5f;
        }
      TU_OK(ae_light_grid_report_samples(g, buf, n));
    }
    TU_OK(ae_light_grid_commit(g));
  }
  size_t size = 0;
  TU_OK(ae_light_grid_save(g, NULL, 0, &size));
  unsigned char *blob = (unsigned char *)malloc(size);
  TU_OK(ae_light_grid_save(g, blob, size, &size));
  TU_OK(ae_light_grid_load(h, blob, size));
  uint32_t bad_info = 0, bad_sample = 0, bad_pdf = 0, bad_prob = 0, states = 0, adaptive = 0;
  double alphas[8];
  uint32_t nalpha = 0;
  static double pa[512], pb[512];
  aet_rng rng;
  aet_rng_seed(&rng, 17);
  for (uint32_t cell = 0; cell < 32; ++cell) {
    ae_light_grid_cell_info a = {.struct_size = sizeof a}, b = {.struct_size = sizeof b};
    TU_OK(ae_light_grid_get_cell_info(g, cell, &a));
    TU_OK(ae_light_grid_get_cell_info(h, cell, &b));
    bad_info += a.state != b.state || a.estimated_gain != b.estimated_gain || a.alpha != b.alpha;
    states |= 1u << a.state;
    if (a.state == AE_CELL_ADAPTIVE) {
      ++adaptive;
      uint32_t k = 0;
      while (k < nalpha && alphas[k] != a.alpha)
        ++k;
      if (k == nalpha && nalpha < 8)
        alphas[nalpha++] = a.alpha;
    }
    TU_OK(ae_light_grid_tile_probabilities(g, cell, pa, 512));
    TU_OK(ae_light_grid_tile_probabilities(h, cell, pb, 512));
    bad_prob += memcmp(pa, pb, sizeof pa) != 0;
    for (int i = 0; i < 2000; ++i) {
      const float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample x, y;
      float px = 0.0f, py = 0.0f;
      ae_light_grid_sample(g, cell, u, &x);
      ae_light_grid_sample(h, cell, u, &y);
      bad_sample += memcmp(x.direction, y.direction, sizeof x.direction) != 0 ||
                    !tu_same_float(x.pdf, y.pdf) || x.tile != y.tile ||
                    x.pixel_x != y.pixel_x || x.pixel_y != y.pixel_y;
      ae_light_grid_pdf(h, cell, x.direction, &py);
      bad_pdf += !tu_same_float(py, x.pdf);
      /* a random direction */
      const double z = 2.0 * aet_rng_double(&rng) - 1.0, phi = 2.0 * TU_PI * aet_rng_double(&rng);
      const double r = sqrt(fmax(0.0, 1.0 - z * z));
      const float d[3] = {(float)(r * cos(phi)), (float)z, (float)(r * sin(phi))};
      ae_light_grid_pdf(g, cell, d, &px);
      ae_light_grid_pdf(h, cell, d, &py);
      bad_pdf += !tu_same_float(px, py);
    }
  }
  tu_info("round trip with reports: %u adaptive cells, %u distinct defensive shares, states "
          "mask 0x%x", adaptive, nalpha, states);
  TU_CHECK(bad_info == 0, "%u cell infos differ after the round trip", bad_info);
  TU_CHECK(bad_sample == 0 && bad_pdf == 0 && bad_prob == 0,
           "round trip: %u samples, %u pdfs, %u cells' tile probabilities differ", bad_sample,
           bad_pdf, bad_prob);
  TU_CHECK(nalpha >= 2, "the adaptive cells' defensive shares vary (%u distinct)", nalpha);
  TU_CHECK((states & (1u << AE_CELL_UNOCCLUDED)) && (states & (1u << AE_CELL_FEW_REPORTS)),
           "the report states are in the blob (mask 0x%x)", states);
  free(blob);
done:
  free(buf);
  ae_light_grid_release(g);
  ae_light_grid_release(h);
}

int main(void) {
  tg_env e, other;
  if (!tg_env_create(&e, 128, 64, 0) || !tg_env_create(&other, 128, 64, 1)) {
    TU_CHECK(0, "environment");
    return tu_finish();
  }
  ae_light_grid *g = make_grid(&e, 8, 4, 0.0f);
  TU_CHECK(g != NULL, "grid");
  size_t size = 0;
  TU_STATUS(ae_light_grid_save(g, NULL, 0, &size), AE_ERROR_INVALID_ARGUMENT); /* not committed */
  int ok = 1;
  for (uint32_t cell = 4; cell < 28; ++cell)
    ok &= tg_learn_cell(g, cell, 20, 1.0f, 1, g_rays, g_values, CAP);
  TU_CHECK(ok, "learning");
  TU_OK(ae_light_grid_commit(g));
  TU_OK(ae_light_grid_save(g, NULL, 0, &size));
  ae_light_grid_info info = {.struct_size = sizeof info};
  ae_light_grid_get_info(g, &info);
  TU_CHECK(size == 48 + 32 * 5 + (size_t)info.cells_adaptive * (4 + 8 + 512 * 4) + 8,
           "blob size %zu for %u adaptive cells", size, info.cells_adaptive);
  unsigned char *blob = (unsigned char *)malloc(size);
  unsigned char *bad = (unsigned char *)malloc(size + 16);
  TU_STATUS(ae_light_grid_save(g, blob, size - 1, &size), AE_ERROR_INVALID_ARGUMENT);
  TU_OK(ae_light_grid_save(g, blob, size, &size));
  TU_STATUS(ae_light_grid_save(NULL, blob, size, &size), AE_ERROR_INVALID_ARGUMENT);

  /* Round trip. */
  ae_light_grid *h = make_grid(&e, 8, 4, 0.0f);
  TU_OK(ae_light_grid_load(h, blob, size));
  TU_CHECK(same_cells(g, h, 32), "loaded grid samples bit for bit like the saved one");
  TU_CHECK(guide_brackets(g), "the committed grid's guide brackets every search");
  TU_CHECK(h->guide && g->num_active == h->num_active &&
               memcmp(g->guide, h->guide, (size_t)g->num_active * AE_LG_GUIDE_BINS) == 0,
           "load rebuilds the same guide");
  TU_CHECK(totals_match(g) && totals_match(h), "the cells' totals are their layouts' own");
  ae_light_grid_info hi = {.struct_size = sizeof hi};
  ae_light_grid_get_info(h, &hi);
  TU_CHECK(hi.committed && hi.cells_adaptive == info.cells_adaptive &&
               hi.cells_unvisited == info.cells_unvisited && hi.committed_bytes == info.committed_bytes,
           "loaded statistics match");
  size_t size2 = 0;
  unsigned char *again = (unsigned char *)malloc(size);
  TU_OK(ae_light_grid_save(h, again, size, &size2));
  TU_CHECK(size2 == size && memcmp(again, blob, size) == 0, "save(load(blob)) == blob");
  free(again);

  /* Refusals leave the target grid as it was: use a fresh (uncommitted) one. */
  ae_light_grid *f = make_grid(&e, 8, 4, 0.0f);
  TU_STATUS(ae_light_grid_load(f, NULL, size), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_load(NULL, blob, size), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_load(f, blob, 10), AE_ERROR_CORRUPT_DATA);
  TU_STATUS(ae_light_grid_load(f, blob, size - 1), AE_ERROR_CORRUPT_DATA);
  TU_STATUS(ae_light_grid_load(f, blob, size / 2), AE_ERROR_CORRUPT_DATA);
  memcpy(bad, blob, size);
  memset(bad + size, 0, 16);
  TU_STATUS(ae_light_grid_load(f, bad, size + 16), AE_ERROR_CORRUPT_DATA);
  int all_flips_refused = 1;
  for (size_t i = 0; i < size; i += 97) {
    memcpy(bad, blob, size);
    bad[i] ^= 0x10;
    ae_status st = ae_light_grid_load(f, bad, size);
    if (st != AE_ERROR_CORRUPT_DATA && st != AE_ERROR_MISMATCH)
      all_flips_refused = 0;
  }
  TU_CHECK(all_flips_refused, "every flipped byte is refused");
  memcpy(bad, blob, size);
  bad[0] = 'X';
  TU_STATUS(ae_light_grid_load(f, bad, size), AE_ERROR_CORRUPT_DATA);
  memcpy(bad, blob, size);
  bad[8] = 3; /* format version 3 */
  TU_STATUS(ae_light_grid_load(f, bad, size), AE_ERROR_MISMATCH);
  TU_CHECK(strstr(ae_last_error_message(), "version 3") != NULL, "version named: %s",
           ae_last_error_message());
  memcpy(bad, blob, size);
  bad[size / 2] ^= 1;
  TU_STATUS(ae_light_grid_load(f, bad, size), AE_ERROR_CORRUPT_DATA);
  /* Resealed but inconsistent: the last tile of the first adaptive cell loses its units. */
  memcpy(bad, blob, size);
  {
    size_t first = 48 + 32 * 5; /* first adaptive cell: index, share, 512 cumulative units */
    size_t last = first + 12 + 511 * 4, prev = first + 12 + 510 * 4;
    memcpy(bad + last, bad + prev, 4);
    reseal(bad, size);
  }
  TU_STATUS(ae_light_grid_load(f, bad, size), AE_ERROR_CORRUPT_DATA);
  memcpy(bad, blob, size);
  bad[48] = 9; /* bad cell state */
  reseal(bad, size);
  TU_STATUS(ae_light_grid_load(f, bad, size), AE_ERROR_CORRUPT_DATA);
  memcpy(bad, blob, size);
  {
    const double two = 2.0; /* a defensive share outside (0, 1] */
    memcpy(bad + 48 + 32 * 5 + 4, &two, 8);
    reseal(bad, size);
  }
  TU_STATUS(ae_light_grid_load(f, bad, size), AE_ERROR_CORRUPT_DATA);
  TU_CHECK(strstr(ae_last_error_message(), "defensive share") != NULL, "share named: %s",
           ae_last_error_message());
  ae_light_grid_info fi = {.struct_size = sizeof fi};
  ae_light_grid_get_info(f, &fi);
  TU_CHECK(!fi.committed, "refused blobs left the grid uncommitted");
  ae_light_grid_release(f);

  /* Mismatches: other grid size, other camera, other map. */
  ae_light_grid *m1 = make_grid(&e, 10, 5, 0.0f);
  TU_STATUS(ae_light_grid_load(m1, blob, size), AE_ERROR_MISMATCH);
  ae_light_grid *m2 = make_grid(&e, 8, 4, 1.0f);
  TU_STATUS(ae_light_grid_load(m2, blob, size), AE_ERROR_MISMATCH);
  ae_light_grid *m3 = make_grid(&other, 8, 4, 0.0f);
  TU_STATUS(ae_light_grid_load(m3, blob, size), AE_ERROR_MISMATCH);
  ae_light_grid_release(m1);
  ae_light_grid_release(m2);
  ae_light_grid_release(m3);

  /* A version 1 blob (no defensive shares) still loads: the same samples,
     shares unknown (0). */
  {
    const uint32_t na = info.cells_adaptive;
    const size_t head = 48 + 32 * 5, rec = 4 + 8 + 512 * 4, size1 = size - 8 * (size_t)na;
    unsigned char *v1 = (unsigned char *)malloc(size1);
    memcpy(v1, blob, head);
    v1[8] = 1;
    for (uint32_t i = 0; i < na; ++i) {
      memcpy(v1 + head + (size_t)i * (rec - 8), blob + head + (size_t)i * rec, 4);
      memcpy(v1 + head + (size_t)i * (rec - 8) + 4, blob + head + (size_t)i * rec + 12, 512 * 4);
    }
    reseal(v1, size1);
    ae_light_grid *o = make_grid(&e, 8, 4, 0.0f);
    TU_OK(ae_light_grid_load(o, v1, size1));
    TU_CHECK(same_cells(g, o, 32), "a version 1 blob samples like the saved grid");
    ae_light_grid_cell_info ci = {.struct_size = sizeof ci}, cg = {.struct_size = sizeof cg};
    uint32_t cell = 0;
    while (cell < 32 && (ae_light_grid_get_cell_info(g, cell, &cg), cg.state != AE_CELL_ADAPTIVE))
      ++cell;
    TU_OK(ae_light_grid_get_cell_info(o, cell < 32 ? cell : 0, &ci));
    TU_CHECK(cell < 32 && cg.alpha > 0.0 && ci.state == AE_CELL_ADAPTIVE && ci.alpha == 0.0,
             "version 1: cell %u adaptive, share %g (saved %g)", cell, ci.alpha, cg.alpha);
    TU_STATUS(ae_light_grid_load(o, v1, size1 - 1), AE_ERROR_CORRUPT_DATA);
    ae_light_grid_release(o);
    free(v1);
  }
  test_round_trip_reports(&e);

  /* Loading over a committed grid replaces it; a refused load keeps it. */
  TU_STATUS(ae_light_grid_load(h, bad, size), AE_ERROR_CORRUPT_DATA);
  TU_CHECK(same_cells(g, h, 32), "refused load kept the committed grid");

  free(blob);
  free(bad);
  ae_light_grid_release(g);
  ae_light_grid_release(h);
  tg_env_destroy(&e);
  tg_env_destroy(&other);
  return tu_finish();
}
