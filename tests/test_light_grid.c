/* Light grid: configuration, cell lookup, learning, commit, sampling and pdf
   (chi-square per cell, pdf integrates to 1, pdf(sample) == sample.pdf),
   fallbacks (never visited, too few points, occluded), reset, statistics and
   bad input. Fixed seeds; thresholds stated at each check. */
#include "test_light_grid_common.h"

#define CAP 1024

static ae_learning_ray g_rays[CAP];
static float g_values[CAP];

static void test_config(const tg_env *e) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  TU_CHECK(c.struct_size == sizeof c, "struct_size");
  TU_CHECK(c.cells_x == 100 && c.cells_y == 50, "default 100x50");
  TU_CHECK(c.alpha > 0.0f && c.alpha < 1.0f, "alpha default");
  TU_CHECK(c.estimator == AE_LEARN_PER_TILE_ALL, "default estimator");
  TU_CHECK(c.world_to_camera[0] == 1.0f && c.world_to_camera[4] == 1.0f &&
               c.world_to_camera[8] == 1.0f && c.world_to_camera[1] == 0.0f,
           "identity frame");
  ae_light_grid *g = (ae_light_grid *)1;
  TU_STATUS(ae_light_grid_create(NULL, NULL, &g), AE_ERROR_INVALID_ARGUMENT);
  TU_CHECK(g == NULL, "out handle NULLed on failure");
  TU_STATUS(ae_light_grid_create(e->sampler, NULL, NULL), AE_ERROR_INVALID_ARGUMENT);
  ae_light_grid_config bad = c;
  bad.struct_size = 3;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad = c;
  bad.alpha = 0.0f;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad.alpha = NAN;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad.alpha = 1.5f;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad = c;
  bad.cells_x = 0;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad = c;
  bad.cells_x = 1u << 13;
  bad.cells_y = 1u << 12;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_TOO_LARGE);
  bad = c;
  bad.world_to_camera[0] = 2.0f;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad = c;
  bad.world_to_camera[0] = -1.0f; /* a reflection */
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad = c;
  bad.camera_position[1] = INFINITY;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad = c;
  bad.estimator = (ae_learning_estimator)7;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  bad = c;
  bad.min_gain = 1.0f;
  TU_STATUS(ae_light_grid_create(e->sampler, &bad, &g), AE_ERROR_INVALID_ARGUMENT);
  ae_light_grid_release(NULL); /* accepted */
  if (TU_OK_IF(ae_light_grid_create(e->sampler, NULL, &g))) {
    ae_light_grid_info info = {.struct_size = sizeof info};
    TU_OK(ae_light_grid_get_info(g, &info));
    TU_CHECK(info.num_cells == 5000 && info.num_tiles == 512, "default grid %u cells %u tiles",
             info.num_cells, info.num_tiles);
    TU_CHECK(info.rays_per_point == 512, "one ray per tile: 512 rays, got %u",
             info.rays_per_point);
    TU_CHECK(info.cells_unvisited == 5000 && !info.committed, "fresh grid");
    TU_CHECK(info.points_per_cell == 16, "8192 rays per cell = 16 points of 512 (%u)",
             info.points_per_cell);
    TU_STATUS(ae_light_grid_get_info(NULL, &info), AE_ERROR_INVALID_ARGUMENT);
    TU_STATUS(ae_light_grid_get_info(g, NULL), AE_ERROR_INVALID_ARGUMENT);
    ae_light_grid_release(g);
  }
}

