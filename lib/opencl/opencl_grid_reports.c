/* adaptenv_opencl: next-event reports on the device. ae_k_grid_report adds
   each report with 64-bit integer atomics to sums laid out like the core's
   report accumulators (integer sums: the same whatever the order the device
   runs them in), and the merge adds those sums into the host grid, so that
   a host commit afterwards equals one fed the same reports on the CPU. */
#include "opencl/opencl_internal.h"

#include <stddef.h>

_Static_assert(sizeof(ae_cl_report) == sizeof(ae_light_report) && sizeof(ae_cl_report) == 40,
               "ae_cl_report layout");
_Static_assert(offsetof(ae_cl_report, pdf) == offsetof(ae_light_report, pdf) &&
                   offsetof(ae_cl_report, visibility) == offsetof(ae_light_report, visibility) &&
                   offsetof(ae_cl_report, cosine) == offsetof(ae_light_report, cosine) &&
                   offsetof(ae_cl_report, contribution) ==
                       offsetof(ae_light_report, contribution) &&
                   offsetof(ae_cl_report, cell) == offsetof(ae_light_report, cell) &&
                   offsetof(ae_cl_report, tile) == offsetof(ae_light_report, tile) &&
                   offsetof(ae_cl_report, reserved) == offsetof(ae_light_report, reserved),
               "ae_cl_report fields");
_Static_assert(AE_CL_REPORT_TILE_UNKNOWN == AE_REPORT_TILE_UNKNOWN, "unknown tile marker");
_Static_assert(AE_CL_REP_STRIDE == AE_LG_EXT_STRIDE, "per-tile report sums");

/* u64 words of the report sums: the counters, then the per-tile sums. */
static size_t rep_counter_words(const ae_opencl_grid *dg) {
  return (size_t)dg->num_cells * AE_CL_REP_COUNTERS;
}
static size_t rep_row_words(const ae_opencl_grid *dg) {
  return (size_t)AE_CL_REP_STRIDE * dg->num_tiles;
}
static size_t rep_bytes(const ae_opencl_grid *dg) {
  return sizeof(uint64_t) * (rep_counter_words(dg) + (size_t)dg->num_cells * rep_row_words(dg));
}

static ae_status rep_clear(ae_opencl_grid *dg, const char *fn) {
  cl_ulong zero = 0;
  cl_int e = clEnqueueFillBuffer(dg->cl->queue, dg->rep, &zero, sizeof zero, 0, rep_bytes(dg), 0,
                                 NULL, NULL);
  if (e == CL_SUCCESS)
    e = clFinish(dg->cl->queue);
  return e == CL_SUCCESS ? AE_SUCCESS : ae__cl_fail(e, fn, "clEnqueueFillBuffer");
}

ae_status ae__cl_grid_upload_closed(ae_opencl_grid *dg, const ae_light_grid *g, const char *fn) {
  if (!dg->cl->has_int64_atomics)
    return AE_SUCCESS;
  dg->inv_total = 1.0 / g->total_energy;
  uint8_t *flags = (uint8_t *)calloc(g->num_cells ? g->num_cells : 1, 1);
  if (!flags)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  /* what ae_light_grid_report_samples skips */
  for (uint32_t c = 0; g->committed && g->state && c < g->num_cells; ++c)
    flags[c] = g->state[c] == AE_CELL_UNOCCLUDED;
  ae_status st = dg->closed ? ae__cl_write(dg->cl, dg->closed, g->num_cells, flags, fn)
                            : ae__cl_buffer(dg->cl, fn, CL_MEM_READ_ONLY, g->num_cells, flags,
                                            &dg->closed, &dg->bytes);
  free(flags);
  return st;
}

void ae__cl_grid_release_reports(ae_opencl_grid *dg) {
  ae__cl_release_mem(dg->cl, &dg->rep);
  ae__cl_release_mem(dg->cl, &dg->closed);
}

/* Runs ae_k_grid_report over `count` reports in `reports`: check != 0 only
   counts the refused ones (bad[0]) and finds the first (bad[1]). */
