/* The environment map's internals, shared by the envmap and sampler code. */
#ifndef AE_ENVMAP_INTERNAL_H
#define AE_ENVMAP_INTERNAL_H

#include <adaptenv/opencl/shared_math.h> /* AE_PI and the formulas shared with OpenCL */
#include <adaptenv/envmap.h>
#include <math.h>

struct ae_envmap {
  uint32_t width, height;
  uint32_t channels;       /* stored: 1 or 3 */
  float *pixels;           /* width * height * channels, packed */
  double *row_omega;       /* solid angle of each pixel in row y */
  double *cos_edge;        /* cos(pi * y / H) for y in [0, H] */
  float world_to_map[9];
  int rotated;             /* world_to_map is not the identity */
  ae_importance importance;
  uint32_t importance_channel;
  double coeff[3];         /* importance = (c0 R + c1 G) + c2 B for 3 channels */
  ae_envmap_info info;
};

/* Importance of a stored pixel (already clamped and finite): the weighted
   sum (c0 R + c1 G) + c2 B with the map's coefficients (Rec.709 luminance, or
   a 1 for the chosen channel: adding exact zeros changes nothing). Each
   product is rounded separately (the library builds with -ffp-contract=off)
   so every backend gets the same bits. */
static inline double ae__importance3(const double c[3], const float *px) {
  return ae__importance_rgb(c[0], c[1], c[2], (double)px[0], (double)px[1], (double)px[2]);
}

static inline double ae__importance(const ae_envmap *m, const float *px) {
  return m->channels == 1 ? (double)px[0] : ae__importance3(m->coeff, px);
}

static inline const float *ae__pixel(const ae_envmap *m, uint32_t x, uint32_t y) {
  return m->pixels + ((size_t)y * m->width + x) * m->channels;
}

/* Map-space unit direction of continuous map coordinates (u, v) in [0,1]^2. */
static inline void ae__uv_to_map_dir(double u, double v, double d[3]) {
  double phi = AE_PI * (1.0 - 2.0 * u);
  double theta = AE_PI * v;
  double st = sin(theta);
  d[0] = sin(phi) * st;
  d[1] = cos(theta);
  d[2] = cos(phi) * st;
}

/* Validates a caller's direction (finite, non-zero). */
static inline int ae__direction_ok(const float d[3]) {
  return isfinite(d[0]) && isfinite(d[1]) && isfinite(d[2]) &&
         (d[0] != 0.0f || d[1] != 0.0f || d[2] != 0.0f);
}

static inline void ae__world_to_map(const ae_envmap *m, const float w[3], double d[3]) {
  ae__rotate_to_map(m->world_to_map, m->rotated, w, d);
}

static inline void ae__map_to_world(const ae_envmap *m, const double d[3], float w[3]) {
  ae__rotate_to_world(m->world_to_map, m->rotated, d, w);
}

/* Pixel of a map-space direction (any length > 0), by the documented cell
   mapping: the seam (phi = +-pi) belongs to column 0. */
static inline void ae__map_dir_to_pixel(const ae_envmap *m, const double d[3], uint32_t *x,
                                        uint32_t *y) {
  ae__latlong_cell(d, m->width, m->height, x, y);
}

static inline void ae__world_dir_to_pixel(const ae_envmap *m, const float w[3], uint32_t *x,
                                          uint32_t *y) {
  double d[3];
  ae__world_to_map(m, w, d);
  ae__map_dir_to_pixel(m, d, x, y);
}

/* World-space unit direction inside pixel (x, y) at fractions a (down the
   row band, uniform in cos(theta)) and b (across, uniform in phi), in (0,1). */
static inline void ae__pixel_point_dir(const ae_envmap *m, uint32_t x, uint32_t y, double a,
                                       double b, float out[3]) {
  double d[3];
  ae__pixel_map_dir(m->cos_edge[y], m->cos_edge[y + 1], x, m->width, a, b, d);
  ae__map_to_world(m, d, out);
}

#endif