static void test_lookup(const tg_env *e) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = 20;
  c.cells_y = 10;
  c.camera_position[0] = 1.0f;
  c.camera_position[1] = 2.0f;
  c.camera_position[2] = 3.0f;
  ae_light_grid *g = NULL;
  if (!TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g)))
    return;
  uint32_t cell = 0;
  float at[3] = {1.0f, 2.0f, 3.0f};
  TU_OK(ae_light_grid_cell_of_point(g, at, &cell));
  TU_CHECK(cell == 5 * 20 + 10, "point at the camera -> cell of +Z (row 5, col 10), got %u", cell);
  float ahead[3] = {1.0f, 2.0f, 10.0f};
  TU_OK(ae_light_grid_cell_of_point(g, ahead, &cell));
  TU_CHECK(cell == 5 * 20 + 10, "ahead -> centre cell, got %u", cell);
  float behind[3] = {1.0f, 2.0f, -5.0f};
  TU_OK(ae_light_grid_cell_of_point(g, behind, &cell));
  TU_CHECK(cell == 5 * 20 + 0, "behind (-Z, the seam) -> column 0, got %u", cell);
  float up[3] = {1.0f, 1e30f, 3.0f};
  TU_OK(ae_light_grid_cell_of_point(g, up, &cell));
  TU_CHECK(cell / 20 == 0, "far up -> row 0, got %u", cell);
  float down[3] = {1.0f, -3e38f, 3.0f};
  TU_OK(ae_light_grid_cell_of_point(g, down, &cell));
  TU_CHECK(cell / 20 == 9, "far down -> last row, got %u", cell);
  float far[3] = {3e38f, 2.0f, 3.0f};
  TU_OK(ae_light_grid_cell_of_point(g, far, &cell));
  TU_CHECK(cell == 5 * 20 + 5, "far +X (phi = pi/2 -> u = 0.25) -> column 5, got %u", cell);
  float nan_p[3] = {NAN, 0.0f, 0.0f};
  TU_STATUS(ae_light_grid_cell_of_point(g, nan_p, &cell), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_cell_of_point(NULL, at, &cell), AE_ERROR_INVALID_ARGUMENT);
  float zero[3] = {0, 0, 0};
  TU_STATUS(ae_light_grid_cell_of_direction(g, zero, &cell), AE_ERROR_INVALID_ARGUMENT);
  /* Point and direction lookups agree on random directions, and every cell is reachable. */
  aet_rng rng;
  aet_rng_seed(&rng, 11);
  int agree = 1;
  for (int i = 0; i < 2000; ++i) {
    float d[3] = {2.0f * aet_rng_float(&rng) - 1.0f, 2.0f * aet_rng_float(&rng) - 1.0f,
                  2.0f * aet_rng_float(&rng) - 1.0f};
    float p[3] = {1.0f + 4.0f * d[0], 2.0f + 4.0f * d[1], 3.0f + 4.0f * d[2]};
    uint32_t a = 0, b = 1;
    if (ae_light_grid_cell_of_direction(g, d, &a) != AE_SUCCESS ||
        ae_light_grid_cell_of_point(g, p, &b) != AE_SUCCESS || a != b || a >= 200)
      agree = 0;
  }
  TU_CHECK(agree, "point and direction lookups agree");
  ae_light_grid_release(g);

  /* A rotated camera: 90 degrees about Y, camera = R * world, world +X -> camera +Z. */
  float r[9] = {0, 0, -1, 0, 1, 0, 1, 0, 0};
  memcpy(c.world_to_camera, r, sizeof r);
  if (TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g))) {
    float px[3] = {11.0f, 2.0f, 3.0f};
    TU_OK(ae_light_grid_cell_of_point(g, px, &cell));
    TU_CHECK(cell == 5 * 20 + 10, "world +X is camera +Z under the rotation, got %u", cell);
    ae_light_grid_release(g);
  }
}

static int same_sample(const ae_sample *a, const ae_sample *b) {
  return memcmp(a->direction, b->direction, sizeof a->direction) == 0 &&
         tu_same_float(a->pdf, b->pdf) && a->tile == b->tile && a->pixel_x == b->pixel_x &&
         a->pixel_y == b->pixel_y;
}

/* The cell behaves exactly like the classical sampler. */
static int matches_classical(const tg_env *e, const ae_light_grid *g, uint32_t cell) {
  aet_rng rng;
  aet_rng_seed(&rng, 99 + cell);
  for (int i = 0; i < 500; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample a, b;
    float pa, pb;
    if (ae_light_grid_sample(g, cell, u, &a) != AE_SUCCESS ||
        ae_sampler_sample(e->sampler, u, &b) != AE_SUCCESS || !same_sample(&a, &b))
      return 0;
    if (ae_light_grid_pdf(g, cell, a.direction, &pa) != AE_SUCCESS ||
        ae_sampler_pdf(e->sampler, a.direction, &pb) != AE_SUCCESS || !tu_same_float(pa, pb))
      return 0;
  }
  return 1;
}

/* Sum over pixels of pdf(pixel centre) * Omega: 1 for a correct pdf. */
static double pdf_integral(const tg_env *e, const ae_light_grid *g, uint32_t cell) {
  ae_envmap_info mi;
  ae_envmap_get_info(e->map, &mi);
  double sum = 0.0;
  for (uint32_t y = 0; y < mi.height; ++y) {
    double omega = 0.0;
    ae_envmap_row_solid_angle(e->map, y, &omega);
    for (uint32_t x = 0; x < mi.width; ++x) {
      float d[3], p = 0.0f;
      ae_envmap_pixel_to_direction(e->map, x + 0.5, y + 0.5, d);
      ae_light_grid_pdf(g, cell, d, &p);
      sum += (double)p * omega;
    }
  }
  return sum;
}

