/* The batch API: argument checks, ISA choice, the scalar batch path. */
#include "batch/batch_internal.h"
#include "common/config_struct.h"

#include <math.h>
#include <string.h>

void ae_batch_options_init(ae_batch_options *options) {
  if (!options)
    return;
  memset(options, 0, sizeof *options);
  options->struct_size = sizeof *options;
}

/* Branch-free forms of the argument checks (ae__direction_ok, ae__u_ok):
   the batch checks every element before writing anything, so the check runs
   as one pass that only accumulates, and the failing index is searched for
   only when there is one. */
static inline uint32_t dir_bad(const float *x, const float *y, const float *z, size_t i) {
  uint32_t a, b, c;
  memcpy(&a, x + i, 4);
  memcpy(&b, y + i, 4);
  memcpy(&c, z + i, 4);
  const uint32_t E = 0x7F800000u;
  return (uint32_t)((a & E) == E) | (uint32_t)((b & E) == E) | (uint32_t)((c & E) == E) |
         (uint32_t)(((a | b | c) & 0x7FFFFFFFu) == 0);
}

int ae__dirs_ok_scalar(const ae_batch_directions *d, size_t count) {
  const size_t ds = d->stride ? d->stride : 1;
  uint32_t bad = 0;
  for (size_t i = 0; i < count; ++i)
    bad |= dir_bad(d->x, d->y, d->z, i * ds);
  return !bad;
}

static int us_all_ok(const ae_batch_uniforms *u, size_t count) {
  const size_t us = u->stride ? u->stride : 1;
  int ok = 1;
  for (size_t i = 0; i < count; ++i) {
    const float a = u->u0[i * us], b = u->u1[i * us];
    ok &= (a >= 0.0f) & (a <= 1.0f) & (b >= 0.0f) & (b <= 1.0f);
  }
  return ok;
}

/* The arguments' checks: the branch-free pass first, then, only when it
   fails, a scan for the first culprit to name it. */
static ae_status check_uniforms(const ae_batch_uniforms *u, size_t count, const char *fn) {
  if (us_all_ok(u, count))
    return AE_SUCCESS;
  const size_t us = u->stride ? u->stride : 1;
  for (size_t i = 0; i < count; ++i) {
    float a = u->u0[i * us], b = u->u1[i * us];
    if (!ae__u_ok(a) || !ae__u_ok(b))
      return ae_report_error(AE_ERROR_OUT_OF_RANGE,
                             "%s: u[%zu] = (%g, %g) is outside [0, 1]", fn, i, (double)a,
                             (double)b);
  }
  return AE_SUCCESS;
}

/* The arrays of a sample batch: both uniform arrays, and all three output
   direction arrays or none. */
static ae_status check_sample_arrays(const ae_batch_uniforms *u, const ae_batch_samples *out,
                                     const char *fn) {
  if (!u->u0 || !u->u1)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL uniform array", fn);
  if ((out->dir_x != NULL) != (out->dir_y != NULL) || (out->dir_x != NULL) != (out->dir_z != NULL))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: give all three direction arrays or none", fn);
  return AE_SUCCESS;
}

static ae_status check_directions(const ae__batch_kernels *k, const ae_batch_directions *dirs,
                                  size_t count, const char *fn) {
  if (k->dirs_ok(dirs, count))
    return AE_SUCCESS;
  const size_t ds = dirs->stride ? dirs->stride : 1;
  for (size_t i = 0; i < count; ++i) {
    const float d[3] = {dirs->x[i * ds], dirs->y[i * ds], dirs->z[i * ds]};
    if (!ae__direction_ok(d))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                             "%s: direction %zu (%g, %g, %g) is zero or not finite", fn, i,
                             (double)d[0], (double)d[1], (double)d[2]);
  }
  return AE_SUCCESS;
}

/* The kernels of a call: the sampler's (options NULL or isa AUTO) or those of
   the ISA the options force. reads_tables: the call reads the sampler's
   tables, which the SIMD kernels may not be able to index. */
