/* adaptenv shared math: the one definition of every formula that the C core
   and the OpenCL device code both compute, so that both get the same
   integers and the same IEEE double operations. Written in the dialect of
   <adaptenv/opencl/layout.h> (C99, C++ and OpenCL C): each function is
   AE_SHARED(name), i.e. ae__name in the core and ae_cl_name on devices.
   Build both sides without contracted multiply-adds (-ffp-contract=off;
   no -cl-mad-enable): the fma calls below are the only fused operations.

   The SIMD paths (lib/batch, lib/tables/sat_*, the 8-wide device passes)
   compute the same formulas lane by lane; they take their constants from
   here. */
#ifndef ADAPTENV_OPENCL_SHARED_MATH_H
#define ADAPTENV_OPENCL_SHARED_MATH_H

#ifndef ADAPTENV_OPENCL_LAYOUT_H
#include <adaptenv/opencl/layout.h>
#endif
#ifndef AE_OPENCL_C
#include <math.h>
#include <string.h>
#endif

/* ---- uniforms ----------------------------------------------------------- */

/* Whether a u value is accepted (in [0, 1], not NaN). */
AE_SHARED_FN int AE_SHARED(u_ok)(float v) { return v >= 0.0f && v <= 1.0f; }

/* u in [0, 1] (already checked) -> 32-bit uniform; 1 acts as 1 - 2^-24. */
AE_SHARED_FN ae_u32 AE_SHARED(u_bits)(float v) {
  if (v == 1.0f)
    v = AE_ONE_MINUS_ULP;
  return (ae_u32)((double)v * AE_TWO_POW_32);
}

/* The uniform that picks the tile and the row: U0 with its nine lowest bits
   XORed with bits 16-24 of U1. A float on a grid of 2^-24 (every float of
   [0.5, 1)) leaves U0's eight lowest bits 0, so u[0] alone resolves the tile
   and the row to 2^-24 only; with u[1]'s bits there (and u_extra's below
   them) the tile step's uniform has 40 bits on a grid of 2^-24, 39 on one of
   2^-23. U0 moves by less than 2^-23, so u[0]'s strata stay the tile and row
   strata, and U1 itself still picks the column. */
AE_SHARED_FN ae_u32 AE_SHARED(u_mix)(ae_u32 U0, ae_u32 U1) {
  return U0 ^ ((U1 >> AE_U_MIX_SHIFT) & AE_U_MIX_MASK);
}

/* Eight more bits of the tile step's uniform, below U0's: bits 8-15 of U1. */
AE_SHARED_FN ae_u32 AE_SHARED(u_extra)(ae_u32 U1) {
  return (U1 >> AE_U_EXTRA_SHIFT) & ((1u << AE_U_EXTRA_BITS) - 1u);
}

/* X of the tile step for a total < 2^32: the 40-bit uniform U0 + E / 2^8
   times total, over 2^8 and rounded down (= U0 total + floor(E total / 2^8),
   < (U0 + 1) total: X >> 32 is a target in [0, total), and a guide built on
   U0 alone still brackets it). Tiles then resolve to 2^-40, and the rest of
   a tile of probability p to 2^-32 / p (at most 2^-32): rows of rare tiles
   that 32 bits cannot tell apart. */
AE_SHARED_FN ae_u64 AE_SHARED(u_scale)(ae_u32 U0, ae_u32 E, ae_u32 total) {
  return (ae_u64)U0 * total + (((ae_u64)E * total) >> AE_U_EXTRA_BITS);
}

/* A u pair (both checked) -> U[0] (tile and row) and U[1] (column). */
AE_SHARED_FN void AE_SHARED(u_pair)(float u0, float u1, ae_u32 U[2]) {
  U[1] = AE_SHARED(u_bits)(u1);
  U[0] = AE_SHARED(u_mix)(AE_SHARED(u_bits)(u0), U[1]);
}

/* Rest of a 32-bit uniform after choosing the interval [lower, lower + width)
   that X / 2^32 fell in: a fresh uniform for the next choice. */
AE_SHARED_FN ae_u32 AE_SHARED(remap)(ae_u64 X, ae_u32 lower, ae_u32 width) {
  return (ae_u32)((X - ((ae_u64)lower << 32)) / width);
}

/* A 32-bit uniform as a double in (0, 1). */
AE_SHARED_FN double AE_SHARED(unit)(ae_u32 U) {
  return ((double)U + 0.5) * AE_INV_TWO_POW_32;
}

