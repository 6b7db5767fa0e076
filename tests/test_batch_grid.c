/* Batch queries of the light grid: every ISA this CPU has against
   the single-sample light-grid calls, on several maps, tilings and grids
   (adaptive and classical cells mixed in every block, a last CDF block
   shorter than the others, rotated cameras and maps, MIS compensation, an
   uncommitted grid, a constant map), edge values of u, strided layouts,
   many threads.

   Cells, tiles, pixels and pdfs must be bit-identical; directions within
   batch.h's bound (1 float ulp per component, or 2^-44 absolute). Run with
   AE_ISA=scalar|avx2|avx512 to make that the default ISA (the ctest entries
   do); an ISA this CPU lacks gives exit code 77 (skip). */
#include "test_light_grid_common.h"

#include <adaptenv/batch.h>

#include <pthread.h>

static uint32_t ulp_distance(float a, float b) {
  int32_t ia, ib;
  memcpy(&ia, &a, 4);
  memcpy(&ib, &b, 4);
  if (ia < 0) ia = INT32_MIN - ia;
  if (ib < 0) ib = INT32_MIN - ib;
  int64_t d = (int64_t)ia - ib;
  return (uint32_t)(d < 0 ? -d : d);
}

static int dir_close(const float a[3], const float b[3], uint32_t *max_ulp) {
  int ok = 1;
  for (int k = 0; k < 3; ++k) {
    if (fabs((double)a[k] - (double)b[k]) <= 0x1p-44)
      continue;
    uint32_t u = ulp_distance(a[k], b[k]);
    if (u > *max_ulp) *max_ulp = u;
    if (u > 1) ok = 0;
  }
  return ok;
}

typedef struct {
  uint64_t samples, pdfs, cells;
  uint32_t max_ulp;
} stats;

/* u values and cells: the edges of u crossed with a few cells, then random. */
static void make_inputs(float *u0, float *u1, uint32_t *cells, size_t n, uint32_t num_cells,
                        uint64_t seed) {
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  const float edges[] = {0.0f, 1.0f, 0x1.fffffep-1f, 0x1p-24f, 0x1p-32f, 0.5f, 0x1.000002p-1f,
                         0x1.fffffep-2f, 0.25f, 0.75f, 1e-7f, 0x1.fffffcp-1f, 0.0625f};
  const size_t ne = sizeof edges / sizeof edges[0];
  size_t k = 0;
  for (size_t a = 0; a < ne && k < n; ++a)
    for (size_t b = 0; b < ne && k < n; ++b) {
      u0[k] = edges[a];
      u1[k] = edges[b];
      cells[k] = (uint32_t)((a * ne + b) * 7919u % num_cells);
      ++k;
    }
  for (uint32_t i = 0; i < 4096 && k < n; ++i, ++k) {
    u0[k] = (float)i / 4096.0f;
    u1[k] = (float)((i * 2654435761u) % 4096u) / 4096.0f;
    cells[k] = (uint32_t)(aet_rng_next_u64(&rng) % num_cells);
  }
  for (; k < n; ++k) {
    u0[k] = aet_rng_float(&rng);
    u1[k] = aet_rng_float(&rng);
    cells[k] = (uint32_t)(aet_rng_next_u64(&rng) % num_cells);
  }
}

