/* Light grid concurrency: the committed result does not depend on the order
   of the reports or on how many threads make them (the saved blobs are
   byte-identical), commit gives the same result with 1 or 2 threads, and
   concurrent reports (including the first touch of a cell by many threads at
   once) and concurrent sample / pdf reads are race-free: run this program
   under ThreadSanitizer (-DAE_TSAN=ON) in CI. */
#include "test_light_grid_common.h"

#include <pthread.h>

#define CAP 1024
#define CELLS_X 8u
#define CELLS_Y 4u
#define POINTS_PER_CELL 24u
#define NUM_POINTS (CELLS_X * CELLS_Y * POINTS_PER_CELL)

typedef struct {
  uint32_t cell;
  uint64_t seed;
} point;

static point g_points[NUM_POINTS];

typedef struct {
  ae_light_grid *grid;
  const uint32_t *order;
  uint32_t begin, step, count;
  int ok;
} feeder;

static void *feed(void *arg) {
  feeder *f = (feeder *)arg;
  ae_learning_ray *rays = (ae_learning_ray *)malloc(sizeof(ae_learning_ray) * CAP);
  float *values = (float *)malloc(sizeof(float) * CAP);
  f->ok = rays && values;
  for (uint32_t i = f->begin; f->ok && i < f->count; i += f->step) {
    const point *p = &g_points[f->order[i]];
    uint32_t n = 0;
    f->ok &= ae_light_grid_learning_rays(f->grid, p->seed, rays, CAP, &n) == AE_SUCCESS;
    for (uint32_t k = 0; k < n; ++k)
      values[k] = tg_visibility(p->cell, rays[k].direction);
    f->ok &= ae_light_grid_report(f->grid, p->cell, rays, values, n) == AE_SUCCESS;
  }
  free(rays);
  free(values);
  return NULL;
}

/* Learns every point in `order` with `threads` threads, commits with
   `commit_threads`, returns the saved blob (malloc'd) and its size. */
static unsigned char *learn(const tg_env *e, const uint32_t *order, uint32_t threads,
                            uint32_t commit_threads, size_t *size) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = CELLS_X;
  c.cells_y = CELLS_Y;
  c.num_threads = commit_threads;
  ae_light_grid *g = NULL;
  if (ae_light_grid_create(e->sampler, &c, &g) != AE_SUCCESS)
    return NULL;
  pthread_t tid[8];
  feeder f[8];
  int ok = 1;
  for (uint32_t t = 0; t < threads; ++t) {
    f[t].grid = g;
    f[t].order = order;
    f[t].begin = t;
    f[t].step = threads;
    f[t].count = NUM_POINTS;
    f[t].ok = 0;
    if (pthread_create(&tid[t], NULL, feed, &f[t]) != 0)
      ok = 0;
  }
  for (uint32_t t = 0; t < threads; ++t) {
    pthread_join(tid[t], NULL);
    ok &= f[t].ok;
  }
  unsigned char *blob = NULL;
  if (ok && ae_light_grid_commit(g) == AE_SUCCESS &&
      ae_light_grid_save(g, NULL, 0, size) == AE_SUCCESS) {
    blob = (unsigned char *)malloc(*size);
    if (blob && ae_light_grid_save(g, blob, *size, size) != AE_SUCCESS) {
      free(blob);
      blob = NULL;
    }
  }
  ae_light_grid_release(g);
  return blob;
}

typedef struct {
  const ae_light_grid *grid;
  uint32_t seed;
  int ok;
  double checksum;
} reader;

static void *read_grid(void *arg) {
  reader *r = (reader *)arg;
  aet_rng rng;
  aet_rng_seed(&rng, r->seed);
  r->ok = 1;
  r->checksum = 0.0;
  for (int i = 0; i < 20000; ++i) {
    uint32_t cell = (uint32_t)(aet_rng_next_u64(&rng) % (CELLS_X * CELLS_Y));
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    ae_sample s;
    float p = 0.0f;
    if (ae_light_grid_sample(r->grid, cell, u, &s) != AE_SUCCESS ||
        ae_light_grid_pdf(r->grid, cell, s.direction, &p) != AE_SUCCESS || !tu_same_float(p, s.pdf))
      r->ok = 0;
    r->checksum += p;
  }
  return NULL;
}