/* ---- quantization (lib/tables/quantize.h) -------------------------------- */

/* Fixed-point bits for n weights, so that n * 2^bits <= 2^62 (room for the
   signed 64-bit remainder arithmetic of the floor step). */
AE_SHARED_FN ae_u32 AE_SHARED(fixed_bits)(ae_u64 n) {
  ae_u32 log2n = 0;
  while (log2n < 62 && ((ae_u64)1 << log2n) < n)
    ++log2n;
  ae_u32 room = 62u - log2n;
  return room < AE_FIXED_BITS ? room : AE_FIXED_BITS;
}

/* 2^(bits - e) where max_weight = mantissa * 2^e, mantissa in [0.5, 1)
   (e = 0 for 0): multiplying by it is exact and maps the maximum below
   2^bits. */
AE_SHARED_FN double AE_SHARED(fixed_scale)(double max_weight, ae_u32 bits) {
  int e = 0;
  (void)frexp(max_weight, &e);
  return ldexp(1.0, (int)bits - e);
}

/* Round to nearest, ties to even, of w * scale < 2^52 by the add-and-subtract
   trick: exact IEEE arithmetic and no libm call on the hot path. Positive
   weights stay positive. */
AE_SHARED_FN ae_u64 AE_SHARED(to_fixed)(double w, double scale) {
  if (!(w > 0.0))
    return 0;
  const double big = 4503599627370496.0; /* 2^52; not folded: IEEE semantics by default */
  double r = (w * scale + big) - big;
  ae_u64 f = (ae_u64)(ae_i64)r; /* r < 2^52: the signed conversion is one instruction */
  return f ? f : (ae_u64)1;
}

/* The floor step: floor(f * budget / total) from the estimate
   ratio = budget / total in double, which is off by at most one; the
   remainder f * budget - q * total then lies in (-total, 2 total) and
   total <= 2^62, so wrapping 64-bit arithmetic gives it exactly. Returns the
   floor (< 2^32; 64 bits wide, as the callers sum it), *rem the exact
   remainder in [0, total). */
AE_SHARED_FN ae_u64 AE_SHARED(floor_step)(ae_u64 f, ae_u64 budget, ae_u64 total, double ratio,
                                          ae_u64 *rem) {
  const ae_i64 big = (ae_i64)total;
  ae_i64 qk = (ae_i64)((double)(ae_i64)f * ratio);
  ae_i64 r = (ae_i64)(f * budget - (ae_u64)qk * total);
  if (r < 0) {
    --qk;
    r += big;
  } else if (r >= big) {
    ++qk;
    r -= big;
  }
  *rem = (ae_u64)r;
  return (ae_u64)qk;
}

/* The cumulative rule's threshold (lib/tables/quantize.h) for n weights
   (0 < n <= 2^31) of fixed-point total F (<= 2^62): ceil(F / (2^32 - 1 - n)).
   Weights below it get a reserved unit; the others' share of the budget is
   at least one unit. */
AE_SHARED_FN ae_u64 AE_SHARED(cum_small)(ae_u64 n, ae_u64 total) {
  const ae_u64 room = (ae_u64)0xFFFFFFFFu - n;
  return (total + room - 1) / room;
}

/* ---- map geometry ------------------------------------------------------- */

/* Importance of an RGB pixel: (c0 R + c1 G) + c2 B, each product rounded. */
AE_SHARED_FN double AE_SHARED(importance_rgb)(double c0, double c1, double c2, double r,
                                              double g, double b) {
  return (c0 * r + c1 * g) + c2 * b;
}

/* Tile of pixel (x, y) in a width x height map cut into tile_rows x
   tile_cols tiles (row-major tile index). */
AE_SHARED_FN ae_u32 AE_SHARED(tile_index)(ae_u32 x, ae_u32 y, ae_u32 tile_rows,
                                          ae_u32 tile_cols, ae_u32 width, ae_u32 height) {
  ae_u32 tr = (ae_u32)((((ae_u64)y + 1) * tile_rows - 1) / height);
  ae_u32 tc = (ae_u32)((((ae_u64)x + 1) * tile_cols - 1) / width);
  return tr * tile_cols + tc;
}

/* Map-space direction of world-space w, by the map's rotation R (row-major,
   map = R world; `rotated` 0: the identity), in double. */
