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
  p->model = AE_SKY_CLEAR;
  p->num_lights = 0;
  p->light_ratio = 5e3f;
  p->light_radius_deg = 0.25f;
  p->light_seed = 1;
}

static void dir_of(double u, double v, double d[3]) {
  double phi = 2.0 * SKY_PI * (0.5 - u), th = SKY_PI * v;
  d[0] = sin(th) * sin(phi);
  d[1] = cos(th);
  d[2] = sin(th) * cos(phi);
}

/* Sky colour: blue zenith, paler horizon, a glow around the sun (clear);
   grey, CIE overcast (1 + 2 cos theta) / 3 (overcast); dark blue with a
   paler horizon (night). The zenith's luminance is `scale` in each. */
static void sky_rgb(const double d[3], const double s[3], double scale, double ground, ae_sky_model model,
                    float out[3]) {
  if (d[1] < 0.0) {
    double g = ground * scale * 0.8;
    if (model == AE_SKY_OVERCAST) g = ground * scale * (7.0 / 9.0); /* the overcast sky's mean: 7/9 of the zenith */
    out[0] = (float)(g * 1.0);
    out[1] = (float)(g * 0.9);
    out[2] = (float)(g * 0.75);
    return;
  }
  if (model == AE_SKY_OVERCAST) {
    double l = scale * (1.0 + 2.0 * d[1]) / 3.0;
    out[0] = out[1] = out[2] = (float)l;
    return;
  }
  if (model == AE_SKY_NIGHT) {
    double h = 1.0 - d[1];
    double r = 0.3 + 0.9 * h * h * h, g = 0.35 + 0.8 * h * h * h, b = 1.0 + 0.4 * h * h * h;
    double zl = 0.2126 * 0.3 + 0.7152 * 0.35 + 0.0722 * 1.0;
    out[0] = (float)(scale * r / zl);
    out[1] = (float)(scale * g / zl);
    out[2] = (float)(scale * b / zl);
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

static double next_unit(uint64_t *s) {
  uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return (double)(z >> 11) * (1.0 / 9007199254740992.0);
}

/* Blends a disc (centre c, angular radius rad) of radiance rgb into the
   pixels it touches, by their covered share of solid angle (16 x 16 samples
   uniform in cos(theta) and phi, as for the sun). */
static void add_disc(float *img, uint32_t width, uint32_t height, const double c[3], double rad, double cos_rad,
                     const float rgb[3]) {
  double th = acos(fmax(-1.0, fmin(1.0, c[1]))), phi = atan2(c[0], c[2]);
  double reach = rad + SKY_PI / height;
  int y0 = (int)floor((th - reach) / SKY_PI * height), y1 = (int)floor((th + reach) / SKY_PI * height);
  if (y0 < 0) y0 = 0;
  if (y1 > (int)height - 1) y1 = (int)height - 1;
  double st = sin(th), dphi = st > sin(reach) ? asin(fmin(1.0, sin(reach) / st)) + SKY_PI / width : SKY_PI;
  double uc = 0.5 - phi / (2.0 * SKY_PI);
  int x0 = (int)floor((uc - dphi / (2.0 * SKY_PI)) * width), x1 = (int)floor((uc + dphi / (2.0 * SKY_PI)) * width);
  if (x1 - x0 >= (int)width) {
    x0 = 0;
    x1 = (int)width - 1;
  }
  for (int y = y0; y <= y1; ++y) {
    double ct0 = cos(SKY_PI * y / height), ct1 = cos(SKY_PI * (y + 1.0) / height);
    for (int xx = x0; xx <= x1; ++xx) {
      uint32_t x = (uint32_t)(((xx % (int)width) + (int)width) % (int)width);
      int hit = 0;
      for (int a = 0; a < 16; ++a)
        for (int b = 0; b < 16; ++b) {
          double ct = ct0 + (ct1 - ct0) * (a + 0.5) / 16.0, sn = sqrt(fmax(0.0, 1.0 - ct * ct));
          double u = (x + (b + 0.5) / 16.0) / width, ph = 2.0 * SKY_PI * (0.5 - u);
          if (sn * sin(ph) * c[0] + ct * c[1] + sn * cos(ph) * c[2] >= cos_rad) ++hit;
        }
      if (!hit) continue;
      double f = hit / 256.0;
      float *o = img + ((size_t)y * width + x) * 3;
      for (int k = 0; k < 3; ++k) o[k] = (float)((1.0 - f) * o[k] + f * rgb[k]);
    }
  }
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
  for (int k = 0; k < 3 && lum > 0.0; ++k) sun_rgb[k] = (float)(sun_rgb[k] * sun_l / lum);
  double reach = rs + 2.0 * SKY_PI / height; /* pixels farther than this miss the disc */
  double cos_reach = cos(reach < SKY_PI ? reach : SKY_PI);
  for (uint32_t y = 0; y < height; ++y) {
    double ct0 = cos(SKY_PI * y / height), ct1 = cos(SKY_PI * (y + 1.0) / height);
    for (uint32_t x = 0; x < width; ++x) {
      double d[3];
      dir_of((x + 0.5) / width, (y + 0.5) / height, d);
      float *o = img + ((size_t)y * width + x) * 3;
      sky_rgb(d, s, p->sky_scale, p->ground_albedo, p->model, o);
      if (!(p->sun_ratio > 0.0f)) continue;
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
  /* small lights: each blended into the pixels near it, by exact coverage */
  uint64_t st = 0x9e3779b97f4a7c15ull * (p->light_seed + 1ull);
  double rl = p->light_radius_deg * SKY_PI / 180.0, cos_rl = cos(rl);
  for (uint32_t i = 0; i < p->num_lights; ++i) {
    double cz = next_unit(&st); /* uniform in solid angle above 2 degrees of elevation */
    double ph = 2.0 * SKY_PI * next_unit(&st), gain = 0.2 + 0.8 * next_unit(&st);
    double y = sin(2.0 * SKY_PI / 180.0) + cz * (1.0 - sin(2.0 * SKY_PI / 180.0)), r = sqrt(fmax(0.0, 1.0 - y * y));
    double c[3] = {r * sin(ph), y, r * cos(ph)};
    double l = (double)p->light_ratio * p->sky_scale * gain;
    float rgb[3] = {(float)(l * 1.0), (float)(l * 0.97), (float)(l * 0.9)};
    double llum = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2];
    for (int k = 0; k < 3; ++k) rgb[k] = (float)(rgb[k] * l / llum);
    add_disc(img, width, height, c, rl, cos_rl, rgb);
  }
  return img;
}
