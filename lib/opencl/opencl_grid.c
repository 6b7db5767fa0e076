/* adaptenv_opencl: device light grids (upload of the committed grid, buffers,
   learning rays, reports, and the merge of device learning into the CPU grid). */
#include "opencl/opencl_internal.h"

/* ---- light grids ---------------------------------------------------------- */

static ae_status grid_upload_committed(ae_opencl_grid *dg, const ae_light_grid *g,
                                       const char *fn) {
  ae_opencl *cl = dg->cl;
  if (g->num_splits)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: the grid has %u split tiles, which the device code does not "
                           "sample (create the grid with split_tiles = 0)",
                           fn, g->num_splits);
  ae_cl_grid hg;
  memset(&hg, 0, sizeof hg);
  for (int i = 0; i < 9; ++i)
    hg.world_to_camera[i] = g->w2c[i];
  for (int i = 0; i < 3; ++i)
    hg.camera_position[i] = (double)g->cfg.camera_position[i];
  hg.cells_x = g->cells_x;
  hg.cells_y = g->cells_y;
  hg.num_cells = g->num_cells;
  hg.num_tiles = g->num_tiles;
  hg.rotated = (ae_u32)g->rotated;
  hg.committed = (ae_u32)(g->committed && g->slot);
  hg.num_active = hg.committed ? g->num_active : 0;
  dg->host_grid = hg;
  ae__cl_release_mem(cl, &dg->slot);
  ae__cl_release_mem(cl, &dg->cell_cdf);
  ae_status st = AE_SUCCESS;
  if (!dg->grid)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof hg, &hg, &dg->grid, &dg->bytes);
  else
    st = ae__cl_write(cl, dg->grid, sizeof hg, &hg, fn);
  size_t cdf_n = (size_t)hg.num_active * g->num_tiles;
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY,
                       sizeof(uint32_t) * (hg.committed ? g->num_cells : 1),
                       hg.committed ? g->slot : NULL, &dg->slot, NULL);
  /* the device's layouts are dense (slot * num_tiles): the host's have a
     line between every AE_LG_SKEW_CELLS of them (ae__lg_layout_offset) */
  uint32_t *dense = cdf_n ? (uint32_t *)malloc(sizeof(uint32_t) * cdf_n) : NULL;
  if (st == AE_SUCCESS && cdf_n && !dense)
    st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  for (uint32_t a = 0; dense && a < hg.num_active; ++a)
    memcpy(dense + (size_t)a * g->num_tiles, g->cdf + ae__lg_layout_offset(g->num_tiles, a),
           sizeof(uint32_t) * g->num_tiles);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * cdf_n, dense, &dg->cell_cdf,
                       NULL);
  free(dense);
  dg->cdf_entries = cdf_n;
  if (st == AE_SUCCESS)
    st = ae__cl_grid_upload_closed(dg, g, fn);
  return st;
}

ae_status ae_opencl_grid_create(ae_opencl *cl, const ae_light_grid *g, ae_opencl_grid **out) {
  const char *fn = "ae_opencl_grid_create";
  if (!out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
  *out = NULL;
  if (!cl || !g)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (g->sampler->info.table_bits != 32)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: the grid's sampler has %u-bit tables; the device code reads "
                           "32-bit tables only (create the sampler with table_bits 32)",
                           fn, g->sampler->info.table_bits);
  ae_opencl_grid *dg = (ae_opencl_grid *)calloc(1, sizeof *dg);
  if (!dg)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  dg->cl = cl;
  dg->num_cells = g->num_cells;
  dg->num_tiles = g->num_tiles;
  dg->pool_k = g->cfg.pool_points;
  dg->alpha = g->cfg.alpha;
  dg->cell_mean = g->cm_first != NULL;
  dg->min_gain = g->cfg.min_gain;
  dg->min_points = g->cfg.min_points;
  ae_status st = ae_opencl_sampler_upload(cl, g->sampler, &dg->sampler);
  if (st == AE_SUCCESS)
    st = grid_upload_committed(dg, g, fn);
  /* The per-tile learning rays: one into every tile with energy. */
  uint32_t *rt = (uint32_t *)malloc(sizeof(uint32_t) * (g->num_tiles ? g->num_tiles : 1));
  float *rw = (float *)malloc(sizeof(float) * (g->num_tiles ? g->num_tiles : 1));
  if (st == AE_SUCCESS && (!rt || !rw))
    st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  uint32_t n = 0;
  if (st == AE_SUCCESS && g->cfg.estimator == AE_LEARN_PER_TILE_ALL)
    for (uint32_t t = 0; t < g->num_tiles; ++t)
      if (g->base_prob[t] > 0.0) {
        rt[n] = t;
        rw[n++] = (float)g->energy_share[t];
      }
  dg->rays_per_point = n;
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * n, n ? rt : NULL,
                       &dg->ray_tiles, &dg->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(float) * n, n ? rw : NULL,
                       &dg->ray_weights, &dg->bytes);
  free(rt);
  free(rw);
  if (st == AE_SUCCESS && cl->has_int64_atomics)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(double) * g->num_tiles, g->energy_share,
                       &dg->energy_share, &dg->bytes);
  if (st == AE_SUCCESS && cl->has_int64_atomics)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(double) * g->num_tiles, g->base_prob,
                       &dg->base_prob, &dg->bytes);
  if (st == AE_SUCCESS && cl->has_int64_atomics) {
    size_t bytes = sizeof(uint64_t) * (size_t)g->num_cells * AE_CL_ACC_STRIDE(g->num_tiles);
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, bytes, NULL, &dg->acc, &dg->bytes);
    if (st == AE_SUCCESS) {
      cl_ulong zero = 0;
      cl_int e = clEnqueueFillBuffer(cl->queue, dg->acc, &zero, sizeof zero, 0, bytes, 0, NULL, NULL);
      if (e == CL_SUCCESS)
        e = clFinish(cl->queue);
      if (e != CL_SUCCESS)
        st = ae__cl_fail(e, fn, "clEnqueueFillBuffer");
    }
  }
  if (st != AE_SUCCESS) {
    ae_opencl_grid_release(dg);
    return st;
  }
  *out = dg;
  return AE_SUCCESS;
}

