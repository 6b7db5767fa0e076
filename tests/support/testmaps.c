/* Procedural environment maps for tests, benchmarks and examples.

   Orientation as in <adaptenv/envmap.h>: pixel (x, y) of a W x H map covers
   u = 0.5 - phi / (2 pi) in [x / W, (x + 1) / W) and v = theta / pi in
   [y / H, (y + 1) / H), theta = acos(dir.y), phi = atan2(dir.x, dir.z). Every
   pixel is evaluated at its centre direction.

   Sky model (aet_make_sky, and the background of aet_make_sun_sky):
   - above the horizon: a blend from a dim grey-blue horizon (luminance ~0.27)
     to a bright blue zenith (~0.79), with s = sqrt(cos theta) as blend factor,
     times an azimuthal glow 1 + 0.2 (1 - cos theta) cos(phi - glow_azimuth)
     (glow towards the sun's azimuth; azimuth 0, i.e. +Z, for the plain sky);
   - below the horizon: a grey ground, luminance ~0.10-0.15 (darker at the nadir).
   Luminances therefore lie in about [0.1, 1.0].

   Sun (aet_make_sun_sky): every pixel whose centre direction lies within
   sun_radius of the sun direction, plus always the pixel that contains the sun
   direction itself (so the sun is never lost at small sizes), is REPLACED by a
   warm white whose Rec.709 luminance is sun_contrast times the mean sky
   radiance, where the mean sky radiance is the solid-angle-weighted mean
   luminance of the sun-less map (sky and ground) over the whole sphere. */
#include "testmaps.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define AET_DEFAULT_SUN_RADIUS (0.5 * M_PI / 180.0)

static float *alloc_image(uint32_t width, uint32_t height, int zeroed) {
  if (width == 0 || height == 0) return NULL;
  size_t n = (size_t)width * (size_t)height;
  if (n / width != height || n > SIZE_MAX / (3 * sizeof(float))) return NULL;
  return zeroed ? (float *)calloc(n * 3, sizeof(float)) : (float *)malloc(n * 3 * sizeof(float));
}

static double lum709(double r, double g, double b) {
  return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}

/* Writes the sky into img and returns the solid-angle-weighted mean luminance. */
static double fill_sky(float *img, uint32_t width, uint32_t height, double glow_azimuth) {
  static const double zenith[3] = {0.50, 0.80, 1.60};
  static const double horizon[3] = {0.25, 0.27, 0.30};
  double *colcos = (double *)malloc((size_t)width * sizeof(double));
  double sum_c = 0.0;
  if (colcos) {
    for (uint32_t x = 0; x < width; ++x) {
      double phi = M_PI * (1.0 - 2.0 * ((double)x + 0.5) / (double)width);
      colcos[x] = cos(phi - glow_azimuth);
      sum_c += colcos[x];
    }
  }
  double weighted = 0.0, omega_total = 0.0;
  for (uint32_t y = 0; y < height; ++y) {
    double theta = M_PI * ((double)y + 0.5) / (double)height;
    double ct = cos(theta);
    double omega = (2.0 * M_PI / (double)width) *
                   (cos(M_PI * (double)y / (double)height) -
                    cos(M_PI * ((double)y + 1.0) / (double)height));
    double rgb[3], glow;
    if (ct >= 0.0) {
      double s = sqrt(ct);
      for (int c = 0; c < 3; ++c) rgb[c] = horizon[c] + (zenith[c] - horizon[c]) * s;
      glow = colcos ? 0.2 * (1.0 - ct) : 0.0;
    } else {
      double gval = 0.15 - 0.05 * (-ct);
      rgb[0] = gval * 1.05;
      rgb[1] = gval;
      rgb[2] = gval * 0.92;
      glow = 0.0;
    }
    float *row = img + (size_t)y * width * 3;
    if (glow != 0.0) {
      float r = (float)rgb[0], g = (float)rgb[1], b = (float)rgb[2];
      float gl = (float)glow;
      for (uint32_t x = 0; x < width; ++x) {
        float f = 1.0f + gl * (float)colcos[x];
        row[3 * x + 0] = r * f;
        row[3 * x + 1] = g * f;
        row[3 * x + 2] = b * f;
      }
    } else {
      float r = (float)rgb[0], g = (float)rgb[1], b = (float)rgb[2];
      for (uint32_t x = 0; x < width; ++x) {
        row[3 * x + 0] = r;
        row[3 * x + 1] = g;
        row[3 * x + 2] = b;
      }
    }
    double row_sum = lum709(rgb[0], rgb[1], rgb[2]) * ((double)width + glow * sum_c);
    weighted += omega * row_sum;
    omega_total += omega * (double)width;
  }
  free(colcos);
  return weighted / omega_total;
}