/* Next-event reports (ae_light_grid_report_samples) from several threads,
   each in batches of its own slice, including the first touch of a cell. */
typedef struct {
  ae_light_grid *grid;
  const ae_light_report *reports;
  size_t begin, end, batch;
  int ok;
} report_feeder;

static void *feed_reports(void *arg) {
  report_feeder *f = (report_feeder *)arg;
  f->ok = 1;
  for (size_t i = f->begin; i < f->end; i += f->batch) {
    size_t n = f->end - i < f->batch ? f->end - i : f->batch;
    f->ok &= ae_light_grid_report_samples(f->grid, f->reports + i, n) == AE_SUCCESS;
  }
  return NULL;
}

/* Three progressive passes: each pass's reports are drawn from the last
   commit (on the main thread, so they are the same in every run), reported
   by `threads` threads in interleaved batches, then committed. Returns the
   final blob. */
#define REPORTS_PER_CELL 400u
static unsigned char *progressive(const tg_env *e, uint32_t threads, size_t *size) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = CELLS_X;
  c.cells_y = CELLS_Y;
  c.num_threads = 1;
  ae_light_grid *g = NULL;
  if (ae_light_grid_create(e->sampler, &c, &g) != AE_SUCCESS)
    return NULL;
  const uint32_t nc = CELLS_X * CELLS_Y;
  ae_light_report *r =
      (ae_light_report *)malloc(sizeof(ae_light_report) * nc * REPORTS_PER_CELL * 4);
  int ok = r != NULL;
  for (uint32_t p = 1; ok && p <= 4; p *= 2) {
    const size_t per = (size_t)REPORTS_PER_CELL * p;
    for (uint32_t cell = 0; ok && cell < nc; ++cell)
      ok = tg_make_reports(g, e->map, cell, (uint32_t)per, p, r + cell * per);
    /* interleave the cells, so that threads hit the same cells at once */
    const size_t total = per * nc, chunk = (total + threads - 1) / threads;
    pthread_t tid[8];
    report_feeder f[8];
    for (uint32_t t = 0; ok && t < threads; ++t) {
      size_t b = t * chunk, en = b + chunk < total ? b + chunk : total;
      f[t] = (report_feeder){g, r, b, en, 37, 0};
      if (pthread_create(&tid[t], NULL, feed_reports, &f[t]) != 0)
        ok = 0;
    }
    for (uint32_t t = 0; ok && t < threads; ++t) {
      pthread_join(tid[t], NULL);
      ok &= f[t].ok;
    }
    ok = ok && ae_light_grid_commit(g) == AE_SUCCESS;
  }
  free(r);
  ae_light_grid_info info = {.struct_size = sizeof info};
  ok = ok && ae_light_grid_get_info(g, &info) == AE_SUCCESS;
  TU_CHECK(ok && info.cells_adaptive > 0 && info.reports == 7ull * REPORTS_PER_CELL * nc,
           "%u threads: %u adaptive cells, %llu reports", threads, ok ? info.cells_adaptive : 0,
           ok ? (unsigned long long)info.reports : 0ull);
  unsigned char *blob = NULL;
  if (ok && ae_light_grid_save(g, NULL, 0, size) == AE_SUCCESS) {
    blob = (unsigned char *)malloc(*size);
    if (blob && ae_light_grid_save(g, blob, *size, size) != AE_SUCCESS) {
      free(blob);
      blob = NULL;
    }
  }
  ae_light_grid_release(g);
  return blob;
}

static void test_reports(const tg_env *e) {
  size_t ref_size = 0;
  unsigned char *ref = progressive(e, 1, &ref_size);
  TU_CHECK(ref != NULL, "progressive reports, 1 thread");
  for (uint32_t threads = 2; ref && threads <= 4; threads += 2) {
    size_t size = 0;
    unsigned char *blob = progressive(e, threads, &size);
    TU_CHECK(blob && size == ref_size && memcmp(blob, ref, size) == 0,
             "progressive reports from %u threads: committed grid identical to 1 thread's",
             threads);
    free(blob);
  }
  free(ref);
}

