/* Light grid learning from next-event reports (ae_light_grid_report_samples):
   bad input, progressive commits (a commit of the changed cells only equals a
   rebuild of every cell), the committed distributions' samples against their
   pdfs (chi-square per cell, pdf bit-equal), the renderer's estimator
   unbiased against an analytic reference after progressive passes, and the
   cells that stop learning or do not pay. Thread-count determinism is in
   test_light_grid_threads (run under TSan too). */
#include "test_light_grid_common.h"

#define CELLS_X 4u
#define CELLS_Y 2u
#define NCELLS (CELLS_X * CELLS_Y)

static ae_light_grid *make_grid_n(const ae_sampler *s, uint32_t cx, uint32_t cy,
                                  uint32_t min_reports, float cost) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = cx;
  c.cells_y = cy;
  c.num_threads = 1;
  c.min_reports = min_reports;
  c.adaptive_cost = cost;
  ae_light_grid *g = NULL;
  if (ae_light_grid_create(s, &c, &g) != AE_SUCCESS)
    return NULL;
  return g;
}

static ae_light_grid *make_grid(const ae_sampler *s, uint32_t min_reports, float cost) {
  return make_grid_n(s, CELLS_X, CELLS_Y, min_reports, cost);
}

/* One progressive pass: `per_cell` reports of every cell in [first, last),
   drawn from the current commit, then a commit. */
static int pass(ae_light_grid *g, const ae_envmap *map, uint32_t first, uint32_t last,
                uint32_t per_cell, uint64_t seed, ae_light_report *buf) {
  for (uint32_t c = first; c < last; ++c) {
    if (!tg_make_reports(g, map, c, per_cell, seed, buf))
      return 0;
    if (ae_light_grid_report_samples(g, buf, per_cell) != AE_SUCCESS)
      return 0;
  }
  return ae_light_grid_commit(g) == AE_SUCCESS;
}

static unsigned char *save(const ae_light_grid *g, size_t *size) {
  if (ae_light_grid_save(g, NULL, 0, size) != AE_SUCCESS)
    return NULL;
  unsigned char *b = (unsigned char *)malloc(*size);
  if (b && ae_light_grid_save(g, b, *size, size) != AE_SUCCESS) {
    free(b);
    return NULL;
  }
  return b;
}

/* Samples of `cell` against its tile probabilities (chi-square), and
   pdf(sample) bit-equal to the sample's pdf. */
static void check_cell_sampling(const ae_light_grid *g, uint32_t c, int state) {
  double prob[512];
  uint64_t counts[512];
  const uint32_t n = 100000;
    TU_OK(ae_light_grid_tile_probabilities(g, c, prob, 512));
    memset(counts, 0, sizeof counts);
    uint32_t mismatched = 0;
    for (uint32_t i = 0; i < n; ++i) {
      const float u[2] = {tg_uniform(((uint64_t)c << 32) + 2 * i),
                          tg_uniform(((uint64_t)c << 32) + 2 * i + 1)};
      ae_sample s;
      float pdf = -1.0f;
      if (ae_light_grid_sample(g, c, u, &s) != AE_SUCCESS ||
          ae_light_grid_pdf(g, c, s.direction, &pdf) != AE_SUCCESS)
        ++mismatched;
      else {
        mismatched += !tu_same_float(pdf, s.pdf);
        counts[s.tile < 512 ? s.tile : 0]++;
      }
    }
    TU_CHECK(mismatched == 0, "cell %u: %u samples whose pdf is not bit-equal", c, mismatched);
    tu_chi2_result r = tu_chi2(prob, counts, 512, n, 20.0);
    TU_CHECK(r.p > 1e-4 && r.impossible == 0, "cell %u (state %d): chi2 %.1f, df %d, p %.3g", c,
             state, r.chi2, r.df, r.p);
}

