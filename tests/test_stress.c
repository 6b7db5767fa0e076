/* Stress under load: many threads learning and sampling at once,
   every result checked bit for bit against a serial run.

   Serial reference: a sampler and a light grid that learned a fixed set of
   learning points on one thread and committed with one thread. Then, for a
   bounded time, rounds of:
     - a second grid (commit with all cores) is reset; learner threads take
       the same learning points from a shared counter (each exactly once, in
       whatever order the scheduler gives) and report them, while sampler
       threads hammer the sampler, the reference grid and the grid being
       learned (still classical: it must sample exactly like the sampler),
       and provoke errors whose per-thread messages must stay their own;
       one thread rebuilds samplers on the shared map with 1-4 build threads
       and compares them with the reference;
     - after joining, the second grid commits; its blob and its samples in
       every cell must equal the serial grid's bit for bit.

   Time: AE_STRESS_SECONDS (default 2; a minute for the run),
   threads: AE_STRESS_THREADS (default 8, at least 3). Runs under TSan
   (-DAE_TSAN=ON) and ASan (-DAE_SANITIZE=ON). */
#define _POSIX_C_SOURCE 200809L
#include "test_util.h"
#include "testmaps.h"

#include <pthread.h>
#include <stdatomic.h>
#include <time.h>

#define MAP_W 256
#define MAP_H 128
#define CELLS_X 16
#define CELLS_Y 8
#define NUM_CELLS (CELLS_X * CELLS_Y)
#define POINTS_PER_CELL 6
#define NUM_POINTS (NUM_CELLS * POINTS_PER_CELL)
#define NREF 2048
#define GRID_U 16
#define MAX_RAYS 1024

typedef struct {
  ae_sample s;
  float pdf;
} ref_sample;

static ae_envmap *g_map;
static ae_sampler *g_sampler;
static ae_light_grid *g_ref_grid, *g_live_grid;
static uint32_t g_rays_per_point;
static ref_sample g_ref[NREF];                     /* sampler */
static ref_sample g_ref_tile[NREF];                /* sample_tile */
static ref_sample g_ref_grid_s[NUM_CELLS][GRID_U]; /* reference grid */
static unsigned char *g_ref_blob;
static size_t g_ref_blob_size;
static uint32_t g_num_tiles;

static atomic_uint g_next_point;
static atomic_int g_learning_done;
static atomic_int g_stop_rebuild;
static atomic_ulong g_checks, g_mismatches;
static atomic_int g_reported;

