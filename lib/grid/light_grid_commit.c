/* The light grid's commit: pooled per-cell estimates -> defensive mixture ->
   integer CDF with the tile tables' quantization rule; cells that do not gain
   share the classical distribution. Deterministic: it reads integer sums and
   combines them in a fixed order, whatever the number of threads. */
#include "grid/light_grid_internal.h"
#include "common/memory.h"
#include "common/parallel.h"
#include "tables/quantize.h"

#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct {
  ae_light_grid *g;
  const uint32_t *cells; /* candidate cells */
  uint32_t *units;       /* per candidate: num_tiles units (then its CDF) */
  double **scratch;      /* per worker: 3 * num_tiles doubles */
  ae_status *status;     /* per candidate */
} ae_lg_commit_job;

static double ae_lg_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Distinct neighbour columns of column cx (wrapping), at most 3. */
static uint32_t ae_lg_neighbour_cols(uint32_t cx, uint32_t n, uint32_t cols[3]) {
  uint32_t k = 0;
  cols[k++] = cx;
  if (n >= 2)
    cols[k++] = (cx + 1) % n;
  if (n >= 3)
    cols[k++] = (cx + n - 1) % n;
  return k;
}

static void ae_lg_commit_cell(void *context, uint32_t index, uint32_t worker) {
  ae_lg_commit_job *job = (ae_lg_commit_job *)context;
  ae_light_grid *g = job->g;
  const uint32_t nt = g->num_tiles;
  const uint32_t cell = job->cells[index];
  const uint32_t cx = cell % g->cells_x, cy = cell / g->cells_x;
  double *own = job->scratch[worker], *pool = own + nt, *w = pool + nt;
  uint32_t *units = job->units + (size_t)index * nt;
  const ae_lg_acc *a = atomic_load_explicit(&g->acc[cell], memory_order_acquire);
  const double points = (double)atomic_load_explicit(&a->points, memory_order_relaxed);

  for (uint32_t t = 0; t < nt; ++t) {
    own[t] = (double)atomic_load_explicit(&a->a[t], memory_order_relaxed);
    pool[t] = 0.0;
  }
  const double k = g->cfg.pool_points;
  if (k > 0.0) {
    uint32_t cols[3];
    uint32_t ncols = ae_lg_neighbour_cols(cx, g->cells_x, cols);
    double pool_points = 0.0;
    for (int dy = -1; dy <= 1; ++dy) {
      int64_t y = (int64_t)cy + dy;
      if (y < 0 || y >= (int64_t)g->cells_y)
        continue;
      for (uint32_t j = 0; j < ncols; ++j) {
        const ae_lg_acc *n =
            atomic_load_explicit(&g->acc[(uint32_t)y * g->cells_x + cols[j]], memory_order_acquire);
        if (!n)
          continue;
        pool_points += (double)atomic_load_explicit(&n->points, memory_order_relaxed);
        for (uint32_t t = 0; t < nt; ++t)
          pool[t] += (double)atomic_load_explicit(&n->a[t], memory_order_relaxed);
      }
    }
    const double scale = pool_points > 0.0 ? k / pool_points : 0.0;
    for (uint32_t t = 0; t < nt; ++t)
      own[t] += scale * pool[t];
  }
  (void)points;
  double sum = 0.0;
  for (uint32_t t = 0; t < nt; ++t)
    sum += own[t];
  if (!(sum > 0.0)) {
    g->state[cell] = AE_CELL_OCCLUDED;
    g->gain[cell] = 1.0f;
    return;
  }
  const double alpha = g->cfg.alpha;
  for (uint32_t t = 0; t < nt; ++t)
    w[t] = g->base_prob[t] > 0.0 ? (1.0 - alpha) * (own[t] / sum) + alpha * g->energy_share[t]
                                 : 0.0;
  uint32_t total = 0;
  ae_status st = ae__quantize_weights(w, nt, units, &total);
  if (st != AE_SUCCESS || total == 0) {
    job->status[index] = st != AE_SUCCESS ? st : AE_ERROR_ZERO_ENERGY;
    return;
  }
  /* Estimated second moments (tile t: E_t * a_t / P(t), a_t = own[t]). */
  double s_cell = 0.0, s_base = 0.0;
  for (uint32_t t = 0; t < nt; ++t) {
    if (!(own[t] > 0.0) || units[t] == 0)
      continue;
    double m = g->energy_share[t] * (own[t] / sum);
    s_cell += m / ((double)units[t] / (double)total);
    s_base += m / g->base_prob[t];
  }
  double gain = s_cell > 0.0 ? s_base / s_cell : 1.0;
  g->gain[cell] = (float)gain;
  if (!(s_cell <= (1.0 - (double)g->cfg.min_gain) * s_base)) {
    g->state[cell] = AE_CELL_NO_GAIN;
    return;
  }
  g->state[cell] = AE_CELL_ADAPTIVE;
  /* Cumulative units in the two-level layout (w is free now: park the units there). */
  for (uint32_t t = 0; t < nt; ++t)
    w[t] = (double)units[t];
  uint32_t run = 0;
  for (uint32_t t = 0; t < nt; ++t) {
    run += (uint32_t)w[t];
    units[ae__lg_pos(nt, t)] = run;
  }
}