float *aet_make_sky(uint32_t width, uint32_t height) {
  float *img = alloc_image(width, height, 0);
  if (img) fill_sky(img, width, height, 0.0);
  return img;
}

float *aet_make_sun_sky(uint32_t width, uint32_t height, double sun_contrast,
                        double sun_elevation, double sun_azimuth, double sun_radius) {
  float *img = alloc_image(width, height, 0);
  if (!img) return NULL;
  double mean = fill_sky(img, width, height, sun_azimuth);
  if (!(sun_radius > 0.0)) sun_radius = AET_DEFAULT_SUN_RADIUS;

  /* Sun colour: warm white, scaled to luminance contrast * mean. */
  static const double base[3] = {1.00, 0.95, 0.85};
  double k = sun_contrast * mean / lum709(base[0], base[1], base[2]);
  float sun[3] = {(float)(base[0] * k), (float)(base[1] * k), (float)(base[2] * k)};

  double ce = cos(sun_elevation), se = sin(sun_elevation);
  double sd[3] = {ce * sin(sun_azimuth), se, ce * cos(sun_azimuth)};
  double len = sqrt(sd[0] * sd[0] + sd[1] * sd[1] + sd[2] * sd[2]);
  for (int c = 0; c < 3; ++c) sd[c] /= len;
  if (sd[1] > 1.0) sd[1] = 1.0;
  if (sd[1] < -1.0) sd[1] = -1.0;
  double theta_s = acos(sd[1]);
  double cos_r = cos(sun_radius);

  /* Rows whose centres can lie within the disc. */
  double t0 = theta_s - sun_radius, t1 = theta_s + sun_radius;
  long y0 = (long)floor(t0 / M_PI * (double)height - 0.5) - 1;
  long y1 = (long)ceil(t1 / M_PI * (double)height - 0.5) + 1;
  if (y0 < 0) y0 = 0;
  if (y1 > (long)height - 1) y1 = (long)height - 1;

  double *cphi = (double *)malloc((size_t)width * 2 * sizeof(double));
  if (!cphi) {
    free(img);
    return NULL;
  }
  double *sphi = cphi + width;
  for (uint32_t x = 0; x < width; ++x) {
    double phi = M_PI * (1.0 - 2.0 * ((double)x + 0.5) / (double)width);
    cphi[x] = cos(phi);
    sphi[x] = sin(phi);
  }
  for (long y = y0; y <= y1; ++y) {
    double theta = M_PI * ((double)y + 0.5) / (double)height;
    double st = sin(theta), ct = cos(theta);
    float *row = img + (size_t)y * width * 3;
    for (uint32_t x = 0; x < width; ++x) {
      /* dir = (st sin phi, ct, st cos phi) */
      double d = st * (sphi[x] * sd[0] + cphi[x] * sd[2]) + ct * sd[1];
      if (d >= cos_r) {
        row[3 * x + 0] = sun[0];
        row[3 * x + 1] = sun[1];
        row[3 * x + 2] = sun[2];
      }
    }
  }
  free(cphi);

  /* The pixel containing the sun direction itself. */
  double phi_s = atan2(sd[0], sd[2]);
  double u = 0.5 - phi_s / (2.0 * M_PI);
  u -= floor(u);
  double fx = floor(u * (double)width), fy = floor(theta_s / M_PI * (double)height);
  uint32_t sx = fx >= (double)width ? width - 1 : (fx < 0.0 ? 0 : (uint32_t)fx);
  uint32_t sy = fy >= (double)height ? height - 1 : (fy < 0.0 ? 0 : (uint32_t)fy);
  float *p = img + ((size_t)sy * width + sx) * 3;
  p[0] = sun[0];
  p[1] = sun[1];
  p[2] = sun[2];
  return img;
}

