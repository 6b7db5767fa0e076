/* pwc2d: the textbook marginal/conditional piecewise-constant 2D sampler, as
   pbrt-v4 ships it (PiecewiseConstant1D / PiecewiseConstant2D, "Physically
   Based Rendering", 4th edition, A.4) with the lat-long Sample_Li / Pdf_Li of
   pbrt's InfiniteAreaLight (pbrt-v3; pbrt-v4's image light maps the sphere
   equal-area instead), written here in C as a baseline for the peer
   benchmark. Same float arithmetic, same running-sum CDFs and the same
   FindInterval binary search as pbrt; nothing of adaptenv is used.

   Domain [0, 1]^2: u (x, the column) along the conditional rows, v (y, the
   row) along the marginal. func[y * nu + x] = luminance x sin(theta) of the
   pixel centre for a lat-long map (pwc2d_latlong_create). Directions use
   adaptenv's frame (+Y up, u = 0.5 - atan2(x, z) / (2 pi)) through a fixed
   swizzle of pbrt's light frame (no matrix product), so both samplers see the
   same pixel at the same direction. pbrt's CHECKs are left out.

   Not part of the library: a benchmark baseline (MIT, like the project). */
#ifndef AE_PEERS_PWC2D_H
#define AE_PEERS_PWC2D_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pwc2d {
  uint32_t nu, nv;
  float *func;          /* nv rows of nu entries (|f|, as pbrt takes it) */
  float *cdf;           /* nv rows of nu + 1 entries */
  float *row_integral;  /* funcInt of each conditional row */
  float *marg_func;     /* nv entries: the rows' integrals */
  float *marg_cdf;      /* nv + 1 entries */
  float marg_integral;  /* funcInt of the marginal */
} pwc2d;

/* Builds the sampler over func (nu * nv floats, row-major); func is copied.
   Returns 0 on success, -1 on bad sizes or out of memory. */
int pwc2d_init(pwc2d *d, const float *func, uint32_t nu, uint32_t nv);

/* A lat-long map's sampler from a W x H RGB float image (top row first,
   tightly packed): func = Rec.709 luminance (negative clamped by |f| as pbrt
   does) x sinf(pi (y + 0.5) / H), computed into a temporary array as pbrt's
   light does before it constructs the distribution. */
int pwc2d_latlong_create(pwc2d *d, const float *rgb, uint32_t width, uint32_t height);

void pwc2d_release(pwc2d *d);

/* PiecewiseConstant2D::Sample: the continuous point (u, v) in [0, 1]^2 and
   its density in (u, v); optional pixel offsets. u[0] picks the column
   (conditional), u[1] the row (marginal), as in pbrt. */
void pwc2d_sample(const pwc2d *d, const float u[2], float out_uv[2], float *out_pdf,
                  uint32_t *out_x, uint32_t *out_y);

/* PiecewiseConstant2D::PDF of a point of [0, 1]^2. */
float pwc2d_pdf(const pwc2d *d, const float uv[2]);

/* Sample_Li of the lat-long light: direction (adaptenv's frame, unit length)
   and solid-angle pdf = pdf(u, v) / (2 pi^2 sin theta), 0 when sin theta is
   0 or the map pdf is 0. */
void pwc2d_sample_direction(const pwc2d *d, const float u[2], float out_dir[3], float *out_pdf);

/* Pdf_Li of the lat-long light for a unit direction in adaptenv's frame. */
float pwc2d_pdf_direction(const pwc2d *d, const float dir[3]);

/* Bytes held (func, cdfs, marginal). */
uint64_t pwc2d_bytes(const pwc2d *d);

#ifdef __cplusplus
}
#endif

#endif