static void test_bad_input(const tg_env *e) {
  ae_light_grid *g = make_grid(e->sampler, 64, 1.05f);
  TU_CHECK(g != NULL, "grid");
  if (!g)
    return;
  ae_light_report r[2];
  TU_CHECK(tg_make_reports(g, e->map, 1, 2, 7, r), "reports");
  TU_STATUS(ae_light_grid_report_samples(NULL, r, 2), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_report_samples(g, NULL, 2), AE_ERROR_INVALID_ARGUMENT);
  TU_OK(ae_light_grid_report_samples(g, NULL, 0)); /* nothing to report */
  struct {
    const char *what;
    ae_light_report r;
    ae_status expected;
  } bad[12];
  int n = 0;
  for (int i = 0; i < 12; ++i)
    bad[i].r = r[1];
  bad[n].what = "NaN pdf"; bad[n].r.pdf = NAN; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "negative pdf"; bad[n].r.pdf = -1.0f; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "zero pdf"; bad[n].r.pdf = 0.0f; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "infinite pdf"; bad[n].r.pdf = INFINITY; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "cell"; bad[n].r.cell = NCELLS; bad[n++].expected = AE_ERROR_OUT_OF_RANGE;
  bad[n].what = "tile"; bad[n].r.tile = 512; bad[n++].expected = AE_ERROR_OUT_OF_RANGE;
  bad[n].what = "visibility"; bad[n].r.visibility = 1.5f; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "NaN visibility"; bad[n].r.visibility = NAN; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "NaN cosine"; bad[n].r.cosine = NAN; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "negative contribution"; bad[n].r.contribution = -1.0f; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "zero direction"; memset(bad[n].r.direction, 0, 12); bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  bad[n].what = "reserved"; bad[n].r.reserved = 1; bad[n++].expected = AE_ERROR_INVALID_ARGUMENT;
  for (int i = 0; i < n; ++i) {
    ae_light_report pair[2] = {r[0], bad[i].r}; /* a good one first: nothing may be added */
    ae_status st = ae_light_grid_report_samples(g, pair, 2);
    TU_CHECK(st == bad[i].expected && ae_last_error_message()[0] != '\0',
             "%s: %s (%s)", bad[i].what, ae_status_string(st), ae_last_error_message());
  }
  ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
  TU_OK(ae_light_grid_get_cell_info(g, 1, &ci));
  TU_CHECK(ci.reports == 0, "a refused batch adds nothing (%llu reports)",
           (unsigned long long)ci.reports);
  TU_OK(ae_light_grid_report_samples(g, r, 2));
  TU_OK(ae_light_grid_get_cell_info(g, 1, &ci));
  TU_CHECK(ci.reports == 2, "2 reports counted (%llu)", (unsigned long long)ci.reports);
  /* zero counts: a commit of cells with too few reports and no learning points */
  TU_OK(ae_light_grid_commit(g));
  TU_OK(ae_light_grid_get_cell_info(g, 1, &ci));
  TU_CHECK(ci.state == AE_CELL_FEW_REPORTS, "2 reports: state %d", (int)ci.state);
  TU_OK(ae_light_grid_get_cell_info(g, 2, &ci));
  TU_CHECK(ci.state == AE_CELL_UNVISITED, "no report: state %d", (int)ci.state);
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  ae_light_grid *bad_grid = NULL;
  c.min_reports = 1;
  TU_STATUS(ae_light_grid_create(e->sampler, &c, &bad_grid), AE_ERROR_INVALID_ARGUMENT);
  c.min_reports = 64;
  c.adaptive_cost = 0.5f;
  TU_STATUS(ae_light_grid_create(e->sampler, &c, &bad_grid), AE_ERROR_INVALID_ARGUMENT);
  c.adaptive_cost = NAN;
  TU_STATUS(ae_light_grid_create(e->sampler, &c, &bad_grid), AE_ERROR_INVALID_ARGUMENT);
  ae_light_grid_release(g);
}

/* Progressive passes of 1, 2, 4, 8 units on an 8 x 4 grid; the last one
   reaches only cells 0 and 1, so its commit recomputes only those and their
   pooling neighbours. A twin
   grid with the same history rebuilds every cell (a load forces that) and
   must give the same bytes. Then each cell's samples against its pdf. */