static void check_isa(const char *label, const ae_light_grid *g, const ae_envmap *m, ae_isa isa,
                      const float *u0, const float *u1, const uint32_t *cells, size_t n,
                      stats *st) {
  ae_batch_options opt;
  ae_batch_options_init(&opt);
  opt.isa = isa;
  const char *in = ae_isa_name(isa);
  float *dir = (float *)malloc(n * 3 * sizeof(float));
  float *pdf = (float *)malloc(n * 2 * sizeof(float));
  uint32_t *tile = (uint32_t *)malloc(n * sizeof(uint32_t));
  uint32_t *px = (uint32_t *)malloc(n * sizeof(uint32_t)), *py = (uint32_t *)malloc(n * sizeof(uint32_t));
  float *pdf2 = (float *)malloc(n * sizeof(float));
  uint32_t *cell2 = (uint32_t *)malloc(n * 2 * sizeof(uint32_t));
  /* AoS directions, stride-2 pdfs, SoA tiles and pixels */
  ae_batch_uniforms U = {u0, u1, 1};
  ae_batch_samples O;
  memset(&O, 0, sizeof O);
  O.dir_x = dir;
  O.dir_y = dir + 1;
  O.dir_z = dir + 2;
  O.dir_stride = 3;
  O.pdf = pdf;
  O.stride = 2;
  TU_OK(ae_light_grid_sample_batch(g, n, cells, 1, &U, &O, &opt));
  ae_batch_samples O2;
  memset(&O2, 0, sizeof O2);
  O2.tile = tile;
  O2.pixel_x = px;
  O2.pixel_y = py;
  TU_OK(ae_light_grid_sample_batch(g, n, cells, 0, &U, &O2, &opt));
  uint64_t bad_idx = 0, bad_pdf = 0, bad_dir = 0, bad_pix = 0;
  for (size_t i = 0; i < n; ++i) {
    const float uu[2] = {u0[i], u1[i]};
    ae_sample ref;
    TU_OK(ae_light_grid_sample(g, cells[i], uu, &ref));
    const float *d = dir + 3 * i;
    if (tile[i] != ref.tile || px[i] != ref.pixel_x || py[i] != ref.pixel_y) {
      if (bad_idx++ < 5)
        printf("  %s %s: sample %zu cell %u u=(%a, %a): tile/pixel %u (%u, %u) vs %u (%u, %u)\n",
               label, in, i, cells[i], (double)u0[i], (double)u1[i], tile[i], px[i], py[i],
               ref.tile, ref.pixel_x, ref.pixel_y);
    }
    if (!tu_same_float(pdf[2 * i], ref.pdf) && bad_pdf++ < 5)
      printf("  %s %s: sample %zu cell %u pdf %a vs %a\n", label, in, i, cells[i],
             (double)pdf[2 * i], (double)ref.pdf);
    if (!dir_close(d, ref.direction, &st->max_ulp) && bad_dir++ < 5)
      printf("  %s %s: sample %zu dir (%a %a %a) vs (%a %a %a)\n", label, in, i, (double)d[0],
             (double)d[1], (double)d[2], (double)ref.direction[0], (double)ref.direction[1],
             (double)ref.direction[2]);
    uint32_t qx = 0, qy = 0;
    ae_envmap_direction_to_pixel(m, d, &qx, &qy);
    bad_pix += qx != px[i] || qy != py[i];
  }
  TU_CHECK(bad_idx == 0, "%s %s: %llu tile/pixel mismatches", label, in,
           (unsigned long long)bad_idx);
  TU_CHECK(bad_pdf == 0, "%s %s: %llu sample pdf mismatches", label, in,
           (unsigned long long)bad_pdf);
  TU_CHECK(bad_dir == 0, "%s %s: %llu directions beyond 1 ulp", label, in,
           (unsigned long long)bad_dir);
  TU_CHECK(bad_pix == 0, "%s %s: %llu directions outside their pixel", label, in,
           (unsigned long long)bad_pix);

  /* pdf: the sampled directions (packed triples), then random directions
     and axes in random cells (SoA, stride-2 cells) */
  ae_batch_directions D = {dir, dir + 1, dir + 2, 3};
  TU_OK(ae_light_grid_pdf_batch(g, n, cells, 1, &D, pdf2, 1, &opt));
  uint64_t bad = 0;
  for (size_t i = 0; i < n; ++i) {
    float r = -1.0f;
    TU_OK(ae_light_grid_pdf(g, cells[i], dir + 3 * i, &r));
    if (!tu_same_float(r, pdf2[i]) && bad++ < 5)
      printf("  %s %s: pdf of sampled dir %zu cell %u: %a vs %a\n", label, in, i, cells[i],
             (double)pdf2[i], (double)r);
  }
  aet_rng rng;
  aet_rng_seed(&rng, 99 + n);
  float *rx = pdf, *ry = pdf + n, *rz = dir; /* reuse buffers */
  size_t k = 0;
  const float ax[] = {0.0f, -0.0f, 1.0f, -1.0f, 1e-8f, -1e-8f, 0x1p-149f, 0.5f, -0.70710677f};
  const size_t na = sizeof ax / sizeof ax[0];
  for (size_t a = 0; a < na; ++a)
    for (size_t b = 0; b < na; ++b)
      for (size_t c = 0; c < na; ++c) {
        if (ax[a] == 0.0f && ax[b] == 0.0f && ax[c] == 0.0f)
          continue;
        rx[k] = ax[a];
        ry[k] = ax[b];
        rz[k] = ax[c];
        ++k;
      }
  for (; k < n; ++k) {
    double zz = 2.0 * aet_rng_double(&rng) - 1.0, ph = 2.0 * TU_PI * aet_rng_double(&rng);
    double r = sqrt(1.0 - zz * zz), scale = 0.25 + 4.0 * aet_rng_double(&rng);
    /* extreme lengths: the reciprocal estimates' range guard */
    static const double extreme[] = {3.3e38, 1.5e38, 0x1p60, 0x1p-60, 1e-30, 1e-38, 1e-42};
    if (k % 61 < 7)
      scale = extreme[k % 61];
    rx[k] = (float)(scale * r * cos(ph));
    ry[k] = (float)(scale * zz);
    rz[k] = (float)(scale * r * sin(ph));
  }
  for (size_t i = 0; i < n; ++i)
    cell2[2 * i] = cells[(i * 31) % n];
  ae_batch_directions D2 = {rx, ry, rz, 1};
  TU_OK(ae_light_grid_pdf_batch(g, n, cell2, 2, &D2, pdf2, 1, &opt));
  for (size_t i = 0; i < n; ++i) {
    float r = -1.0f;
    const float d[3] = {rx[i], ry[i], rz[i]};
    TU_OK(ae_light_grid_pdf(g, cell2[2 * i], d, &r));
    if (!tu_same_float(r, pdf2[i]) && bad++ < 5)
      printf("  %s %s: pdf of dir %zu (%a %a %a) cell %u: %a vs %a\n", label, in, i,
             (double)d[0], (double)d[1], (double)d[2], cell2[2 * i], (double)pdf2[i], (double)r);
  }
  /* packed directions and cells from an offset that is no multiple of a SIMD
     block, an odd count (a partial last block) and strided pdfs */
  if (n > 16) {
    const size_t off = 3, cnt = n - off - 6;
    float *p3 = (float *)malloc(sizeof(float) * 2 * cnt);
    TU_CHECK(p3 != NULL, "out of memory");
    if (!p3)
      return;
    ae_batch_directions D3 = {rx + off, ry + off, rz + off, 1};
    TU_OK(ae_light_grid_pdf_batch(g, cnt, cells + off, 1, &D3, p3, 2, &opt));
    for (size_t i = 0; i < cnt; ++i) {
      float r = -1.0f;
      const float d[3] = {rx[off + i], ry[off + i], rz[off + i]};
      TU_OK(ae_light_grid_pdf(g, cells[off + i], d, &r));
      if (!tu_same_float(r, p3[2 * i]) && bad++ < 5)
        printf("  %s %s: strided pdf of dir %zu cell %u: %a vs %a\n", label, in, off + i,
               cells[off + i], (double)p3[2 * i], (double)r);
    }
    free(p3);
  }
  TU_CHECK(bad == 0, "%s %s: %llu batch pdf mismatches", label, in, (unsigned long long)bad);

  /* cell lookup: the same arrays as camera-space directions, then as points
     (scaled, offset, the camera position itself among them) */
  TU_OK(ae_light_grid_cell_of_direction_batch(g, n, &D2, cell2, 2, &opt));
  uint64_t bad_cell = 0;
  for (size_t i = 0; i < n; ++i) {
    const float d[3] = {rx[i], ry[i], rz[i]};
    uint32_t c = 0;
    TU_OK(ae_light_grid_cell_of_direction(g, d, &c));
    if (c != cell2[2 * i] && bad_cell++ < 5)
      printf("  %s %s: cell of direction %zu (%a %a %a): %u vs %u\n", label, in, i, (double)d[0],
             (double)d[1], (double)d[2], cell2[2 * i], c);
  }
  ae_light_grid_info gi = {.struct_size = sizeof gi};
  ae_light_grid_get_info(g, &gi);
  (void)gi;
  for (size_t i = 0; i < n; ++i) {
    double s = i % 3 == 0 ? 1e3 : (i % 3 == 1 ? 1.0 : 1e-3);
    if (fabs(rx[i]) > 1e30f || fabs(ry[i]) > 1e30f || fabs(rz[i]) > 1e30f)
      s = 1.0; /* stay finite */
    rx[i] = (float)(rx[i] * s + 0.25);
    ry[i] = (float)(ry[i] * s - 1.5);
    rz[i] = (float)(rz[i] * s + 2.0);
  }
  rx[0] = 0.25f; ry[0] = -1.5f; rz[0] = 2.0f; /* see main: the camera of rotated grids */
  TU_OK(ae_light_grid_cell_of_point_batch(g, n, &D2, cell2, 1, &opt));
  for (size_t i = 0; i < n; ++i) {
    const float p[3] = {rx[i], ry[i], rz[i]};
    uint32_t c = 0;
    TU_OK(ae_light_grid_cell_of_point(g, p, &c));
    if (c != cell2[i] && bad_cell++ < 5)
      printf("  %s %s: cell of point %zu (%a %a %a): %u vs %u\n", label, in, i, (double)p[0],
             (double)p[1], (double)p[2], cell2[i], c);
  }
  TU_CHECK(bad_cell == 0, "%s %s: %llu cell lookup mismatches", label, in,
           (unsigned long long)bad_cell);
  st->samples += n;
  st->pdfs += 2 * n;
  st->cells += 2 * n;
  free(dir);
  free(pdf);
  free(tile);
  free(px);
  free(py);
  free(pdf2);
  free(cell2);
}