/* Chi-square of pixel counts against P_cell(pixel) = P_cell(t) / P_base(t) * P_base(pixel). */
static void chi_square_cell(const tg_env *e, const ae_light_grid *g, uint32_t cell, uint64_t n) {
  ae_envmap_info mi;
  ae_envmap_get_info(e->map, &mi);
  ae_sampler_info si;
  ae_sampler_get_info(e->sampler, &si);
  uint32_t nt = si.tile_rows * si.tile_cols;
  size_t np = (size_t)mi.width * mi.height;
  double *tp = (double *)malloc(sizeof(double) * nt);
  double *prob = (double *)malloc(sizeof(double) * np);
  uint64_t *count = (uint64_t *)calloc(np, sizeof(uint64_t));
  ae_light_grid_tile_probabilities(g, cell, tp, nt);
  for (uint32_t y = 0; y < mi.height; ++y)
    for (uint32_t x = 0; x < mi.width; ++x) {
      double pb = 0.0;
      ae_sampler_pixel_probability(e->sampler, x, y, &pb);
      uint32_t t = tu_tile_of(y, mi.height, si.tile_rows) * si.tile_cols +
                   tu_tile_of(x, mi.width, si.tile_cols);
      ae_tile_info ti;
      ae_sampler_get_tile_info(e->sampler, t, &ti);
      prob[(size_t)y * mi.width + x] = ti.probability > 0 ? pb * tp[t] / ti.probability : 0.0;
    }
  aet_rng rng;
  aet_rng_seed(&rng, 1234 + cell);
  int consistent = 1;
  for (uint64_t i = 0; i < n; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample s;
    float p = 0.0f;
    if (ae_light_grid_sample(g, cell, u, &s) != AE_SUCCESS) {
      consistent = 0;
      break;
    }
    count[(size_t)s.pixel_y * mi.width + s.pixel_x]++;
    ae_light_grid_pdf(g, cell, s.direction, &p);
    uint32_t px, py;
    ae_envmap_direction_to_pixel(e->map, s.direction, &px, &py);
    if (!tu_same_float(p, s.pdf) || px != s.pixel_x || py != s.pixel_y || !(s.pdf > 0.0f))
      consistent = 0;
  }
  TU_CHECK(consistent, "cell %u: pdf(sample) == sample.pdf bitwise, sample in its pixel", cell);
  tu_chi2_result r = tu_chi2(prob, count, np, n, 20.0);
  TU_CHECK(r.impossible == 0 && r.p > TU_CHI2_ALPHA,
           "cell %u chi-square %.1f df %d p %.3g impossible %llu", cell, r.chi2, r.df, r.p,
           (unsigned long long)r.impossible);
  tu_info("cell %u: chi2 %.1f, df %d, p %.3f", cell, r.chi2, r.df, r.p);
  free(tp);
  free(prob);
  free(count);
}