static void test_progressive(const tg_env *e) {
  const uint32_t ncells = 32;
  ae_light_grid *g = make_grid_n(e->sampler, 8, 4, 64, 1.05f);
  ae_light_grid *twin = make_grid_n(e->sampler, 8, 4, 64, 1.05f);
  ae_light_report *buf = (ae_light_report *)malloc(sizeof(ae_light_report) * 8 * 400);
  TU_CHECK(g && twin && buf, "setup");
  if (!g || !twin || !buf)
    goto done;
  for (uint32_t k = 1; k <= 4; k *= 2) {
    TU_CHECK(pass(g, e->map, 0, ncells, 400 * k, 100 + k, buf), "pass %u", k);
    TU_CHECK(pass(twin, e->map, 0, ncells, 400 * k, 100 + k, buf), "twin pass %u", k);
  }
  /* the 8 unit pass in cells 0 and 1 only */
  for (uint32_t c = 0; c < 2; ++c) {
    TU_CHECK(tg_make_reports(g, e->map, c, 3200, 108, buf), "reports");
    TU_OK(ae_light_grid_report_samples(g, buf, 3200));
    TU_CHECK(tg_make_reports(twin, e->map, c, 3200, 108, buf), "reports");
    TU_OK(ae_light_grid_report_samples(twin, buf, 3200));
  }
  TU_OK(ae_light_grid_commit(g));
  ae_light_grid_info info = {.struct_size = sizeof info};
  TU_OK(ae_light_grid_get_info(g, &info));
  TU_CHECK(info.cells_rebuilt == 8, "dirty-only commit rebuilt %u of %u cells (8 expected)",
           info.cells_rebuilt, ncells);
  size_t sa = 0, sb = 0;
  unsigned char *mid = save(twin, &sa);
  TU_CHECK(mid && ae_light_grid_load(twin, mid, sa) == AE_SUCCESS, "twin reload");
  free(mid);
  TU_OK(ae_light_grid_commit(twin));
  ae_light_grid_info tinfo = {.struct_size = sizeof tinfo};
  TU_OK(ae_light_grid_get_info(twin, &tinfo));
  TU_CHECK(tinfo.cells_rebuilt == ncells, "full commit rebuilt %u cells", tinfo.cells_rebuilt);
  unsigned char *a = save(g, &sa), *b = save(twin, &sb);
  TU_CHECK(a && b && sa == sb && memcmp(a, b, sa) == 0,
           "dirty-only commit equals a full commit (%zu vs %zu bytes)", sa, sb);
  free(a);
  free(b);
  TU_CHECK(info.cells_adaptive >= 8, "%u adaptive cells after progressive passes",
           info.cells_adaptive);
  TU_CHECK(info.reports == (uint64_t)ncells * 2800 + 6400, "%llu reports",
           (unsigned long long)info.reports);

  for (uint32_t c = 0; c < ncells; ++c) {
    ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
    TU_OK(ae_light_grid_get_cell_info(g, c, &ci));
    if (ci.state == AE_CELL_ADAPTIVE)
      TU_CHECK(ci.alpha > 0.0 && ci.alpha <= 0.5 && ci.estimated_gain > 1.05,
               "cell %u: alpha %g, gain %g", c, ci.alpha, ci.estimated_gain);
    check_cell_sampling(g, c, (int)ci.state);
  }
done:
  free(buf);
  ae_light_grid_release(g);
  ae_light_grid_release(twin);
}

/* A map whose upper hemisphere has luminance 1 (the lower 0.25), seen from
   points with normal +Y behind an occluder of the half-space x < 0: the
   visible cosine-weighted integral is exactly pi / 2. After progressive
   passes, the renderer's estimator V cos Y / pdf with the committed
   distributions must average to it, with less variance than classical. */