AE_SHARED_FN void AE_SHARED(rotate_to_map)(AE_GLOBAL const float *R, int rotated,
                                           const float w[3], double d[3]) {
  if (!rotated) {
    d[0] = w[0]; d[1] = w[1]; d[2] = w[2];
    return;
  }
  for (int i = 0; i < 3; ++i)
    d[i] = (double)R[3 * i] * w[0] + (double)R[3 * i + 1] * w[1] + (double)R[3 * i + 2] * w[2];
}

/* Its inverse (the transpose: R is a rotation), rounded to float. */
AE_SHARED_FN void AE_SHARED(rotate_to_world)(AE_GLOBAL const float *R, int rotated,
                                             const double d[3], float w[3]) {
  if (!rotated) {
    w[0] = (float)d[0]; w[1] = (float)d[1]; w[2] = (float)d[2];
    return;
  }
  for (int i = 0; i < 3; ++i)
    w[i] = (float)((double)R[i] * d[0] + (double)R[3 + i] * d[1] + (double)R[6 + i] * d[2]);
}

/* Solid angle of a band of rows with edge cosines c0 > c1, w of the map's
   `width` columns wide. */
AE_SHARED_FN double AE_SHARED(band_solid_angle)(double c0, double c1, ae_u32 w, ae_u32 width) {
  return (c0 - c1) * (2.0 * AE_PI * w / width);
}

/* Energy of such a band of a constant map whose pixels' importance is
   `value` (in this order of operations: the tables' and the device's). */
AE_SHARED_FN double AE_SHARED(band_energy)(double value, double c0, double c1, ae_u32 w,
                                           ae_u32 width) {
  return value * (c0 - c1) * (2.0 * AE_PI * w / width);
}

/* The classical distribution's probability of a pixel with q of its tile's
   `units`, the tile holding tile_units of all `total` units. */
AE_SHARED_FN double AE_SHARED(pixel_prob)(ae_u32 tile_units, ae_u32 total, double q,
                                          double units) {
  double tile_p = (double)tile_units / (double)total;
  return tile_p * (q / units);
}

/* Density (per steradian) within its tile of a pixel with q of the tile's
   `units`, the pixel's solid angle omega. */
AE_SHARED_FN double AE_SHARED(pixel_density)(double q, double units, double omega) {
  return (q / units) / omega;
}

/* Inclusive 2D prefix sum at tile-local (x, y) of a 32-bit table (the tile's
   entries from `offset`, w a row); 0 left of or above the tile. */
AE_SHARED_FN ae_u32 AE_SHARED(sat_prefix)(AE_GLOBAL const ae_u32 *table, ae_u64 offset, ae_u32 w,
                                          ae_i64 x, ae_i64 y) {
  if (x < 0 || y < 0)
    return 0;
  return table[offset + (ae_u64)y * w + (ae_u64)x];
}

/* Units of the tile-local rectangle [x0, x1) x [y0, y1) of such a table,
   exact (wrapping arithmetic: the true value fits 32 bits). */
AE_SHARED_FN ae_u32 AE_SHARED(sat_rect)(AE_GLOBAL const ae_u32 *table, ae_u64 offset, ae_u32 w,
                                        ae_u32 x0, ae_u32 y0, ae_u32 x1, ae_u32 y1) {
  return AE_SHARED(sat_prefix)(table, offset, w, (ae_i64)x1 - 1, (ae_i64)y1 - 1) -
         AE_SHARED(sat_prefix)(table, offset, w, (ae_i64)x0 - 1, (ae_i64)y1 - 1) -
         AE_SHARED(sat_prefix)(table, offset, w, (ae_i64)x1 - 1, (ae_i64)y0 - 1) +
         AE_SHARED(sat_prefix)(table, offset, w, (ae_i64)x0 - 1, (ae_i64)y0 - 1);
}

/* Cell (x, y) of a W x H lat-long grid holding direction d (any length > 0),
   with the library's rule: column floor(W (0.5 - atan2(d.x, d.z) / 2 pi)),
   row floor(H theta / pi); the seam belongs to column 0, the poles to rows
   0 and H - 1. Environment-map pixels and light-grid cells both use it. */
