/* Batch sampling and pdf: every ISA this CPU has against the
   scalar single-sample API, on several maps and tile grids, millions of
   samples, edge values of u, strided and SoA layouts, zero-energy tiles,
   rotated and constant maps.

   Tiles, pixels and pdfs must be bit-identical; directions within batch.h's
   bound (1 float ulp per component, or 2^-44 absolute) and inside the pixel
   returned. Run with AE_ISA=scalar|avx2|avx512 to make that the default ISA
   (the ctest entries do); an ISA this CPU lacks gives exit code 77 (skip). */
#include "test_util.h"
#include "testmaps.h"

#include <adaptenv/batch.h>

#include <pthread.h>
#include <stddef.h>

#define N_RANDOM (1u << 20)

static ae_envmap *make_map(float *rgb, uint32_t w, uint32_t h, const float *rot) {
  ae_image_view view;
  memset(&view, 0, sizeof view);
  view.pixels = rgb;
  view.width = w;
  view.height = h;
  view.channels = 3;
  ae_envmap_options opt;
  ae_envmap_options_init(&opt);
  if (rot)
    memcpy(opt.world_to_map, rot, sizeof opt.world_to_map);
  ae_envmap *m = NULL;
  TU_OK(ae_envmap_create(&view, &opt, &m));
  free(rgb);
  return m;
}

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
    uint32_t u = ulp_distance(a[k], b[k]);
    if (fabs((double)a[k] - (double)b[k]) <= 0x1p-44)
      continue;
    if (u > *max_ulp) *max_ulp = u;
    if (u > 1) ok = 0;
  }
  return ok;
}

/* u values: random, then the edges. */
static size_t make_uniforms(float *u0, float *u1, size_t n, uint64_t seed) {
  aet_rng rng;
  aet_rng_seed(&rng, seed);
  const float edges[] = {0.0f, 1.0f, 0x1.fffffep-1f, 0x1p-24f, 0x1p-32f, 1e-30f, 0.5f,
                         0x1.000002p-1f, 0x1.fffffep-2f, 0.25f, 0.75f, 1e-7f, 0x1.fffffcp-1f};
  const size_t ne = sizeof edges / sizeof edges[0];
  size_t k = 0;
  for (size_t a = 0; a < ne; ++a)
    for (size_t b = 0; b < ne; ++b) {
      u0[k] = edges[a];
      u1[k] = edges[b];
      ++k;
    }
  /* exact grid of k / 2^12 (lands on many CDF boundaries of small grids) */
  for (uint32_t i = 0; i < 4096 && k < n; ++i) {
    u0[k] = (float)i / 4096.0f;
    u1[k] = (float)((i * 2654435761u) % 4096u) / 4096.0f;
    ++k;
  }
  for (; k < n; ++k) {
    u0[k] = aet_rng_float(&rng);
    u1[k] = aet_rng_float(&rng);
  }
  return k;
}

typedef struct {
  uint64_t samples, pdfs, unsafe_dirs;
  uint32_t max_ulp;
} stats;