static void test_unbiased(void) {
  const uint32_t W = 64, H = 32;
  float *px = (float *)malloc(sizeof(float) * 3 * W * H);
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x)
      for (int k = 0; k < 3; ++k)
        px[3 * (y * W + x) + k] = y < H / 2 ? 1.0f : 0.25f;
  ae_image_view v = {px, W, H, 3, 0};
  ae_envmap *map = NULL;
  ae_sampler *s = NULL;
  TU_OK(ae_envmap_create(&v, NULL, &map));
  TU_OK(ae_sampler_create(map, NULL, &s));
  ae_light_grid *g = s ? make_grid(s, 64, 1.05f) : NULL;
  const uint32_t cell = 0, per = 4000;
  ae_light_report *buf = (ae_light_report *)malloc(sizeof(ae_light_report) * 8 * per);
  TU_CHECK(g && buf, "setup");
  if (!g || !buf)
    goto done;
  for (uint32_t k = 1; k <= 8; k *= 2) {
    for (uint32_t i = 0; i < k * per; ++i) {
      const float u[2] = {tg_uniform(((uint64_t)k << 40) + 2 * i),
                          tg_uniform(((uint64_t)k << 40) + 2 * i + 1)};
      ae_sample sm;
      float rgb[3];
      TU_OK(ae_light_grid_sample(g, cell, u, &sm));
      TU_OK(ae_envmap_eval(map, sm.direction, rgb));
      ae_light_report *r = &buf[i];
      memset(r, 0, sizeof *r);
      memcpy(r->direction, sm.direction, 12);
      r->pdf = sm.pdf;
      r->visibility = sm.direction[0] < 0.0f ? 0.0f : 1.0f;
      r->cosine = sm.direction[1];
      r->contribution = (float)tu_luminance(rgb);
      r->cell = cell;
      r->tile = sm.tile;
    }
    TU_OK(ae_light_grid_report_samples(g, buf, k * per));
    TU_OK(ae_light_grid_commit(g));
  }
  ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
  TU_OK(ae_light_grid_get_cell_info(g, cell, &ci));
  TU_CHECK(ci.state == AE_CELL_ADAPTIVE, "occluded cell adaptive (state %d, gain %g)",
           (int)ci.state, ci.estimated_gain);
  double mean[2] = {0, 0}, m2[2] = {0, 0};
  const uint32_t n = 400000;
  for (int mode = 0; mode < 2; ++mode) {
    for (uint32_t i = 0; i < n; ++i) {
      const float u[2] = {tg_uniform((1ull << 50) + 2 * i), tg_uniform((1ull << 50) + 2 * i + 1)};
      ae_sample sm;
      float rgb[3];
      if (mode == 0)
        ae_light_grid_sample(g, cell, u, &sm);
      else
        ae_sampler_sample(s, u, &sm);
      ae_envmap_eval(map, sm.direction, rgb);
      double f = sm.direction[0] >= 0.0f && sm.direction[1] > 0.0f
                     ? tu_luminance(rgb) * sm.direction[1] / sm.pdf
                     : 0.0;
      mean[mode] += f;
      m2[mode] += f * f;
    }
    mean[mode] /= n;
    m2[mode] = m2[mode] / n - mean[mode] * mean[mode];
    double se = sqrt(m2[mode] / n);
    TU_CHECK(fabs(mean[mode] - TU_PI / 2) < 5.0 * se,
             "%s estimate %.5f vs pi/2 = %.5f (se %.5f)", mode ? "classical" : "adaptive",
             mean[mode], TU_PI / 2, se);
  }
  TU_CHECK(m2[0] < 0.8 * m2[1], "adaptive variance %.4f vs classical %.4f", m2[0], m2[1]);
  tu_info("visible integral pi/2: adaptive %.5f (var %.4f), classical %.5f (var %.4f), alpha %g",
          mean[0], m2[0], mean[1], m2[1], ci.alpha);
done:
  free(buf);
  ae_light_grid_release(g);
  ae_sampler_release(s);
  ae_envmap_release(map);
  free(px);
}

/* Cells that stop learning (nothing occluded) and cells whose learned
   distribution does not pay for its cost. */
