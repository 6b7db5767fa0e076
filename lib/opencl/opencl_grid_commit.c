/* adaptenv_opencl: the light grid's commit on the device. */
#include "opencl/opencl_internal.h"

/* ---- the commit on the device ---------------------------------------------- */

/* Candidates a launch of ae_k_commit_cell takes (its scratch: 24 bytes a
   tile each). */
#define AE_COMMIT_CHUNK 1024u

ae_status ae_opencl_grid_commit(ae_opencl_grid *dg, uint32_t *out_active_cells) {
  const char *fn = "ae_opencl_grid_commit";
  if (!dg)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (!dg->acc)
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: device %s lacks cl_khr_int64_base_atomics",
                           fn, dg->cl->name);
  if (dg->cell_mean)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: a grid with AE_MIS_CELL_MEAN commits on the host only "
                           "(ae_opencl_grid_merge_learning, ae_light_grid_commit, "
                           "ae_opencl_grid_update)",
                           fn);
  ae_opencl *cl = dg->cl;
  const uint32_t nc = dg->num_cells, nt = dg->num_tiles;
  uint32_t *state = (uint32_t *)malloc(sizeof(uint32_t) * nc); /* then: per candidate */
  uint32_t *cand = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  uint32_t *slot = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  cl_mem mstate = NULL, mcand = NULL, mcum = NULL, mres = NULL, mown = NULL, mw = NULL, mf = NULL,
         mrows = NULL, mslot = NULL, mcdf = NULL, mcs = NULL;
  ae_status st = state && cand && slot
                     ? AE_SUCCESS
                     : ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  /* 1. which cells have enough points; the host lists them (4 bytes a cell
     each way: the accumulators and CDFs stay on the device) */
  cl_uint unt = nt, unc = nc, minp = dg->min_points;
  cl_kernel k = cl->kernels[AE_K_COMMIT_CLASSIFY];
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, 4 * (size_t)nc, NULL, &mstate, NULL);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 0, dg->acc, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 1, sizeof unt, &unt, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 2, sizeof unc, &unc, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 3, sizeof minp, &minp, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 4, mstate, fn);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, nc, 0, fn);
  if (st == AE_SUCCESS) st = ae__cl_read(cl, mstate, 4 * (size_t)nc, state, fn);
  uint32_t ncand = 0;
  for (uint32_t c = 0; st == AE_SUCCESS && c < nc; ++c) {
    slot[c] = AE_LG_NO_SLOT;
    if (state[c] == AE_CL_CELL_CANDIDATE)
      cand[ncand++] = c;
  }
  /* 2. the candidates' distributions and states */
  const uint32_t chunk = ncand < AE_COMMIT_CHUNK ? ncand : AE_COMMIT_CHUNK;
  if (st == AE_SUCCESS && ncand) {
    const cl_mem_flags rw = CL_MEM_READ_WRITE;
    const size_t per_chunk = (size_t)chunk * nt;
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * (size_t)ncand, cand, &mcand, NULL);
    if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, rw, 4 * (size_t)ncand * nt, NULL, &mcum, NULL);
    if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, rw, 4 * (size_t)ncand, NULL, &mres, NULL);
    if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, rw, 8 * per_chunk, NULL, &mown, NULL);
    if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, rw, 8 * per_chunk, NULL, &mw, NULL);
    if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, rw, 8 * per_chunk, NULL, &mf, NULL);
    if (st == AE_SUCCESS) st = ae__cl_buffer(cl, fn, rw, 4 * (size_t)chunk, NULL, &mrows, NULL);
    k = cl->kernels[AE_K_COMMIT_CELL];
    cl_uint cx = dg->host_grid.cells_x, cy = dg->host_grid.cells_y, one = 1;
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 0, dg->acc, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 1, sizeof unt, &unt, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 2, sizeof cx, &cx, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 3, sizeof cy, &cy, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 4, mcand, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 6, sizeof dg->pool_k, &dg->pool_k, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 7, sizeof dg->alpha, &dg->alpha, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 8, sizeof dg->min_gain, &dg->min_gain, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 9, dg->energy_share, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 10, dg->base_prob, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 11, mown, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 12, mw, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 13, mf, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 14, mrows, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 15, sizeof one, &one, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 16, NULL, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 17, mcum, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 18, mres, fn);
    const uint32_t L = ae__cl_wg(cl, k);
    for (uint32_t first = 0; st == AE_SUCCESS && first < ncand; first += chunk) {
      cl_uint f0 = first;
      uint32_t groups = ncand - first < chunk ? ncand - first : chunk;
      st = ae__cl_set_arg(k, 5, sizeof f0, &f0, fn);
      if (st == AE_SUCCESS) st = ae__cl_run(cl, k, (size_t)groups * L, L, fn);
    }
    if (st == AE_SUCCESS) st = ae__cl_read(cl, mres, 4 * (size_t)ncand, state, fn);
  }
  /* 3. slots in cell order, as the core compacts them; state[i] becomes
     candidate i's slot */
  uint32_t active = 0;
  for (uint32_t i = 0; st == AE_SUCCESS && i < ncand; ++i) {
    if (state[i] == AE_CL_CELL_FAILED)
      st = ae_report_error(AE_ERROR_ZERO_ENERGY, "%s: cell %u could not be quantized", fn, cand[i]);
    else if (state[i] == AE_CL_CELL_ADAPTIVE)
      slot[cand[i]] = active++;
    state[i] = slot[cand[i]];
  }
  const size_t cdf_n = (size_t)active * nt;
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * nc, slot, &mslot, NULL);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(uint32_t) * cdf_n, NULL, &mcdf, NULL);
  if (st == AE_SUCCESS && active) {
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * (size_t)ncand, state, &mcs, NULL);
    cl_ulong count = (cl_ulong)ncand * nt;
    k = cl->kernels[AE_K_COMMIT_LAYOUT];
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 0, sizeof unt, &unt, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 1, sizeof count, &count, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 2, mcs, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 3, mcum, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 4, mcdf, fn);
    if (st == AE_SUCCESS) st = ae__cl_run(cl, k, (size_t)count, 0, fn);
  }
  ae_cl_grid hg = dg->host_grid;
  hg.committed = 1;
  hg.num_active = active;
  if (st == AE_SUCCESS) st = ae__cl_write(cl, dg->grid, sizeof hg, &hg, fn);
  if (st == AE_SUCCESS) {
    ae__cl_release_mem(cl, &dg->slot);
    ae__cl_release_mem(cl, &dg->cell_cdf);
    dg->slot = mslot;
    dg->cell_cdf = mcdf;
    mslot = mcdf = NULL;
    dg->cdf_entries = cdf_n;
    dg->host_grid = hg;
    if (out_active_cells)
      *out_active_cells = active;
  }
  cl_mem *ms[11] = {&mstate, &mcand, &mcum, &mres, &mown, &mw,
                    &mf,     &mrows, &mslot, &mcdf, &mcs};
  for (int i = 0; i < 11; ++i)
    ae__cl_release_mem(cl, ms[i]);
  free(state);
  free(cand);
  free(slot);
  return st;
}