static void test_learned(const tg_env *e, int constant) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = 8;
  c.cells_y = 4;
  c.num_threads = 2;
  ae_light_grid *g = NULL;
  if (!TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g)))
    return;
  /* Before any commit: classical everywhere. */
  TU_CHECK(matches_classical(e, g, 3), "uncommitted grid samples like classical");
  const float half_u[2] = {0.5f, 0.5f};
  ae_light_grid_prefetch(g, 3, half_u); /* nothing to fetch yet */
  ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
  TU_OK(ae_light_grid_get_cell_info(g, 3, &ci));
  TU_CHECK(ci.state == AE_CELL_UNCOMMITTED, "uncommitted state");
  /* Learn rows 1-2 fully (16 cells, 40 points each); cell 0 gets 1 point
     (< min_points 2); row 3 stays unvisited. */
  int ok = 1;
  for (uint32_t cell = 8; cell < 24; ++cell)
    ok &= tg_learn_cell(g, cell, 40, 1.0f, 7, g_rays, g_values, CAP);
  ok &= tg_learn_cell(g, 0, 1, 1.0f, 7, g_rays, g_values, CAP);
  TU_CHECK(ok, "learning calls succeed");
  TU_OK(ae_light_grid_commit(g));
  ae_light_grid_info info = {.struct_size = sizeof info};
  TU_OK(ae_light_grid_get_info(g, &info));
  tu_info("%s map: %u adaptive, %u unvisited, %u few points, %u occluded, %u no gain; "
          "%zu committed bytes, %zu learning bytes",
          constant ? "constant" : "sun-sky", info.cells_adaptive, info.cells_unvisited,
          info.cells_few_points, info.cells_occluded, info.cells_no_gain, info.committed_bytes,
          info.learning_bytes);
  TU_CHECK(info.cells_adaptive >= 12, "most learned cells adapt (%u of 16)", info.cells_adaptive);
  TU_CHECK(info.cells_unvisited == 15 && info.cells_few_points == 1,
           "unvisited %u (expect 15), few points %u (expect 1)", info.cells_unvisited,
           info.cells_few_points);
  TU_CHECK(info.learning_points == 16 * 40 + 1, "learning points %llu",
           (unsigned long long)info.learning_points);
  TU_CHECK(info.committed_bytes <= (size_t)info.cells_adaptive * (512 * 4 + 32 + 4) + 32 * 17,
           "committed bytes %zu: 4 B per tile, a 32 B search guide and a 4 B total per "
           "adaptive cell, 17 B per cell", info.committed_bytes);
  TU_OK(ae_light_grid_get_cell_info(g, 0, &ci));
  TU_CHECK(ci.state == AE_CELL_FEW_POINTS && ci.points == 1, "cell 0 few points");
  TU_CHECK(matches_classical(e, g, 0), "few-points cell samples like classical");
  TU_OK(ae_light_grid_get_cell_info(g, 30, &ci));
  TU_CHECK(ci.state == AE_CELL_UNVISITED && ci.points == 0, "cell 30 never visited");
  TU_CHECK(matches_classical(e, g, 30), "never-visited cell samples like classical");

  uint32_t tested = 0;
  for (uint32_t cell = 8; cell < 24 && tested < 3; cell += 5) {
    TU_OK(ae_light_grid_get_cell_info(g, cell, &ci));
    if (ci.state != AE_CELL_ADAPTIVE)
      continue;
    ++tested;
    double tp[512], sum = 0.0;
    TU_OK(ae_light_grid_tile_probabilities(g, cell, tp, 512));
    int positive = 1, differs = 0;
    for (uint32_t t = 0; t < 512; ++t) {
      ae_tile_info ti;
      ae_sampler_get_tile_info(e->sampler, t, &ti);
      sum += tp[t];
      if (ti.probability > 0 && !(tp[t] > 0))
        positive = 0;
      if (fabs(tp[t] - ti.probability) > 0.1 * ti.probability)
        differs = 1;
    }
    TU_CHECK(fabs(sum - 1.0) < 1e-9, "cell %u tile probabilities sum to 1 (%.12f)", cell, sum);
    TU_CHECK(positive, "cell %u: every tile with energy has P > 0", cell);
    TU_CHECK(differs, "cell %u learned something other than the classical distribution", cell);
    double integral = pdf_integral(e, g, cell);
    TU_CHECK(fabs(integral - 1.0) < 2e-4, "cell %u: pdf integrates to %.6f (|.-1| < 2e-4)", cell,
             integral);
    chi_square_cell(e, g, cell, 300000);
  }
  TU_CHECK(tested == 3, "three adaptive cells tested (%u)", tested);

  /* A progressive pass: rays drawn from the learned distribution, reported
     into the same accumulators, committed again. */
  {
    uint32_t n = 0, cell = 13;
    int prog_ok = 1, tiles_ok = 1;
    double tp[512];
    ae_light_grid_tile_probabilities(g, cell, tp, 512);
    for (uint32_t pnt = 0; pnt < 20 && prog_ok; ++pnt) {
      prog_ok &= ae_light_grid_learning_rays_in_cell(g, cell, 900 + pnt, g_rays, CAP, &n) ==
                 AE_SUCCESS;
      for (uint32_t i = 0; i < n; ++i) {
        g_values[i] = tg_visibility(cell, g_rays[i].direction);
        tiles_ok &= tp[g_rays[i].tile] > 0.0;
      }
      prog_ok &= ae_light_grid_report(g, cell, g_rays, g_values, n) == AE_SUCCESS;
    }
    TU_CHECK(prog_ok && tiles_ok && n == 512, "progressive pass: %u rays per point", n);
    TU_STATUS(ae_light_grid_learning_rays_in_cell(g, 32, 1, g_rays, CAP, &n),
              AE_ERROR_OUT_OF_RANGE);
    TU_OK(ae_light_grid_commit(g));
    TU_OK(ae_light_grid_get_cell_info(g, cell, &ci));
    TU_CHECK(ci.state == AE_CELL_ADAPTIVE && ci.points == 60, "cell %u after the pass: state %d, "
             "%llu points", cell, (int)ci.state, (unsigned long long)ci.points);
    double integral = pdf_integral(e, g, cell);
    TU_CHECK(fabs(integral - 1.0) < 2e-4, "after the pass: pdf integrates to %.6f", integral);
    chi_square_cell(e, g, cell, 200000);
  }

  /* The prefetch hint changes no answer; bad input is ignored (ASan checks
     that nothing out of range is read). */
  {
    aet_rng rng;
    aet_rng_seed(&rng, 5);
    for (int i = 0; i < 2000; ++i) {
      const uint32_t cell = (uint32_t)(aet_rng_next_u64(&rng) % 32);
      float uu[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
      ae_sample a, b;
      TU_OK(ae_light_grid_sample(g, cell, uu, &a));
      ae_light_grid_prefetch(g, cell, uu);
      TU_OK(ae_light_grid_sample(g, cell, uu, &b));
      TU_CHECK(same_sample(&a, &b), "cell %u: a prefetch changed the sample", cell);
    }
    const float nan_u[2] = {NAN, 0.5f}, big_u[2] = {2.0f, 0.5f}, ok_u[2] = {0.5f, 0.5f};
    ae_light_grid_prefetch(NULL, 0, ok_u);
    ae_light_grid_prefetch(g, 0, NULL);
    ae_light_grid_prefetch(g, 32, ok_u);
    ae_light_grid_prefetch(g, UINT32_MAX, ok_u);
    ae_light_grid_prefetch(g, 8, nan_u);
    ae_light_grid_prefetch(g, 8, big_u);
  }

  /* Bad input. */
  float u[2] = {0.5f, 0.5f}, d[3] = {0, 1, 0}, p;
  ae_sample s;
  double tp[512];
  TU_STATUS(ae_light_grid_sample(g, 32, u, &s), AE_ERROR_OUT_OF_RANGE);
  TU_STATUS(ae_light_grid_pdf(g, 32, d, &p), AE_ERROR_OUT_OF_RANGE);
  TU_STATUS(ae_light_grid_tile_probabilities(g, 32, tp, 512), AE_ERROR_OUT_OF_RANGE);
  TU_STATUS(ae_light_grid_tile_probabilities(g, 8, tp, 100), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_get_cell_info(g, 32, &ci), AE_ERROR_OUT_OF_RANGE);
  TU_STATUS(ae_light_grid_sample(NULL, 0, u, &s), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_sample(g, 8, NULL, &s), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_pdf(g, 8, NULL, &p), AE_ERROR_INVALID_ARGUMENT);
  float bad_u[2] = {1.5f, 0.0f};
  TU_STATUS(ae_light_grid_sample(g, 8, bad_u, &s), AE_ERROR_OUT_OF_RANGE);
  bad_u[0] = NAN;
  TU_STATUS(ae_light_grid_sample(g, 30, bad_u, &s), AE_ERROR_OUT_OF_RANGE);
  float zero[3] = {0, 0, 0};
  TU_STATUS(ae_light_grid_pdf(g, 8, zero, &p), AE_ERROR_INVALID_ARGUMENT);
  float one[2] = {1.0f, 1.0f};
  TU_OK(ae_light_grid_sample(g, 8, one, &s));
  uint32_t n = 0;
  TU_STATUS(ae_light_grid_learning_rays(g, 1, g_rays, 3, &n), AE_ERROR_INVALID_ARGUMENT);
  TU_OK(ae_light_grid_learning_rays(g, 1, g_rays, CAP, &n));
  g_values[0] = NAN;
  TU_STATUS(ae_light_grid_report(g, 8, g_rays, g_values, n), AE_ERROR_INVALID_ARGUMENT);
  g_values[0] = 0.5f;
  TU_STATUS(ae_light_grid_report(g, 32, g_rays, g_values, n), AE_ERROR_OUT_OF_RANGE);
  TU_STATUS(ae_light_grid_report(g, 8, NULL, g_values, n), AE_ERROR_INVALID_ARGUMENT);
  ae_learning_ray bad_ray = g_rays[0];
  bad_ray.tile = 512;
  TU_STATUS(ae_light_grid_report(g, 8, &bad_ray, g_values, 1), AE_ERROR_OUT_OF_RANGE);
  bad_ray = g_rays[0];
  bad_ray.weight = -1.0f;
  TU_STATUS(ae_light_grid_report(g, 8, &bad_ray, g_values, 1), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_commit(NULL), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_reset(NULL), AE_ERROR_INVALID_ARGUMENT);

  /* Reset: everything classical again, no memory held for cells. */
  TU_OK(ae_light_grid_reset(g));
  TU_OK(ae_light_grid_get_info(g, &info));
  TU_CHECK(!info.committed && info.learning_bytes == 0 && info.committed_bytes == 0 &&
               info.learning_points == 0,
           "reset frees everything");
  TU_CHECK(matches_classical(e, g, 8), "after reset, a learned cell samples like classical");
  /* Relearn and commit again. */
  ok = 1;
  for (uint32_t cell = 8; cell < 24; ++cell)
    ok &= tg_learn_cell(g, cell, 40, 1.0f, 7, g_rays, g_values, CAP);
  TU_CHECK(ok, "relearning");
  TU_OK(ae_light_grid_commit(g));
  TU_OK(ae_light_grid_get_info(g, &info));
  TU_CHECK(info.cells_adaptive >= 12, "relearned grid adapts again (%u)", info.cells_adaptive);

  /* Dropping the accumulators keeps the committed distributions bit for bit. */
  size_t before = 0, after = 0;
  TU_OK(ae_light_grid_save(g, NULL, 0, &before));
  unsigned char *blob_a = (unsigned char *)malloc(before), *blob_b = (unsigned char *)malloc(before);
  TU_OK(ae_light_grid_save(g, blob_a, before, &before));
  ae_sample s_before, s_after;
  TU_OK(ae_light_grid_sample(g, 9, u, &s_before));
  TU_STATUS(ae_light_grid_drop_learning(NULL), AE_ERROR_INVALID_ARGUMENT);
  TU_OK(ae_light_grid_drop_learning(g));
  ae_light_grid_info dropped = {.struct_size = sizeof dropped};
  TU_OK(ae_light_grid_get_info(g, &dropped));
  TU_CHECK(dropped.learning_bytes == 0 && dropped.committed &&
               dropped.cells_adaptive == info.cells_adaptive &&
               dropped.committed_bytes == info.committed_bytes,
           "drop_learning frees the accumulators (%zu bytes left) and keeps the commit",
           dropped.learning_bytes);
  TU_OK(ae_light_grid_save(g, blob_b, before, &after));
  TU_CHECK(after == before && memcmp(blob_a, blob_b, before) == 0,
           "the saved grid is unchanged by drop_learning");
  TU_OK(ae_light_grid_sample(g, 9, u, &s_after));
  TU_CHECK(memcmp(&s_before, &s_after, sizeof s_before) == 0, "samples unchanged by drop_learning");
  free(blob_a);
  free(blob_b);
  /* Learning can start again afterwards. */
  TU_CHECK(tg_learn_cell(g, 9, 10, 1.0f, 11, g_rays, g_values, CAP), "learning after drop");
  TU_OK(ae_light_grid_get_info(g, &dropped));
  TU_CHECK(dropped.learning_bytes > 0, "new accumulators after drop_learning");
  ae_light_grid_release(g);
}