AE_SHARED_FN void AE_SHARED(latlong_cell)(const double d[3], ae_u32 W, ae_u32 H, ae_u32 *x,
                                          ae_u32 *y) {
  double phi = atan2(d[0], d[2]);
  double theta = atan2(sqrt(d[0] * d[0] + d[2] * d[2]), d[1]);
  double u = 0.5 - phi / (2.0 * AE_PI);
  double v = theta / AE_PI;
  double fx = floor(u * W), fy = floor(v * H);
  ae_u32 ix = fx <= 0.0 ? 0u : (ae_u32)fx;
  ae_u32 iy = fy <= 0.0 ? 0u : (ae_u32)fy;
  *x = ix >= W ? 0u : ix;
  *y = iy >= H ? H - 1 : iy;
}

/* Uniform point over the band of rows [y0, y1) and columns [x0, x1) of a
   constant map, whose row edges have cosines ce[y] (uniform in solid
   angle): its pixel (*ox, *oy) and the fractions *oa (down the row band) and
   *ob (across) for the pixel direction. */
AE_SHARED_FN void AE_SHARED(band_point)(AE_GLOBAL const double *ce, ae_u32 x0, ae_u32 y0,
                                        ae_u32 x1, ae_u32 y1, ae_u32 U0, ae_u32 U1, ae_u32 *ox,
                                        ae_u32 *oy, double *oa, double *ob) {
  double c0 = ce[y0], c1 = ce[y1];
  double z = c0 - AE_SHARED(unit)(U0) * (c0 - c1);
  ae_u32 lo = y0, hi = y1 - 1; /* the row whose band holds z: ce[y + 1] < z */
  while (lo < hi) {
    ae_u32 mid = lo + (hi - lo) / 2;
    if (ce[mid + 1] < z)
      hi = mid;
    else
      lo = mid + 1;
  }
  double col = (double)x0 + AE_SHARED(unit)(U1) * (double)(x1 - x0);
  ae_u32 x = (ae_u32)col;
  x = x < x0 ? x0 : (x >= x1 ? x1 - 1 : x);
  ae_u32 y = lo;
  double a = (c0 == c1) ? 0.5 : (ce[y] - z) / (ce[y] - ce[y + 1]);
  a = a > 0.0 && a < 1.0 ? a : 0.5;
  double b = col - (double)x;
  b = b > 0.0 && b < 1.0 ? b : 0.5;
  *ox = x;
  *oy = y;
  *oa = a;
  *ob = b;
}

/* ---- polynomial sin / cos / atan2 ---------------------------------------
   For phi in [-pi, pi]: fdlibm's sin / cos kernels with Cody-Waite
   reduction by pi / 2 (within 1 double ulp). atan2: Cephes' atan on [0, 1]
   with the pi / 4 split (within ~1e-15 rad). The CPU SIMD batch paths and
   the devices use them (a device's double sin, cos and atan2 cost ~100 ns
   each on PoCL); the scalar C core uses libm. */
#define AE_SINCOS_2_OVER_PI 6.36619772367581382433e-01
#define AE_SINCOS_PIO2_HI 1.57079632673412561417e+00
#define AE_SINCOS_PIO2_LO 6.07710050650619224932e-11
#define AE_SIN_S1 (-1.66666666666666324348e-01)
#define AE_SIN_S2 8.33333333332248946124e-03
#define AE_SIN_S3 (-1.98412698298579493134e-04)
#define AE_SIN_S4 2.75573137070700676789e-06
#define AE_SIN_S5 (-2.50507602534068634195e-08)
#define AE_SIN_S6 1.58969099521155010221e-10
#define AE_COS_C1 4.16666666666666019037e-02
#define AE_COS_C2 (-1.38888888888741095749e-03)
#define AE_COS_C3 2.48015872894767294178e-05
#define AE_COS_C4 (-2.75573143513906633035e-07)
#define AE_COS_C5 2.08757232129817482790e-09
#define AE_COS_C6 (-1.13596475577881948265e-11)
/* atan(x) = x + x z P(z) / Q(z), z = x^2 (Q monic) */
#define AE_ATAN_P0 (-6.485021904942025371773e+01)
#define AE_ATAN_P1 (-1.228866684490136173410e+02)
#define AE_ATAN_P2 (-7.500855792314704667340e+01)
#define AE_ATAN_P3 (-1.615753718733365076637e+01)
#define AE_ATAN_P4 (-8.750608600031904122785e-01)
#define AE_ATAN_Q0 1.945506571482613964425e+02
#define AE_ATAN_Q1 4.853903996359136964868e+02
#define AE_ATAN_Q2 4.328810604912902668951e+02
#define AE_ATAN_Q3 1.650270098316988542046e+02
#define AE_ATAN_Q4 2.485846490142306297962e+01
/* ratio above it: atan(r) = pi / 4 + atan((r - 1) / (r + 1)) */
#define AE_ATAN_SPLIT 0.66
/* pi / 4, pi / 2 and pi as a double plus the rest */
#define AE_ATAN_PIO4_HI 7.853981633974483096157e-01
#define AE_ATAN_PIO4_LO 3.061616997868382943065e-17
#define AE_ATAN_PIO2_HI 1.57079632679489655800e+00
#define AE_ATAN_PIO2_LO 6.12323399573676603587e-17
#define AE_ATAN_PI_HI 3.14159265358979311600e+00
#define AE_ATAN_PI_LO 1.22464679914735317723e-16

