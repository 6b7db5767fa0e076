/* adaptenv_opencl: the batch queries of device samplers and light grids (with
   their argument checks). */
#include "opencl/opencl_internal.h"

/* ---- batch queries -------------------------------------------------------- */

ae_status ae__cl_check_count(size_t count, const char *fn) {
  if (count > 0xFFFFFFFFu / 3)
    return ae_report_error(AE_ERROR_TOO_LARGE, "%s: %zu queries exceed one call's limit", fn, count);
  return AE_SUCCESS;
}

static ae_status check_u(size_t count, const float *u, const char *fn) {
  for (size_t i = 0; i < 2 * count; ++i)
    if (!(u[i] >= 0.0f && u[i] <= 1.0f))
      return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: u[%zu] = %g is outside [0, 1]", fn, i,
                             (double)u[i]);
  return AE_SUCCESS;
}

static ae_status check_dirs(size_t count, const float *d, const char *fn) {
  for (size_t i = 0; i < count; ++i)
    if (!ae__direction_ok(d + 3 * i))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                             "%s: direction %zu is zero or not finite", fn, i);
  return AE_SUCCESS;
}

/* The list of directions near a pixel edge that ae_k_pdf and ae_k_grid_pdf
   leave to their fix kernels: room for `count`, its length set to 0. */
static ae_status fix_prepare(ae_opencl_sampler *d, size_t count, const char *fn) {
  ae_opencl *cl = d->cl;
  if (d->fix_size < 4 * (count + 1)) {
    ae__cl_release_mem(cl, &d->fix);
    d->fix_size = 0;
    ae_status st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, 4 * (count + 1), NULL, &d->fix, NULL);
    if (st != AE_SUCCESS)
      return st;
    d->fix_size = 4 * (count + 1);
  }
  static const cl_uint zero = 0; /* static: the write is not waited for */
  cl_int e =
      clEnqueueWriteBuffer(cl->queue, d->fix, CL_FALSE, 0, sizeof zero, &zero, 0, NULL, NULL);
  return e == CL_SUCCESS ? AE_SUCCESS : ae__cl_fail(e, fn, "clEnqueueWriteBuffer");
}

ae_status ae_opencl_sample_batch_mem(ae_opencl_sampler *d, size_t count, cl_mem u, cl_mem dir,
                                     cl_mem pdf, cl_mem tile, cl_mem pixel) {
  const char *fn = "ae_opencl_sample_batch";
  if (!d || (count && !u))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__cl_check_count(count, fn);
  cl_kernel k = d->cl->kernels[AE_K_SAMPLE];
  cl_uint n = (cl_uint)count;
  if (st == AE_SUCCESS) st = ae_opencl_sampler_set_args(d, k, 0);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 7, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 8, u, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 9, dir, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 10, pdf, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 11, tile, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 12, pixel, fn);
  const size_t lanes = d->cl->lanes;
  if (st == AE_SUCCESS) st = ae__cl_run(d->cl, k, (count + lanes - 1) / lanes, 0, fn);
  return st;
}

ae_status ae_opencl_pdf_batch_mem(ae_opencl_sampler *d, size_t count, cl_mem dir, cl_mem pdf,
                                  cl_mem pixel) {
  const char *fn = "ae_opencl_pdf_batch";
  if (!d || (count && (!dir || !pdf)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__cl_check_count(count, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = d->cl;
  if ((st = fix_prepare(d, count, fn)) != AE_SUCCESS)
    return st;
  cl_uint nfix = 0;
  cl_kernel k = cl->kernels[AE_K_PDF];
  cl_uint n = (cl_uint)count;
  st = ae_opencl_sampler_set_args(d, k, 0);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 7, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 8, dir, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 9, pdf, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 10, pixel, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 11, d->fix, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 12, d->tile_p, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 13, d->tile_look, fn);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, ae__cl_pdf_work_items(cl, count), 0, fn);
  if (st == AE_SUCCESS) st = ae__cl_read(cl, d->fix, sizeof nfix, &nfix, fn);
  if (st == AE_SUCCESS && nfix) {
    k = cl->kernels[AE_K_PDF_FIX];
    st = ae_opencl_sampler_set_args(d, k, 0);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 7, dir, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 8, pdf, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 9, pixel, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 10, d->fix, fn);
    if (st == AE_SUCCESS) st = ae__cl_run(cl, k, nfix, 0, fn);
  }
  return st;
}