static void check_isa(const char *label, ae_sampler *s, const ae_envmap *m, ae_isa isa,
                      const float *u0, const float *u1, size_t n, stats *st) {
  ae_batch_options opt;
  ae_batch_options_init(&opt);
  opt.isa = isa;
  /* SoA outputs for the first half, interleaved / strided for the second. */
  float *dx = (float *)malloc(n * 3 * sizeof(float));
  float *pdf = (float *)malloc(n * 2 * sizeof(float));
  uint32_t *tile = (uint32_t *)malloc(n * 2 * sizeof(uint32_t));
  uint32_t *pxy = (uint32_t *)malloc(n * 4 * sizeof(uint32_t));
  float *pdf2 = (float *)malloc(n * sizeof(float));
  size_t h = n / 2;
  ae_batch_uniforms U = {u0, u1, 1};
  ae_batch_samples O;
  memset(&O, 0, sizeof O);
  O.dir_x = dx;
  O.dir_y = dx + n;
  O.dir_z = dx + 2 * n;
  O.dir_stride = 1;
  O.pdf = pdf;
  O.tile = tile;
  O.pixel_x = pxy;
  O.pixel_y = pxy + n;
  O.stride = 1;
  TU_OK(ae_sampler_sample_batch(s, h, &U, &O, &opt));
  /* second half: AoS direction triples, stride-2 scalars */
  float *aos = (float *)malloc((n - h) * 3 * sizeof(float));
  ae_batch_uniforms U2 = {u0 + h, u1 + h, 1};
  ae_batch_samples O2;
  memset(&O2, 0, sizeof O2);
  O2.dir_x = aos;
  O2.dir_y = aos + 1;
  O2.dir_z = aos + 2;
  O2.dir_stride = 3;
  O2.pdf = pdf + 2 * h;
  O2.tile = tile + 2 * h;
  O2.pixel_x = pxy + 2 * n;
  O2.pixel_y = pxy + 2 * n + 1;
  O2.stride = 2;
  TU_OK(ae_sampler_sample_batch(s, n - h, &U2, &O2, &opt));

  uint64_t bad_idx = 0, bad_pdf = 0, bad_dir = 0, bad_pix = 0;
  float *dirs = (float *)malloc(n * 3 * sizeof(float));
  for (size_t i = 0; i < n; ++i) {
    float uu[2] = {u0[i], u1[i]};
    ae_sample ref;
    ae_sampler_sample(s, uu, &ref);
    float d[3];
    float p;
    uint32_t t, x, y;
    if (i < h) {
      d[0] = dx[i]; d[1] = dx[n + i]; d[2] = dx[2 * n + i];
      p = pdf[i]; t = tile[i]; x = pxy[i]; y = pxy[n + i];
    } else {
      size_t j = i - h;
      d[0] = aos[3 * j]; d[1] = aos[3 * j + 1]; d[2] = aos[3 * j + 2];
      p = pdf[2 * h + 2 * j]; t = tile[2 * h + 2 * j];
      x = pxy[2 * n + 2 * j]; y = pxy[2 * n + 2 * j + 1];
    }
    memcpy(dirs + 3 * i, d, sizeof d);
    if (t != ref.tile || x != ref.pixel_x || y != ref.pixel_y) {
      if (bad_idx++ < 5)
        printf("  %s %s: sample %zu u=(%a, %a): tile/pixel %u (%u, %u) vs scalar %u (%u, %u)\n",
               label, ae_isa_name(isa), i, (double)u0[i], (double)u1[i], t, x, y, ref.tile,
               ref.pixel_x, ref.pixel_y);
    }
    if (!tu_same_float(p, ref.pdf)) {
      if (bad_pdf++ < 5)
        printf("  %s %s: sample %zu pdf %a vs %a\n", label, ae_isa_name(isa), i, (double)p,
               (double)ref.pdf);
    }
    if (!dir_close(d, ref.direction, &st->max_ulp)) {
      if (bad_dir++ < 5)
        printf("  %s %s: sample %zu dir (%a %a %a) vs (%a %a %a)\n", label, ae_isa_name(isa), i,
               (double)d[0], (double)d[1], (double)d[2], (double)ref.direction[0],
               (double)ref.direction[1], (double)ref.direction[2]);
    }
    uint32_t qx = 0, qy = 0;
    ae_envmap_direction_to_pixel(m, d, &qx, &qy);
    if (qx != x || qy != y)
      ++bad_pix;
  }
  TU_CHECK(bad_idx == 0, "%s %s: %llu tile/pixel mismatches", label, ae_isa_name(isa),
           (unsigned long long)bad_idx);
  TU_CHECK(bad_pdf == 0, "%s %s: %llu pdf mismatches", label, ae_isa_name(isa),
           (unsigned long long)bad_pdf);
  TU_CHECK(bad_dir == 0, "%s %s: %llu directions beyond 1 ulp", label, ae_isa_name(isa),
           (unsigned long long)bad_dir);
  TU_CHECK(bad_pix == 0, "%s %s: %llu directions outside their pixel", label, ae_isa_name(isa),
           (unsigned long long)bad_pix);

  /* pdf batch: sampled directions (packed triples), then random and axis
     directions (SoA) */
  ae_batch_directions D = {dirs, dirs + 1, dirs + 2, 3};
  TU_OK(ae_sampler_pdf_batch(s, n, &D, pdf2, 1, &opt));
  uint64_t bad = 0;
  for (size_t i = 0; i < n; ++i) {
    float r = 0.0f;
    ae_sampler_pdf(s, dirs + 3 * i, &r);
    if (!tu_same_float(r, pdf2[i]) && bad++ < 5)
      printf("  %s %s: pdf of sampled dir %zu: %a vs scalar %a\n", label, ae_isa_name(isa), i,
             (double)pdf2[i], (double)r);
  }
  /* random directions, plus axes, seam, poles and their float neighbours */
  aet_rng rng;
  aet_rng_seed(&rng, 1234);
  float *rx = dx, *ry = dx + n, *rz = dx + 2 * n;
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
  ae_batch_directions D2 = {rx, ry, rz, 1};
  TU_OK(ae_sampler_pdf_batch(s, n, &D2, pdf2, 1, &opt));
  for (size_t i = 0; i < n; ++i) {
    float r = 0.0f;
    const float d[3] = {rx[i], ry[i], rz[i]};
    ae_sampler_pdf(s, d, &r);
    if (!tu_same_float(r, pdf2[i]) && bad++ < 5)
      printf("  %s %s: pdf of dir %zu (%a %a %a): %a vs scalar %a\n", label, ae_isa_name(isa),
             i, (double)d[0], (double)d[1], (double)d[2], (double)pdf2[i], (double)r);
  }
  /* the same directions from an offset that is no multiple of a SIMD block,
     an odd count (a partial last block) and strided pdfs */
  if (n > 16) {
    const size_t off = 5, cnt = n - off - 6;
    float *p3 = (float *)malloc(sizeof(float) * 3 * cnt);
    TU_CHECK(p3 != NULL, "out of memory");
    if (!p3)
      return;
    ae_batch_directions D3 = {rx + off, ry + off, rz + off, 1};
    TU_OK(ae_sampler_pdf_batch(s, cnt, &D3, p3, 3, &opt));
    for (size_t i = 0; i < cnt; ++i)
      if (!tu_same_float(p3[3 * i], pdf2[off + i]) && bad++ < 5)
        printf("  %s %s: strided pdf %zu: %a vs %a\n", label, ae_isa_name(isa), off + i,
               (double)p3[3 * i], (double)pdf2[off + i]);
    free(p3);
  }
  TU_CHECK(bad == 0, "%s %s: %llu batch pdf mismatches", label, ae_isa_name(isa),
           (unsigned long long)bad);
  st->samples += n;
  st->pdfs += 2 * n;
  free(dx);
  free(pdf);
  free(tile);
  free(pxy);
  free(pdf2);
  free(aos);
  free(dirs);
}