float *aet_make_hot_pixel(uint32_t width, uint32_t height, uint32_t hot_x, uint32_t hot_y,
                          float value) {
  float *img = alloc_image(width, height, 1);
  if (img && hot_x < width && hot_y < height) {
    float *p = img + ((size_t)hot_y * width + hot_x) * 3;
    p[0] = p[1] = p[2] = value;
  }
  return img;
}

float *aet_make_constant(uint32_t width, uint32_t height, float value) {
  float *img = alloc_image(width, height, 0);
  if (img) {
    size_t n = (size_t)width * height * 3;
    for (size_t i = 0; i < n; ++i) img[i] = value;
  }
  return img;
}

float *aet_make_noise(uint32_t width, uint32_t height, uint64_t seed, float lo, float hi) {
  float *img = alloc_image(width, height, 0);
  if (img) {
    aet_rng rng;
    aet_rng_seed(&rng, seed);
    size_t n = (size_t)width * height * 3;
    float span = hi - lo;
    for (size_t i = 0; i < n; ++i) {
      float v = lo + span * aet_rng_float(&rng);
      /* Rounding may reach hi; keep the documented half-open range. */
      if (v >= hi && hi > lo) v = nextafterf(hi, lo);
      img[i] = v;
    }
  }
  return img;
}

/* splitmix64 (Steele, Lea, Flood 2014). */
void aet_rng_seed(aet_rng *rng, uint64_t seed) {
  rng->state = seed ^ 0x6A09E667F3BCC909ull;
}

uint64_t aet_rng_next_u64(aet_rng *rng) {
  uint64_t z = (rng->state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

float aet_rng_float(aet_rng *rng) {
  return (float)(aet_rng_next_u64(rng) >> 40) * (1.0f / 16777216.0f);
}

double aet_rng_double(aet_rng *rng) {
  return (double)(aet_rng_next_u64(rng) >> 11) * (1.0 / 9007199254740992.0);
}

float *aet_make_lights(uint32_t w, uint32_t h) {
  float *img = aet_make_sky(w, h);
  if (!img) return NULL;
  for (size_t i = 0; i < (size_t)w * h * 3; ++i) img[i] *= 0.02f;
  aet_rng rng;
  aet_rng_seed(&rng, 77);
  const double scale = (double)w / 1024.0;
  for (int k = 0; k < 400; ++k) {
    double cx = aet_rng_double(&rng) * w, cy = aet_rng_double(&rng) * h;
    double r = (1.0 + 3.0 * aet_rng_double(&rng)) * scale;
    double lum = pow(10.0, 2.0 + 3.0 * aet_rng_double(&rng));
    float rgb[3] = {(float)(lum * (0.8 + 0.4 * aet_rng_double(&rng))), (float)lum,
                    (float)(lum * (0.6 + 0.6 * aet_rng_double(&rng)))};
    long x0 = (long)floor(cx - r), x1 = (long)ceil(cx + r);
    long y0 = (long)floor(cy - r), y1 = (long)ceil(cy + r);
    for (long y = y0 < 0 ? 0 : y0; y <= y1 && y < (long)h; ++y)
      for (long x = x0; x <= x1; ++x) {
        double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
        if (dx * dx + dy * dy > r * r && !(x == (long)cx && y == (long)cy)) continue;
        long xx = ((x % (long)w) + (long)w) % (long)w; /* wraps around the seam */
        float *p = img + ((size_t)y * w + (size_t)xx) * 3;
        p[0] = rgb[0];
        p[1] = rgb[1];
        p[2] = rgb[2];
      }
  }
  return img;
}