static void test_skips(const tg_env *e) {
  ae_light_grid *g = make_grid(e->sampler, 64, 1.05f);
  ae_light_report *buf = (ae_light_report *)malloc(sizeof(ae_light_report) * 256);
  TU_CHECK(g && buf, "setup");
  if (!g || !buf)
    goto done;
  /* cell 3: every report visible with a positive cosine */
  TU_CHECK(tg_make_reports(g, e->map, 3, 256, 5, buf), "reports");
  for (uint32_t i = 0; i < 256; ++i) {
    buf[i].visibility = 1.0f;
    buf[i].cosine = 0.5f;
  }
  TU_OK(ae_light_grid_report_samples(g, buf, 64));
  TU_OK(ae_light_grid_commit(g));
  ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
  TU_OK(ae_light_grid_get_cell_info(g, 3, &ci));
  TU_CHECK(ci.state == AE_CELL_UNOCCLUDED, "unoccluded cell: state %d", (int)ci.state);
  TU_OK(ae_light_grid_report_samples(g, buf + 64, 192));
  TU_OK(ae_light_grid_get_cell_info(g, 3, &ci));
  TU_CHECK(ci.reports == 64 && ci.reports_skipped == 192,
           "after it stopped: %llu reports, %llu skipped", (unsigned long long)ci.reports,
           (unsigned long long)ci.reports_skipped);
  TU_OK(ae_light_grid_commit(g)); /* skipped reports change nothing */
  ae_light_grid_info info = {.struct_size = sizeof info};
  TU_OK(ae_light_grid_get_info(g, &info));
  TU_CHECK(info.cells_unoccluded == 1 && info.reports_skipped == 192 && info.cells_rebuilt == 0,
           "info: %u unoccluded, %llu skipped, %u rebuilt", info.cells_unoccluded,
           (unsigned long long)info.reports_skipped, info.cells_rebuilt);
  ae_light_grid_release(g);
  /* the same occluded cell, once at the default cost and once at cost 100 */
  uint32_t states[2];
  for (int k = 0; k < 2; ++k) {
    g = make_grid(e->sampler, 64, k ? 100.0f : 1.05f);
    if (!g)
      break;
    for (int p = 0; p < 4; ++p) {
      TU_CHECK(tg_make_reports(g, e->map, 7, 256, 9 + p, buf), "reports");
      TU_OK(ae_light_grid_report_samples(g, buf, 256));
      TU_OK(ae_light_grid_commit(g));
    }
    TU_OK(ae_light_grid_get_cell_info(g, 7, &ci));
    states[k] = ci.state;
    tu_info("cost %g: state %d, estimated gain %.2f", k ? 100.0 : 1.05, (int)ci.state,
            ci.estimated_gain);
    TU_OK(ae_light_grid_get_info(g, &info));
    if (k)
      TU_CHECK(info.cells_no_payoff + info.cells_no_gain == 1 && info.cells_adaptive == 0,
               "cost 100: %u no payoff, %u no gain", info.cells_no_payoff, info.cells_no_gain);
    ae_light_grid_release(g);
    g = NULL;
  }
  TU_CHECK(states[0] == AE_CELL_ADAPTIVE && states[1] == AE_CELL_NO_PAYOFF,
           "occluded cell: state %u at cost 1.05, %u at cost 100", states[0], states[1]);
done:
  free(buf);
  ae_light_grid_release(g);
}

/* The info structs as a caller compiled before the next-event fields were
   appended sees them. */
typedef struct v1_grid_info {
  size_t struct_size;
  uint32_t cells_x, cells_y, num_cells, num_tiles;
  uint32_t rays_per_point, points_per_cell;
  int committed;
  uint32_t cells_adaptive;
  uint32_t cells_unvisited, cells_few_points, cells_occluded, cells_no_gain;
  uint32_t tiles_skipped;
  uint64_t learning_points, learning_rays;
  size_t committed_bytes, learning_bytes, bytes;
  double commit_seconds;
  int mis_compensated, mis_skipped;
} v1_grid_info;
typedef struct v1_cell_info {
  size_t struct_size;
  ae_cell_state state;
  uint64_t points, rays;
  double estimated_gain;
} v1_cell_info;
_Static_assert(offsetof(v1_grid_info, mis_skipped) == offsetof(ae_light_grid_info, mis_skipped),
               "v1 info layout");
_Static_assert(sizeof(v1_cell_info) == offsetof(ae_light_grid_cell_info, reports),
               "v1 cell info layout");

/* Calls get_info / get_cell_info (cell < UINT32_MAX) on a struct_size of
   `size` in a buffer of 0xA5 bytes; returns the status, *untouched whether
   every byte from `keep` on is still 0xA5. */
static ae_status info_at_size(const ae_light_grid *g, uint32_t cell, size_t size, size_t keep,
                              unsigned char *buf, size_t cap, int *untouched) {
  memset(buf, 0xA5, cap);
  memcpy(buf, &size, sizeof size);
  ae_status st = cell == UINT32_MAX
                     ? ae_light_grid_get_info(g, (ae_light_grid_info *)(void *)buf)
                     : ae_light_grid_get_cell_info(g, cell, (ae_light_grid_cell_info *)(void *)buf);
  *untouched = 1;
  for (size_t i = keep; i < cap; ++i)
    *untouched &= buf[i] == 0xA5;
  return st;
}

/* struct_size: an older, shorter struct gets its own fields and nothing past
   them; one too small for the first field is refused with a message. */