/* Many threads at once on one grid, mixed ISAs: the same answers. */
typedef struct {
  const ae_light_grid *g;
  const float *u0, *u1;
  const uint32_t *cells;
  size_t n;
  ae_isa isa;
  uint32_t *tile;
  float *pdf;
  int ok;
} thread_job;

static void *thread_main(void *arg) {
  thread_job *j = (thread_job *)arg;
  ae_batch_options opt;
  ae_batch_options_init(&opt);
  opt.isa = j->isa;
  j->ok = 1;
  for (size_t i = 0; i < j->n && j->ok; i += 777) {
    size_t c = j->n - i < 777 ? j->n - i : 777;
    ae_batch_uniforms u = {j->u0 + i, j->u1 + i, 1};
    ae_batch_samples o;
    memset(&o, 0, sizeof o);
    o.tile = j->tile + i;
    o.pdf = j->pdf + i;
    j->ok = ae_light_grid_sample_batch(j->g, c, j->cells + i, 1, &u, &o, &opt) == AE_SUCCESS;
  }
  return NULL;
}

static void check_threads(const ae_light_grid *g, const float *u0, const float *u1,
                          const uint32_t *cells, size_t n) {
  enum { T = 6 };
  uint32_t *tiles = (uint32_t *)malloc(sizeof(uint32_t) * n * T);
  float *pdfs = (float *)malloc(sizeof(float) * n * T);
  thread_job jobs[T];
  pthread_t tid[T];
  for (int t = 0; t < T; ++t) {
    ae_isa isa = (ae_isa)(1 + t % 3);
    if (!ae_isa_supported(isa))
      isa = AE_ISA_SCALAR;
    jobs[t] = (thread_job){g, u0, u1, cells, n, isa, tiles + (size_t)t * n, pdfs + (size_t)t * n, 0};
    pthread_create(&tid[t], NULL, thread_main, &jobs[t]);
  }
  for (int t = 0; t < T; ++t)
    pthread_join(tid[t], NULL);
  uint64_t bad = 0;
  for (int t = 0; t < T; ++t) {
    TU_CHECK(jobs[t].ok, "thread %d batch calls succeed", t);
    for (size_t i = 0; i < n; ++i)
      bad += tiles[(size_t)t * n + i] != tiles[i] ||
             !tu_same_float(pdfs[(size_t)t * n + i], pdfs[i]);
  }
  TU_CHECK(bad == 0, "%d threads on mixed ISAs agree (%llu differences)", T,
           (unsigned long long)bad);
  free(tiles);
  free(pdfs);
}