/* Margin in pixels of a direction -> pixel mapping by atan2_fast (within
   ~1e-15 rad of libm's atan2: this leaves 4 orders of magnitude): a
   coordinate closer to a pixel edge is mapped again with the exact atan2. */
#define AE_PIXEL_MARGIN 1e-7

/* Margin (radians, and units of cos theta) that float rounding of a unit
   direction, and a rotation's float matrix, cannot cross: a sampled point
   further than this from its pixel's edges needs no in-pixel check. */
#define AE_EDGE_MARGIN 1e-6

/* Whether the point at fractions (a, b) of a pixel of a map `width` pixels
   wide, whose row band has cosines c0 > c1, lies further than AE_EDGE_MARGIN
   from the pixel's edges (in cos theta, and in arc across). */
AE_SHARED_FN int AE_SHARED(point_clear_of_edges)(double c0, double c1, ae_u32 width, double a,
                                                 double b) {
  const double z = c0 - a * (c0 - c1);
  const double st = sqrt(fmax(0.0, (1.0 - z) * (1.0 + z)));
  const double arc = (b < 1.0 - b ? b : 1.0 - b) * ((2.0 * AE_PI / width) * st);
  return c0 - z > AE_EDGE_MARGIN && z - c1 > AE_EDGE_MARGIN && arc > AE_EDGE_MARGIN;
}

AE_SHARED_FN void AE_SHARED(sincos_fast)(double phi, double *out_sin, double *out_cos) {
  const double n = rint(phi * AE_SINCOS_2_OVER_PI);
  const double r = (phi - n * AE_SINCOS_PIO2_HI) - n * AE_SINCOS_PIO2_LO;
  const double z = r * r;
  /* sin(r) = r + r z (S1 + z (S2 + ...)) */
  double ps = fma(z, AE_SIN_S6, AE_SIN_S5);
  ps = fma(z, ps, AE_SIN_S4);
  ps = fma(z, ps, AE_SIN_S3);
  ps = fma(z, ps, AE_SIN_S2);
  const double v = z * r;
  const double sr = r + v * fma(z, ps, AE_SIN_S1);
  /* cos(r) = w + (((1 - w) - z/2) + z^2 C(z)), w = 1 - z/2 */
  double pc = fma(z, AE_COS_C6, AE_COS_C5);
  pc = fma(z, pc, AE_COS_C4);
  pc = fma(z, pc, AE_COS_C3);
  pc = fma(z, pc, AE_COS_C2);
  pc = fma(z, pc, AE_COS_C1);
  const double hz = 0.5 * z;
  const double w = 1.0 - hz;
  const double cr = w + (((1.0 - w) - hz) + (z * z) * pc);
  /* quadrant n in {-2, ..., 2} */
  const double an = fabs(n);
  const int odd = an > 0.5 && an < 1.5, two = an > 1.5;
  double sv = odd ? cr : sr, cv = odd ? sr : cr;
  *out_sin = (two || n < -0.5) ? -sv : sv;
  *out_cos = (two || (odd && n > 0.5)) ? -cv : cv;
}

/* atan2's argument reduction (Cephes): the octant flags and xr in
   [0, tan(pi/8)] whose atan the caller's rational approximation gives. */
AE_SHARED_FN double AE_SHARED(atan_reduce)(double y, double x, int *big, int *swap) {
  const double ax = fabs(x), ay = fabs(y);
  *swap = ay > ax;
  const double num = *swap ? ax : ay, den = *swap ? ay : ax;
  *big = num > AE_ATAN_SPLIT * den;
  return (*big ? num - den : num) / (*big ? num + den : den);
}