static void mismatch(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void mismatch(const char *fmt, ...) {
  atomic_fetch_add(&g_mismatches, 1);
  if (atomic_fetch_add(&g_reported, 1) < 20) {
    va_list ap;
    va_start(ap, fmt);
    printf("MISMATCH: ");
    vprintf(fmt, ap);
    printf("\n");
    fflush(stdout);
    va_end(ap);
  }
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Deterministic u for index i (edges included). */
static void u_of(uint32_t i, float u[2]) {
  uint64_t h = (uint64_t)i * 0x9E3779B97F4A7C15ull;
  h ^= h >> 29;
  h *= 0xBF58476D1CE4E5B9ull;
  h ^= h >> 32;
  u[0] = (float)(h >> 40) * 0x1p-24f;
  u[1] = (float)((h >> 8) & 0xFFFFFF) * 0x1p-24f;
  if (i % 97 == 0)
    u[0] = 0.0f;
  if (i % 89 == 0)
    u[1] = 0x1.fffffep-1f;
  if (i % 83 == 0)
    u[0] = 1.0f;
}

static int same_sample(const ae_sample *a, const ae_sample *b) {
  return memcmp(a->direction, b->direction, sizeof a->direction) == 0 &&
         tu_same_float(a->pdf, b->pdf) && a->tile == b->tile && a->pixel_x == b->pixel_x &&
         a->pixel_y == b->pixel_y;
}

/* Visibility of the learning rays of a point in `cell`: a horizon that
   rises with the cell's row, and a wall on one side for odd columns. */
static float visibility(uint32_t cell, const float d[3]) {
  uint32_t row = cell / CELLS_X, col = cell % CELLS_X;
  float horizon = -0.6f + 1.2f * (float)row / (float)CELLS_Y;
  if (d[1] < horizon)
    return 0.0f;
  if ((col & 1) && d[0] > 0.2f)
    return 0.0f;
  return d[1] > 0.0f ? d[1] : 0.05f;
}

static int learn_point(ae_light_grid *grid, uint32_t p, ae_learning_ray *rays, float *values) {
  uint32_t cell = p % NUM_CELLS, n = 0;
  if (ae_light_grid_learning_rays(grid, 1000003ull * p + 17, rays, MAX_RAYS, &n) != AE_SUCCESS)
    return 0;
  for (uint32_t i = 0; i < n; ++i)
    values[i] = visibility(cell, rays[i].direction);
  return ae_light_grid_report(grid, cell, rays, values, n) == AE_SUCCESS;
}

static ae_light_grid *make_grid(uint32_t commit_threads) {
  ae_light_grid_config c;
  ae_light_grid_config_init(&c);
  c.cells_x = CELLS_X;
  c.cells_y = CELLS_Y;
  c.num_threads = commit_threads;
  ae_light_grid *g = NULL;
  if (ae_light_grid_create(g_sampler, &c, &g) != AE_SUCCESS) {
    printf("grid: %s\n", ae_last_error_message());
    return NULL;
  }
  return g;
}

static int setup(void) {
  float *px = aet_make_sun_sky(MAP_W, MAP_H, 1e5, 0.5, 1.0, 0.0);
  ae_image_view v = {px, MAP_W, MAP_H, 3, 0};
  ae_sampler_config sc;
  ae_sampler_config_init(&sc);
  sc.num_threads = 1;
  int ok = TU_OK_IF(ae_envmap_create(&v, NULL, &g_map)) &&
           TU_OK_IF(ae_sampler_create(g_map, &sc, &g_sampler));
  free(px);
  if (!ok)
    return 0;
  ae_sampler_info si;
  ae_sampler_get_info(g_sampler, &si);
  g_num_tiles = si.tile_rows * si.tile_cols;
  for (uint32_t i = 0; i < NREF; ++i) {
    float u[2];
    u_of(i, u);
    if (!TU_OK_IF(ae_sampler_sample(g_sampler, u, &g_ref[i].s)) ||
        !TU_OK_IF(ae_sampler_pdf(g_sampler, g_ref[i].s.direction, &g_ref[i].pdf)))
      return 0;
    TU_CHECK(tu_same_float(g_ref[i].pdf, g_ref[i].s.pdf), "serial pdf(sample) != sample.pdf");
    uint32_t t = i % g_num_tiles;
    ae_status st = ae_sampler_sample_tile(g_sampler, t, u, &g_ref_tile[i].s);
    if (st == AE_ERROR_ZERO_ENERGY)
      memset(&g_ref_tile[i], 0, sizeof g_ref_tile[i]);
    else if (!TU_OK_IF(st))
      return 0;
  }
  g_ref_grid = make_grid(1);
  g_live_grid = make_grid(0);
  if (!g_ref_grid || !g_live_grid)
    return 0;
  ae_light_grid_info gi = {.struct_size = sizeof gi};
  ae_light_grid_get_info(g_ref_grid, &gi);
  g_rays_per_point = gi.rays_per_point;
  TU_CHECK(g_rays_per_point <= MAX_RAYS, "rays per point %u", g_rays_per_point);
  ae_learning_ray *rays = (ae_learning_ray *)malloc(sizeof *rays * MAX_RAYS);
  float *values = (float *)malloc(sizeof(float) * MAX_RAYS);
  for (uint32_t p = 0; p < NUM_POINTS; ++p)
    ok &= learn_point(g_ref_grid, p, rays, values);
  free(rays);
  free(values);
  if (!TU_OK_IF(ae_light_grid_commit(g_ref_grid)) || !ok)
    return 0;
  ae_light_grid_get_info(g_ref_grid, &gi);
  tu_info("reference grid: %u of %u cells adaptive, %llu rays", gi.cells_adaptive, gi.num_cells,
          (unsigned long long)gi.learning_rays);
  TU_CHECK(gi.cells_adaptive > 0, "no adaptive cell: the stress would not exercise the grid");
  for (uint32_t c = 0; c < NUM_CELLS; ++c)
    for (uint32_t k = 0; k < GRID_U; ++k) {
      float u[2];
      u_of(c * GRID_U + k, u);
      if (!TU_OK_IF(ae_light_grid_sample(g_ref_grid, c, u, &g_ref_grid_s[c][k].s)) ||
          !TU_OK_IF(ae_light_grid_pdf(g_ref_grid, c, g_ref_grid_s[c][k].s.direction,
                                      &g_ref_grid_s[c][k].pdf)))
        return 0;
      TU_CHECK(tu_same_float(g_ref_grid_s[c][k].pdf, g_ref_grid_s[c][k].s.pdf),
               "serial grid pdf(sample) != sample.pdf in cell %u", c);
    }
  if (!TU_OK_IF(ae_light_grid_save(g_ref_grid, NULL, 0, &g_ref_blob_size)))
    return 0;
  g_ref_blob = (unsigned char *)malloc(g_ref_blob_size);
  return TU_OK_IF(ae_light_grid_save(g_ref_grid, g_ref_blob, g_ref_blob_size, &g_ref_blob_size));
}

/* ---- threads ------------------------------------------------------------ */

static void *learner(void *arg) {
  (void)arg;
  ae_learning_ray *rays = (ae_learning_ray *)malloc(sizeof *rays * MAX_RAYS);
  float *values = (float *)malloc(sizeof(float) * MAX_RAYS);
  for (;;) {
    uint32_t p = atomic_fetch_add(&g_next_point, 1u);
    if (p >= NUM_POINTS)
      break;
    if (!learn_point(g_live_grid, p, rays, values))
      mismatch("learning point %u failed: %s", p, ae_last_error_message());
  }
  free(rays);
  free(values);
  return NULL;
}

typedef struct {
  uint32_t id;
  uint64_t checks;
} sampler_arg;

static void sampler_checks(sampler_arg *a, uint32_t i) {
  float u[2], pdf;
  ae_sample s;
  u_of(i, u);
  /* classical sampler */
  if (ae_sampler_sample(g_sampler, u, &s) != AE_SUCCESS || !same_sample(&s, &g_ref[i].s))
    mismatch("thread %u: sample %u differs from the serial run", a->id, i);
  if (ae_sampler_pdf(g_sampler, g_ref[i].s.direction, &pdf) != AE_SUCCESS ||
      !tu_same_float(pdf, g_ref[i].pdf))
    mismatch("thread %u: pdf %u differs", a->id, i);
  uint32_t t = i % g_num_tiles;
  ae_status st = ae_sampler_sample_tile(g_sampler, t, u, &s);
  if (g_ref_tile[i].s.pdf > 0.0f ? st != AE_SUCCESS || !same_sample(&s, &g_ref_tile[i].s)
                                 : st != AE_ERROR_ZERO_ENERGY)
    mismatch("thread %u: sample_tile %u differs", a->id, i);
  /* reference grid, committed */
  uint32_t c = i % NUM_CELLS, k = (i / NUM_CELLS) % GRID_U;
  float gu[2];
  u_of(c * GRID_U + k, gu);
  if (ae_light_grid_sample(g_ref_grid, c, gu, &s) != AE_SUCCESS ||
      !same_sample(&s, &g_ref_grid_s[c][k].s))
    mismatch("thread %u: grid sample cell %u differs", a->id, c);
  if (ae_light_grid_pdf(g_ref_grid, c, g_ref_grid_s[c][k].s.direction, &pdf) != AE_SUCCESS ||
      !tu_same_float(pdf, g_ref_grid_s[c][k].pdf))
    mismatch("thread %u: grid pdf cell %u differs", a->id, c);
  /* the grid being learned: classical until it commits */
  if (ae_light_grid_sample(g_live_grid, c, u, &s) != AE_SUCCESS || !same_sample(&s, &g_ref[i].s))
    mismatch("thread %u: learning grid (uncommitted) sample %u is not classical", a->id, i);
  /* errors: each thread's message is its own */
  if (i % 16 == 0) {
    float bad[2] = {2.0f + (float)a->id, 0.5f};
    char want[64];
    snprintf(want, sizeof want, "%g", (double)bad[0]);
    if (ae_sampler_sample(g_sampler, bad, &s) != AE_ERROR_OUT_OF_RANGE ||
        strstr(ae_last_error_message(), want) == NULL)
      mismatch("thread %u: error message \"%s\" is not its own (%s)", a->id,
               ae_last_error_message(), want);
  }
  a->checks += 8;
}

static void *sampler_thread(void *arg) {
  sampler_arg *a = (sampler_arg *)arg;
  uint32_t i = a->id * 7919u;
  do {
    for (int k = 0; k < 64; ++k, ++i)
      sampler_checks(a, i % NREF);
  } while (!atomic_load(&g_learning_done));
  return NULL;
}

static void *rebuild_thread(void *arg) {
  uint32_t round = *(uint32_t *)arg;
  do {
    ae_sampler_config sc;
    ae_sampler_config_init(&sc);
    sc.num_threads = 1 + round++ % 4;
    ae_sampler *s = NULL;
    if (ae_sampler_create(g_map, &sc, &s) != AE_SUCCESS) {
      mismatch("rebuild: %s", ae_last_error_message());
      break;
    }
    for (uint32_t i = round % 7; i < NREF; i += 61) {
      float u[2];
      ae_sample smp;
      u_of(i, u);
      if (ae_sampler_sample(s, u, &smp) != AE_SUCCESS || !same_sample(&smp, &g_ref[i].s))
        mismatch("rebuilt sampler (%u threads) sample %u differs", sc.num_threads, i);
    }
    ae_sampler_release(s);
  } while (!atomic_load(&g_stop_rebuild));
  return NULL;
}

static void compare_live_grid(uint32_t round) {
  size_t size = 0;
  if (ae_light_grid_save(g_live_grid, NULL, 0, &size) != AE_SUCCESS) {
    mismatch("round %u: save: %s", round, ae_last_error_message());
    return;
  }
  unsigned char *blob = (unsigned char *)malloc(size);
  if (ae_light_grid_save(g_live_grid, blob, size, &size) != AE_SUCCESS || size != g_ref_blob_size ||
      memcmp(blob, g_ref_blob, size) != 0)
    mismatch("round %u: the concurrently learned grid's blob (%zu bytes) differs from the serial "
             "grid's (%zu bytes)",
             round, size, g_ref_blob_size);
  free(blob);
  for (uint32_t c = 0; c < NUM_CELLS; ++c)
    for (uint32_t k = 0; k < GRID_U; ++k) {
      float u[2], pdf;
      ae_sample s;
      u_of(c * GRID_U + k, u);
      if (ae_light_grid_sample(g_live_grid, c, u, &s) != AE_SUCCESS ||
          !same_sample(&s, &g_ref_grid_s[c][k].s) ||
          ae_light_grid_pdf(g_live_grid, c, s.direction, &pdf) != AE_SUCCESS ||
          !tu_same_float(pdf, g_ref_grid_s[c][k].pdf)) {
        mismatch("round %u: cell %u sample %u differs from the serial grid", round, c, k);
        return;
      }
    }
}

int main(void) {
  const char *env_s = getenv("AE_STRESS_SECONDS"), *env_t = getenv("AE_STRESS_THREADS");
  double seconds = env_s ? atof(env_s) : 2.0;
  int threads = env_t ? atoi(env_t) : 8;
  if (threads < 3)
    threads = 3;
  if (threads > 256)
    threads = 256;
  if (!setup()) {
    TU_CHECK(0, "setup failed");
    return tu_finish();
  }
  const int learners = (threads - 1) / 2, samplers = threads - 1 - learners;
  tu_info("%d learner, %d sampler and 1 rebuild thread(s) for %.1f s", learners, samplers, seconds);
  pthread_t tid[256];
  sampler_arg args[256];
  uint32_t rounds = 0, rebuild_seed = 0;
  pthread_t rebuild;
  atomic_store(&g_stop_rebuild, 0);
  pthread_create(&rebuild, NULL, rebuild_thread, &rebuild_seed);
  double start = now_s();
  do {
    if (ae_light_grid_reset(g_live_grid) != AE_SUCCESS)
      mismatch("reset: %s", ae_last_error_message());
    atomic_store(&g_next_point, 0u);
    atomic_store(&g_learning_done, 0);
    for (int k = 0; k < samplers; ++k) {
      args[k].id = (uint32_t)k;
      args[k].checks = 0;
      pthread_create(&tid[k], NULL, sampler_thread, &args[k]);
    }
    for (int k = 0; k < learners; ++k)
      pthread_create(&tid[samplers + k], NULL, learner, NULL);
    for (int k = 0; k < learners; ++k)
      pthread_join(tid[samplers + k], NULL);
    atomic_store(&g_learning_done, 1);
    for (int k = 0; k < samplers; ++k) {
      pthread_join(tid[k], NULL);
      atomic_fetch_add(&g_checks, args[k].checks);
    }
    if (ae_light_grid_commit(g_live_grid) != AE_SUCCESS)
      mismatch("commit: %s", ae_last_error_message());
    else
      compare_live_grid(rounds);
    ++rounds;
  } while (now_s() - start < seconds);
  atomic_store(&g_stop_rebuild, 1);
  pthread_join(rebuild, NULL);
  unsigned long bad = atomic_load(&g_mismatches);
  tu_info("%u rounds of concurrent learning, %lu concurrent checks, %lu mismatches", rounds,
          (unsigned long)atomic_load(&g_checks), bad);
  TU_CHECK(bad == 0, "%lu results differ from the serial run", bad);
  TU_CHECK(rounds > 0 && atomic_load(&g_checks) > 0, "nothing ran");
  free(g_ref_blob);
  ae_light_grid_release(g_live_grid);
  ae_light_grid_release(g_ref_grid);
  ae_sampler_release(g_sampler);
  ae_envmap_release(g_map);
  return tu_finish();
}