ae_status ae_opencl_grid_update(ae_opencl_grid *dg, const ae_light_grid *g) {
  const char *fn = "ae_opencl_grid_update";
  if (!dg || !g)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (g->num_cells != dg->num_cells || g->num_tiles != dg->num_tiles)
    return ae_report_error(AE_ERROR_MISMATCH, "%s: the grid is not the one the device copy was made from",
                           fn);
  return grid_upload_committed(dg, g, fn);
}

void ae_opencl_grid_release(ae_opencl_grid *dg) {
  if (!dg)
    return;
  ae_opencl *cl = dg->cl;
  ae__cl_io_free(cl, &dg->io);
  ae__cl_grid_release_reports(dg);
  cl_mem *ms[8] = {&dg->grid,      &dg->slot,        &dg->cell_cdf,     &dg->acc,
                   &dg->ray_tiles, &dg->ray_weights, &dg->energy_share, &dg->base_prob};
  for (int i = 0; i < 8; ++i)
    ae__cl_release_mem(cl, ms[i]);
  ae_opencl_sampler_release(dg->sampler);
  free(dg);
}

ae_opencl_sampler *ae_opencl_grid_sampler(ae_opencl_grid *dg) { return dg ? dg->sampler : NULL; }

ae_status ae_opencl_grid_buffers_get(const ae_opencl_grid *dg, ae_opencl_grid_buffers *o) {
  if (!dg || !o)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_opencl_grid_buffers_get: NULL argument");
  o->grid = dg->grid;
  o->slot = dg->slot;
  o->cell_cdf = dg->cell_cdf;
  o->acc = dg->acc;
  o->ray_tiles = dg->ray_tiles;
  o->ray_weights = dg->ray_weights;
  o->num_cells = dg->num_cells;
  o->num_tiles = dg->num_tiles;
  o->rays_per_point = dg->rays_per_point;
  o->bytes = dg->bytes + sizeof(uint32_t) * (dg->num_cells + dg->cdf_entries);
  return AE_SUCCESS;
}

ae_status ae_opencl_grid_set_args(const ae_opencl_grid *dg, cl_kernel k, cl_uint a) {
  const char *fn = "ae_opencl_grid_set_args";
  if (!dg || !k)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__cl_set_mem(k, a, dg->grid, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, a + 1, dg->slot, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, a + 2, dg->cell_cdf, fn);
  return st;
}

ae_status ae_opencl_grid_learning_rays_batch(ae_opencl_grid *dg, size_t points,
                                             const uint64_t *seeds, float *dir) {
  const char *fn = "ae_opencl_grid_learning_rays_batch";
  if (!dg || (points && (!seeds || !dir)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (dg->rays_per_point == 0)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: the grid's estimator draws its learning rays on the host only "
                           "(device rays: AE_LEARN_PER_TILE_ALL)",
                           fn);
  const uint32_t rpp = dg->rays_per_point;
  ae_status st = ae__cl_check_count(points * rpp, fn);
  if (st != AE_SUCCESS || points == 0)
    return st;
  ae_opencl *cl = dg->cl;
  cl_mem mseeds = NULL, mdir = NULL;
  st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 8 * points, seeds, &mseeds, NULL);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_WRITE_ONLY, 12 * points * rpp, NULL, &mdir, NULL);
  cl_kernel k = cl->kernels[AE_K_LEARNING_RAYS];
  cl_uint np = (cl_uint)points, r = rpp;
  if (st == AE_SUCCESS) st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 7, sizeof np, &np, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 8, sizeof r, &r, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 9, mseeds, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 10, dg->ray_tiles, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 11, mdir, fn);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, points * rpp, 0, fn);
  if (st == AE_SUCCESS) st = ae__cl_read(cl, mdir, 12 * points * rpp, dir, fn);
  ae__cl_release_mem(cl, &mseeds);
  ae__cl_release_mem(cl, &mdir);
  return st;
}