static void check_map(const char *label, ae_envmap *m, uint32_t rows, uint32_t cols, size_t n,
                      stats *st) {
  ae_sampler_config cfg;
  ae_sampler_config_init(&cfg);
  cfg.tile_rows = rows;
  cfg.tile_cols = cols;
  ae_sampler *s = NULL;
  if (!TU_OK_IF(ae_sampler_create(m, &cfg, &s)))
    return;
  float *u0 = (float *)malloc(n * sizeof(float)), *u1 = (float *)malloc(n * sizeof(float));
  n = make_uniforms(u0, u1, n, 77 + n + rows);
  /* the default ISA (AE_ISA), then every other one this CPU has */
  check_isa(label, s, m, AE_ISA_AUTO, u0, u1, n, st);
  for (int isa = AE_ISA_SCALAR; isa <= AE_ISA_AVX512; ++isa)
    if (ae_isa_supported((ae_isa)isa) && (ae_isa)isa != ae_batch_isa())
      check_isa(label, s, m, (ae_isa)isa, u0, u1, n / 8, st);
  free(u0);
  free(u1);
  ae_sampler_release(s);
}

/* Tables built by every ISA's SAT loops must be the scalar build's, integer
   for integer: tile units, energies, every pixel's units. */
static void check_tables(const char *label, const ae_envmap *m, uint32_t rows, uint32_t cols) {
  ae_sampler_config cfg;
  ae_sampler_config_init(&cfg);
  cfg.tile_rows = rows;
  cfg.tile_cols = cols;
  ae_sampler *ref = NULL;
  cfg.isa = AE_ISA_SCALAR;
  if (!TU_OK_IF(ae_sampler_create(m, &cfg, &ref)))
    return;
  ae_envmap_info mi;
  ae_envmap_get_info(m, &mi);
  ae_sampler_info si;
  ae_sampler_get_info(ref, &si);
  for (int isa = AE_ISA_AVX2; isa <= AE_ISA_AVX512; ++isa) {
    if (!ae_isa_supported((ae_isa)isa))
      continue;
    ae_sampler *s = NULL;
    cfg.isa = (ae_isa)isa;
    if (!TU_OK_IF(ae_sampler_create(m, &cfg, &s)))
      continue;
    uint64_t bad_tiles = 0, bad_px = 0, px = 0;
    for (uint32_t t = 0; t < si.tile_rows * si.tile_cols; ++t) {
      ae_tile_info a, b;
      ae_sampler_get_tile_info(ref, t, &a);
      ae_sampler_get_tile_info(s, t, &b);
      if (a.units != b.units || memcmp(&a.energy, &b.energy, sizeof a.energy) ||
          memcmp(&a.probability, &b.probability, sizeof a.probability))
        ++bad_tiles;
      if (a.units == 0 || si.table_skipped)
        continue;
      for (uint32_t y = a.rect.y0; y < a.rect.y1; ++y)
        for (uint32_t x = a.rect.x0; x < a.rect.x1; ++x) {
          ae_rect r = {x, y, x + 1, y + 1};
          uint64_t ua = 0, ub = 0;
          ae_sampler_tile_rect_units(ref, t, &r, &ua);
          ae_sampler_tile_rect_units(s, t, &r, &ub);
          bad_px += ua != ub;
          ++px;
        }
    }
    TU_CHECK(bad_tiles == 0 && bad_px == 0,
             "%s: %s build differs from scalar in %llu tiles and %llu of %llu pixels", label,
             ae_isa_name((ae_isa)isa), (unsigned long long)bad_tiles,
             (unsigned long long)bad_px, (unsigned long long)px);
    ae_sampler_release(s);
  }
  ae_sampler_release(ref);
}

