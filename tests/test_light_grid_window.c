/* Light grid unbiasedness on a scene with exact visibility: points on the
   floor (y = 0) of the box [-1, 1] x [0, 2] x [-1, 1] whose only opening is a
   rectangular window in the wall x = +1 (y in [0.6, 1.4], z in [-0.4, 0.4]).
   A ray from a floor point leaves the box through the window or not: an exact
   ray-rectangle test. The sun (elevation 0.5 rad towards +X) shines through
   the window onto part of the floor.

   For four floor points, the adaptive estimate of irradiance (integral of
   Y(L) V cos) with 200k samples must agree with a classical one of 1M
   samples within 3 sigma (combined standard error), and its per-sample
   variance must be lower than the classical one. Learning: the default
   per-tile estimator with pooling, fixed seeds. */
#include "test_util.h"
#include "testmaps.h"

#define CAP 1024

static int window_visible(const float p[3], const float d[3]) {
  if (!(d[0] > 0.0f))
    return 0;
  double t = (1.0 - (double)p[0]) / (double)d[0];
  double y = (double)p[1] + t * d[1], z = (double)p[2] + t * d[2];
  return y >= 0.6 && y <= 1.4 && z >= -0.4 && z <= 0.4;
}

static double radiance(const ae_envmap *map, const float d[3]) {
  float rgb[3];
  ae_envmap_eval(map, d, rgb);
  return tu_luminance(rgb);
}

typedef struct {
  double mean, var; /* estimate and per-sample variance */
} estimate;

static estimate irradiance(const ae_envmap *map, const ae_sampler *s, const ae_light_grid *g,
                           uint32_t cell, const float p[3], uint32_t n, uint64_t seed) {
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  double sum = 0.0, sum2 = 0.0;
  for (uint32_t i = 0; i < n; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample smp;
    ae_status st = g ? ae_light_grid_sample(g, cell, u, &smp) : ae_sampler_sample(s, u, &smp);
    if (st != AE_SUCCESS || !(smp.pdf > 0.0f))
      continue;
    double f = 0.0;
    if (smp.direction[1] > 0.0f && window_visible(p, smp.direction))
      f = radiance(map, smp.direction) * smp.direction[1] / smp.pdf;
    sum += f;
    sum2 += f * f;
  }
  estimate e;
  e.mean = sum / n;
  e.var = sum2 / n - e.mean * e.mean;
  return e;
}