/* atan2 from atan(xr) and the flags atan_reduce set. */
AE_SHARED_FN double AE_SHARED(atan_unreduce)(double a, int big, int swap, double y, double x) {
  if (big)
    a = AE_ATAN_PIO4_HI + (a + AE_ATAN_PIO4_LO);
  if (swap)
    a = (AE_ATAN_PIO2_HI - a) + AE_ATAN_PIO2_LO;
  if (signbit(x))
    a = (AE_ATAN_PI_HI - a) + AE_ATAN_PI_LO;
  return signbit(y) ? -a : a;
}

AE_SHARED_FN double AE_SHARED(atan2_fast)(double y, double x) {
  int big, swap;
  const double xr = AE_SHARED(atan_reduce)(y, x, &big, &swap);
  const double z = xr * xr;
  double p = fma(z, AE_ATAN_P4, AE_ATAN_P3);
  p = fma(z, p, AE_ATAN_P2);
  p = fma(z, p, AE_ATAN_P1);
  p = fma(z, p, AE_ATAN_P0);
  double q = z + AE_ATAN_Q4;
  q = fma(z, q, AE_ATAN_Q3);
  q = fma(z, q, AE_ATAN_Q2);
  q = fma(z, q, AE_ATAN_Q1);
  q = fma(z, q, AE_ATAN_Q0);
  double a = fma(xr, (z * p) / q, xr);
  return AE_SHARED(atan_unreduce)(a, big, swap, y, x);
}

/* Map-space unit direction inside pixel (x, y) of a map `width` pixels wide,
   whose row's band edges have cosines c0 (top) and c1, at fractions a (down
   the band, uniform in cos theta) and b (across, uniform in phi). sin / cos:
   libm's on the host, the polynomial on devices. */
AE_SHARED_FN void AE_SHARED(pixel_map_dir)(double c0, double c1, ae_u32 x, ae_u32 width,
                                           double a, double b, double d[3]) {
  double z = c0 - a * (c0 - c1);
  double st = sqrt(fmax(0.0, (1.0 - z) * (1.0 + z)));
  double phi = AE_PI * (1.0 - 2.0 * (((double)x + b) / (double)width));
  double sp, cp;
#ifdef AE_OPENCL_C
  ae_cl_sincos_fast(phi, &sp, &cp);
#else
  sp = sin(phi);
  cp = cos(phi);
#endif
  d[0] = sp * st;
  d[1] = z;
  d[2] = cp * st;
}

/* ---- light grid (lib/grid/light_grid_internal.h) ------------------------- */

/* Counter-based hash (splitmix64's finaliser), identical on every thread. */
AE_SHARED_FN ae_u64 AE_SHARED(lg_mix)(ae_u64 z) {
  z += AE_U64_C(0x9E3779B97F4A7C15);
  z = (z ^ (z >> 30)) * AE_U64_C(0xBF58476D1CE4E5B9);
  z = (z ^ (z >> 27)) * AE_U64_C(0x94D049BB133111EB);
  return z ^ (z >> 31);
}

/* The uniforms of learning ray k of a learning point drawn from `seed`. */
AE_SHARED_FN ae_u64 AE_SHARED(lg_hash)(ae_u64 seed, ae_u64 k) {
  return AE_SHARED(lg_mix)(seed ^
                           AE_SHARED(lg_mix)(k * AE_U64_C(0xD1B54A32D192ED03) + AE_U64_C(0x632BE59BD9B4E019)));
}

/* A learning report's 32.32 fixed-point increment: weight * value, value
   clamped to [0, 1], in one rounding of an exact-enough product. */
AE_SHARED_FN ae_u64 AE_SHARED(lg_report_units)(float weight, float value) {
  float v = value > 1.0f ? 1.0f : (value > 0.0f ? value : 0.0f);
  double x = (double)weight * (double)v * AE_LG_FIXED_SCALE;
  return (ae_u64)(x + 0.5);
}

/* ---- next-event reports (ae_light_grid_report_samples) ---- */

/* The bits of a float. */
AE_SHARED_FN ae_u32 AE_SHARED(float_bits)(float f) {
#ifdef AE_OPENCL_C
  return as_uint(f);
#else
  ae_u32 u;
  memcpy(&u, &f, sizeof u);
  return u;
#endif
}

