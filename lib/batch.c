/* The batch API: argument checks, ISA choice, the scalar batch path. */
#include "batch_internal.h"
#include "config_struct.h"

#include <string.h>

void ae_batch_options_init(ae_batch_options *options) {
  if (!options)
    return;
  memset(options, 0, sizeof *options);
  options->struct_size = sizeof *options;
}

static ae_status ae_batch_pick_isa(const ae_sampler *s, const ae_batch_options *options,
                                   const char *function, ae_isa *out) {
  ae_batch_options opt;
  ae_batch_options_init(&opt);
  if (options) {
    ae_status st = ae__read_config(&opt, sizeof opt, options, sizeof opt, function,
                                   "ae_batch_options");
    if (st != AE_SUCCESS)
      return st;
  }
  ae_isa isa = opt.isa;
  if ((int)isa < (int)AE_ISA_AUTO || (int)isa > (int)AE_ISA_AVX512)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: unknown ISA %d", function, (int)isa);
  if (isa == AE_ISA_AUTO)
    isa = ae_batch_isa();
  else if (!ae__cpu_has(isa))
    return ae_report_error(AE_ERROR_UNSUPPORTED, "%s: this CPU or build cannot run %s", function,
                           ae_isa_name(isa));
  /* The SIMD kernels index the tables with 32-bit gathers. */
  if (s->constant || s->table_entries > AE_SIMD_MAX_ENTRIES ||
      s->row_entries > AE_SIMD_MAX_ENTRIES)
    isa = AE_ISA_SCALAR;
  *out = isa;
  return AE_SUCCESS;
}

static void ae_sample_batch_scalar(const ae_sampler *s, size_t begin, size_t end,
                                   const ae_batch_uniforms *u, const ae_batch_samples *out) {
  const size_t us = u->stride ? u->stride : 1;
  for (size_t i = begin; i < end; ++i) {
    ae_sample smp;
    ae__sample_bits(s, ae__u_bits(u->u0[i * us]), ae__u_bits(u->u1[i * us]), &smp);
    ae__batch_store(out, i, smp.direction, smp.pdf, smp.tile, smp.pixel_x, smp.pixel_y);
  }
}

static void ae_pdf_batch_scalar(const ae_sampler *s, size_t begin, size_t end,
                                const ae_batch_directions *d, float *pdf, size_t pdf_stride) {
  const size_t ds = d->stride ? d->stride : 1, ps = pdf_stride ? pdf_stride : 1;
  for (size_t i = begin; i < end; ++i) {
    const float dir[3] = {d->x[i * ds], d->y[i * ds], d->z[i * ds]};
    pdf[i * ps] = ae__pdf_of(s, dir);
  }
}

ae_status ae_sampler_sample_batch(const ae_sampler *sampler, size_t count,
                                  const ae_batch_uniforms *u, const ae_batch_samples *out,
                                  const ae_batch_options *options) {
  static const char fn[] = "ae_sampler_sample_batch";
  if (!sampler || !u || !out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (count == 0)
    return AE_SUCCESS;
  if (!u->u0 || !u->u1)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL uniform array", fn);
  if ((out->dir_x != NULL) != (out->dir_y != NULL) || (out->dir_x != NULL) != (out->dir_z != NULL))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: give all three direction arrays or none", fn);
  ae_isa isa = AE_ISA_SCALAR;
  ae_status st = ae_batch_pick_isa(sampler, options, fn, &isa);
  if (st != AE_SUCCESS)
    return st;
  const size_t us = u->stride ? u->stride : 1;
  for (size_t i = 0; i < count; ++i) {
    float a = u->u0[i * us], b = u->u1[i * us];
    if (!ae__u_ok(a) || !ae__u_ok(b))
      return ae_report_error(AE_ERROR_OUT_OF_RANGE,
                             "%s: u[%zu] = (%g, %g) is outside [0, 1]", fn, i, (double)a,
                             (double)b);
  }
  switch (isa) {
#if AE_HAVE_X86_KERNELS
  case AE_ISA_AVX2:
    ae__sample_batch_avx2(sampler, 0, count, u, out);
    break;
  case AE_ISA_AVX512:
    ae__sample_batch_avx512(sampler, 0, count, u, out);
    break;
#endif
  default:
    ae_sample_batch_scalar(sampler, 0, count, u, out);
    break;
  }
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
  ae_isa isa = AE_ISA_SCALAR;
  ae_status st = ae_batch_pick_isa(sampler, options, fn, &isa);
  if (st != AE_SUCCESS)
    return st;
  const size_t ds = dirs->stride ? dirs->stride : 1;
  for (size_t i = 0; i < count; ++i) {
    const float d[3] = {dirs->x[i * ds], dirs->y[i * ds], dirs->z[i * ds]};
    if (!ae__direction_ok(d))
      return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                             "%s: direction %zu (%g, %g, %g) is zero or not finite", fn, i,
                             (double)d[0], (double)d[1], (double)d[2]);
  }
  switch (isa) {
#if AE_HAVE_X86_KERNELS
  case AE_ISA_AVX2:
    ae__pdf_batch_avx2(sampler, 0, count, dirs, pdf, pdf_stride);
    break;
  case AE_ISA_AVX512:
    ae__pdf_batch_avx512(sampler, 0, count, dirs, pdf, pdf_stride);
    break;
#endif
  default:
    ae_pdf_batch_scalar(sampler, 0, count, dirs, pdf, pdf_stride);
    break;
  }
  return AE_SUCCESS;
}