static void test_struct_size(const tg_env *e) {
  ae_light_grid *g = make_grid(e->sampler, 64, 1.05f);
  ae_light_report *buf = (ae_light_report *)malloc(sizeof(ae_light_report) * 128);
  TU_CHECK(g && buf, "setup");
  if (!g || !buf) {
    free(buf);
    ae_light_grid_release(g);
    return;
  }
  /* cell 3 stops learning: the appended fields are not zero */
  TU_CHECK(tg_make_reports(g, e->map, 3, 128, 5, buf), "reports");
  for (uint32_t i = 0; i < 128; ++i) {
    buf[i].visibility = 1.0f;
    buf[i].cosine = 0.5f;
  }
  TU_OK(ae_light_grid_report_samples(g, buf, 64));
  TU_OK(ae_light_grid_commit(g));
  TU_OK(ae_light_grid_report_samples(g, buf + 64, 64));
  ae_light_grid_info full = {.struct_size = sizeof full};
  ae_light_grid_cell_info cfull = {.struct_size = sizeof cfull};
  TU_OK(ae_light_grid_get_info(g, &full));
  TU_OK(ae_light_grid_get_cell_info(g, 3, &cfull));
  TU_CHECK(full.struct_size == sizeof full && cfull.struct_size == sizeof cfull,
           "struct_size kept: %zu, %zu", full.struct_size, cfull.struct_size);
  TU_CHECK(full.cells_unoccluded == 1 && full.reports_skipped == 64 && cfull.reports == 64,
           "appended fields set (%u unoccluded, %llu skipped)", full.cells_unoccluded,
           (unsigned long long)full.reports_skipped);
  _Alignas(8) unsigned char b[sizeof(ae_light_grid_info) + 32];
  int untouched = 0;
  /* the old grid info: its fields, nothing past it */
  TU_OK(info_at_size(g, UINT32_MAX, sizeof(v1_grid_info), sizeof(v1_grid_info), b, sizeof b,
                     &untouched));
  v1_grid_info v1;
  memcpy(&v1, b, sizeof v1);
  TU_CHECK(untouched, "v1 info: bytes past its %zu written", sizeof v1);
  TU_CHECK(v1.struct_size == sizeof v1, "v1 info: struct_size %zu", v1.struct_size);
  TU_CHECK(memcmp(b + sizeof(size_t), (const unsigned char *)&full + sizeof(size_t),
                  offsetof(ae_light_grid_info, mis_skipped) + sizeof(int) - sizeof(size_t)) == 0 &&
               v1.num_cells == NCELLS && v1.committed == 1,
           "v1 info: the same fields as the full struct");
  /* the old cell info */
  TU_OK(info_at_size(g, 3, sizeof(v1_cell_info), sizeof(v1_cell_info), b, sizeof b, &untouched));
  v1_cell_info c1;
  memcpy(&c1, b, sizeof c1);
  TU_CHECK(untouched, "v1 cell info: bytes past its %zu written", sizeof c1);
  TU_CHECK(c1.struct_size == sizeof c1 && c1.state == AE_CELL_UNOCCLUDED &&
               c1.estimated_gain == cfull.estimated_gain && c1.points == cfull.points,
           "v1 cell info: state %d, struct_size %zu", (int)c1.state, c1.struct_size);
  /* a newer, longer struct: the library's fields, struct_size says how many */
  TU_OK(info_at_size(g, UINT32_MAX, sizeof full + 16, sizeof full, b, sizeof b, &untouched));
  size_t got;
  memcpy(&got, b, sizeof got);
  TU_CHECK(untouched && got == sizeof full, "longer struct: %zu bytes written", got);
  /* just the first field */
  const size_t first = offsetof(ae_light_grid_info, cells_x) + sizeof(uint32_t);
  TU_OK(info_at_size(g, UINT32_MAX, first, first, b, sizeof b, &untouched));
  uint32_t cx;
  memcpy(&cx, b + offsetof(ae_light_grid_info, cells_x), sizeof cx);
  TU_CHECK(untouched && cx == CELLS_X, "first field only: cells_x %u", cx);
  /* too small: refused, nothing written, a message naming struct_size */
  const size_t small[3] = {0, first - 1, sizeof(size_t)};
  for (int i = 0; i < 3; ++i) {
    ae_status st = info_at_size(g, UINT32_MAX, small[i], sizeof(size_t), b, sizeof b, &untouched);
    TU_CHECK(st == AE_ERROR_INVALID_ARGUMENT && untouched &&
                 strstr(ae_last_error_message(), "struct_size") != NULL,
             "info struct_size %zu: %s (%s)", small[i], ae_status_string(st),
             ae_last_error_message());
    st = info_at_size(g, 3, small[i] < sizeof(size_t) ? small[i] : sizeof(size_t) + 3,
                      sizeof(size_t), b, sizeof b, &untouched);
    TU_CHECK(st == AE_ERROR_INVALID_ARGUMENT && untouched &&
                 strstr(ae_last_error_message(), "ae_light_grid_cell_info.struct_size") != NULL,
             "cell info struct_size: %s (%s)", ae_status_string(st), ae_last_error_message());
  }
  free(buf);
  ae_light_grid_release(g);
}