static ae_status pick_kernels(const ae_sampler *s, int reads_tables,
                              const ae_batch_options *options, const char *function,
                              const ae__batch_kernels **out) {
  ae_batch_options opt;
  ae_batch_options_init(&opt);
  if (options) {
    ae_status st = ae__read_config(&opt, sizeof opt, options, sizeof opt, function,
                                   "ae_batch_options");
    if (st != AE_SUCCESS)
      return st;
  }
  const ae__batch_kernels *k = s->batch;
  if (opt.isa != AE_ISA_AUTO) {
    ae_isa isa = AE_ISA_SCALAR;
    ae_status st = ae__resolve_isa(opt.isa, function, &isa);
    if (st != AE_SUCCESS)
      return st;
    k = ae__batch_kernels_for(isa);
  }
  if (reads_tables && !s->batch_reads_tables)
    k = &ae__batch_kernels_scalar;
  *out = k;
  return AE_SUCCESS;
}

/* ---- the scalar kernels ---- */

static void sample_batch_scalar(const ae_sampler *s, size_t begin, size_t end,
                                const ae_batch_uniforms *u, const ae_batch_samples *out) {
  const size_t us = u->stride ? u->stride : 1;
  for (size_t i = begin; i < end; ++i) {
    ae_sample smp;
    uint32_t U[2];
    ae__u_pair(u->u0[i * us], u->u1[i * us], U);
    ae__sample_bits(s, U[0], U[1], &smp);
    ae__batch_store(out, i, smp.direction, smp.pdf, smp.tile, smp.pixel_x, smp.pixel_y);
  }
}

static void pdf_batch_scalar(const ae_sampler *s, size_t begin, size_t end,
                             const ae_batch_directions *d, float *pdf, size_t pdf_stride) {
  const size_t ds = d->stride ? d->stride : 1, ps = pdf_stride ? pdf_stride : 1;
  for (size_t i = begin; i < end; ++i) {
    const float dir[3] = {d->x[i * ds], d->y[i * ds], d->z[i * ds]};
    pdf[i * ps] = ae__pdf_of(s, dir);
  }
}

static void lg_sample_batch_scalar(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                                   size_t begin, size_t end, const ae_batch_uniforms *u,
                                   const ae_batch_samples *out) {
  const size_t us = u->stride ? u->stride : 1;
  for (size_t i = begin; i < end; ++i) {
    const size_t a = i + AE_LG_SAMPLE_AHEAD;
    uint32_t U[2];
    if (a < end) {
      ae__u_pair(u->u0[a * us], u->u1[a * us], U);
      ae__lg_prefetch_sample(g, cells[a * cs], U[0]);
    }
    ae_sample smp;
    ae__u_pair(u->u0[i * us], u->u1[i * us], U);
    ae__lg_sample_bits(g, cells[i * cs], U[0], U[1], &smp);
    ae__batch_store(out, i, smp.direction, smp.pdf, smp.tile, smp.pixel_x, smp.pixel_y);
  }
}

static void lg_pdf_batch_scalar(const ae_light_grid *g, const uint32_t *cells, size_t cs,
                                size_t begin, size_t end, const ae_batch_directions *d,
                                float *pdf, size_t pdf_stride) {
  const size_t ds = d->stride ? d->stride : 1, ps = pdf_stride ? pdf_stride : 1;
  for (size_t i = begin; i < end; ++i) {
    const float dir[3] = {d->x[i * ds], d->y[i * ds], d->z[i * ds]};
    pdf[i * ps] = ae__lg_pdf_of(g, cells[i * cs], dir);
  }
}

static void lg_cells_batch_scalar(const ae_light_grid *g, int points, size_t begin, size_t end,
                                  const ae_batch_directions *p, uint32_t *cells, size_t cs) {
  const size_t ps = p->stride ? p->stride : 1;
  for (size_t i = begin; i < end; ++i) {
    const float v[3] = {p->x[i * ps], p->y[i * ps], p->z[i * ps]};
    if (points) {
      cells[i * cs] = ae__lg_cell_of_world_point(g, v);
    } else {
      const double d[3] = {v[0], v[1], v[2]};
      cells[i * cs] = ae__lg_cell_of_camera_dir(g, d);
    }
  }
}

