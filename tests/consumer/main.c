/* Consumer of an installed adaptenv: builds a map from memory, a sampler,
   draws samples and checks them. Exit status 0 on success. Uses only the
   public API, as C99. */
#include <adaptenv/adaptenv.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define W 64
#define H 32

static int fail(const char *what, ae_status status) {
  fprintf(stderr, "consumer: %s: %s (%s)\n", what, ae_status_string(status),
          ae_last_error_message());
  return 1;
}

int main(void) {
  static float pixels[W * H * 3];
  ae_image_view image;
  ae_envmap *map = NULL;
  ae_sampler *sampler = NULL;
  ae_status st;
  int i, rc = 1;

  if (ae_version() != AE_VERSION || strcmp(ae_version_string(), AE_VERSION_STRING) != 0) {
    fprintf(stderr, "consumer: header version %s (%d) but library %s (%u)\n",
            AE_VERSION_STRING, AE_VERSION, ae_version_string(), (unsigned)ae_version());
    return 1;
  }

  /* A dim sky with one bright "sun" pixel block. */
  for (i = 0; i < W * H; ++i) {
    float v = (i / W < H / 2) ? 0.5f : 0.05f;
    if (i / W >= 5 && i / W < 8 && i % W >= 40 && i % W < 43) v = 1000.0f;
    pixels[3 * i + 0] = v;
    pixels[3 * i + 1] = v;
    pixels[3 * i + 2] = v;
  }
  memset(&image, 0, sizeof image);
  image.pixels = pixels;
  image.width = W;
  image.height = H;
  image.channels = 3;
  image.row_stride = 0;

  st = ae_envmap_create(&image, NULL, &map);
  if (st != AE_SUCCESS) return fail("ae_envmap_create", st);
  st = ae_sampler_create(map, NULL, &sampler);
  if (st != AE_SUCCESS) {
    rc = fail("ae_sampler_create", st);
    goto done;
  }

  for (i = 0; i < 16; ++i) {
    const float u[2] = {(float)i / 16.0f, (float)((i * 7) % 16) / 16.0f};
    ae_sample s;
    float pdf = -1.0f;
    st = ae_sampler_sample(sampler, u, &s);
    if (st != AE_SUCCESS) {
      rc = fail("ae_sampler_sample", st);
      goto done;
    }
    st = ae_sampler_pdf(sampler, s.direction, &pdf);
    if (st != AE_SUCCESS) {
      rc = fail("ae_sampler_pdf", st);
      goto done;
    }
    if (!(s.pdf > 0.0f) || memcmp(&pdf, &s.pdf, sizeof pdf) != 0) {
      fprintf(stderr, "consumer: sample %d: pdf %g but ae_sampler_pdf gives %g\n", i,
              (double)s.pdf, (double)pdf);
      goto done;
    }
  }

  /* Errors come back as a status plus a message. */
  {
    const float bad_u[2] = {2.0f, 0.0f};
    ae_sample s;
    st = ae_sampler_sample(sampler, bad_u, &s);
    if (st != AE_ERROR_OUT_OF_RANGE || ae_last_error_message()[0] == '\0') {
      fprintf(stderr, "consumer: u = 2 gave %s with message '%s'\n", ae_status_string(st),
              ae_last_error_message());
      goto done;
    }
  }

  printf("consumer: adaptenv %s OK\n", ae_version_string());
  rc = 0;
done:
  ae_sampler_release(sampler);
  ae_envmap_release(map);
  return rc;
}
