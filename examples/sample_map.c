/* ae_sample_map: draws importance samples from an environment map with the
   classical tiled sampler and writes a PNG of the tone-mapped map with the
   sample points drawn over it.

     ae_sample_map [--width W] [--height H] [--samples N] [--contrast C]
                   [--out PATH] [--exr PATH]

   Without --exr it generates a procedural sun-and-sky map (W x H, default
   2048 x 1024, sun contrast C = 1e5 times the mean sky radiance). It uses only
   the public API of adaptenv (plus the procedural maps of tests/support). */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include <adaptenv/adaptenv.h>
#ifdef AE_SAMPLE_MAP_WITH_EXR
#include <adaptenv/exr.h>
#endif
#include "testmaps.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmissing-prototypes"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wimplicit-fallthrough"
#endif
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb/stb_image_write.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

#define PI 3.14159265358979323846
/* Largest width of the PNG: bigger maps are shown downsampled. */
#define MAX_OUT_WIDTH 2048u

static double now_seconds(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double lum709(const float c[3]) {
  return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
}

static int fail(const char *what, ae_status st) {
  fprintf(stderr, "ae_sample_map: %s failed: %s (%s)\n", what, ae_status_string(st),
          ae_last_error_message());
  return 1;
}

static void usage(FILE *f) {
  fprintf(f,
          "usage: ae_sample_map [--width W] [--height H] [--samples N] [--contrast C]\n"
          "                     [--out PATH] [--exr PATH]\n"
          "  --width/--height  procedural map size (default 2048 x 1024; height = width/2)\n"
          "  --samples N       number of samples (default 4000)\n"
          "  --contrast C      sun radiance / mean sky radiance (default 1e5)\n"
          "  --out PATH        PNG to write (default sample_map.png)\n"
          "  --exr PATH        load an OpenEXR lat-long map instead of generating one\n");
}

static int parse_u32(const char *s, uint32_t *out) {
  char *end = NULL;
  unsigned long long v = strtoull(s, &end, 10);
  if (!s[0] || *end || v == 0 || v > 0xFFFFFFFFull) return 0;
  *out = (uint32_t)v;
  return 1;
}

static unsigned char to_srgb8(double linear) {
  double c = linear <= 0.0031308 ? 12.92 * linear : 1.055 * pow(linear, 1.0 / 2.4) - 0.055;
  if (c < 0.0) c = 0.0;
  if (c > 1.0) c = 1.0;
  return (unsigned char)(c * 255.0 + 0.5);
}

static void put_marker(unsigned char *img, uint32_t w, uint32_t h, long cx, long cy,
                       const unsigned char rgb[3]) {
  for (long dy = -1; dy <= 1; ++dy) {
    for (long dx = -1; dx <= 1; ++dx) {
      long x = cx + dx, y = cy + dy;
      if (y < 0 || y >= (long)h) continue;
      x = (x + (long)w) % (long)w; /* wrap around the longitude seam */
      unsigned char *p = img + ((size_t)y * w + (size_t)x) * 3;
      p[0] = rgb[0];
      p[1] = rgb[1];
      p[2] = rgb[2];
    }
  }
}

int main(int argc, char **argv) {
  uint32_t width = 2048, height = 0, nsamples = 4000;
  double contrast = 1e5;
  const char *out_path = "sample_map.png";
  const char *exr_path = NULL;

  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i];
    const char *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage(stdout);
      return 0;
    } else if (!strcmp(a, "--width") && v) {
      if (!parse_u32(v, &width)) goto bad;
      ++i;
    } else if (!strcmp(a, "--height") && v) {
      if (!parse_u32(v, &height)) goto bad;
      ++i;
    } else if (!strcmp(a, "--samples") && v) {
      if (!parse_u32(v, &nsamples)) goto bad;
      ++i;
    } else if (!strcmp(a, "--contrast") && v) {
      char *end = NULL;
      contrast = strtod(v, &end);
      if (*end || !(contrast >= 0.0)) goto bad;
      ++i;
    } else if (!strcmp(a, "--out") && v) {
      out_path = v;
      ++i;
    } else if (!strcmp(a, "--exr") && v) {
      exr_path = v;
      ++i;
    } else {
    bad:
      fprintf(stderr, "ae_sample_map: bad argument '%s'\n", a);
      usage(stderr);
      return 2;
    }
  }
  if (height == 0) height = width / 2 ? width / 2 : 1;

  /* ---- the map ---- */
  ae_envmap *map = NULL;
  ae_status st;
  double sun_threshold; /* luminance from which a pixel counts as "sun" */
  const char *sun_label;
  double t0 = now_seconds();
  if (exr_path) {
#ifdef AE_SAMPLE_MAP_WITH_EXR
    st = ae_envmap_load_exr(exr_path, NULL, &map);
    if (st != AE_SUCCESS) return fail("ae_envmap_load_exr", st);
    sun_threshold = -1.0; /* set below from the map's mean radiance */
    sun_label = "fraction of samples on pixels >= 100x mean radiance";
#else
    fprintf(stderr, "ae_sample_map: built without OpenEXR support (adaptenv_exr)\n");
    return 1;
#endif
  } else {
    float *pixels = aet_make_sun_sky(width, height, contrast, 0.5, 1.0, 0.0);
    if (!pixels) {
      fprintf(stderr, "ae_sample_map: cannot allocate a %u x %u map\n", width, height);
      return 1;
    }
    /* The sun pixels are the brightest ones, all of the same radiance. */
    double max_lum = 0.0;
    size_t n = (size_t)width * height;
    for (size_t i = 0; i < n; ++i) {
      double l = lum709(pixels + 3 * i);
      if (l > max_lum) max_lum = l;
    }
    sun_threshold = 0.5 * max_lum;
    sun_label = "fraction of samples on the sun";
    ae_image_view view;
    memset(&view, 0, sizeof view);
    view.pixels = pixels;
    view.width = width;
    view.height = height;
    view.channels = 3;
    view.row_stride = 0;
    st = ae_envmap_create(&view, NULL, &map);
    free(pixels);
    if (st != AE_SUCCESS) return fail("ae_envmap_create", st);
  }
  double t_map = now_seconds() - t0;

  ae_envmap_info minfo;
  st = ae_envmap_get_info(map, &minfo);
  if (st != AE_SUCCESS) return fail("ae_envmap_get_info", st);
  width = minfo.width;
  height = minfo.height;
  double mean_radiance = minfo.total_weight / (4.0 * PI);
  if (sun_threshold < 0.0) sun_threshold = 100.0 * mean_radiance;

  /* ---- the sampler ---- */
  ae_sampler *sampler = NULL;
  t0 = now_seconds();
  st = ae_sampler_create(map, NULL, &sampler);
  double t_build = now_seconds() - t0;
  if (st != AE_SUCCESS) {
    ae_envmap_release(map);
    return fail("ae_sampler_create", st);
  }
  ae_sampler_info sinfo;
  st = ae_sampler_get_info(sampler, &sinfo);
  if (st != AE_SUCCESS) return fail("ae_sampler_get_info", st);

  /* ---- the samples ---- */
  ae_sample *samples = (ae_sample *)malloc((size_t)nsamples * sizeof *samples);
  if (!samples) {
    fprintf(stderr, "ae_sample_map: out of memory\n");
    return 1;
  }
  aet_rng rng;
  aet_rng_seed(&rng, 20180812u);
  uint32_t on_sun = 0, pixel_mismatch = 0, pdf_mismatch = 0;
  double sum_pdf = 0.0, sum_inv_pdf = 0.0, sum_lum_over_pdf = 0.0;
  t0 = now_seconds();
  for (uint32_t i = 0; i < nsamples; ++i) {
    float u[2] = {aet_rng_float(&rng), aet_rng_float(&rng)};
    st = ae_sampler_sample(sampler, u, &samples[i]);
    if (st != AE_SUCCESS) return fail("ae_sampler_sample", st);
  }
  double t_sample = now_seconds() - t0;
  for (uint32_t i = 0; i < nsamples; ++i) {
    const ae_sample *s = &samples[i];
    float rgb[3], pdf = 0.0f;
    uint32_t px = 0, py = 0;
    st = ae_envmap_eval(map, s->direction, rgb);
    if (st != AE_SUCCESS) return fail("ae_envmap_eval", st);
    st = ae_envmap_direction_to_pixel(map, s->direction, &px, &py);
    if (st != AE_SUCCESS) return fail("ae_envmap_direction_to_pixel", st);
    st = ae_sampler_pdf(sampler, s->direction, &pdf);
    if (st != AE_SUCCESS) return fail("ae_sampler_pdf", st);
    if (px != s->pixel_x || py != s->pixel_y) ++pixel_mismatch;
    if (pdf != s->pdf) ++pdf_mismatch;
    double l = lum709(rgb);
    if (l >= sun_threshold) ++on_sun;
    sum_pdf += s->pdf;
    if (s->pdf > 0.0f) {
      sum_inv_pdf += 1.0 / s->pdf;
      sum_lum_over_pdf += (l > 0.0 ? l : 0.0) / s->pdf;
    }
  }

  /* ---- the picture: tone-mapped map, downsampled to at most MAX_OUT_WIDTH ---- */
  uint32_t ow = width, oh = height;
  if (ow > MAX_OUT_WIDTH) {
    ow = MAX_OUT_WIDTH;
    oh = (uint32_t)((uint64_t)height * MAX_OUT_WIDTH / width);
    if (oh == 0) oh = 1;
  }
  float *radiance = (float *)malloc((size_t)ow * oh * 3 * sizeof(float));
  unsigned char *png = (unsigned char *)malloc((size_t)ow * oh * 3);
  if (!radiance || !png) {
    fprintf(stderr, "ae_sample_map: out of memory\n");
    return 1;
  }
  double log_sum = 0.0;
  for (uint32_t y = 0; y < oh; ++y) {
    for (uint32_t x = 0; x < ow; ++x) {
      double px = ((double)x + 0.5) * width / ow, py = ((double)y + 0.5) * height / oh;
      float dir[3];
      float *c = radiance + ((size_t)y * ow + x) * 3;
      st = ae_envmap_pixel_to_direction(map, px, py, dir);
      if (st != AE_SUCCESS) return fail("ae_envmap_pixel_to_direction", st);
      st = ae_envmap_eval(map, dir, c);
      if (st != AE_SUCCESS) return fail("ae_envmap_eval", st);
      log_sum += log(1e-4 + (lum709(c) > 0.0 ? lum709(c) : 0.0));
    }
  }
  /* Reinhard on each channel with the log-average luminance mapped to 0.18. */
  double exposure = 0.18 / exp(log_sum / ((double)ow * oh));
  for (size_t i = 0; i < (size_t)ow * oh * 3; ++i) {
    double v = radiance[i] * exposure;
    if (!(v > 0.0)) v = 0.0;
    png[i] = to_srgb8(v / (1.0 + v));
  }
  /* Sample points: 3x3 red markers at the pixel each direction falls in. The
     ones on the sun (thousands on a few pixels) would hide it: they are left
     out of the main picture, a yellow ring marks the sun, and an inset in the
     lower left corner shows the sun magnified with every sample on it as one
     red dot at its exact position. */
  static const unsigned char red[3] = {255, 32, 32};
  static const unsigned char yellow[3] = {255, 220, 0};
  double *sun_pos = (double *)malloc((size_t)nsamples * 2 * sizeof(double));
  if (!sun_pos) {
    fprintf(stderr, "ae_sample_map: out of memory\n");
    return 1;
  }
  uint32_t sun_n = 0;
  for (uint32_t i = 0; i < nsamples; ++i) {
    const float *d = samples[i].direction;
    uint32_t px = 0, py = 0;
    float rgb[3];
    ae_envmap_direction_to_pixel(map, d, &px, &py);
    ae_envmap_eval(map, d, rgb);
    if (lum709(rgb) >= sun_threshold) {
      /* Continuous map coordinates (envmap.h; the map has no rotation). */
      double len = sqrt((double)d[0] * d[0] + (double)d[1] * d[1] + (double)d[2] * d[2]);
      double u = 0.5 - atan2((double)d[0], (double)d[2]) / (2.0 * PI);
      double v = acos((double)d[1] / len) / PI;
      double mx = u * width, my = v * height;
      if (sun_n > 0) { /* unwrap around the seam relative to the first one */
        if (mx - sun_pos[0] > 0.5 * width) mx -= width;
        if (sun_pos[0] - mx > 0.5 * width) mx += width;
      }
      sun_pos[2 * sun_n] = mx;
      sun_pos[2 * sun_n + 1] = my;
      ++sun_n;
    } else {
      long ox = (long)(((double)px + 0.5) * ow / width);
      long oy = (long)(((double)py + 0.5) * oh / height);
      put_marker(png, ow, oh, ox, oy, red);
    }
  }
  if (sun_n > 0) {
    double cx = 0.0, cy = 0.0, x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (uint32_t i = 0; i < sun_n; ++i) {
      double mx = sun_pos[2 * i], my = sun_pos[2 * i + 1];
      cx += mx;
      cy += my;
      x0 = fmin(x0, mx);
      x1 = fmax(x1, mx);
      y0 = fmin(y0, my);
      y1 = fmax(y1, my);
    }
    cx /= sun_n;
    cy /= sun_n;
    /* Ring in the main picture. */
    double ocx = cx * ow / width, ocy = cy * oh / height;
    double radius = 0.5 * fmax(x1 - x0, y1 - y0) * ow / width + 10.0;
    for (int k = 0; k < 1440; ++k) {
      double a = 2.0 * PI * k / 1440.0;
      long x = (long)floor(ocx + radius * cos(a));
      long y = (long)floor(ocy + radius * sin(a));
      if (y < 0 || y >= (long)oh) continue;
      x = (x % (long)ow + (long)ow) % (long)ow;
      memcpy(png + ((size_t)y * ow + (size_t)x) * 3, yellow, 3);
    }
    /* Inset: a window of `win` map pixels around the sun, INSET x INSET. */
    enum { INSET = 256, MARGIN = 8 };
    if (ow >= INSET + 2 * MARGIN && oh >= INSET + 2 * MARGIN) {
      double win = fmax(16.0, 2.0 * fmax(x1 - x0, y1 - y0));
      uint32_t bx = MARGIN, by = oh - MARGIN - INSET;
      for (uint32_t j = 0; j < INSET; ++j) {
        for (uint32_t i = 0; i < INSET; ++i) {
          double mx = cx + ((double)i + 0.5 - 0.5 * INSET) / INSET * win;
          double my = cy + ((double)j + 0.5 - 0.5 * INSET) / INSET * win;
          mx -= floor(mx / width) * width;
          my = my < 0.0 ? 0.0 : (my > height ? height : my);
          float dir[3], c[3] = {0.0f, 0.0f, 0.0f};
          if (ae_envmap_pixel_to_direction(map, mx, my, dir) == AE_SUCCESS)
            ae_envmap_eval(map, dir, c);
          unsigned char *p = png + ((size_t)(by + j) * ow + bx + i) * 3;
          for (int k = 0; k < 3; ++k) {
            double e = c[k] * exposure;
            p[k] = to_srgb8(e > 0.0 ? e / (1.0 + e) : 0.0);
          }
        }
      }
      for (uint32_t i = 0; i < sun_n; ++i) {
        double ix = (sun_pos[2 * i] - cx) / win * INSET + 0.5 * INSET;
        double iy = (sun_pos[2 * i + 1] - cy) / win * INSET + 0.5 * INSET;
        if (ix < 0.0 || iy < 0.0 || ix >= INSET || iy >= INSET) continue;
        memcpy(png + ((size_t)(by + (uint32_t)iy) * ow + bx + (uint32_t)ix) * 3, red, 3);
      }
      for (uint32_t k = 0; k < INSET + 2; ++k) { /* frame */
        memcpy(png + ((size_t)(by - 1) * ow + bx - 1 + k) * 3, yellow, 3);
        memcpy(png + ((size_t)(by + INSET) * ow + bx - 1 + k) * 3, yellow, 3);
        memcpy(png + ((size_t)(by - 1 + k) * ow + bx - 1) * 3, yellow, 3);
        memcpy(png + ((size_t)(by - 1 + k) * ow + bx + INSET) * 3, yellow, 3);
      }
    }
  }
  free(sun_pos);
  int ok = stbi_write_png(out_path, (int)ow, (int)oh, 3, png, (int)(ow * 3));

  /* ---- report ---- */
  double pixels = (double)width * height;
  printf("map: %u x %u (%s), %.3f s to %s\n", width, height, exr_path ? exr_path : "procedural sun and sky",
         t_map, exr_path ? "load" : "generate and copy");
  printf("tiles: %u x %u, %u with energy, %u skipped%s\n", sinfo.tile_rows, sinfo.tile_cols,
         sinfo.tiles_with_energy, sinfo.tiles_skipped, sinfo.table_skipped ? " (constant map: no table)" : "");
  printf("table bytes: %zu (%.3f B/px); sampler bytes: %zu (%.3f B/px)\n", sinfo.table_bytes,
         sinfo.table_bytes / pixels, sinfo.bytes, sinfo.bytes / pixels);
  printf("build time: %.3f ms (wall), %.3f ms (reported by the sampler)\n", t_build * 1e3,
         sinfo.build_seconds * 1e3);
  printf("samples: %u in %.3f ms (%.2f M/s)\n", nsamples, t_sample * 1e3,
         t_sample > 0 ? nsamples / t_sample * 1e-6 : 0.0);
  printf("%s: %.4f\n", sun_label, nsamples ? (double)on_sun / nsamples : 0.0);
  printf("mean pdf: %.6g\n", nsamples ? sum_pdf / nsamples : 0.0);
  printf("mean 1/pdf: %.6g (4 pi = %.6g when every pixel has weight)\n",
         nsamples ? sum_inv_pdf / nsamples : 0.0, 4.0 * PI);
  printf("mean Y/pdf: %.6g (map total weight %.6g)\n", nsamples ? sum_lum_over_pdf / nsamples : 0.0,
         minfo.total_weight);
  printf("checks: %u pixel mismatches (sample vs direction_to_pixel), %u pdf mismatches "
         "(sample.pdf vs ae_sampler_pdf)\n", pixel_mismatch, pdf_mismatch);
  if (ok)
    printf("wrote %s (%u x %u)\n", out_path, ow, oh);
  else
    fprintf(stderr, "ae_sample_map: cannot write %s\n", out_path);

  free(radiance);
  free(png);
  free(samples);
  ae_sampler_release(sampler);
  ae_envmap_release(map);
  return ok && pixel_mismatch == 0 && pdf_mismatch == 0 ? 0 : 1;
}