ae_status ae_opencl_sample_batch(ae_opencl_sampler *d, size_t count, const float *u, float *dir,
                                 float *pdf, uint32_t *tile, uint32_t *pixel) {
  const char *fn = "ae_opencl_sample_batch";
  if (!d || (count && !u))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__cl_check_count(count, fn);
  if (st == AE_SUCCESS) st = check_u(count, u, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = d->cl;
  ae__io *io = &d->io;
  st = ae__cl_io_get(cl, io, 0, 8 * count, fn);
  if (st == AE_SUCCESS && dir) st = ae__cl_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS && pdf) st = ae__cl_io_get(cl, io, 2, 4 * count, fn);
  if (st == AE_SUCCESS && tile) st = ae__cl_io_get(cl, io, 3, 4 * count, fn);
  if (st == AE_SUCCESS && pixel) st = ae__cl_io_get(cl, io, 4, 8 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_write(cl, io->mem[0], 8 * count, u, fn);
  if (st == AE_SUCCESS)
    st = ae_opencl_sample_batch_mem(d, count, io->mem[0], dir ? io->mem[1] : NULL,
                                    pdf ? io->mem[2] : NULL, tile ? io->mem[3] : NULL,
                                    pixel ? io->mem[4] : NULL);
  if (st == AE_SUCCESS && dir) st = ae__cl_read(cl, io->mem[1], 12 * count, dir, fn);
  if (st == AE_SUCCESS && pdf) st = ae__cl_read(cl, io->mem[2], 4 * count, pdf, fn);
  if (st == AE_SUCCESS && tile) st = ae__cl_read(cl, io->mem[3], 4 * count, tile, fn);
  if (st == AE_SUCCESS && pixel) st = ae__cl_read(cl, io->mem[4], 8 * count, pixel, fn);
  return st;
}

ae_status ae_opencl_pdf_batch(ae_opencl_sampler *d, size_t count, const float *dir, float *pdf,
                              uint32_t *pixel) {
  const char *fn = "ae_opencl_pdf_batch";
  if (!d || (count && (!dir || !pdf)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__cl_check_count(count, fn);
  if (st == AE_SUCCESS) st = check_dirs(count, dir, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = d->cl;
  ae__io *io = &d->io;
  st = ae__cl_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 2, 4 * count, fn);
  if (st == AE_SUCCESS && pixel) st = ae__cl_io_get(cl, io, 4, 8 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_write(cl, io->mem[1], 12 * count, dir, fn);
  if (st == AE_SUCCESS)
    st = ae_opencl_pdf_batch_mem(d, count, io->mem[1], io->mem[2], pixel ? io->mem[4] : NULL);
  if (st == AE_SUCCESS) st = ae__cl_read(cl, io->mem[2], 4 * count, pdf, fn);
  if (st == AE_SUCCESS && pixel) st = ae__cl_read(cl, io->mem[4], 8 * count, pixel, fn);
  return st;
}

ae_status ae__cl_check_cells(const ae_opencl_grid *dg, size_t count, const uint32_t *cells,
                             const char *fn) {
  for (size_t i = 0; i < count; ++i)
    if (cells[i] >= dg->num_cells)
      return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: cell %u >= %u", fn, cells[i],
                             dg->num_cells);
  return AE_SUCCESS;
}

ae_status ae_opencl_grid_sample_batch(ae_opencl_grid *dg, size_t count, const uint32_t *cells,
                                      const float *u, float *dir, float *pdf, uint32_t *tile,
                                      uint32_t *pixel) {
  const char *fn = "ae_opencl_grid_sample_batch";
  if (!dg || (count && (!u || !cells)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__cl_check_count(count, fn);
  if (st == AE_SUCCESS) st = check_u(count, u, fn);
  if (st == AE_SUCCESS) st = ae__cl_check_cells(dg, count, cells, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = dg->cl;
  ae__io *io = &dg->io;
  cl_mem mcells = NULL;
  st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * count, cells, &mcells, NULL);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 0, 8 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 2, 4 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 3, 4 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 4, 8 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_write(cl, io->mem[0], 8 * count, u, fn);
  cl_kernel k = cl->kernels[AE_K_GRID_SAMPLE];
  cl_uint n = (cl_uint)count;
  if (st == AE_SUCCESS) st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
  if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 7);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 10, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 11, mcells, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 12, io->mem[0], fn);
  for (int i = 1; i <= 4 && st == AE_SUCCESS; ++i)
    st = ae__cl_set_mem(k, 12 + (cl_uint)i, io->mem[i], fn);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, count, 0, fn);
  if (st == AE_SUCCESS && dir) st = ae__cl_read(cl, io->mem[1], 12 * count, dir, fn);
  if (st == AE_SUCCESS && pdf) st = ae__cl_read(cl, io->mem[2], 4 * count, pdf, fn);
  if (st == AE_SUCCESS && tile) st = ae__cl_read(cl, io->mem[3], 4 * count, tile, fn);
  if (st == AE_SUCCESS && pixel) st = ae__cl_read(cl, io->mem[4], 8 * count, pixel, fn);
  ae__cl_release_mem(cl, &mcells);
  return st;
}

ae_status ae_opencl_grid_pdf_batch(ae_opencl_grid *dg, size_t count, const uint32_t *cells,
                                   const float *dir, float *pdf) {
  const char *fn = "ae_opencl_grid_pdf_batch";
  if (!dg || (count && (!dir || !cells || !pdf)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__cl_check_count(count, fn);
  if (st == AE_SUCCESS) st = check_dirs(count, dir, fn);
  if (st == AE_SUCCESS) st = ae__cl_check_cells(dg, count, cells, fn);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = dg->cl;
  ae__io *io = &dg->io;
  cl_mem mcells = NULL;
  st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, 4 * count, cells, &mcells, NULL);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 2, 4 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_write(cl, io->mem[1], 12 * count, dir, fn);
  if (st == AE_SUCCESS) st = fix_prepare(dg->sampler, count, fn);
  cl_kernel k = cl->kernels[AE_K_GRID_PDF];
  cl_uint n = (cl_uint)count, nfix = 0;
  cl_mem fix = dg->sampler->fix;
  if (st == AE_SUCCESS) st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
  if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 7);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 10, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 11, mcells, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 12, io->mem[1], fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 13, io->mem[2], fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 14, fix, fn);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, ae__cl_pdf_work_items(cl, count), 0, fn);
  if (st == AE_SUCCESS) st = ae__cl_read(cl, fix, sizeof nfix, &nfix, fn);
  if (st == AE_SUCCESS && nfix) {
    k = cl->kernels[AE_K_GRID_PDF_FIX];
    st = ae_opencl_sampler_set_args(dg->sampler, k, 0);
    if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 7);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 10, mcells, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 11, io->mem[1], fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 12, io->mem[2], fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 13, fix, fn);
    if (st == AE_SUCCESS) st = ae__cl_run(cl, k, nfix, 0, fn);
  }
  if (st == AE_SUCCESS) st = ae__cl_read(cl, io->mem[2], 4 * count, pdf, fn);
  ae__cl_release_mem(cl, &mcells);
  return st;
}

