#include "sky.h"

#include <math.h>
#include <stdlib.h>

#define SKY_PI 3.14159265358979323846

void ae_sky_params_init(ae_sky_params *p) {
  p->sun_dir[0] = 0.6f;
  p->sun_dir[1] = 0.5f;
  p->sun_dir[2] = 0.3f;
  p->sun_ratio = 2e5f;
  p->sun_radius_deg = 0.27f;
  p->sky_scale = 1.0f;
  p->ground_albedo = 0.15f;
}

static void dir_of(double u, double v, double d[3]) {
  double phi = 2.0 * SKY_PI * (0.5 - u), th = SKY_PI * v;
  d[0] = sin(th) * sin(phi);
  d[1] = cos(th);
  d[2] = sin(th) * cos(phi);
}

/* Sky colour: blue zenith, paler horizon, a glow around the sun. */
static void sky_rgb(const double d[3], const double s[3], double scale, double ground, float out[3]) {
  if (d[1] < 0.0) {
    double g = ground * scale * 0.8;
    out[0] = (float)(g * 1.0);
    out[1] = (float)(g * 0.9);
    out[2] = (float)(g * 0.75);
    return;
  }
  double h = 1.0 - d[1]; /* 0 at the zenith, 1 at the horizon */
  double cosg = d[0] * s[0] + d[1] * s[1] + d[2] * s[2];
  double glow = 0.6 * exp(8.0 * (cosg - 1.0)) + 0.15 * (1.0 + cosg * cosg);
  double r = 0.25 + 0.75 * h * h + glow, g = 0.45 + 0.55 * h * h + 0.8 * glow, b = 1.0 + 0.1 * h + 0.5 * glow;
  /* normalise so that the zenith luminance (glow excluded) is `scale` */
  double zl = 0.2126 * 0.25 + 0.7152 * 0.45 + 0.0722 * 1.0;
  out[0] = (float)(scale * r / zl);
  out[1] = (float)(scale * g / zl);
  out[2] = (float)(scale * b / zl);
}

float *ae_sky_make(uint32_t width, uint32_t height, const ae_sky_params *p) {
  if (!width || !height || width > 65536 || height > 32768) return NULL;
  float *img = (float *)malloc((size_t)width * height * 3 * sizeof(float));
  if (!img) return NULL;
  double s[3] = {p->sun_dir[0], p->sun_dir[1], p->sun_dir[2]};
  double sl = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
  for (int k = 0; k < 3; ++k) s[k] /= sl;
  double rs = p->sun_radius_deg * SKY_PI / 180.0, cos_rs = cos(rs);
  double sun_l = (double)p->sun_ratio * p->sky_scale; /* luminance of the disc */
  float sun_rgb[3] = {(float)(sun_l * 1.05), (float)(sun_l * 1.0), (float)(sun_l * 0.9)};
  double lum = 0.2126 * sun_rgb[0] + 0.7152 * sun_rgb[1] + 0.0722 * sun_rgb[2];
  for (int k = 0; k < 3; ++k) sun_rgb[k] = (float)(sun_rgb[k] * sun_l / lum);
  double reach = rs + 2.0 * SKY_PI / height; /* pixels farther than this miss the disc */
  double cos_reach = cos(reach < SKY_PI ? reach : SKY_PI);
  for (uint32_t y = 0; y < height; ++y) {
    double ct0 = cos(SKY_PI * y / height), ct1 = cos(SKY_PI * (y + 1.0) / height);
    for (uint32_t x = 0; x < width; ++x) {
      double d[3];
      dir_of((x + 0.5) / width, (y + 0.5) / height, d);
      float *o = img + ((size_t)y * width + x) * 3;
      sky_rgb(d, s, p->sky_scale, p->ground_albedo, o);
      double c = d[0] * s[0] + d[1] * s[1] + d[2] * s[2];
      if (c < cos_reach) continue;
      /* coverage in solid angle: 16 x 16 stratified, uniform in cos(theta) and phi */
      int hit = 0;
      for (int a = 0; a < 16; ++a)
        for (int b = 0; b < 16; ++b) {
          double ct = ct0 + (ct1 - ct0) * (a + 0.5) / 16.0, st = sqrt(fmax(0.0, 1.0 - ct * ct));
          double u = (x + (b + 0.5) / 16.0) / width, phi = 2.0 * SKY_PI * (0.5 - u);
          double e[3] = {st * sin(phi), ct, st * cos(phi)};
          if (e[0] * s[0] + e[1] * s[1] + e[2] * s[2] >= cos_rs) ++hit;
        }
      double f = hit / 256.0;
      for (int k = 0; k < 3; ++k) o[k] = (float)((1.0 - f) * o[k] + f * sun_rgb[k]);
    }
  }
  return img;
}