typedef struct {
  const char *label;
  uint32_t w, h;
  int map_kind;       /* 0 sun sky, 1 constant, 2 noise, 3 rotated sun sky */
  uint32_t tile_rows, tile_cols;
  uint32_t cells_x, cells_y;
  int rotated_camera, mis, commit;
  uint32_t learn_every; /* learn cells c with c % learn_every == 0 */
  size_t n;
} grid_case;

static void run_case(const grid_case *gc, stats *st, int threads) {
  float *px = NULL;
  if (gc->map_kind == 1)
    px = aet_make_constant(gc->w, gc->h, 0.5f);
  else if (gc->map_kind == 2)
    px = aet_make_noise(gc->w, gc->h, 9, 0.0f, 4.0f);
  else
    px = aet_make_sun_sky(gc->w, gc->h, 1e3, 0.6, 1.0, 0.05);
  ae_image_view v = {px, gc->w, gc->h, 3, 0};
  ae_envmap_options mo;
  ae_envmap_options_init(&mo);
  if (gc->map_kind == 3) {
    const float c = 0.8f, sn = 0.6f;
    const float rot[9] = {c, 0.0f, sn, sn * sn, c, -sn * c, -sn * c, sn, c * c};
    memcpy(mo.world_to_map, rot, sizeof rot);
  }
  ae_envmap *m = NULL;
  ae_sampler *s = NULL;
  ae_light_grid *g = NULL;
  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  sc.tile_rows = gc->tile_rows;
  sc.tile_cols = gc->tile_cols;
  if (!TU_OK_IF(ae_envmap_create(&v, &mo, &m)) || !TU_OK_IF(ae_sampler_create(m, &sc, &s)))
    goto done;
  ae_light_grid_config lc;
  ae_light_grid_config_init(&lc);
  lc.cells_x = gc->cells_x;
  lc.cells_y = gc->cells_y;
  lc.mis_compensation = gc->mis;
  lc.camera_position[0] = 0.25f;
  lc.camera_position[1] = -1.5f;
  lc.camera_position[2] = 2.0f;
  if (gc->rotated_camera) {
    const float c = 0.6f, sn = 0.8f; /* about z */
    const float r[9] = {c, -sn, 0.0f, sn, c, 0.0f, 0.0f, 0.0f, 1.0f};
    memcpy(lc.world_to_camera, r, sizeof r);
  }
  if (!TU_OK_IF(ae_light_grid_create(s, &lc, &g)))
    goto done;
  ae_light_grid_info info = {.struct_size = sizeof info};
  ae_light_grid_get_info(g, &info);
  if (gc->commit) {
    uint32_t cap = info.rays_per_point;
    ae_learning_ray *rays = (ae_learning_ray *)malloc(sizeof *rays * cap);
    float *vals = (float *)malloc(sizeof(float) * cap);
    for (uint32_t c = 0; c < info.num_cells; c += gc->learn_every)
      TU_CHECK(tg_learn_cell(g, c, 3, 1.0f, 11, rays, vals, cap), "learn cell %u", c);
    TU_OK(ae_light_grid_commit(g));
    free(rays);
    free(vals);
    ae_light_grid_get_info(g, &info);
  }
  tu_info("%s: %u tiles, %u of %u cells adaptive", gc->label, info.num_tiles,
          info.cells_adaptive, info.num_cells);
  {
    size_t n = gc->n;
    float *u0 = (float *)malloc(n * sizeof(float)), *u1 = (float *)malloc(n * sizeof(float));
    uint32_t *cells = (uint32_t *)malloc(n * sizeof(uint32_t));
    make_inputs(u0, u1, cells, n, info.num_cells, 7 + n);
    /* bias half the cells towards adaptive ones so that blocks mix them */
    for (size_t i = 1; i < n; i += 2)
      cells[i] = (cells[i] / gc->learn_every) * gc->learn_every;
    check_isa(gc->label, g, m, AE_ISA_AUTO, u0, u1, cells, n, st);
    for (int isa = AE_ISA_SCALAR; isa <= AE_ISA_AVX512; ++isa)
      if (ae_isa_supported((ae_isa)isa) && (ae_isa)isa != ae_batch_isa())
        check_isa(gc->label, g, m, (ae_isa)isa, u0, u1, cells, n / 4, st);
    if (threads)
      check_threads(g, u0, u1, cells, n / 4);
    free(u0);
    free(u1);
    free(cells);
  }
done:
  ae_light_grid_release(g);
  ae_sampler_release(s);
  ae_envmap_release(m);
  free(px);
}