/* Whether a next-event report is accepted (AE_LG_REPORT_OK) or why not. */
AE_SHARED_FN ae_u32 AE_SHARED(lg_report_check)(ae_u32 cell, ae_u32 tile, float d0, float d1,
                                               float d2, float pdf, float visibility,
                                               float cosine, float contribution, ae_u32 reserved,
                                               ae_u32 num_cells, ae_u32 num_tiles) {
  if (cell >= num_cells)
    return AE_LG_REPORT_BAD_CELL;
  if (tile != AE_CL_REPORT_TILE_UNKNOWN && tile >= num_tiles)
    return AE_LG_REPORT_BAD_TILE;
  if (!(isfinite(d0) && isfinite(d1) && isfinite(d2)) || (d0 == 0.0f && d1 == 0.0f && d2 == 0.0f))
    return AE_LG_REPORT_BAD_DIRECTION;
  if (!(pdf > 0.0f) || !isfinite(pdf))
    return AE_LG_REPORT_BAD_PDF;
  if (!(visibility >= 0.0f && visibility <= 1.0f))
    return AE_LG_REPORT_BAD_VISIBILITY;
  if (!isfinite(cosine) || !isfinite(contribution) || !(contribution >= 0.0f))
    return AE_LG_REPORT_BAD_VALUES;
  if (reserved != 0)
    return AE_LG_REPORT_BAD_RESERVED;
  return AE_LG_REPORT_OK;
}

/* Which half a report falls in: a hash of what it says (cell, direction,
   pdf), so the same report lands in the same half on any thread, in any
   order, on any device. */
AE_SHARED_FN ae_u32 AE_SHARED(lg_report_half)(ae_u32 cell, float d0, float d1, float d2,
                                              float pdf) {
  ae_u64 h = AE_SHARED(lg_mix)(((ae_u64)cell << 32) ^ AE_SHARED(float_bits)(d0));
  h = AE_SHARED(lg_mix)(h ^ ((ae_u64)AE_SHARED(float_bits)(d1) << 32) ^
                        AE_SHARED(float_bits)(d2));
  h = AE_SHARED(lg_mix)(h ^ AE_SHARED(float_bits)(pdf));
  return (ae_u32)(h >> 63);
}

/* x >= 0 in 32.32 fixed point, clamped to AE_LG_MAX_WEIGHT. */
AE_SHARED_FN ae_u64 AE_SHARED(lg_fixed)(double x) {
  x = x < (double)AE_LG_MAX_WEIGHT ? x : (double)AE_LG_MAX_WEIGHT;
  return (ae_u64)(x * AE_LG_FIXED_SCALE + 0.5);
}

/* What one accepted report adds: *f its estimate x = V cos C / (pdf sum E)
   (cos clamped to [0, 1], inv_total = 1 / sum E) to its half's tile sum,
   *f2 = x^2 p_used to its half's second-moment sum, p_used the probability
   of the tile it was drawn in (both 0 where p_used is 0). Returns 1 when
   the report saw occlusion or a back-facing direction. */
AE_SHARED_FN int AE_SHARED(lg_next_event)(float visibility, float cosine, float contribution,
                                          float pdf, double inv_total, double p_used, ae_u64 *f,
                                          ae_u64 *f2) {
  const float c = cosine > 0.0f ? (cosine < 1.0f ? cosine : 1.0f) : 0.0f;
  *f = 0;
  *f2 = 0;
  if (p_used > 0.0) {
    const double x =
        (double)visibility * (double)c * (double)contribution / (double)pdf * inv_total;
    *f = AE_SHARED(lg_fixed)(x);
    *f2 = AE_SHARED(lg_fixed)(x * x * p_used);
  }
  return visibility < 1.0f || !(c > 0.0f);
}

/* Cell CDF layout: the inclusive cumulative units of n tiles, blocks of
   AE_LG_BLOCK; first each block's last entry (nblocks of them, a coarse
   CDF), then the other AE_LG_BLOCK - 1 entries of every block. */
AE_SHARED_FN ae_u32 AE_SHARED(lg_nblocks)(ae_u32 n) {
  return (n + AE_LG_BLOCK - 1) / AE_LG_BLOCK;
}