static ae_status run_reports(ae_opencl_grid *dg, cl_mem reports, size_t count, cl_uint check,
                             cl_mem bad, const char *fn) {
  ae_opencl *cl = dg->cl;
  cl_kernel k = cl->kernels[AE_K_GRID_REPORT];
  cl_uint n = (cl_uint)count;
  ae_status st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
  if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 7);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 10, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 11, sizeof check, &check, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 12, reports, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 13, dg->closed, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 14, dg->base_prob, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 15, sizeof dg->inv_total, &dg->inv_total, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 16, dg->rep, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 17, bad, fn);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, count, 0, fn);
  return st;
}

/* The checks every report call starts with; allocates the sums. */
static ae_status reports_begin(ae_opencl_grid *dg, size_t count, const char *fn) {
  if (!dg->acc)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: device %s lacks cl_khr_int64_base_atomics",
                           fn, dg->cl->name);
  ae_status st = ae__cl_check_count(count, fn);
  if (st != AE_SUCCESS || dg->rep || count == 0)
    return st;
  st = ae__cl_buffer(dg->cl, fn, CL_MEM_READ_WRITE, rep_bytes(dg), NULL, &dg->rep, &dg->bytes);
  if (st == AE_SUCCESS)
    st = rep_clear(dg, fn);
  if (st != AE_SUCCESS)
    ae__cl_release_mem(dg->cl, &dg->rep);
  return st;
}

ae_status ae_opencl_grid_report_samples(ae_opencl_grid *dg, const ae_light_report *reports,
                                        size_t count) {
  const char *fn = "ae_opencl_grid_report_samples";
  if (!dg || (count && !reports))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = reports_begin(dg, count, fn);
  if (st == AE_SUCCESS)
    st = ae__lg_check_reports(dg->num_cells, dg->num_tiles, reports, count, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  const size_t bytes = sizeof(ae_light_report) * count;
  st = ae__cl_io_get(dg->cl, &dg->io, 0, bytes, fn);
  if (st == AE_SUCCESS) st = ae__cl_write(dg->cl, dg->io.mem[0], bytes, reports, fn);
  if (st == AE_SUCCESS) st = run_reports(dg, dg->io.mem[0], count, 0, NULL, fn);
  return st;
}

ae_status ae_opencl_grid_report_samples_mem(ae_opencl_grid *dg, size_t count, cl_mem reports) {
  const char *fn = "ae_opencl_grid_report_samples_mem";
  if (!dg || (count && !reports))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = reports_begin(dg, count, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  size_t have = 0;
  cl_int e = clGetMemObjectInfo(reports, CL_MEM_SIZE, sizeof have, &have, NULL);
  if (e != CL_SUCCESS)
    return ae__cl_fail(e, fn, "clGetMemObjectInfo");
  if (have / sizeof(ae_cl_report) < count)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: the buffer holds %zu bytes, %zu reports need %zu", fn, have,
                           count, sizeof(ae_cl_report) * count);
  /* the whole batch is checked first, on the device: a batch with a bad
     report adds nothing */
  cl_uint bad[2] = {0, 0xFFFFFFFFu};
  st = ae__cl_io_get(dg->cl, &dg->io, 1, sizeof bad, fn);
  if (st == AE_SUCCESS) st = ae__cl_write(dg->cl, dg->io.mem[1], sizeof bad, bad, fn);
  if (st == AE_SUCCESS) st = run_reports(dg, reports, count, 1, dg->io.mem[1], fn);
  if (st == AE_SUCCESS) st = ae__cl_read(dg->cl, dg->io.mem[1], sizeof bad, bad, fn);
  if (st == AE_SUCCESS && bad[0]) {
    /* the first refused report, read back for the host's message */
    ae_light_report r;
    e = clEnqueueReadBuffer(dg->cl->queue, reports, CL_TRUE, sizeof r * (size_t)bad[1], sizeof r,
                            &r, 0, NULL, NULL);
    if (e != CL_SUCCESS)
      return ae__cl_fail(e, fn, "clEnqueueReadBuffer");
    const uint32_t why = ae__lg_report_check(r.cell, r.tile, r.direction[0], r.direction[1],
                                             r.direction[2], r.pdf, r.visibility, r.cosine,
                                             r.contribution, r.reserved, dg->num_cells,
                                             dg->num_tiles);
    if (why != AE_LG_REPORT_OK)
      return ae__lg_report_error(dg->num_cells, dg->num_tiles, &r, bad[1], why, fn);
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: %u reports refused (report %u first)",
                           fn, bad[0], bad[1]);
  }
  if (st == AE_SUCCESS) st = run_reports(dg, reports, count, 0, NULL, fn);
  return st;
}