const ae__batch_kernels ae__batch_kernels_scalar = {
    sample_batch_scalar, pdf_batch_scalar, lg_sample_batch_scalar, lg_pdf_batch_scalar,
    lg_cells_batch_scalar, ae__dirs_ok_scalar};

const ae__batch_kernels *ae__batch_kernels_for(ae_isa isa) {
#if AE_HAVE_X86_KERNELS
  if (isa == AE_ISA_AVX2)
    return &ae__batch_kernels_avx2;
  if (isa == AE_ISA_AVX512)
    return &ae__batch_kernels_avx512;
#endif
  (void)isa;
  return &ae__batch_kernels_scalar;
}

/* ---- the entry points ---- */

ae_status ae_sampler_sample_batch(const ae_sampler *sampler, size_t count,
                                  const ae_batch_uniforms *u, const ae_batch_samples *out,
                                  const ae_batch_options *options) {
  static const char fn[] = "ae_sampler_sample_batch";
  if (!sampler || !u || !out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (count == 0)
    return AE_SUCCESS;
  ae_status arrays = check_sample_arrays(u, out, fn);
  if (arrays != AE_SUCCESS)
    return arrays;
  const ae__batch_kernels *k = NULL;
  ae_status st = pick_kernels(sampler, 1, options, fn, &k);
  if (st != AE_SUCCESS)
    return st;
  st = check_uniforms(u, count, fn);
  if (st != AE_SUCCESS)
    return st;
  k->sample(sampler, 0, count, u, out);
  return AE_SUCCESS;
}

ae_status ae_sampler_pdf_batch(const ae_sampler *sampler, size_t count,
                               const ae_batch_directions *dirs, float *pdf, size_t pdf_stride,
                               const ae_batch_options *options) {
  static const char fn[] = "ae_sampler_pdf_batch";
  if (!sampler || !dirs || !pdf)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (count == 0)
    return AE_SUCCESS;
  if (!dirs->x || !dirs->y || !dirs->z)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL direction array", fn);
  const ae__batch_kernels *k = NULL;
  ae_status st = pick_kernels(sampler, 1, options, fn, &k);
  if (st != AE_SUCCESS)
    return st;
  st = check_directions(k, dirs, count, fn);
  if (st != AE_SUCCESS)
    return st;
  k->pdf(sampler, 0, count, dirs, pdf, pdf_stride);
  return AE_SUCCESS;
}

/* ---- the light grid ---------------------------------------------------- */

static ae_status lg_pick_kernels(const ae_light_grid *g, const ae_batch_options *options,
                                const char *function, const ae__batch_kernels **out) {
  ae_status st = pick_kernels(g->sampler, 1, options, function, out);
  if (st != AE_SUCCESS)
    return st;
  /* lanes index the cells' layouts with 32-bit gathers too */
  if (g->committed && ae__lg_layout_entries(g->num_tiles, g->num_active) > AE_SIMD_MAX_ENTRIES)
    *out = &ae__batch_kernels_scalar;
  return AE_SUCCESS;
}

static ae_status lg_check_cells(const ae_light_grid *g, size_t count, const uint32_t *cells,
                                size_t cs, const char *function) {
  if (!cells)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL cell array", function);
  for (size_t i = 0; i < count; ++i)
    if (cells[i * cs] >= g->num_cells)
      return ae_report_error(AE_ERROR_OUT_OF_RANGE, "%s: cell[%zu] = %u >= %u", function, i,
                             cells[i * cs], g->num_cells);
  return AE_SUCCESS;
}

/* The checks and the kernel choice that every per-cell grid batch call makes. */
static ae_status lg_prepare(const ae_light_grid *grid, size_t count, const uint32_t *cells,
                            size_t cell_stride, const ae_batch_options *options, const char *fn,
                            size_t *cs, const ae__batch_kernels **k) {
  *cs = cell_stride ? cell_stride : 1;
  ae_status st = lg_check_cells(grid, count, cells, *cs, fn);
  if (st != AE_SUCCESS)
    return st;
  return lg_pick_kernels(grid, options, fn, k);
}

ae_status ae_light_grid_sample_batch(const ae_light_grid *grid, size_t count,
                                     const uint32_t *cells, size_t cell_stride,
                                     const ae_batch_uniforms *u, const ae_batch_samples *out,
                                     const ae_batch_options *options) {
  static const char fn[] = "ae_light_grid_sample_batch";
  if (!grid || !u || !out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (count == 0)
    return AE_SUCCESS;
  ae_status arrays = check_sample_arrays(u, out, fn);
  if (arrays != AE_SUCCESS)
    return arrays;
  size_t cs;
  const ae__batch_kernels *k = NULL;
  ae_status st = lg_prepare(grid, count, cells, cell_stride, options, fn, &cs, &k);
  if (st != AE_SUCCESS)
    return st;
  st = check_uniforms(u, count, fn);
  if (st != AE_SUCCESS)
    return st;
  k->lg_sample(grid, cells, cs, 0, count, u, out);
  return AE_SUCCESS;
}

ae_status ae_light_grid_pdf_batch(const ae_light_grid *grid, size_t count, const uint32_t *cells,
                                  size_t cell_stride, const ae_batch_directions *dirs, float *pdf,
                                  size_t pdf_stride, const ae_batch_options *options) {
  static const char fn[] = "ae_light_grid_pdf_batch";
  if (!grid || !dirs || !pdf)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (count == 0)
    return AE_SUCCESS;
  if (!dirs->x || !dirs->y || !dirs->z)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL direction array", fn);
  size_t cs;
  const ae__batch_kernels *k = NULL;
  ae_status st = lg_prepare(grid, count, cells, cell_stride, options, fn, &cs, &k);
  if (st != AE_SUCCESS)
    return st;
  st = check_directions(k, dirs, count, fn);
  if (st != AE_SUCCESS)
    return st;
  k->lg_pdf(grid, cells, cs, 0, count, dirs, pdf, pdf_stride);
  return AE_SUCCESS;
}

static ae_status lg_cells_batch(const ae_light_grid *grid, int points, size_t count,
                                const ae_batch_directions *p, uint32_t *cells,
                                size_t cell_stride, const ae_batch_options *options,
                                const char *fn) {
  if (!grid || !p || !cells)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (count == 0)
    return AE_SUCCESS;
  if (!p->x || !p->y || !p->z)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL coordinate array", fn);
  const ae__batch_kernels *k = NULL;
  ae_status st = pick_kernels(grid->sampler, 0, options, fn, &k); /* reads no table */
  if (st != AE_SUCCESS)
    return st;
  const size_t ps = p->stride ? p->stride : 1, cs = cell_stride ? cell_stride : 1;
  for (size_t i = 0; i < count; ++i) {
    const float v[3] = {p->x[i * ps], p->y[i * ps], p->z[i * ps]};
    if (points ? !(isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2])) : !ae__direction_ok(v))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: %s %zu (%g, %g, %g) is %s", fn,
                             points ? "point" : "direction", i, (double)v[0], (double)v[1],
                             (double)v[2], points ? "not finite" : "zero or not finite");
  }
  k->lg_cells(grid, points, 0, count, p, cells, cs);
  return AE_SUCCESS;
}

ae_status ae_light_grid_cell_of_point_batch(const ae_light_grid *grid, size_t count,
                                            const ae_batch_directions *points, uint32_t *cells,
                                            size_t cell_stride, const ae_batch_options *options) {
  return lg_cells_batch(grid, 1, count, points, cells, cell_stride, options,
                        "ae_light_grid_cell_of_point_batch");
}

ae_status ae_light_grid_cell_of_direction_batch(const ae_light_grid *grid, size_t count,
                                                const ae_batch_directions *dirs, uint32_t *cells,
                                                size_t cell_stride,
                                                const ae_batch_options *options) {
  return lg_cells_batch(grid, 0, count, dirs, cells, cell_stride, options,
                        "ae_light_grid_cell_of_direction_batch");
}
