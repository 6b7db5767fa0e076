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

/* atan2(y, x) for x, y not both 0: shared_math.h's atan2_fast (the Cephes
   rational approximation, within a few ulp of libm's) with plain products,
   which the host compiles without FMA calls. */
static inline double ae__atan2_poly(double y, double x) {
  int big, swap;
  const double xr = ae__atan_reduce(y, x, &big, &swap);
  const double z = xr * xr;
  const double p = (((AE_ATAN_P4 * z + AE_ATAN_P3) * z + AE_ATAN_P2) * z + AE_ATAN_P1) * z +
                   AE_ATAN_P0;
  const double q =
      ((((z + AE_ATAN_Q4) * z + AE_ATAN_Q3) * z + AE_ATAN_Q2) * z + AE_ATAN_Q1) * z + AE_ATAN_Q0;
  double a = xr + xr * ((z * p) / q);
  return ae__atan_unreduce(a, big, swap, y, x);
}

/* ae__map_dir_to_pixel with the polynomial atan2, libm's only where the
   position lies within AE_PIXEL_MARGIN of a pixel edge (or at a pole):
   the same pixel, at a fraction of the cost. */
static inline void ae__map_dir_to_pixel_fast(const ae_envmap *m, const double d[3], uint32_t *x,
                                             uint32_t *y) {
  const double hyp = sqrt(d[0] * d[0] + d[2] * d[2]);
  const double phi = ae__atan2_poly(d[0], d[2]); /* NaN at a pole: the libm path */
  const double theta = ae__atan2_poly(hyp, d[1]);
  const double fu = (0.5 - phi * (1.0 / (2.0 * AE_PI))) * m->width;
  const double fv = theta * (1.0 / AE_PI) * m->height;
  const double fx = floor(fu), fy = floor(fv);
  const double ru = fu - fx, rv = fv - fy;
  if (!(ru > AE_PIXEL_MARGIN && ru < 1.0 - AE_PIXEL_MARGIN &&
        rv > AE_PIXEL_MARGIN && rv < 1.0 - AE_PIXEL_MARGIN && hyp > 1e-300)) {
    ae__map_dir_to_pixel(m, d, x, y);
    return;
  }
  uint32_t ix = fx <= 0.0 ? 0u : (uint32_t)fx;
  uint32_t iy = fy <= 0.0 ? 0u : (uint32_t)fy;
  *x = ix >= m->width ? 0u : ix;
  *y = iy >= m->height ? m->height - 1 : iy;
}

static inline void ae__world_dir_to_pixel(const ae_envmap *m, const float w[3], uint32_t *x,
                                          uint32_t *y) {
  double d[3];
  ae__world_to_map(m, w, d);
  ae__map_dir_to_pixel_fast(m, d, x, y);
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