static void check_errors(void) {
  tg_env e;
  TU_CHECK(tg_env_create(&e, 128, 64, 0), "env");
  ae_light_grid *g = NULL;
  TU_OK(ae_light_grid_create(e.sampler, NULL, &g));
  float u0[3] = {0.1f, 0.2f, 0.3f}, u1[3] = {0.1f, 0.2f, 0.3f}, pdf[3] = {-1, -1, -1};
  uint32_t cells[3] = {0, 1, 5000}, outc[3] = {7, 7, 7};
  ae_batch_uniforms U = {u0, u1, 1};
  ae_batch_samples O;
  memset(&O, 0, sizeof O);
  O.pdf = pdf;
  TU_STATUS(ae_light_grid_sample_batch(g, 3, cells, 1, &U, &O, NULL), AE_ERROR_OUT_OF_RANGE);
  TU_CHECK(pdf[0] == -1.0f, "nothing written on failure");
  TU_OK(ae_light_grid_sample_batch(g, 2, cells, 1, &U, &O, NULL));
  TU_OK(ae_light_grid_sample_batch(g, 0, NULL, 1, &U, &O, NULL));
  TU_STATUS(ae_light_grid_sample_batch(g, 2, NULL, 1, &U, &O, NULL), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_sample_batch(NULL, 2, cells, 1, &U, &O, NULL),
            AE_ERROR_INVALID_ARGUMENT);
  u0[1] = NAN;
  TU_STATUS(ae_light_grid_sample_batch(g, 2, cells, 1, &U, &O, NULL), AE_ERROR_OUT_OF_RANGE);
  float zx[2] = {0.0f, 1.0f}, zy[2] = {0.0f, 0.0f}, zz[2] = {0.0f, INFINITY};
  ae_batch_directions D = {zx, zy, zz, 1};
  TU_STATUS(ae_light_grid_pdf_batch(g, 1, cells, 1, &D, pdf, 1, NULL), AE_ERROR_INVALID_ARGUMENT);
  TU_STATUS(ae_light_grid_cell_of_direction_batch(g, 1, &D, outc, 1, NULL),
            AE_ERROR_INVALID_ARGUMENT);
  TU_OK(ae_light_grid_cell_of_point_batch(g, 1, &D, outc, 1, NULL)); /* the camera position */
  D.x = zx + 1; D.y = zy + 1; D.z = zz + 1;
  TU_STATUS(ae_light_grid_cell_of_point_batch(g, 1, &D, outc, 1, NULL), AE_ERROR_INVALID_ARGUMENT);
  TU_CHECK(outc[1] == 7, "nothing written on failure");
  ae_batch_options opt;
  ae_batch_options_init(&opt);
  opt.isa = (ae_isa)42;
  TU_STATUS(ae_light_grid_cell_of_point_batch(g, 1, &D, outc, 1, &opt), AE_ERROR_INVALID_ARGUMENT);
  for (int isa = AE_ISA_AVX2; isa <= AE_ISA_AVX512; ++isa)
    if (!ae_isa_supported((ae_isa)isa)) {
      ae_batch_options_init(&opt);
      opt.isa = (ae_isa)isa;
      TU_STATUS(ae_light_grid_sample_batch(g, 1, cells, 1, &U, &O, &opt), AE_ERROR_UNSUPPORTED);
    }
  ae_light_grid_release(g);
  tg_env_destroy(&e);
}