ae_status ae_opencl_grid_report_batch(ae_opencl_grid *dg, size_t points, uint32_t rpp,
                                      const uint32_t *cells, const uint32_t *tiles,
                                      const float *weights, const float *values) {
  const char *fn = "ae_opencl_grid_report_batch";
  if (!dg || (points && (!cells || (rpp && (!tiles || !weights || !values)))))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (!dg->acc)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: device %s lacks cl_khr_int64_base_atomics",
                           fn, dg->cl->name);
  if (rpp == 0)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: rays_per_point is 0", fn);
  const size_t nr = points * rpp;
  ae_status st = ae__cl_check_count(nr, fn);
  if (st == AE_SUCCESS) st = ae__cl_check_cells(dg, points, cells, fn);
  for (size_t i = 0; st == AE_SUCCESS && i < nr; ++i) {
    if (tiles[i] >= dg->num_tiles)
      st = ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: ray %zu: tile %u >= %u", fn, i, tiles[i],
                           dg->num_tiles);
    else if (!(weights[i] >= 0.0f && weights[i] <= AE_LG_MAX_WEIGHT))
      st = ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: ray %zu: weight %g is not one the "
                           "library handed out", fn, i, (double)weights[i]);
    else if (isnan(values[i]))
      st = ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: value %zu is NaN", fn, i);
  }
  if (st != AE_SUCCESS || points == 0)
    return st;
  ae_opencl *cl = dg->cl;
  cl_mem m[4] = {NULL, NULL, NULL, NULL};
  st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * points, cells, &m[0], NULL);
  if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * nr, tiles, &m[1], NULL);
  if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * nr, weights, &m[2], NULL);
  if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * nr, values, &m[3], NULL);
  cl_kernel k = cl->kernels[AE_K_LEARN_REPORT];
  cl_uint nt = dg->num_tiles, np = (cl_uint)points, r = rpp;
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 0, dg->acc, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 1, sizeof nt, &nt, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 2, sizeof np, &np, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 3, sizeof r, &r, fn);
  for (cl_uint i = 0; i < 4 && st == AE_SUCCESS; ++i)
    st = ae__cl_set_mem(k, 4 + i, m[i], fn);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, nr, 0, fn);
  for (int i = 0; i < 4; ++i)
    ae__cl_release_mem(cl, &m[i]);
  return st;
}

ae_status ae_opencl_grid_merge_learning(ae_opencl_grid *dg, ae_light_grid *g) {
  const char *fn = "ae_opencl_grid_merge_learning";
  if (!dg || !g)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (g->num_cells != dg->num_cells || g->num_tiles != dg->num_tiles)
    return ae_report_error(AE_ERROR_MISMATCH, "%s: the grid is not the one the device copy was made from",
                           fn);
  if (!dg->acc)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: device %s lacks cl_khr_int64_base_atomics",
                           fn, dg->cl->name);
  const size_t stride = AE_CL_ACC_STRIDE(g->num_tiles);
  const size_t bytes = sizeof(uint64_t) * g->num_cells * stride;
  uint64_t *h = (uint64_t *)malloc(bytes);
  if (!h)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory for %zu bytes", fn, bytes);
  ae_status st = ae__cl_read(dg->cl, dg->acc, bytes, h, fn);
  for (uint32_t c = 0; st == AE_SUCCESS && c < g->num_cells; ++c) {
    const uint64_t *src = h + (size_t)c * stride;
    if (src[0] == 0 && src[1] == 0)
      continue; /* no learning point: nothing was reported */
    ae__lg_acc *a = ae__lg_cell_acc(g, c);
    if (!a) {
      st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory for cell %u", fn, c);
      break;
    }
    atomic_fetch_add_explicit(&a->points, src[0], memory_order_relaxed);
    atomic_fetch_add_explicit(&a->rays, src[1], memory_order_relaxed);
    for (uint32_t t = 0; t < g->num_tiles; ++t)
      if (src[2 + t])
        atomic_fetch_add_explicit(&a->a[t], src[2 + t], memory_order_relaxed);
    ae__lg_mark_dirty(g, c);
  }
  free(h);
  if (st == AE_SUCCESS)
    st = ae__cl_grid_merge_reports(dg, g, fn);
  if (st == AE_SUCCESS) {
    cl_ulong zero = 0;
    cl_int e = clEnqueueFillBuffer(dg->cl->queue, dg->acc, &zero, sizeof zero, 0, bytes, 0, NULL,
                                   NULL);
    if (e == CL_SUCCESS)
      e = clFinish(dg->cl->queue);
    if (e != CL_SUCCESS)
      st = ae__cl_fail(e, fn, "clEnqueueFillBuffer");
  }
  return st;
}