int main(void) {
  tg_env e;
  if (!tg_env_create(&e, 128, 64, 0)) {
    TU_CHECK(0, "environment");
    return tu_finish();
  }
  for (uint32_t i = 0; i < NUM_POINTS; ++i) {
    g_points[i].cell = i % (CELLS_X * CELLS_Y);
    g_points[i].seed = 0xABCDEFull * (i + 1);
  }
  uint32_t *forward = (uint32_t *)malloc(sizeof(uint32_t) * NUM_POINTS);
  uint32_t *shuffled = (uint32_t *)malloc(sizeof(uint32_t) * NUM_POINTS);
  for (uint32_t i = 0; i < NUM_POINTS; ++i)
    forward[i] = shuffled[i] = i;
  aet_rng rng;
  aet_rng_seed(&rng, 5);
  for (uint32_t i = NUM_POINTS - 1; i > 0; --i) {
    uint32_t j = (uint32_t)(aet_rng_next_u64(&rng) % (i + 1));
    uint32_t t = shuffled[i];
    shuffled[i] = shuffled[j];
    shuffled[j] = t;
  }
  size_t ref_size = 0;
  unsigned char *ref = learn(&e, forward, 1, 1, &ref_size);
  TU_CHECK(ref != NULL, "serial learning and commit");
  struct {
    const uint32_t *order;
    uint32_t threads, commit_threads;
    const char *name;
  } runs[] = {{shuffled, 1, 1, "shuffled, 1 thread"},
              {forward, 4, 1, "in order, 4 threads"},
              {shuffled, 3, 2, "shuffled, 3 threads, commit on 2"},
              {forward, 8, 2, "in order, 8 threads, commit on 2"},
              {forward, 1, 2, "in order, 1 thread, commit on 2"}};
  for (size_t k = 0; ref && k < sizeof runs / sizeof runs[0]; ++k) {
    size_t size = 0;
    unsigned char *blob = learn(&e, runs[k].order, runs[k].threads, runs[k].commit_threads, &size);
    TU_CHECK(blob && size == ref_size && memcmp(blob, ref, size) == 0,
             "%s: committed grid identical to the serial one", runs[k].name);
    free(blob);
  }

  /* Many threads touching one cell first, at once. */
  ae_light_grid *g = NULL;
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = CELLS_X;
  c.cells_y = CELLS_Y;
  if (TU_OK_IF(ae_light_grid_create(e.sampler, &c, &g))) {
    uint32_t *same = (uint32_t *)malloc(sizeof(uint32_t) * NUM_POINTS);
    for (uint32_t i = 0; i < NUM_POINTS; ++i)
      same[i] = (i * CELLS_X * CELLS_Y) % NUM_POINTS; /* all cell 0 ... */
    pthread_t tid[6];
    feeder f[6];
    for (uint32_t t = 0; t < 6; ++t) {
      f[t] = (feeder){g, same, t, 6, 64, 0};
      pthread_create(&tid[t], NULL, feed, &f[t]);
    }
    int ok = 1;
    for (uint32_t t = 0; t < 6; ++t) {
      pthread_join(tid[t], NULL);
      ok &= f[t].ok;
    }
    ae_light_grid_cell_info ci = {.struct_size = sizeof ci};
    ae_light_grid_get_cell_info(g, 0, &ci);
    TU_CHECK(ok && ci.points == 64, "64 concurrent first reports to one cell all counted (%llu)",
             (unsigned long long)ci.points);
    free(same);
    /* Concurrent reads of a committed grid. */
    ae_light_grid_release(g);
    g = NULL;
  }
  if (ref && TU_OK_IF(ae_light_grid_create(e.sampler, &c, &g))) {
    TU_OK(ae_light_grid_load(g, ref, ref_size));
    pthread_t tid[4];
    reader r[4];
    for (uint32_t t = 0; t < 4; ++t) {
      r[t] = (reader){g, 77, 0, 0.0};
      pthread_create(&tid[t], NULL, read_grid, &r[t]);
    }
    for (uint32_t t = 0; t < 4; ++t)
      pthread_join(tid[t], NULL);
    int same_result = 1;
    for (uint32_t t = 0; t < 4; ++t)
      same_result &= r[t].ok && r[t].checksum == r[0].checksum;
    TU_CHECK(same_result, "4 concurrent readers agree with each other, pdf(sample) == pdf");
    ae_light_grid_release(g);
  }
  test_reports(&e);
  free(ref);
  free(forward);
  free(shuffled);
  tg_env_destroy(&e);
  return tu_finish();
}
