/* adaptenv_opencl: device buffers (with the device-memory budget), the scratch
   I/O slots, argument setting and kernel launches. */
#include "opencl/opencl_internal.h"

/* ---- buffers -------------------------------------------------------------- */

ae_status ae__cl_buffer(ae_opencl *cl, const char *fn, cl_mem_flags flags, size_t bytes,
                        const void *host, cl_mem *out, size_t *account) {
  if (bytes == 0)
    bytes = 8;
  if ((cl->max_alloc && bytes > cl->max_alloc) ||
      (cl->max_total && cl->used + bytes > cl->max_total))
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY,
                           "%s: out of device memory: a %zu-byte buffer exceeds the limit of %s "
                           "(max allocation %llu, total %llu, in use %llu bytes)",
                           fn, bytes, cl->name, (unsigned long long)cl->max_alloc,
                           (unsigned long long)cl->max_total, (unsigned long long)cl->used);
  cl_int e;
  if (host && !(flags & CL_MEM_USE_HOST_PTR))
    flags |= CL_MEM_COPY_HOST_PTR;
  *out = clCreateBuffer(cl->context, flags, bytes, (void *)host, &e);
  if (e != CL_SUCCESS) {
    *out = NULL;
    return ae__cl_fail(e, fn, "clCreateBuffer");
  }
  cl->used += bytes;
  if (account)
    *account += bytes;
  return AE_SUCCESS;
}

void ae__cl_release_mem(ae_opencl *cl, cl_mem *m) {
  if (*m) {
    size_t sz = 0;
    if (clGetMemObjectInfo(*m, CL_MEM_SIZE, sizeof sz, &sz, NULL) == CL_SUCCESS && sz <= cl->used)
      cl->used -= sz;
    clReleaseMemObject(*m);
    *m = NULL;
  }
}

/* Scratch I/O buffer slot i of at least `bytes`. */
ae_status ae__cl_io_get(ae_opencl *cl, ae__io *io, int i, size_t bytes, const char *fn) {
  if (io->mem[i] && io->size[i] >= bytes)
    return AE_SUCCESS;
  ae__cl_release_mem(cl, &io->mem[i]);
  io->size[i] = 0;
  ae_status st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, bytes, NULL, &io->mem[i], NULL);
  if (st == AE_SUCCESS)
    io->size[i] = bytes ? bytes : 8;
  return st;
}

void ae__cl_io_free(ae_opencl *cl, ae__io *io) {
  for (int i = 0; i < 5; ++i)
    ae__cl_release_mem(cl, &io->mem[i]);
}

ae_status ae__cl_write(ae_opencl *cl, cl_mem m, size_t bytes, const void *p, const char *fn) {
  cl_int e = clEnqueueWriteBuffer(cl->queue, m, CL_TRUE, 0, bytes, p, 0, NULL, NULL);
  return e == CL_SUCCESS ? AE_SUCCESS : ae__cl_fail(e, fn, "clEnqueueWriteBuffer");
}

ae_status ae__cl_read(ae_opencl *cl, cl_mem m, size_t bytes, void *p, const char *fn) {
  cl_int e = clEnqueueReadBuffer(cl->queue, m, CL_TRUE, 0, bytes, p, 0, NULL, NULL);
  return e == CL_SUCCESS ? AE_SUCCESS : ae__cl_fail(e, fn, "clEnqueueReadBuffer");
}

ae_status ae__cl_set_arg(cl_kernel k, cl_uint i, size_t size, const void *v, const char *fn) {
  cl_int e = clSetKernelArg(k, i, size, v);
  return e == CL_SUCCESS ? AE_SUCCESS : ae__cl_fail(e, fn, "clSetKernelArg");
}

ae_status ae__cl_set_mem(cl_kernel k, cl_uint i, cl_mem m, const char *fn) {
  return ae__cl_set_arg(k, i, sizeof(cl_mem), m ? (const void *)&m : NULL, fn);
}

ae_status ae__cl_run(ae_opencl *cl, cl_kernel k, size_t global, size_t local, const char *fn) {
  if (global == 0)
    return AE_SUCCESS;
  if (!local && cl->batch_local)
    local = cl->batch_local;
  size_t g = local ? (global + local - 1) / local * local : global;
  cl_int e = clEnqueueNDRangeKernel(cl->queue, k, 1, NULL, &g, local ? &local : NULL, 0, NULL,
                                    NULL);
  if (e == CL_SUCCESS)
    e = clFinish(cl->queue);
  return e == CL_SUCCESS ? AE_SUCCESS : ae__cl_fail(e, fn, "clEnqueueNDRangeKernel");
}

/* Work-items of a pdf kernel for `count` queries (AE_CL_PDF_GROUPS). */
size_t ae__cl_pdf_work_items(const ae_opencl *cl, size_t count) {
  const size_t per = cl->lanes == 8 ? 8 * (size_t)AE_CL_PDF_GROUPS : cl->lanes;
  return (count + per - 1) / per;
}

uint32_t ae__cl_wg(ae_opencl *cl, cl_kernel k) {
  size_t kw = 0;
  if (clGetKernelWorkGroupInfo(k, cl->device, CL_KERNEL_WORK_GROUP_SIZE, sizeof kw, &kw, NULL) !=
      CL_SUCCESS)
    kw = 1;
  size_t lim = kw < cl->max_wg ? kw : cl->max_wg;
  uint32_t L = cl->build_wg;
  const char *env = getenv("AE_OPENCL_SAT_WG"); /* testing: other work-group sizes */
  if (env && atoi(env) > 0 && atoi(env) <= 256)
    L = (uint32_t)atoi(env);
  while (L > 1 && L > lim)
    L >>= 1;
  return L;
}