int main(void) {
  const char *env = getenv("AE_ISA");
  if (env && (!strcmp(env, "scalar") || !strcmp(env, "avx2") || !strcmp(env, "avx512"))) {
    ae_isa want = !strcmp(env, "avx512") ? AE_ISA_AVX512
                  : !strcmp(env, "avx2") ? AE_ISA_AVX2
                                         : AE_ISA_SCALAR;
    if (!ae_isa_supported(want)) {
      printf("SKIP: AE_ISA=%s but this CPU cannot run %s\n", env, ae_isa_name(want));
      return 77;
    }
    TU_CHECK(ae_batch_isa() == want, "AE_ISA=%s selects %s", env, ae_isa_name(ae_batch_isa()));
  }
  tu_info("default ISA: %s", ae_isa_name(ae_batch_isa()));
  stats st;
  memset(&st, 0, sizeof st);
  check_errors();
  const grid_case cases[] = {
      {"sunsky 2048x1024 16x32, 20x10 cells", 2048, 1024, 0, 0, 0, 20, 10, 0, 0, 1, 2, 1u << 19},
      {"noise 1001x503 7x13, 100x50 cells, rotated camera", 1001, 503, 2, 7, 13, 100, 50, 1, 0, 1,
       3, 1u << 18},
      {"rotated sunsky 1500x750 5x11, 8x4 cells, MIS", 1500, 750, 3, 5, 11, 8, 4, 1, 1, 1, 1,
       1u << 17},
      {"sunsky 640x320 16x32, 1x1 cell", 640, 320, 0, 16, 32, 1, 1, 0, 0, 1, 1, 1u << 16},
      {"noise 300x150 1x1 tile, 6x3 cells", 300, 150, 2, 1, 1, 6, 3, 0, 0, 1, 2, 1u << 16},
      {"sunsky 512x256 uncommitted", 512, 256, 0, 0, 0, 100, 50, 0, 0, 0, 1, 1u << 16},
      {"constant 300x150, 10x5 cells", 300, 150, 1, 0, 0, 10, 5, 1, 0, 1, 2, 1u << 15},
      /* over 256 blocks of tiles: the grid keeps no search hints (guide,
         cell totals), and every path reads the layouts alone */
      {"noise 1024x512 64x80 (5120 tiles), 6x3 cells", 1024, 512, 2, 64, 80, 6, 3, 0, 0, 1, 2,
       1u << 15},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i)
    run_case(&cases[i], &st, i == 0);
  tu_info("%llu samples, %llu pdfs, %llu cell lookups compared; largest direction difference %u ulp",
          (unsigned long long)st.samples, (unsigned long long)st.pdfs,
          (unsigned long long)st.cells, st.max_ulp);
  return tu_finish();
}