/* An all-occluded cell (no pooling, so its neighbours cannot lend it energy)
   and an all-occluded grid fall back to classical. */
static void test_occluded(const tg_env *e) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = 8;
  c.cells_y = 4;
  c.pool_points = 0.0f;
  ae_light_grid *g = NULL;
  if (!TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g)))
    return;
  int ok = tg_learn_cell(g, 9, 20, 0.0f, 3, g_rays, g_values, CAP);
  ok &= tg_learn_cell(g, 10, 20, 1.0f, 3, g_rays, g_values, CAP);
  TU_CHECK(ok, "learning");
  TU_OK(ae_light_grid_commit(g));
  ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
  TU_OK(ae_light_grid_get_cell_info(g, 9, &ci));
  TU_CHECK(ci.state == AE_CELL_OCCLUDED, "occluded cell state %d", (int)ci.state);
  TU_CHECK(matches_classical(e, g, 9), "occluded cell samples like classical");
  TU_OK(ae_light_grid_get_cell_info(g, 10, &ci));
  TU_CHECK(ci.state == AE_CELL_ADAPTIVE, "its visible neighbour adapts (state %d)", (int)ci.state);
  ae_light_grid_release(g);

  /* Pooled: a grid whose every visited cell is occluded. */
  c.pool_points = 12.0f;
  if (!TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g)))
    return;
  ok = 1;
  for (uint32_t cell = 0; cell < 32; ++cell)
    ok &= tg_learn_cell(g, cell, 5, 0.0f, 5, g_rays, g_values, CAP);
  TU_CHECK(ok, "learning");
  TU_OK(ae_light_grid_commit(g));
  ae_light_grid_info info = {.struct_size = sizeof info};
  TU_OK(ae_light_grid_get_info(g, &info));
  TU_CHECK(info.cells_occluded == 32 && info.cells_adaptive == 0 && info.committed_bytes < 32 * 24,
           "all occluded: %u occluded, %u adaptive, %zu bytes", info.cells_occluded,
           info.cells_adaptive, info.committed_bytes);
  TU_CHECK(matches_classical(e, g, 17), "all-occluded grid samples like classical");
  ae_light_grid_release(g);
}