int main(void) {
  const uint32_t W = 256, H = 128;
  float *pix = aet_make_sun_sky(W, H, 1e3, 0.5, TU_PI / 2, 0.05);
  ae_image_view view = {pix, W, H, 3, 0};
  ae_envmap *map = NULL;
  ae_sampler *sampler = NULL;
  ae_light_grid *grid = NULL;
  if (!TU_OK_IF(ae_envmap_create(&view, NULL, &map)) ||
      !TU_OK_IF(ae_sampler_create(map, NULL, &sampler)))
    return tu_finish();
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = 20;
  c.cells_y = 10;
  c.camera_position[1] = 1.5f;
  if (!TU_OK_IF(ae_light_grid_create(sampler, &c, &grid)))
    return tu_finish();

  /* Learning: 3000 random floor points, 512 rays each (default estimator). */
  static ae_learning_ray rays[CAP];
  static float values[CAP];
  aet_rng rng;
  aet_rng_seed(&rng, 2018);
  int ok = 1;
  for (uint32_t k = 0; k < 3000 && ok; ++k) {
    float p[3] = {2.0f * aet_rng_float(&rng) - 1.0f, 0.0f, 2.0f * aet_rng_float(&rng) - 1.0f};
    uint32_t cell = 0, n = 0;
    ok &= ae_light_grid_cell_of_point(grid, p, &cell) == AE_SUCCESS;
    ok &= ae_light_grid_learning_rays(grid, 0x5EED0000ull + k, rays, CAP, &n) == AE_SUCCESS;
    for (uint32_t i = 0; i < n; ++i) {
      const float *d = rays[i].direction;
      values[i] = window_visible(p, d) && d[1] > 0.0f ? d[1] : 0.0f;
    }
    ok &= ae_light_grid_report(grid, cell, rays, values, n) == AE_SUCCESS;
  }
  TU_CHECK(ok, "learning calls succeed");
  TU_OK(ae_light_grid_commit(grid));
  ae_light_grid_info info = {.struct_size = sizeof info};
  ae_light_grid_get_info(grid, &info);
  tu_info("learned: %u adaptive cells, %u no gain, %u few points, %u occluded, %llu rays",
          info.cells_adaptive, info.cells_no_gain, info.cells_few_points, info.cells_occluded,
          (unsigned long long)info.learning_rays);

  const float points[4][3] = {{-0.5f, 0, 0}, {0.5f, 0, 0.5f}, {-0.8f, 0, -0.7f}, {0.2f, 0, 0}};
  double log_ratio = 0.0;
  estimate refs[4];
  for (int i = 0; i < 4; ++i) {
    uint32_t cell = 0;
    ae_light_grid_cell_of_point(grid, points[i], &cell);
    ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
    ae_light_grid_get_cell_info(grid, cell, &ci);
    estimate ref = irradiance(map, sampler, NULL, 0, points[i], 1000000, 100 + i);
    refs[i] = ref;
    estimate ad = irradiance(map, sampler, grid, cell, points[i], 200000, 200 + i);
    double sigma = sqrt(ref.var / 1000000 + ad.var / 200000);
    double z = sigma > 0 ? fabs(ad.mean - ref.mean) / sigma : 0.0;
    tu_info("point %d cell %u (state %d): classical %.5f (var %.4g), adaptive %.5f (var %.4g), "
            "|z| %.2f, variance ratio %.2fx",
            i, cell, (int)ci.state, ref.mean, ref.var, ad.mean, ad.var, z,
            ad.var > 0 ? ref.var / ad.var : 0.0);
    TU_CHECK(ci.state == AE_CELL_ADAPTIVE, "point %d: its cell adapted (state %d)", i,
             (int)ci.state);
    TU_CHECK(z < 3.0, "point %d: adaptive within 3 sigma of classical (|z| = %.2f)", i, z);
    TU_CHECK(ad.var < ref.var, "point %d: adaptive variance %.4g < classical %.4g", i, ad.var,
             ref.var);
    log_ratio += log(ref.var / ad.var);
  }
  tu_info("geometric-mean variance ratio classical/adaptive: %.2fx", exp(log_ratio / 4));
  ae_light_grid_release(grid);

  /* MIS compensation: light samples from a compensated grid combined with
     cosine-weighted BSDF samples (balance heuristic, one of each per
     estimate) agree with the classical reference within 3 sigma. */
  c.mis_compensation = 1;
  grid = NULL;
  if (TU_OK_IF(ae_light_grid_create(sampler, &c, &grid))) {
    ae_light_grid_get_info(grid, &info);
    TU_CHECK(info.mis_compensated && !info.mis_skipped, "sun-sky map is compensated");
    aet_rng_seed(&rng, 2019);
    ok = 1;
    for (uint32_t k = 0; k < 3000 && ok; ++k) {
      float p[3] = {2.0f * aet_rng_float(&rng) - 1.0f, 0.0f, 2.0f * aet_rng_float(&rng) - 1.0f};
      uint32_t cell = 0, n = 0;
      ok &= ae_light_grid_cell_of_point(grid, p, &cell) == AE_SUCCESS;
      ok &= ae_light_grid_learning_rays(grid, 0x3EED0000ull + k, rays, CAP, &n) == AE_SUCCESS;
      for (uint32_t i = 0; i < n; ++i) {
        const float *d = rays[i].direction;
        values[i] = window_visible(p, d) && d[1] > 0.0f ? d[1] : 0.0f;
      }
      ok &= ae_light_grid_report(grid, cell, rays, values, n) == AE_SUCCESS;
    }
    TU_CHECK(ok, "compensated learning");
    TU_OK(ae_light_grid_commit(grid));
    for (int i = 0; i < 4; ++i) {
      uint32_t cell = 0;
      ae_light_grid_cell_of_point(grid, points[i], &cell);
      estimate ref = refs[i];
      aet_rng_seed(&rng, 300 + i);
      const uint32_t n = 200000;
      double sum = 0.0, sum2 = 0.0;
      for (uint32_t k = 0; k < n; ++k) {
        float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
        ae_sample smp;
        double f = 0.0;
        if (ae_light_grid_sample(grid, cell, u, &smp) == AE_SUCCESS && smp.pdf > 0.0f &&
            smp.direction[1] > 0.0f && window_visible(points[i], smp.direction)) {
          double pb = smp.direction[1] / TU_PI;
          f += radiance(map, smp.direction) * smp.direction[1] / (smp.pdf + pb);
        }
        double r1 = aet_rng_double(&rng), r2 = aet_rng_double(&rng);
        double sr = sqrt(r1);
        float d[3] = {(float)(sr * cos(2 * TU_PI * r2)), (float)sqrt(1.0 - r1),
                      (float)(sr * sin(2 * TU_PI * r2))};
        float pl = 0.0f;
        if (d[1] > 0.0f && window_visible(points[i], d) &&
            ae_light_grid_pdf(grid, cell, d, &pl) == AE_SUCCESS) {
          double pb = d[1] / TU_PI;
          f += radiance(map, d) * d[1] / (pl + pb);
        }
        sum += f;
        sum2 += f * f;
      }
      double mean = sum / n, var = sum2 / n - mean * mean;
      double sigma = sqrt(ref.var / 1000000 + var / n);
      double z = sigma > 0 ? fabs(mean - ref.mean) / sigma : 0.0;
      tu_info("MIS point %d: classical %.5f, compensated MIS %.5f (var %.4g), |z| %.2f", i,
              ref.mean, mean, var, z);
      TU_CHECK(z < 3.0, "MIS point %d within 3 sigma (|z| = %.2f)", i, z);
    }
    ae_light_grid_release(grid);
  }
  ae_sampler_release(sampler);
  ae_envmap_release(map);
  free(pix);
  return tu_finish();
}
