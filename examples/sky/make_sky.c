/* ae_make_sky: writes a procedural sun-and-sky lat-long map as EXR. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../renderer/image_io.h"
#include "sky.h"

static void usage(void) {
  printf("usage: ae_make_sky [--width W] [--height H] [--sun X,Y,Z] [--sun-ratio R]\n"
         "                   [--sun-radius DEG] [--model clear|overcast|night] [--lights N]\n"
         "                   [--light-ratio R] [--png PATH] --out PATH.exr\n"
         "  W x H up to 16384 x 8192 (default 2048 x 1024); R = sun radiance / zenith sky\n"
         "  luminance (default 2e5, at least 1e5 for the benchmark's scenes; 0 = no sun);\n"
         "  N small lights (stars, lamps) of radiance up to --light-ratio (default 5e3) times\n"
         "  the zenith sky.\n");
}

int main(int argc, char **argv) {
  uint32_t w = 2048, h = 1024;
  const char *out = NULL, *png = NULL;
  ae_sky_params p;
  ae_sky_params_init(&p);
  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage();
      return 0;
    }
    if (!v) {
      usage();
      return 2;
    }
    ++i;
    if (!strcmp(a, "--width")) w = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--height")) h = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--sun")) {
      if (sscanf(v, "%f,%f,%f", &p.sun_dir[0], &p.sun_dir[1], &p.sun_dir[2]) != 3) return 2;
    } else if (!strcmp(a, "--sun-ratio")) p.sun_ratio = strtof(v, NULL);
    else if (!strcmp(a, "--sun-radius")) p.sun_radius_deg = strtof(v, NULL);
    else if (!strcmp(a, "--model")) {
      if (!strcmp(v, "clear")) p.model = AE_SKY_CLEAR;
      else if (!strcmp(v, "overcast")) p.model = AE_SKY_OVERCAST;
      else if (!strcmp(v, "night")) p.model = AE_SKY_NIGHT;
      else {
        usage();
        return 2;
      }
    } else if (!strcmp(a, "--lights")) p.num_lights = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--light-ratio")) p.light_ratio = strtof(v, NULL);
    else if (!strcmp(a, "--out")) out = v;
    else if (!strcmp(a, "--png")) png = v;
    else {
      usage();
      return 2;
    }
  }
  if (!out || w < 2 || h < 1 || w > 16384 || h > 8192) {
    usage();
    return 2;
  }
  float *img = ae_sky_make(w, h, &p);
  if (!img) {
    fprintf(stderr, "ae_make_sky: out of memory\n");
    return 1;
  }
  int rc = rt_write_exr(out, img, w, h);
  if (!rc && png) rc = rt_write_png(png, img, w, h, 0.5f);
  free(img);
  if (rc) return 1;
  printf("ae_make_sky: wrote %s (%ux%u, sun ratio %g)\n", out, w, h, p.sun_ratio);
  return 0;
}