/* The other estimators run, and an unoccluded volume-like cell (no cosine)
   gains nothing and shares the classical distribution. */
static void test_estimators(const tg_env *e) {
  ae_learning_estimator est[3] = {AE_LEARN_PER_TILE_BLOCKS, AE_LEARN_NAIVE,
                                  AE_LEARN_PER_TILE_ALL};
  for (int k = 0; k < 3; ++k) {
    ae_light_grid_config c;
    ae_light_grid_config_init(&c);
    c.cells_x = 4;
    c.cells_y = 2;
    c.estimator = est[k];
    c.naive_rays_per_point = 256;
    ae_light_grid *g = NULL;
    if (!TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g)))
      continue;
    ae_light_grid_info info = {.struct_size = sizeof info};
    ae_light_grid_get_info(g, &info);
    uint32_t n = 0;
    TU_OK(ae_light_grid_learning_rays(g, 42, g_rays, CAP, &n));
    TU_CHECK(n == info.rays_per_point && n == (k == 0 ? 64u : k == 1 ? 256u : 512u), "estimator %d: %u rays",
             k, n);
    int ok = 1;
    /* cells 0-6: synthetic visibility; cell 7: unoccluded, no cosine */
    for (uint32_t cell = 0; cell < 7; ++cell)
      ok &= tg_learn_cell(g, cell, 30, 1.0f, 9, g_rays, g_values, CAP);
    for (uint32_t p = 0; p < 30 && ok; ++p) {
      ok &= ae_light_grid_learning_rays(g, 777 + p, g_rays, CAP, &n) == AE_SUCCESS;
      for (uint32_t i = 0; i < n; ++i)
        g_values[i] = 1.0f;
      ok &= ae_light_grid_report(g, 7, g_rays, g_values, n) == AE_SUCCESS;
    }
    TU_CHECK(ok, "learning");
    TU_OK(ae_light_grid_commit(g));
    ae_light_grid_get_info(g, &info);
    TU_CHECK(info.cells_adaptive >= 1, "estimator %d: %u adaptive cells", k, info.cells_adaptive);
    ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
    ae_light_grid_get_cell_info(g, 7, &ci);
    tu_info("estimator %d: unoccluded no-cosine cell: state %d, gain %.3f", k, (int)ci.state,
            ci.estimated_gain);
    if (k != 1)
      TU_CHECK(ci.state == AE_CELL_NO_GAIN || ci.estimated_gain < 1.1,
               "per-tile: an unoccluded cell without cosine gains < 10%% (state %d, gain %.3f)",
               (int)ci.state, ci.estimated_gain);
    if (k == 2)
      TU_CHECK(ci.state == AE_CELL_NO_GAIN,
               "default estimator: unoccluded cell without cosine shares the base (state %d)",
               (int)ci.state);
    ae_light_grid_release(g);
  }
}