/* Many threads at once on one sampler, every ISA: the same answers. */
typedef struct {
  const ae_sampler *s;
  const float *u0, *u1;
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
  ae_batch_samples o;
  memset(&o, 0, sizeof o);
  o.tile = j->tile;
  o.pdf = j->pdf;
  j->ok = 1;
  for (size_t i = 0; i < j->n && j->ok; i += 1000) {
    size_t c = j->n - i < 1000 ? j->n - i : 1000;
    ae_batch_uniforms u = {j->u0 + i, j->u1 + i, 1};
    ae_batch_samples oo = o;
    oo.tile = j->tile + i;
    oo.pdf = j->pdf + i;
    j->ok = ae_sampler_sample_batch(j->s, c, &u, &oo, &opt) == AE_SUCCESS;
  }
  return NULL;
}

static void check_threads(const ae_envmap *m) {
  enum { T = 6 };
  const size_t n = 100000;
  ae_sampler *s = NULL;
  if (!TU_OK_IF(ae_sampler_create(m, NULL, &s)))
    return;
  float *u0 = (float *)malloc(n * sizeof(float)), *u1 = (float *)malloc(n * sizeof(float));
  make_uniforms(u0, u1, n, 4242);
  uint32_t *tiles = (uint32_t *)malloc(sizeof(uint32_t) * n * T);
  float *pdfs = (float *)malloc(sizeof(float) * n * T);
  thread_job jobs[T];
  pthread_t tid[T];
  for (int t = 0; t < T; ++t) {
    ae_isa isa = (ae_isa)(1 + t % 3);
    if (!ae_isa_supported(isa))
      isa = AE_ISA_SCALAR;
    jobs[t] = (thread_job){s, u0, u1, n, isa, tiles + (size_t)t * n, pdfs + (size_t)t * n, 0};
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
  free(u0);
  free(u1);
  free(tiles);
  free(pdfs);
  ae_sampler_release(s);
}

static void check_errors(void) {
  float *rgb = aet_make_sky(64, 32);
  ae_envmap *m = make_map(rgb, 64, 32, NULL);
  ae_sampler *s = NULL;
  TU_OK(ae_sampler_create(m, NULL, &s));
  float u0[4] = {0.1f, 0.2f, 1.5f, 0.3f}, u1[4] = {0.1f, 0.2f, 0.3f, 0.4f};
  float pdf[4] = {-1, -1, -1, -1};
  ae_batch_uniforms U = {u0, u1, 1};
  ae_batch_samples O;
  memset(&O, 0, sizeof O);
  O.pdf = pdf;
  TU_STATUS(ae_sampler_sample_batch(s, 4, &U, &O, NULL), AE_ERROR_OUT_OF_RANGE);
  TU_CHECK(pdf[0] == -1.0f, "nothing written on failure");
  u0[2] = NAN;
  TU_STATUS(ae_sampler_sample_batch(s, 4, &U, &O, NULL), AE_ERROR_OUT_OF_RANGE);
  TU_OK(ae_sampler_sample_batch(s, 2, &U, &O, NULL));
  TU_OK(ae_sampler_sample_batch(s, 0, &U, &O, NULL));
  TU_STATUS(ae_sampler_sample_batch(NULL, 2, &U, &O, NULL), AE_ERROR_INVALID_ARGUMENT);
  O.dir_x = pdf;
  TU_STATUS(ae_sampler_sample_batch(s, 2, &U, &O, NULL), AE_ERROR_INVALID_ARGUMENT);
  float zx[2] = {0.0f, 1.0f}, zy[2] = {0.0f, 0.0f}, zz[2] = {0.0f, INFINITY};
  ae_batch_directions D = {zx, zy, zz, 1};
  TU_STATUS(ae_sampler_pdf_batch(s, 1, &D, pdf, 1, NULL), AE_ERROR_INVALID_ARGUMENT);
  D.x = zx + 1; D.y = zy + 1; D.z = zz + 1;
  TU_STATUS(ae_sampler_pdf_batch(s, 1, &D, pdf, 1, NULL), AE_ERROR_INVALID_ARGUMENT);
  /* one bad direction among 37 (vector blocks and a scalar tail), at every
     position, in separate arrays, xyz triples and 7-float records, on every ISA: the
     error names it and nothing is written */
  {
    enum { N = 37 };
    static const float bad_x[][3] = {{NAN, 0.0f, 1.0f},      {0.0f, INFINITY, 1.0f},
                                     {0.5f, 0.5f, -INFINITY}, {0.0f, 0.0f, 0.0f},
                                     {-0.0f, 0.0f, -0.0f},    {0.0f, -NAN, 0.0f}};
    float aos[3 * N], soa[3 * N], rec[7 * N], out[N];
    for (int isa = AE_ISA_SCALAR; isa <= AE_ISA_AVX512; ++isa) {
      if (!ae_isa_supported((ae_isa)isa))
        continue;
      ae_batch_options o;
      ae_batch_options_init(&o);
      o.isa = (ae_isa)isa;
      for (size_t b = 0; b < sizeof bad_x / sizeof bad_x[0]; ++b)
        for (int at = 0; at < N; ++at)
          for (int layout = 0; layout < 3; ++layout) {
            for (int i = 0; i < N; ++i)
              for (int c = 0; c < 3; ++c) {
                const float v = i == at ? bad_x[b][c] : (c == 1 ? 0.6f : (c ? 0.8f : 1e-30f));
                aos[3 * i + c] = v;
                soa[c * N + i] = v;
                rec[7 * i + c] = v;
              }
            for (int i = 0; i < N; ++i)
              out[i] = -1.0f;
            const ae_batch_directions d =
                layout == 0   ? (ae_batch_directions){soa, soa + N, soa + 2 * N, 1}
                : layout == 1 ? (ae_batch_directions){aos, aos + 1, aos + 2, 3}
                              : (ae_batch_directions){rec, rec + 1, rec + 2, 7};
            TU_STATUS(ae_sampler_pdf_batch(s, N, &d, out, 1, &o), AE_ERROR_INVALID_ARGUMENT);
            char want[32];
            snprintf(want, sizeof want, "direction %d ", at);
            TU_CHECK(strstr(ae_last_error_message(), want) != NULL, "%s: message names %s: %s",
                     ae_isa_name((ae_isa)isa), want, ae_last_error_message());
            int written = 0;
            for (int i = 0; i < N; ++i)
              written |= out[i] != -1.0f;
            TU_CHECK(!written, "%s: nothing written on failure", ae_isa_name((ae_isa)isa));
          }
    }
  }
  ae_sampler *bad = NULL;
  ae_sampler_config bad_cfg;
  ae_sampler_config_init(&bad_cfg);
  bad_cfg.isa = (ae_isa)42;
  TU_STATUS(ae_sampler_create(m, &bad_cfg, &bad), AE_ERROR_INVALID_ARGUMENT);
  for (int isa = AE_ISA_AVX2; isa <= AE_ISA_AVX512; ++isa) {
    bad_cfg.isa = (ae_isa)isa;
    if (!ae_isa_supported((ae_isa)isa))
      TU_STATUS(ae_sampler_create(m, &bad_cfg, &bad), AE_ERROR_UNSUPPORTED);
  }
  /* A caller built before the isa field passes the shorter struct: AUTO. */
  {
    unsigned char old[sizeof(ae_sampler_config)];
    bad_cfg.isa = (ae_isa)42; /* beyond the old size: must not be read */
    bad_cfg.struct_size = offsetof(ae_sampler_config, isa);
    memcpy(old, &bad_cfg, sizeof old);
    ae_sampler *s_old = NULL;
    TU_OK(ae_sampler_create(m, (const ae_sampler_config *)(const void *)old, &s_old));
    ae_sampler_release(s_old);
  }
  TU_CHECK(bad == NULL, "no sampler on failure");
  ae_batch_options opt;
  ae_batch_options_init(&opt);
  opt.isa = (ae_isa)42;
  O.dir_x = NULL;
  TU_STATUS(ae_sampler_sample_batch(s, 2, &U, &O, &opt), AE_ERROR_INVALID_ARGUMENT);
  opt.struct_size = 3;
  opt.isa = AE_ISA_AUTO;
  TU_STATUS(ae_sampler_sample_batch(s, 2, &U, &O, &opt), AE_ERROR_INVALID_ARGUMENT);
  for (int isa = AE_ISA_AVX2; isa <= AE_ISA_AVX512; ++isa)
    if (!ae_isa_supported((ae_isa)isa)) {
      ae_batch_options_init(&opt);
      opt.isa = (ae_isa)isa;
      TU_STATUS(ae_sampler_sample_batch(s, 2, &U, &O, &opt), AE_ERROR_UNSUPPORTED);
    }
  TU_CHECK(!strcmp(ae_isa_name(AE_ISA_AVX2), "avx2"), "isa name");
  ae_sampler_release(s);
  ae_envmap_release(m);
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
  } else if (env && *env) {
    tu_info("AE_ISA=%s is not an ISA name: the library chooses by itself", env);
  }
  tu_info("default ISA: %s (avx2 %s, avx512 %s)", ae_isa_name(ae_batch_isa()),
          ae_isa_supported(AE_ISA_AVX2) ? "yes" : "no",
          ae_isa_supported(AE_ISA_AVX512) ? "yes" : "no");
  stats st;
  memset(&st, 0, sizeof st);
  check_errors();
  {
    ae_envmap *m = make_map(aet_make_sun_sky(2048, 1024, 1e5, 0.5, 1.0, 0.0), 2048, 1024, NULL);
    check_threads(m);
    check_tables("sunsky 2048x1024 16x32", m, 0, 0);
    check_tables("sunsky 2048x1024 5x11", m, 5, 11);
    /* tiles of 2^19 pixels, larger than the L2 */
    check_tables("sunsky 2048x1024 2x2", m, 2, 2);
    check_map("sunsky 2048x1024 16x32", m, 0, 0, N_RANDOM, &st);
    check_map("sunsky 2048x1024 8x16", m, 8, 16, N_RANDOM / 4, &st);
    ae_envmap_release(m);
  }
  {
    ae_envmap *m = make_map(aet_make_noise(1001, 503, 9, 0.0f, 4.0f), 1001, 503, NULL);
    check_tables("noise 1001x503 7x13", m, 7, 13);
    check_tables("noise 1001x503 1x1", m, 1, 1);
    check_map("noise 1001x503 7x13", m, 7, 13, N_RANDOM, &st);
    check_map("noise 1001x503 1x1", m, 1, 1, N_RANDOM / 4, &st);
    ae_envmap_release(m);
  }
  {
    /* most tiles without energy: a hot pixel and a dim band */
    float *rgb = aet_make_hot_pixel(640, 320, 17, 300, 1e6f);
    for (uint32_t y = 100; y < 110; ++y)
      for (uint32_t x = 0; x < 640; ++x)
        rgb[3 * ((size_t)y * 640 + x) + 1] = 1e-3f * (float)(x % 7);
    ae_envmap *m = make_map(rgb, 640, 320, NULL);
    check_tables("hot+band 640x320 16x32", m, 16, 32);
    check_tables("hot+band 640x320 1x1", m, 1, 1);
    check_map("hot+band 640x320 16x32", m, 16, 32, N_RANDOM / 2, &st);
    ae_envmap_release(m);
  }
  {
    const float c = 0.8f, sn = 0.6f; /* rotation about y, then about x */
    const float rot[9] = {c, 0.0f, sn, sn * sn, c, -sn * c, -sn * c, sn, c * c};
    ae_envmap *m = make_map(aet_make_sun_sky(1500, 750, 1e4, 0.3, -2.0, 0.05), 1500, 750, rot);
    check_map("rotated sunsky 1500x750 16x32", m, 0, 0, N_RANDOM / 2, &st);
    ae_envmap_release(m);
  }
  {
    /* one channel, large constant regions (identical remainders: the tie rule) */
    uint32_t w = 777, h = 389;
    float *lum = (float *)malloc(sizeof(float) * w * h);
    for (uint32_t y = 0; y < h; ++y)
      for (uint32_t x = 0; x < w; ++x)
        lum[(size_t)y * w + x] = y < h / 2 ? 1.0f : (x < 300 ? 0.25f : (float)((x * 7 + y) % 13));
    lum[5] = 1e7f;
    ae_image_view view;
    memset(&view, 0, sizeof view);
    view.pixels = lum;
    view.width = w;
    view.height = h;
    view.channels = 1;
    ae_envmap *m = NULL;
    TU_OK(ae_envmap_create(&view, NULL, &m));
    free(lum);
    check_tables("1-channel 777x389 16x32", m, 0, 0);
    check_tables("1-channel 777x389 3x3", m, 3, 3);
    check_tables("1-channel 777x389 1x1", m, 1, 1);
    check_map("1-channel 777x389 3x3", m, 3, 3, N_RANDOM / 4, &st);
    ae_envmap_release(m);
  }
  {
    /* period 8 across rows, a divisor of every vector width: lanes see
       different remainders, and long runs of equal ones in the same lane */
    uint32_t w = 1024, h = 256;
    float *lum = (float *)malloc(sizeof(float) * w * h);
    for (uint32_t y = 0; y < h; ++y)
      for (uint32_t x = 0; x < w; ++x)
        lum[(size_t)y * w + x] =
            x % 8 == 0 ? 3.0f + 1e-3f * (float)(y % 5) : 1.0f + 0.1f * (float)(x % 3);
    ae_image_view view;
    memset(&view, 0, sizeof view);
    view.pixels = lum;
    view.width = w;
    view.height = h;
    view.channels = 1;
    ae_envmap *m = NULL;
    TU_OK(ae_envmap_create(&view, NULL, &m));
    free(lum);
    check_tables("period-8 1024x256 1x1", m, 1, 1);
    check_tables("period-8 1024x256 2x1", m, 2, 1);
    ae_envmap_release(m);
  }
  {
    ae_envmap *m = make_map(aet_make_constant(300, 150, 2.0f), 300, 150, NULL);
    check_tables("constant 300x150", m, 0, 0);
    check_map("constant 300x150", m, 0, 0, N_RANDOM / 16, &st);
    ae_envmap_release(m);
  }
  tu_info("%llu samples and %llu pdfs compared; largest direction difference %u ulp",
          (unsigned long long)st.samples, (unsigned long long)st.pdfs, st.max_ulp);
  return tu_finish();
}
