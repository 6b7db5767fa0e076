/* libFuzzer target: the EXR loader (ae_envmap_load_exr) on arbitrary bytes.
   The loader takes a path, so each input is written to one temporary file
   (under $TMPDIR, removed at exit). Statuses must be the documented ones for
   a readable file (never AE_ERROR_IO); a map that loads is sampled and its
   pdf checked. With AE_FUZZ_EXR_STRICT=1 in the environment, a file of less
   than 1 MiB must not give AE_ERROR_OUT_OF_MEMORY either (exr.h: broken or
   truncated files give AE_ERROR_CORRUPT_DATA): the known bug replayed by
   the disabled test fuzz_exr_known_bug_huge_window. */
#define _POSIX_C_SOURCE 200809L
#include "fuzz_common.h"

#include <adaptenv/exr.h>
#include <unistd.h>

static char g_path[4096];

static void remove_file(void) {
  if (g_path[0])
    unlink(g_path);
}

static int prepare(void) {
  if (g_path[0])
    return 1;
  const char *dir = getenv("TMPDIR");
  snprintf(g_path, sizeof g_path, "%s/ae_fuzz_exr_XXXXXX", dir && dir[0] ? dir : "/tmp");
  int fd = mkstemp(g_path);
  if (fd < 0) {
    g_path[0] = '\0';
    return 0;
  }
  close(fd);
  atexit(remove_file);
  return 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (!prepare())
    return 0;
  FILE *f = fopen(g_path, "wb");
  if (!f)
    return 0;
  size_t wrote = size ? fwrite(data, 1, size, f) : 0;
  fclose(f);
  if (wrote != size)
    return 0;
  ae_envmap_options opt;
  ae_envmap_options_init(&opt);
  opt.nonfinite = size && (data[size - 1] & 1) ? AE_NONFINITE_ZERO : AE_NONFINITE_ERROR;
  opt.num_threads = 1;
  ae_envmap *m = NULL;
  ae_status st = ae_envmap_load_exr(g_path, &opt, &m);
  if (st != AE_SUCCESS) {
    FZ_CHECK(m == NULL, "handle set on failure");
    FZ_CHECK(st == AE_ERROR_CORRUPT_DATA || st == AE_ERROR_UNSUPPORTED ||
                 st == AE_ERROR_TOO_LARGE || st == AE_ERROR_OUT_OF_MEMORY ||
                 st == AE_ERROR_INVALID_PIXEL,
             "status %s: %s", ae_status_string(st), ae_last_error_message());
    FZ_CHECK(ae_last_error_message()[0] != '\0', "no message");
    const char *strict = getenv("AE_FUZZ_EXR_STRICT");
    if (strict && strict[0] == '1')
      FZ_CHECK(st != AE_ERROR_OUT_OF_MEMORY || size >= (1u << 20),
               "a %zu-byte file gives AE_ERROR_OUT_OF_MEMORY: %s", size, ae_last_error_message());
    return 0;
  }
  ae_envmap_info mi;
  ae_envmap_get_info(m, &mi);
  FZ_CHECK(isfinite(mi.total_weight) && mi.total_weight >= 0.0, "total weight %g",
           mi.total_weight);
  ae_sampler_config c;
  ae_sampler_config_init(&c);
  c.num_threads = 1;
  ae_sampler *s = NULL;
  st = ae_sampler_create(m, &c, &s);
  if (st == AE_SUCCESS) {
    for (int i = 0; i < 8; ++i) {
      float u[2] = {(float)i / 8.0f, (float)((i * 3) % 8) / 8.0f};
      ae_sample smp;
      FZ_CHECK(ae_sampler_sample(s, u, &smp) == AE_SUCCESS, "sample");
      float pdf = -1.0f;
      FZ_CHECK(ae_sampler_pdf(s, smp.direction, &pdf) == AE_SUCCESS &&
                   fz_same_float(pdf, smp.pdf) && smp.pdf > 0.0f && isfinite(smp.pdf),
               "pdf(sample) %a, sample.pdf %a", (double)pdf, (double)smp.pdf);
    }
  } else {
    FZ_CHECK(st == AE_ERROR_ZERO_ENERGY && mi.positive_pixels == 0, "sampler status %s: %s",
             ae_status_string(st), ae_last_error_message());
  }
  ae_sampler_release(s);
  ae_envmap_release(m);
  return 0;
}