static void test_memory(const tg_env *e) {
  ae_light_grid *g = NULL;
  if (!TU_OK_IF(ae_light_grid_create(e->sampler, NULL, &g)))
    return;
  TU_OK(ae_light_grid_commit(g));
  ae_light_grid_info info = {.struct_size = sizeof info};
  TU_OK(ae_light_grid_get_info(g, &info));
  TU_CHECK(info.cells_unvisited == 5000 && info.committed_bytes <= 5000 * 17 &&
               info.learning_bytes == 0,
           "unvisited default grid: %zu committed bytes (<= 17 per cell), %zu learning",
           info.committed_bytes, info.learning_bytes);
  tu_info("unvisited default grid: %zu bytes in all", info.bytes);
  ae_light_grid_release(g);
}

/* MIS compensation: a sun-sky map gets a compensated distribution whose pdf
   integrates to 1 and is 0 below the mean (the ground); a constant map keeps
   the classical one. */
static void test_mis(const tg_env *e, int constant) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = 8;
  c.cells_y = 4;
  c.mis_compensation = 1;
  ae_light_grid *g = NULL;
  if (!TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g)))
    return;
  ae_light_grid_info info = {.struct_size = sizeof info};
  ae_light_grid_get_info(g, &info);
  if (constant) {
    TU_CHECK(!info.mis_compensated && info.mis_skipped, "constant map: compensation skipped");
    TU_CHECK(matches_classical(e, g, 5), "constant map: classical distribution");
  } else {
    TU_CHECK(info.mis_compensated && !info.mis_skipped, "sun-sky map: compensated");
    float ground[3] = {0.3f, -0.9f, 0.1f}, p = 1.0f;
    TU_OK(ae_light_grid_pdf(g, 5, ground, &p));
    TU_CHECK(p == 0.0f, "ground below the mean has compensated pdf 0 (%g)", (double)p);
  }
  int ok = 1;
  for (uint32_t cell = 8; cell < 16; ++cell)
    ok &= tg_learn_cell(g, cell, 10, 1.0f, 7, g_rays, g_values, CAP);
  TU_CHECK(ok, "learning");
  TU_OK(ae_light_grid_commit(g));
  ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
  ae_light_grid_get_cell_info(g, 10, &ci);
  double integral = pdf_integral(e, g, 10);
  TU_CHECK(fabs(integral - 1.0) < 2e-4, "compensated cell (state %d) pdf integrates to %.6f",
           (int)ci.state, integral);
  aet_rng rng;
  aet_rng_seed(&rng, 8);
  int same = 1;
  for (int i = 0; i < 2000; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)}, p = 0.0f;
    ae_sample s;
    if (ae_light_grid_sample(g, 10, u, &s) != AE_SUCCESS ||
        ae_light_grid_pdf(g, 10, s.direction, &p) != AE_SUCCESS || !tu_same_float(p, s.pdf) ||
        !(p > 0.0f))
      same = 0;
  }
  TU_CHECK(same, "compensated: pdf(sample) == sample.pdf > 0");
  ae_light_grid_release(g);
}