/* AE_MIS_CELL_MEAN against the global mean: a cell whose points see the sky
   but not the sun (everything above the map's mean is hidden). With the
   global mean nothing it sees is above the mean, so light sampling leaves
   its sky to BSDF sampling; with its own mean most of its learned
   distribution goes to the sky, and every tile with energy keeps P > 0. */
static void test_cell_mean(const tg_env *e) {
  ae_envmap_info mi;
  TU_OK(ae_envmap_get_info(e->map, &mi));
  const double global_mean = mi.total_weight / (4.0 * TU_PI);
  double plain[512], prob[2][512];
  ae_light_grid *g0 = make_grid(e->sampler, 64, 1.05f);
  TU_OK(ae_light_grid_tile_probabilities(g0, 0, plain, 512));
  ae_light_grid_release(g0);
  ae_light_report *buf = (ae_light_report *)malloc(sizeof(ae_light_report) * 4000);
  double sky_mass[2] = {0, 0};
  for (int k = 0; k < 2 && buf; ++k) {
    ae_light_grid_config c;
    ae_light_grid_config_init(&c);
    c.cells_x = CELLS_X;
    c.cells_y = CELLS_Y;
    c.num_threads = 1;
    c.mis_compensation = k ? AE_MIS_CELL_MEAN : AE_MIS_GLOBAL_MEAN;
    ae_light_grid *g = NULL;
    if (!TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g)))
      break;
    for (int pass = 0; pass < 3; ++pass) {
      TU_CHECK(tg_make_reports(g, e->map, 0, 4000, 40 + pass, buf), "reports");
      for (uint32_t i = 0; i < 4000; ++i) {
        buf[i].visibility = buf[i].contribution > global_mean ? 0.0f : 1.0f;
        buf[i].cosine = 1.0f;
      }
      TU_OK(ae_light_grid_report_samples(g, buf, 4000));
      TU_OK(ae_light_grid_commit(g));
    }
    ae_light_grid_info info = {.struct_size = sizeof info};
    TU_OK(ae_light_grid_get_info(g, &info));
    TU_CHECK(info.mis_compensated == !k && info.mis_cell_mean == k, "mode %d: flags %d %d", k,
             info.mis_compensated, info.mis_cell_mean);
    TU_OK(ae_light_grid_tile_probabilities(g, 0, prob[k], 512));
    ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
    TU_OK(ae_light_grid_get_cell_info(g, 0, &ci));
    if (k) {
      TU_CHECK(ci.state == AE_CELL_ADAPTIVE, "cell mean: state %d", (int)ci.state);
      tu_info("cell mean: alpha %g, estimated gain %.2f", ci.alpha, ci.estimated_gain);
      uint32_t bad = 0;
      for (uint32_t t = 0; t < 512; ++t)
        bad += (prob[1][t] > 0.0) != (plain[t] > 0.0);
      TU_CHECK(bad == 0, "cell mean: %u tiles with energy but P = 0 (or the reverse)", bad);
      check_cell_sampling(g, 0, (int)ci.state);
    }
    ae_light_grid_release(g);
  }
  /* the sky: tiles the global compensation gives nothing */
  for (uint32_t t = 0; t < 512; ++t)
    if (prob[0][t] == 0.0) {
      sky_mass[0] += prob[0][t];
      sky_mass[1] += prob[1][t];
    }
  TU_CHECK(sky_mass[0] == 0.0 && sky_mass[1] > 0.3,
           "probability of the tiles below the map's mean: %.3f with the global mean, %.3f with "
           "the cell's own", sky_mass[0], sky_mass[1]);
  free(buf);
}

int main(void) {
  tg_env e;
  if (!tg_env_create(&e, 256, 128, 0)) {
    printf("setup failed: %s\n", ae_last_error_message());
    return 1;
  }
  test_bad_input(&e);
  test_progressive(&e);
  test_unbiased();
  test_skips(&e);
  test_struct_size(&e);
  test_cell_mean(&e);
  tg_env_destroy(&e);
  return tu_finish();
}