ae_status ae_opencl_grid_cell_of_point_batch(ae_opencl_grid *dg, size_t count,
                                             const float *points, uint32_t *cells) {
  const char *fn = "ae_opencl_grid_cell_of_point_batch";
  if (!dg || (count && (!points || !cells)))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  ae_status st = ae__cl_check_count(count, fn);
  for (size_t i = 0; st == AE_SUCCESS && i < 3 * count; ++i)
    if (!isfinite(points[i]))
      st = ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: point %zu is not finite", fn, i / 3);
  if (st != AE_SUCCESS || count == 0)
    return st;
  ae_opencl *cl = dg->cl;
  ae__io *io = &dg->io;
  st = ae__cl_io_get(cl, io, 1, 12 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_io_get(cl, io, 3, 4 * count, fn);
  if (st == AE_SUCCESS) st = ae__cl_write(cl, io->mem[1], 12 * count, points, fn);
  cl_kernel k = cl->kernels[AE_K_CELL_OF_POINT];
  cl_uint n = (cl_uint)count;
  if (st == AE_SUCCESS) st = ae_opencl_grid_set_args(dg, k, 0);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 3, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 4, io->mem[1], fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 5, io->mem[3], fn);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, count, 0, fn);
  if (st == AE_SUCCESS) st = ae__cl_read(cl, io->mem[3], 4 * count, cells, fn);
  return st;
}