/* Rays facing a normal: the plain rays in the same order less some whose
   every direction is behind the surface (each left out has n . dir < 0),
   for every estimator; bad normals refused. */
static void test_facing(const tg_env *e) {
  static ae_learning_ray facing[CAP];
  const float normals[4][3] = {{0, 1, 0}, {0.3f, -0.9f, 0.2f}, {-2, 0.5f, 1}, {0, 0, -1e-3f}};
  const ae_learning_estimator ests[3] = {AE_LEARN_PER_TILE_ALL, AE_LEARN_PER_TILE_BLOCKS,
                                         AE_LEARN_NAIVE};
  for (int k = 0; k < 3; ++k) {
    ae_light_grid_config c;
    ae_light_grid_config_init(&c);
    c.cells_x = 8;
    c.cells_y = 4;
    c.estimator = ests[k];
    ae_light_grid *g = NULL;
    if (!TU_OK_IF(ae_light_grid_create(e->sampler, &c, &g)))
      return;
    int subsequence = 1, behind = 1;
    uint32_t total = 0, kept = 0;
    for (int i = 0; i < 4; ++i)
      for (uint64_t seed = 1; seed <= 6; ++seed) {
        uint32_t n = 0, m = 0;
        if (!TU_OK_IF(ae_light_grid_learning_rays(g, seed, g_rays, CAP, &n)) ||
            !TU_OK_IF(ae_light_grid_learning_rays_facing(g, seed, normals[i], facing, CAP, &m)))
          continue;
        total += n;
        kept += m;
        uint32_t j = 0;
        for (uint32_t r = 0; r < n; ++r) {
          if (j < m && !memcmp(&g_rays[r], &facing[j], sizeof facing[j])) {
            ++j;
            continue;
          }
          const float *d = g_rays[r].direction, *nv = normals[i];
          behind &= nv[0] * d[0] + nv[1] * d[1] + nv[2] * d[2] < 0.0f;
        }
        subsequence &= j == m;
      }
    TU_CHECK(subsequence, "estimator %d: facing rays are the plain ones in order", k);
    TU_CHECK(behind, "estimator %d: every ray left out is behind the surface", k);
    TU_CHECK(kept < total && kept > total / 4, "estimator %d: some rays left out (%u of %u kept)",
             k, kept, total);
    uint32_t n = 0;
    const float zero[3] = {0, 0, 0}, inf[3] = {INFINITY, 0, 0};
    TU_STATUS(ae_light_grid_learning_rays_facing(g, 1, NULL, facing, CAP, &n),
              AE_ERROR_INVALID_ARGUMENT);
    TU_STATUS(ae_light_grid_learning_rays_facing(g, 1, zero, facing, CAP, &n),
              AE_ERROR_INVALID_ARGUMENT);
    TU_STATUS(ae_light_grid_learning_rays_facing(g, 1, inf, facing, CAP, &n),
              AE_ERROR_INVALID_ARGUMENT);
    TU_STATUS(ae_light_grid_learning_rays_facing(g, 1, normals[0], facing, 3, &n),
              AE_ERROR_INVALID_ARGUMENT);
    TU_STATUS(ae_light_grid_learning_rays_facing(NULL, 1, normals[0], facing, CAP, &n),
              AE_ERROR_INVALID_ARGUMENT);
    ae_light_grid_release(g);
  }
}

int main(void) {
  tg_env e;
  if (!TU_OK_IF(tg_env_create(&e, 128, 64, 0) ? AE_SUCCESS : AE_ERROR_INVALID_ARGUMENT))
    return tu_finish();
  test_config(&e);
  test_lookup(&e);
  test_learned(&e, 0);
  test_occluded(&e);
  test_estimators(&e);
  test_facing(&e);
  test_memory(&e);
  test_mis(&e, 0);
  tg_env_destroy(&e);
  tg_env ce;
  if (TU_OK_IF(tg_env_create(&ce, 128, 64, 1) ? AE_SUCCESS : AE_ERROR_INVALID_ARGUMENT))
  {
    test_learned(&ce, 1);
    test_mis(&ce, 1);
  }
  tg_env_destroy(&ce);
  return tu_finish();
}