ae_status ae_light_grid_commit(ae_light_grid *grid) {
  if (!grid)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_commit: grid is NULL");
  double start = ae_lg_now();
  ae_light_grid *g = grid;
  const uint32_t nc = g->num_cells, nt = g->num_tiles;
  uint8_t *state = (uint8_t *)malloc(nc);
  float *gain = (float *)malloc(sizeof(float) * nc);
  uint32_t *slot = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  uint32_t *cells = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  if (!state || !gain || !slot || !cells) {
    free(state); free(gain); free(slot); free(cells);
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "ae_light_grid_commit: out of memory");
  }
  uint32_t ncand = 0;
  for (uint32_t c = 0; c < nc; ++c) {
    const ae_lg_acc *a = atomic_load_explicit(&g->acc[c], memory_order_acquire);
    gain[c] = 1.0f;
    slot[c] = AE_LG_NO_SLOT;
    uint64_t points = a ? atomic_load_explicit(&a->points, memory_order_relaxed) : 0;
    if (!a || points == 0)
      state[c] = AE_CELL_UNVISITED;
    else if (points < g->cfg.min_points)
      state[c] = AE_CELL_FEW_POINTS;
    else
      cells[ncand++] = c;
  }
  uint32_t *units = ncand ? (uint32_t *)malloc(sizeof(uint32_t) * (size_t)ncand * nt) : NULL;
  ae_status *status = ncand ? (ae_status *)calloc(ncand, sizeof(ae_status)) : NULL;
  uint32_t workers = ae__parallel_workers(g->cfg.num_threads, ncand ? ncand : 1);
  double **scratch = (double **)calloc(workers, sizeof(double *));
  int ok = (!ncand || (units && status)) && scratch;
  for (uint32_t w = 0; ok && w < workers; ++w)
    ok = (scratch[w] = (double *)malloc(sizeof(double) * 3 * (size_t)nt)) != NULL;
  ae_status st = ok ? AE_SUCCESS
                    : ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                                      "ae_light_grid_commit: out of memory for %u cells", ncand);
  if (ok && ncand) {
    /* The per-cell results land in the new arrays: swap them in first so the
       workers see them through the grid. */
    uint8_t *old_state = g->state;
    float *old_gain = g->gain;
    g->state = state;
    g->gain = gain;
    ae_lg_commit_job job = {g, cells, units, scratch, status};
    ae__parallel_for(workers, ncand, ae_lg_commit_cell, &job);
    g->state = old_state;
    g->gain = old_gain;
    for (uint32_t i = 0; i < ncand && st == AE_SUCCESS; ++i)
      if (status[i] != AE_SUCCESS)
        st = ae_report_error(status[i], "ae_light_grid_commit: cell %u could not be quantized",
                             cells[i]);
  }
  for (uint32_t w = 0; scratch && w < workers; ++w)
    free(scratch[w]);
  free(scratch);
  free(status);
  if (st != AE_SUCCESS) {
    free(state); free(gain); free(slot); free(cells); free(units);
    return st;
  }
  /* The adaptive cells' CDFs, in cell order, each at its slot's place
     (ae__lg_layout_offset), in huge pages where the OS has them: random-cell
     queries touch a different CDF each time, and with 4 KiB pages each costs
     a TLB miss too (measured: random-cell sampling 0.65x -> 0.71-0.77x of
     classical). */
  uint32_t active = 0;
  for (uint32_t i = 0; i < ncand; ++i)
    if (state[cells[i]] == AE_CELL_ADAPTIVE)
      slot[cells[i]] = active++;
  uint32_t *cdf = NULL;
  if (active) {
    cdf = (uint32_t *)ae__alloc_large(sizeof(uint32_t) * ae__lg_layout_entries(nt, active));
    if (!cdf) {
      free(state); free(gain); free(slot); free(cells); free(units);
      return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                             "ae_light_grid_commit: out of memory for %u cell CDFs", active);
    }
    for (uint32_t i = 0; i < ncand; ++i) {
      const uint32_t c = cells[i];
      if (state[c] != AE_CELL_ADAPTIVE)
        continue;
      memcpy(cdf + ae__lg_layout_offset(nt, slot[c]), units + (size_t)i * nt,
             sizeof(uint32_t) * nt);
    }
    ae__lg_clear_spare_lines(cdf, nt, active);
  }
  free(cells);
  free(units);
  ae__lg_free_committed(g);
  g->state = state;
  g->gain = gain;
  g->slot = slot;
  g->cdf = cdf;
  g->num_active = active;
  g->committed = 1;
  ae__lg_build_search_hints(g);
  g->commit_seconds = ae_lg_now() - start;
  return AE_SUCCESS;
}