/* Position of tile t's inclusive cumulative units in that layout. */
AE_SHARED_FN ae_u32 AE_SHARED(lg_pos)(ae_u32 n, ae_u32 t) {
  ae_u32 b = t / AE_LG_BLOCK, j = t % AE_LG_BLOCK;
  ae_u32 len = n - b * AE_LG_BLOCK < AE_LG_BLOCK ? n - b * AE_LG_BLOCK : AE_LG_BLOCK;
  return j == len - 1 ? b : AE_SHARED(lg_nblocks)(n) + b * (AE_LG_BLOCK - 1) + j;
}

/* Tile t's inclusive cumulative units in layout L. */
AE_SHARED_FN ae_u32 AE_SHARED(lg_cum)(AE_GLOBAL const ae_u32 *L, ae_u32 n, ae_u32 t) {
  return L[AE_SHARED(lg_pos)(n, t)];
}

/* P_c(t) of a layout whose total units are `total`, exactly as every path
   computes the samples' pdfs. */
AE_SHARED_FN double AE_SHARED(lg_tile_prob_t)(AE_GLOBAL const ae_u32 *L, ae_u32 n, ae_u32 t,
                                              ae_u32 total) {
  ae_u32 below = t ? AE_SHARED(lg_cum)(L, n, t - 1) : 0u;
  return (double)(AE_SHARED(lg_cum)(L, n, t) - below) / (double)total;
}

/* Camera-space direction of w = point - camera position (finite), by the
   rotation w2c (row-major; `rotated` 0: the identity); a point at the
   camera looks straight ahead, (0, 0, 1). */
AE_SHARED_FN void AE_SHARED(camera_dir)(AE_GLOBAL const double *w2c, int rotated,
                                        const double w[3], double d[3]) {
  if (w[0] == 0.0 && w[1] == 0.0 && w[2] == 0.0) {
    d[0] = 0.0; d[1] = 0.0; d[2] = 1.0;
  } else if (!rotated) {
    d[0] = w[0]; d[1] = w[1]; d[2] = w[2];
  } else {
    for (int i = 0; i < 3; ++i)
      d[i] = w2c[3 * i] * w[0] + w2c[3 * i + 1] * w[1] + w2c[3 * i + 2] * w[2];
  }
}

/* The smallest i < n - 1 with cdf[i] > target, else n - 1, by bisection
   (predicted branches run ahead of the loads; a branch-free count waits for
   every entry). In an inclusive CDF whose last entry exceeds target: the
   entry that target falls in. */
AE_SHARED_FN ae_u32 AE_SHARED(upper_bound)(AE_GLOBAL const ae_u32 *cdf, ae_u32 n, ae_u32 target) {
  ae_u32 lo = 0, hi = n - 1;
  while (lo < hi) {
    ae_u32 mid = lo + (hi - lo) / 2;
    if (cdf[mid] > target)
      hi = mid;
    else
      lo = mid + 1;
  }
  return lo;
}

/* The search of a cell CDF in the layout for target = X >> 32 takes two
   steps (the core prefetches the block's entries between them): the block
   b = upper_bound(L, nblocks, target) over the first level, then the tile t
   of block b with cum(t - 1) <= target < cum(t); *rest the
   rest of the uniform, *width the tile's units cum(t) - cum(t - 1). */
AE_SHARED_FN ae_u32 AE_SHARED(lg_pick_in_block)(AE_GLOBAL const ae_u32 *L, ae_u32 n, ae_u32 nb,
                                                ae_u32 b, ae_u64 X, ae_u32 *rest,
                                                ae_u32 *width) {
  const ae_u32 target = (ae_u32)(X >> 32);
  const ae_u32 len = n - b * AE_LG_BLOCK < AE_LG_BLOCK ? n - b * AE_LG_BLOCK : AE_LG_BLOCK;
  AE_GLOBAL const ae_u32 *inner = L + nb + b * (AE_LG_BLOCK - 1);
  ae_u32 j = 0; /* smallest j < len - 1 with inner[j] > target, else len - 1 */
  while (j < len - 1 && inner[j] <= target)
    ++j;
  ae_u32 at = j < len - 1 ? inner[j] : L[b];
  ae_u32 below = j ? inner[j - 1] : (b ? L[b - 1] : 0u);
  *rest = AE_SHARED(remap)(X, below, at - below);
  *width = at - below;
  return b * AE_LG_BLOCK + j;
}

#endif