ae_status ae__cl_grid_merge_reports(ae_opencl_grid *dg, ae_light_grid *g, const char *fn) {
  if (!dg->rep)
    return AE_SUCCESS; /* nothing reported on the device */
  ae_opencl *cl = dg->cl;
  const uint32_t nc = dg->num_cells;
  const size_t ncw = rep_counter_words(dg), row = rep_row_words(dg);
  uint64_t *cnt = (uint64_t *)malloc(sizeof(uint64_t) * ncw);
  uint32_t *cells = (uint32_t *)malloc(sizeof(uint32_t) * (nc ? nc : 1));
  if (!cnt || !cells) {
    free(cnt);
    free(cells);
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  }
  ae_status st = ae__cl_read(cl, dg->rep, sizeof(uint64_t) * ncw, cnt, fn);
  uint32_t nr = 0;
  for (uint32_t c = 0; st == AE_SUCCESS && c < nc; ++c) {
    const uint64_t *k = cnt + (size_t)c * AE_CL_REP_COUNTERS;
    if (k[AE_CL_REP_REPORTS0] | k[AE_CL_REP_REPORTS0 + 1] | k[AE_CL_REP_SKIPPED])
      cells[nr++] = c;
  }
  /* the per-tile sums of the cells with reports only */
  uint64_t *rows = nr ? (uint64_t *)malloc(sizeof(uint64_t) * row * nr) : NULL;
  if (st == AE_SUCCESS && nr && !rows)
    st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory for %u cells' sums", fn, nr);
  for (uint32_t i = 0; st == AE_SUCCESS && i < nr; ++i) {
    cl_int e = clEnqueueReadBuffer(cl->queue, dg->rep, CL_FALSE,
                                   sizeof(uint64_t) * (ncw + (size_t)cells[i] * row),
                                   sizeof(uint64_t) * row, rows + (size_t)i * row, 0, NULL, NULL);
    if (e != CL_SUCCESS)
      st = ae__cl_fail(e, fn, "clEnqueueReadBuffer");
  }
  if (nr) {
    cl_int e = clFinish(cl->queue);
    if (st == AE_SUCCESS && e != CL_SUCCESS)
      st = ae__cl_fail(e, fn, "clFinish");
  }
  for (uint32_t i = 0; st == AE_SUCCESS && i < nr; ++i) {
    const uint32_t c = cells[i];
    const uint64_t *k = cnt + (size_t)c * AE_CL_REP_COUNTERS, *v = rows + (size_t)i * row;
    ae__lg_acc *a = ae__lg_cell_acc(g, c);
    ae__lg_ext *x = a ? ae__lg_cell_ext(g, a) : NULL;
    if (!x) {
      st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory for cell %u", fn, c);
      break;
    }
    atomic_fetch_add_explicit(&x->reports[0], k[AE_CL_REP_REPORTS0], memory_order_relaxed);
    atomic_fetch_add_explicit(&x->reports[1], k[AE_CL_REP_REPORTS0 + 1], memory_order_relaxed);
    atomic_fetch_add_explicit(&x->occluded, k[AE_CL_REP_OCCLUDED], memory_order_relaxed);
    atomic_fetch_add_explicit(&x->adaptive, k[AE_CL_REP_ADAPTIVE], memory_order_relaxed);
    atomic_fetch_add_explicit(&x->skipped, k[AE_CL_REP_SKIPPED], memory_order_relaxed);
    for (size_t j = 0; j < row; ++j)
      if (v[j])
        atomic_fetch_add_explicit(&x->v[j], v[j], memory_order_relaxed);
    /* as the host's reports: skipped ones change no data */
    if (k[AE_CL_REP_REPORTS0] + k[AE_CL_REP_REPORTS0 + 1])
      ae__lg_mark_dirty(g, c);
  }
  free(cnt);
  free(cells);
  free(rows);
  if (st == AE_SUCCESS)
    st = rep_clear(dg, fn);
  return st;
}
