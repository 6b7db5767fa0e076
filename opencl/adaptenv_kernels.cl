/* adaptenv's own kernels (the host library's batch queries, the device table
   build, learning). Built by lib/opencl from ae_opencl_device_source() plus
   this file; renderers need only adaptenv.cl. */
#ifndef ADAPTENV_CL
#include "adaptenv.cl"
#endif

/* restrict: the buffers never overlap, which lets the compiler keep loads
   across the kernels' stores. */
#define AE_CL_SAMPLER_ARGS                                                              \
  __global const ae_cl_map *restrict map, __global const ae_cl_tile *restrict tiles,    \
      __global const uint *restrict tile_cdf, __global const uint *restrict table,      \
      __global const uint *restrict row_cdf, __global const double *restrict cos_edge,  \
      __global const double *restrict row_omega
#define AE_CL_SAMPLER_INIT(s)                                                           \
  ae_cl_sampler s;                                                                      \
  s.map = map; s.tiles = tiles; s.tile_cdf = tile_cdf; s.table = table;                 \
  s.row_cdf = row_cdf; s.cos_edge = cos_edge; s.row_omega = row_omega
#define AE_CL_GRID_ARGS                                                                 \
  __global const ae_cl_grid *restrict grid, __global const uint *restrict slot,         \
      __global const uint *restrict cell_cdf
#define AE_CL_GRID_INIT(g)                                                              \
  ae_cl_light_grid g;                                                                   \
  g.grid = grid; g.slot = slot; g.cell_cdf = cell_cdf

/* Outputs: dir 3 floats a sample (or 0), pdf, tile, pixel 2 uints (each may be 0). */
AE_CL_INLINE void ae_cl_store_sample(const ae_cl_result *r, uint i, __global float *dir,
                                     __global float *pdf, __global uint *tile,
                                     __global uint *pixel) {
  if (dir) {
    dir[3 * (ulong)i] = r->dir[0];
    dir[3 * (ulong)i + 1] = r->dir[1];
    dir[3 * (ulong)i + 2] = r->dir[2];
  }
  if (pdf)
    pdf[i] = r->pdf;
  if (tile)
    tile[i] = r->tile;
  if (pixel) {
    pixel[2 * (ulong)i] = r->pixel_x;
    pixel[2 * (ulong)i + 1] = r->pixel_y;
  }
}

/* Queries a work-item of ae_k_sample, ae_k_pdf and ae_k_grid_pdf: 1 on
   GPUs; 8 on CPU devices (set by the host), where the direction arithmetic
   of 8 queries runs in double8 vectors: a CPU runtime executes a
   work-group's items one after the other and does not vectorise these
   kernels across them. The vector code is the scalar code lane by lane (the
   same IEEE operations, selects for the branches), so every result is the
   same; the searches stay scalar, query by query. */
#ifndef AE_CL_LANES
#define AE_CL_LANES 1
#endif

#if AE_CL_LANES == 8
typedef double8 ae_vd;
typedef long8 ae_vm; /* comparison results: -1 true, 0 false */

AE_CL_INLINE void ae_cl_sincos8(ae_vd phi, ae_vd *out_sin, ae_vd *out_cos) {
  const ae_vd n = rint(phi * AE_SINCOS_2_OVER_PI);
  const ae_vd r = (phi - n * AE_SINCOS_PIO2_HI) - n * AE_SINCOS_PIO2_LO;
  const ae_vd z = r * r;
  ae_vd ps = fma(z, (ae_vd)AE_SIN_S6, (ae_vd)AE_SIN_S5);
  ps = fma(z, ps, (ae_vd)AE_SIN_S4);
  ps = fma(z, ps, (ae_vd)AE_SIN_S3);
  ps = fma(z, ps, (ae_vd)AE_SIN_S2);
  const ae_vd v = z * r;
  const ae_vd sr = r + v * fma(z, ps, (ae_vd)AE_SIN_S1);
  ae_vd pc = fma(z, (ae_vd)AE_COS_C6, (ae_vd)AE_COS_C5);
  pc = fma(z, pc, (ae_vd)AE_COS_C4);
  pc = fma(z, pc, (ae_vd)AE_COS_C3);
  pc = fma(z, pc, (ae_vd)AE_COS_C2);
  pc = fma(z, pc, (ae_vd)AE_COS_C1);
  const ae_vd hz = 0.5 * z;
  const ae_vd w = 1.0 - hz;
  const ae_vd cr = w + (((1.0 - w) - hz) + (z * z) * pc);
  const ae_vd an = fabs(n);
  const ae_vm odd = (an > 0.5) & (an < 1.5), two = an > 1.5;
  const ae_vd sv = select(sr, cr, odd), cv = select(cr, sr, odd);
  *out_sin = select(sv, -sv, two | (n < -0.5));
  *out_cos = select(cv, -cv, two | (odd & (n > 0.5)));
}

AE_CL_INLINE ae_vd ae_cl_atan2_fast8(ae_vd y, ae_vd x) {
  const ae_vd ax = fabs(x), ay = fabs(y);
  const ae_vm swap = ay > ax;
  const ae_vd num = select(ay, ax, swap), den = select(ax, ay, swap);
  const ae_vm big = num > AE_ATAN_SPLIT * den;
  const ae_vd xr = select(num, num - den, big) / select(den, num + den, big);
  const ae_vd z = xr * xr;
  ae_vd p = fma(z, (ae_vd)AE_ATAN_P4, (ae_vd)AE_ATAN_P3);
  p = fma(z, p, (ae_vd)AE_ATAN_P2);
  p = fma(z, p, (ae_vd)AE_ATAN_P1);
  p = fma(z, p, (ae_vd)AE_ATAN_P0);
  ae_vd q = z + AE_ATAN_Q4;
  q = fma(z, q, (ae_vd)AE_ATAN_Q3);
  q = fma(z, q, (ae_vd)AE_ATAN_Q2);
  q = fma(z, q, (ae_vd)AE_ATAN_Q1);
  q = fma(z, q, (ae_vd)AE_ATAN_Q0);
  ae_vd a = fma(xr, (z * p) / q, xr);
  a = select(a, AE_ATAN_PIO4_HI + (a + AE_ATAN_PIO4_LO), big);
  a = select(a, (AE_ATAN_PIO2_HI - a) + AE_ATAN_PIO2_LO, swap);
  a = select(a, (AE_ATAN_PI_HI - a) + AE_ATAN_PI_LO, signbit(x));
  return select(a, -a, signbit(y));
}

/* ae_cl_dir_to_cell_fast of 8 directions: the mask of those it maps, and
   their cells (0 where it does not). */
AE_CL_INLINE ae_vm ae_cl_dir_to_cell_fast8(ae_vd d0, ae_vd d1, ae_vd d2, uint W, uint H,
                                           uint8 *x, uint8 *y) {
  const ae_vd m = fmax(fabs(d0), fmax(fabs(d1), fabs(d2)));
  const ae_vd rxz = sqrt(d0 * d0 + d2 * d2);
  ae_vm ok = (m > 0x1p-60) & (m < 0x1p60) & (rxz > 0.0);
  const ae_vd u = 0.5 - ae_cl_atan2_fast8(d0, d2) / (2.0 * AE_PI);
  const ae_vd v = ae_cl_atan2_fast8(rxz, d1) / AE_PI;
  ae_vd fx = u * (double)W, fy = v * (double)H;
  const ae_vd gx = fx - floor(fx), gy = fy - floor(fy);
  ok &= (gx > AE_PIXEL_MARGIN) & (gx < 1.0 - AE_PIXEL_MARGIN) &
        (gy > AE_PIXEL_MARGIN) & (gy < 1.0 - AE_PIXEL_MARGIN) & (fx > 0.0) & (fy > 0.0);
  fx = select((ae_vd)0.0, fx, ok);
  fy = select((ae_vd)0.0, fy, ok);
  const uint8 ix = convert_uint8(fx), iy = convert_uint8(fy);
  *x = select(ix, (uint8)0u, ix >= W);
  *y = select(iy, (uint8)(H - 1), iy >= H);
  return ok;
}

/* world -> map of 8 float directions, in double (ae_cl_world_to_map). */
AE_CL_INLINE void ae_cl_world_to_map8(__global const ae_cl_map *m, float8 w0, float8 w1,
                                      float8 w2, ae_vd *d0, ae_vd *d1, ae_vd *d2) {
  const ae_vd a = convert_double8(w0), b = convert_double8(w1), c = convert_double8(w2);
  if (!m->rotated) {
    *d0 = a; *d1 = b; *d2 = c;
    return;
  }
  __global const float *R = m->world_to_map;
  *d0 = (double)R[0] * a + (double)R[1] * b + (double)R[2] * c;
  *d1 = (double)R[3] * a + (double)R[4] * b + (double)R[5] * c;
  *d2 = (double)R[6] * a + (double)R[7] * b + (double)R[8] * c;
}
#endif

/* u: 2 floats a sample in [0, 1] (checked by the host API). */
__kernel void ae_k_sample(AE_CL_SAMPLER_ARGS, uint count, __global const float *restrict u,
                          __global float *restrict dir, __global float *restrict pdf,
                          __global uint *restrict tile, __global uint *restrict pixel) {
#if AE_CL_LANES == 8
  const ulong i0 = (ulong)get_global_id(0) * 8;
  if (i0 >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  const uint nl = count - i0 < 8 ? (uint)(count - i0) : 8u;
  ae_cl_result r;
  if (map->is_constant) {
    for (uint l = 0; l < nl; ++l) {
      ae_cl_sample(&s, u[2 * (i0 + l)], u[2 * (i0 + l) + 1], &r);
      ae_cl_store_sample(&r, (uint)(i0 + l), dir, pdf, tile, pixel);
    }
    return;
  }
  /* the searches (lanes past nl repeat the first query): every lane's tile,
     then every lane's row, whose tables stay in cache, then every lane's
     column, so that the table rows the columns read (prefetched on CPU
     devices) load side by side rather than one lane after the other. The
     tiles apart from the rows: one lane's row search then overlaps the next
     lane's, not just its tile search (PoCL, paired runs: 1.09-1.11x). */
  uint t[8], px[8], py[8], pq[8], ru[8], rest[8], U1[8];
  double pa[8], pb[8], c0[8], c1[8];
  for (uint l = 0; l < 8; ++l) {
    const ulong i = l < nl ? i0 + l : i0;
    uint U[2];
    ae_cl_u_pair(u[2 * i], u[2 * i + 1], U);
    U1[l] = U[1];
    t[l] = ae_cl_pick_tile(&s, U[0], ae_cl_u_extra(U[1]), &rest[l]);
  }
  for (uint l = 0; l < 8; ++l) {
    uint ua;
    py[l] = ae_cl_pick_row(&s, &tiles[t[l]], rest[l], &ru[l], &ua);
    pa[l] = ae_cl_unit(ua);
  }
  for (uint l = 0; l < 8; ++l) {
    __global const ae_cl_tile *tt = &tiles[t[l]];
    uint lx, ub;
    ae_cl_pick_col(&s, tt, py[l], ru[l], U1[l], &lx, &pq[l], &ub);
    px[l] = tt->x0 + lx;
    py[l] += tt->y0;
    pb[l] = ae_cl_unit(ub);
    c0[l] = cos_edge[py[l]];
    c1[l] = cos_edge[py[l] + 1];
  }
  /* the directions (ae_cl_pixel_point_dir) and their pixel check, 8 at once */
  const uint8 vx = vload8(0, px), vy = vload8(0, py);
  const ae_vd a = vload8(0, pa), b = vload8(0, pb), e0 = vload8(0, c0), e1 = vload8(0, c1);
  const ae_vd z = e0 - a * (e0 - e1);
  const ae_vd st = sqrt(fmax((ae_vd)0.0, (1.0 - z) * (1.0 + z)));
  const ae_vd phi = AE_PI * (1.0 - 2.0 * ((convert_double8(vx) + b) / (double)map->width));
  ae_vd sp, cp;
  ae_cl_sincos8(phi, &sp, &cp);
  const ae_vd d0 = sp * st, d2 = cp * st;
  float8 o0, o1, o2;
  if (!map->rotated) {
    o0 = convert_float8(d0);
    o1 = convert_float8(z);
    o2 = convert_float8(d2);
  } else {
    __global const float *R = map->world_to_map;
    o0 = convert_float8((double)R[0] * d0 + (double)R[3] * z + (double)R[6] * d2);
    o1 = convert_float8((double)R[1] * d0 + (double)R[4] * z + (double)R[7] * d2);
    o2 = convert_float8((double)R[2] * d0 + (double)R[5] * z + (double)R[8] * d2);
  }
  ae_vd m0, m1, m2;
  ae_cl_world_to_map8(map, o0, o1, o2, &m0, &m1, &m2);
  uint8 fx, fy;
  const ae_vm ok = ae_cl_dir_to_cell_fast8(m0, m1, m2, map->width, map->height, &fx, &fy);
  const int8 good = convert_int8(ok) & (fx == vx) & (fy == vy);
  float w0[8], w1[8], w2[8];
  int gd[8];
  vstore8(o0, 0, w0);
  vstore8(o1, 0, w1);
  vstore8(o2, 0, w2);
  vstore8(good, 0, gd);
  for (uint l = 0; l < nl; ++l) {
    r.dir[0] = w0[l];
    r.dir[1] = w1[l];
    r.dir[2] = w2[l];
    if (!gd[l]) { /* what ae_cl_pixel_direction does after the fast check */
      uint cx, cy;
      ae_cl_world_dir_to_pixel(&s, r.dir, &cx, &cy);
      if (cx != px[l] || cy != py[l])
        ae_cl_pixel_point_dir(&s, px[l], py[l], 0.5, 0.5, r.dir);
    }
    r.pdf = (float)(ae_cl_pixel_probability(&s, t[l], pq[l]) / row_omega[py[l]]);
    r.tile = t[l];
    r.pixel_x = px[l];
    r.pixel_y = py[l];
    ae_cl_store_sample(&r, (uint)(i0 + l), dir, pdf, tile, pixel);
  }
#else
  uint i = get_global_id(0);
  if (i >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  ae_cl_result r;
  ae_cl_sample(&s, u[2 * (ulong)i], u[2 * (ulong)i + 1], &r);
  ae_cl_store_sample(&r, i, dir, pdf, tile, pixel);
#endif
}

/* pdf in two passes: the fast direction -> pixel mapping here; the few
   directions near a pixel edge are appended to fix (fix[0] = their number)
   and done by ae_k_pdf_fix with the builtin atan2. (On CPU devices the
   vectorised work-item loop would otherwise evaluate both paths.) */
#if AE_CL_LANES == 8
/* The pixels of the (up to) 8 directions from i0 by the fast mapping, in
   double8; returns how many directions there are. ok[l] == 0: the fast
   mapping cannot decide (near a pixel edge), the fix-up kernel will. */
AE_CL_INLINE uint ae_cl_fast_pixels8(__global const ae_cl_map *restrict map,
                                     __global const float *restrict dir, ulong i0, uint count,
                                     uint *x, uint *y, int *ok) {
  const uint nl = count - i0 < 8 ? (uint)(count - i0) : 8u;
  float w0[8], w1[8], w2[8];
  for (uint l = 0; l < 8; ++l) {
    const ulong i = l < nl ? i0 + l : i0;
    w0[l] = dir[3 * i];
    w1[l] = dir[3 * i + 1];
    w2[l] = dir[3 * i + 2];
  }
  ae_vd m0, m1, m2;
  ae_cl_world_to_map8(map, vload8(0, w0), vload8(0, w1), vload8(0, w2), &m0, &m1, &m2);
  uint8 fx, fy;
  const int8 good =
      convert_int8(ae_cl_dir_to_cell_fast8(m0, m1, m2, map->width, map->height, &fx, &fy));
  vstore8(fx, 0, x);
  vstore8(fy, 0, y);
  vstore8(good, 0, ok);
  return nl;
}
#endif

#if AE_CL_LANES == 8
/* The tiles of the lanes ae_cl_fast_pixels8 decided (0 for the others),
   with their table lines requested at once on CPU devices, before any lane
   reads them, so that the lanes' cache misses overlap. */
AE_CL_INLINE void ae_cl_lane_tiles8(const ae_cl_sampler *s, __global const uint *restrict look,
                                    uint nl, const uint *x, const uint *y, const int *ok,
                                    uint *tile) {
  const uint W = s->map->width;
  for (uint l = 0; l < nl; ++l) {
    tile[l] = 0u;
    if (ok[l]) {
      tile[l] = look ? look[x[l]] + look[W + y[l]] : ae_cl_tile_of(s, x[l], y[l]);
      ae_cl_prefetch_pixel(s, tile[l], x[l], y[l]);
    }
  }
}

/* The first half of a pdf work-item: the pixels and tiles of its up to
   8 * AE_CL_PDF_GROUPS directions from q0, every group's table lines
   requested before the second half reads any. Returns how many there are
   (query q0 + j in entry j). */
AE_CL_INLINE uint ae_cl_pdf_front(const ae_cl_sampler *s, __global const uint *restrict look,
                                  __global const float *restrict dir, ulong q0, uint count,
                                  uint *x, uint *y, uint *tile, int *ok) {
  uint n = 0;
  for (uint h = 0; h < AE_CL_PDF_GROUPS && q0 + 8 * h < count; ++h) {
    const uint o = 8 * h;
    const uint nl = ae_cl_fast_pixels8(s->map, dir, q0 + o, count, x + o, y + o, ok + o);
    ae_cl_lane_tiles8(s, look, nl, x + o, y + o, ok + o, tile + o);
    n += nl;
  }
  return n;
}
#endif

/* ae_cl_pdf_of_tile_pixel with the tile's P(t) read from tile_p (the
   library's own per-tile buffer, the quotient ae_cl_pixel_probability
   computes) instead of its two CDF entries, the total and a division; the
   same bits. */
AE_CL_INLINE float ae_cl_pdf_of_tile_pixel_p(const ae_cl_sampler *s,
                                             __global const double *restrict tile_p, uint tile,
                                             uint x, uint y) {
  if (s->map->is_constant)
    return (float)AE_INV_4PI;
  __global const ae_cl_tile *t = &s->tiles[tile];
  if (t->units == 0)
    return 0.0f;
  const uint q = ae_cl_pixel_units(s, t, x - t->x0, y - t->y0);
  return (float)(tile_p[tile] * ((double)q / (double)t->units) / s->row_omega[y]);
}

__kernel void ae_k_pdf(AE_CL_SAMPLER_ARGS, uint count, __global const float *restrict dir,
                       __global float *restrict pdf, __global uint *restrict pixel,
                       __global uint *restrict fix, __global const double *restrict tile_p,
                       __global const uint *restrict look) {
#if AE_CL_LANES == 8
  const ulong q0 = (ulong)get_global_id(0) * (8 * AE_CL_PDF_GROUPS);
  if (q0 >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  uint x[8 * AE_CL_PDF_GROUPS], y[8 * AE_CL_PDF_GROUPS], tl[8 * AE_CL_PDF_GROUPS];
  int gd[8 * AE_CL_PDF_GROUPS];
  const uint nq = ae_cl_pdf_front(&s, look, dir, q0, count, x, y, tl, gd);
  for (uint l = 0; l < nq; ++l) {
    const ulong i = q0 + l;
    if (!gd[l]) {
      uint k = atomic_inc(fix);
      fix[1 + k] = (uint)i;
      continue;
    }
    pdf[i] = ae_cl_pdf_of_tile_pixel_p(&s, tile_p, tl[l], x[l], y[l]);
    if (pixel) {
      pixel[2 * i] = x[l];
      pixel[2 * i + 1] = y[l];
    }
  }
#else
  uint i = get_global_id(0);
  if (i >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  float d[3] = {dir[3 * (ulong)i], dir[3 * (ulong)i + 1], dir[3 * (ulong)i + 2]};
  double md[3];
  uint x, y;
  ae_cl_world_to_map(&s, d, md);
  if (!ae_cl_dir_to_cell_fast(md, map->width, map->height, &x, &y)) {
    uint k = atomic_inc(fix);
    fix[1 + k] = i;
    return;
  }
  pdf[i] = ae_cl_pdf_of_tile_pixel_p(&s, tile_p, look[x] + look[map->width + y], x, y);
  if (pixel) {
    pixel[2 * (ulong)i] = x;
    pixel[2 * (ulong)i + 1] = y;
  }
#endif
}

__kernel void ae_k_pdf_fix(AE_CL_SAMPLER_ARGS, __global const float *dir, __global float *pdf,
                           __global uint *pixel, __global const uint *fix) {
  uint j = get_global_id(0);
  if (j >= fix[0])
    return;
  AE_CL_SAMPLER_INIT(s);
  uint i = fix[1 + j];
  float d[3] = {dir[3 * (ulong)i], dir[3 * (ulong)i + 1], dir[3 * (ulong)i + 2]};
  uint x, y;
  pdf[i] = ae_cl_pdf_pixel(&s, d, &x, &y);
  if (pixel) {
    pixel[2 * (ulong)i] = x;
    pixel[2 * (ulong)i + 1] = y;
  }
}

__kernel void ae_k_grid_sample(AE_CL_SAMPLER_ARGS, AE_CL_GRID_ARGS, uint count,
                               __global const uint *cells, __global const float *u,
                               __global float *dir, __global float *pdf, __global uint *tile,
                               __global uint *pixel) {
  uint i = get_global_id(0);
  if (i >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  AE_CL_GRID_INIT(g);
  ae_cl_result r;
  ae_cl_grid_sample(&s, &g, cells[i], u[2 * (ulong)i], u[2 * (ulong)i + 1], &r);
  ae_cl_store_sample(&r, i, dir, pdf, tile, pixel);
}

/* Grid pdf in the same two passes as ae_k_pdf / ae_k_pdf_fix. */
__kernel void ae_k_grid_pdf(AE_CL_SAMPLER_ARGS, AE_CL_GRID_ARGS, uint count,
                            __global const uint *restrict cells, __global const float *restrict dir,
                            __global float *restrict pdf, __global uint *restrict fix) {
#if AE_CL_LANES == 8
  const ulong q0 = (ulong)get_global_id(0) * (8 * AE_CL_PDF_GROUPS);
  if (q0 >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  AE_CL_GRID_INIT(g);
  uint x[8 * AE_CL_PDF_GROUPS], y[8 * AE_CL_PDF_GROUPS], tl[8 * AE_CL_PDF_GROUPS];
  int gd[8 * AE_CL_PDF_GROUPS];
  const uint nq = ae_cl_pdf_front(&s, NULL, dir, q0, count, x, y, tl, gd);
  for (uint l = 0; l < nq; ++l) {
    const ulong i = q0 + l;
    if (!gd[l]) {
      uint k = atomic_inc(fix);
      fix[1 + k] = (uint)i;
      continue;
    }
    pdf[i] = ae_cl_grid_pdf_of_tile_pixel(&s, &g, cells[i], tl[l], x[l], y[l]);
  }
#else
  uint i = get_global_id(0);
  if (i >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  AE_CL_GRID_INIT(g);
  float d[3] = {dir[3 * (ulong)i], dir[3 * (ulong)i + 1], dir[3 * (ulong)i + 2]};
  double md[3];
  uint x, y;
  ae_cl_world_to_map(&s, d, md);
  if (!ae_cl_dir_to_cell_fast(md, map->width, map->height, &x, &y)) {
    uint k = atomic_inc(fix);
    fix[1 + k] = i;
    return;
  }
  pdf[i] = ae_cl_grid_pdf_of_pixel(&s, &g, cells[i], x, y);
#endif
}

__kernel void ae_k_grid_pdf_fix(AE_CL_SAMPLER_ARGS, AE_CL_GRID_ARGS,
                                __global const uint *restrict cells,
                                __global const float *restrict dir, __global float *restrict pdf,
                                __global const uint *restrict fix) {
  uint j = get_global_id(0);
  if (j >= fix[0])
    return;
  AE_CL_SAMPLER_INIT(s);
  AE_CL_GRID_INIT(g);
  uint i = fix[1 + j];
  float d[3] = {dir[3 * (ulong)i], dir[3 * (ulong)i + 1], dir[3 * (ulong)i + 2]};
  pdf[i] = ae_cl_grid_pdf(&s, &g, cells[i], d);
}

__kernel void ae_k_cell_of_point(AE_CL_GRID_ARGS, uint count, __global const float *points,
                                 __global uint *cells) {
  uint i = get_global_id(0);
  if (i >= count)
    return;
  AE_CL_GRID_INIT(g);
  float p[3] = {points[3 * (ulong)i], points[3 * (ulong)i + 1], points[3 * (ulong)i + 2]};
  cells[i] = ae_cl_cell_of_point(&g, p);
}

/* Rays of learning points: point i has rays [i * rpp, (i + 1) * rpp) whose
   tile and weight are ray_tiles[k], ray_weights[k] (k < rpp), directions
   drawn from seeds[i]. */
__kernel void ae_k_learning_rays(AE_CL_SAMPLER_ARGS, uint points, uint rpp,
                                 __global const ulong *seeds, __global const uint *ray_tiles,
                                 __global float *dir) {
  uint i = get_global_id(0);
  if (i >= points * rpp)
    return;
  AE_CL_SAMPLER_INIT(s);
  uint p = i / rpp, k = i % rpp;
  float d[3];
  ae_cl_learning_ray(&s, seeds[p], ray_tiles[k], d);
  dir[3 * (ulong)i] = d[0];
  dir[3 * (ulong)i + 1] = d[1];
  dir[3 * (ulong)i + 2] = d[2];
}

#ifndef AE_CL_NO_LEARNING
/* Reports: ray i belongs to point i / rpp of cell cells[i / rpp]. */
__kernel void ae_k_learn_report(__global ulong *acc, uint num_tiles, uint points, uint rpp,
                                __global const uint *cells, __global const uint *tiles_of_ray,
                                __global const float *weights, __global const float *values) {
  uint i = get_global_id(0);
  if (i >= points * rpp)
    return;
  uint p = i / rpp;
  ae_cl_learn_report(acc, num_tiles, cells[p], tiles_of_ray[i], weights[i], values[i]);
  if (i % rpp == 0)
    ae_cl_learn_point(acc, num_tiles, cells[p], rpp);
}

__kernel void ae_k_learn_points(__global ulong *acc, uint num_tiles, uint points,
                                __global const uint *cells) {
  uint i = get_global_id(0);
  if (i < points)
    ae_cl_learn_point(acc, num_tiles, cells[i], 0);
}

/* Next-event reports (ae_opencl_grid_report_samples; layouts in layout.h).
   check != 0: only the checks of ae_light_grid_report_samples, bad[0]
   counting the refused reports and bad[1] the first one's index. Else
   report i adds to rep what the core's ae_light_grid_report_samples adds to
   its accumulators, with the same shared arithmetic (tile probability of
   the cell's committed distribution, half, 32.32 increments, counters). */
__kernel void ae_k_grid_report(AE_CL_SAMPLER_ARGS, AE_CL_GRID_ARGS, uint count, uint check,
                               __global const ae_cl_report *restrict reports,
                               __global const uchar *restrict closed,
                               __global const double *restrict base_prob, double inv_total,
                               __global ulong *restrict rep, __global uint *restrict bad) {
  const uint i = get_global_id(0);
  if (i >= count)
    return;
  const ae_cl_report r = reports[i];
  const uint nt = grid->num_tiles;
  if (check) {
    if (ae_cl_lg_report_check(r.cell, r.tile, r.direction[0], r.direction[1], r.direction[2],
                              r.pdf, r.visibility, r.cosine, r.contribution, r.reserved,
                              grid->num_cells, nt) != AE_LG_REPORT_OK) {
      atomic_inc(bad);
      atomic_min(bad + 1, i);
    }
    return;
  }
  AE_CL_SAMPLER_INIT(s);
  AE_CL_GRID_INIT(g);
  __global ulong *cnt = rep + (ulong)r.cell * AE_CL_REP_COUNTERS;
  if (closed[r.cell]) {
    atom_inc(cnt + AE_CL_REP_SKIPPED);
    return;
  }
  uint t = r.tile;
  if (t == AE_CL_REPORT_TILE_UNKNOWN) {
    const float d[3] = {r.direction[0], r.direction[1], r.direction[2]};
    uint x, y;
    ae_cl_world_dir_to_pixel(&s, d, &x, &y);
    t = ae_cl_tile_of(&s, x, y);
  }
  const uint part = ae_cl_lg_report_half(r.cell, r.direction[0], r.direction[1], r.direction[2],
                                         r.pdf);
  __global const uint *L = ae_cl_cell_cdf(&g, r.cell);
  const double p_used = L ? ae_cl_lg_tile_prob(L, nt, t) : base_prob[t];
  ulong f, f2;
  const int occ = ae_cl_lg_next_event(r.visibility, r.cosine, r.contribution, r.pdf, inv_total,
                                      p_used, &f, &f2);
  __global ulong *v = rep + (ulong)grid->num_cells * AE_CL_REP_COUNTERS +
                      ((ulong)r.cell * nt + t) * AE_CL_REP_STRIDE;
  if (f)
    atom_add(v + part, f);
  if (f2)
    atom_add(v + 2 + part, f2);
  atom_inc(cnt + AE_CL_REP_REPORTS0 + part);
  if (occ)
    atom_inc(cnt + AE_CL_REP_OCCLUDED);
  if (L)
    atom_inc(cnt + AE_CL_REP_ADAPTIVE);
}
#endif

/* ---- the table build ------------------------------------------------------
   One work-group per tile (local size a power of two <= AE_CL_SAT_WG). The
   quantization of lib/tables/quantize.c, reproduced integer for integer:
   fixed point relative to a power of two above the tile maximum, exact
   integer total, floors q = floor(f * B / F), the deficit handed to the
   largest remainders (ties: lower index first; found by a radix selection on
   8-bit digits), +1 for positive weights left at 0, then the inclusive 2D
   prefix sums (rows in parallel, then columns in parallel). */
#define AE_CL_SAT_WG 256
/* Radix histogram: 0 counts with local atomics (GPUs); N > 0 gives N
   work-items a private row each (the host sets 2 on CPU devices, where a
   work-group runs on one thread and every local atomic is a locked
   instruction: more rows there only add rows to clear and merge). The
   selection, hence every integer, is the same. */
#ifndef AE_CL_HIST_ROWS
#define AE_CL_HIST_ROWS 0
#endif
/* The most candidates a digit's bucket may hold for the selection to pick
   among them directly (fits lsum and lcnt; their pairwise comparisons cost
   about one pass over a table's remainders). */
#define AE_CL_FEW 64u

/* CPU devices (AE_CL_LANES 8) run the elementwise passes in 8-wide vectors,
   the same IEEE and integer operations lane by lane (selects for the
   branches): a CPU runtime does not vectorise across work-items. Entries
   [0, n8) go in chunks of 8, the rest one by one; tiles narrower than 8
   pixels go one by one. */
#if AE_CL_LANES == 8
#define AE_CL_BUILD_VEC(n, w) ((w) >= 8 ? (n) & ~7u : 0u)
#define AE_CL_GATHER8(T, p, i)                                                  \
  ((T)((p)[(i).s0], (p)[(i).s1], (p)[(i).s2], (p)[(i).s3], (p)[(i).s4], (p)[(i).s5], \
       (p)[(i).s6], (p)[(i).s7]))
/* v (a T8) becomes its inclusive prefix sum over the lanes: three shifts */
#define AE_CL_SCAN8(v, T)                                                       \
  do {                                                                          \
    (v) += (T##8)((T)0, (v).s012, (v).s3456);                                   \
    (v) += (T##8)((T##2)0, (v).s0123, (v).s45);                                 \
    (v) += (T##8)((T##4)0, (v).s0123);                                          \
  } while (0)
#define AE_CL_LANES_SUM(acc, v)                                                 \
  (acc) += (((v).s0 + (v).s1) + ((v).s2 + (v).s3)) + (((v).s4 + (v).s5) + ((v).s6 + (v).s7))
#define AE_CL_LANES_MAX(m, v)                                                   \
  do {                                                                          \
    const double ae_l_[8] = {(v).s0, (v).s1, (v).s2, (v).s3, (v).s4, (v).s5, (v).s6, (v).s7}; \
    for (int ae_i_ = 0; ae_i_ < 8; ++ae_i_)                                     \
      (m) = ae_l_[ae_i_] > (m) ? ae_l_[ae_i_] : (m);                            \
  } while (0)
#else
#define AE_CL_BUILD_VEC(n, w) 0u
#endif

/* ae_cl_fixed_bits, ae_cl_fixed_scale, ae_cl_to_fixed, ae_cl_floor_step: the
   C core's quantization arithmetic (shared_math.h); the 8-wide passes below
   are the same operations lane by lane. */

/* The device quantization of the tile CDF and the light grid's cells (the
   core's largest-remainder ae__quantize_fixed, lib/tables/quantize.c, in the
   same integers) and the 2D prefix sums, by one work-group, in phases; the
   tile tables share phases 1, 2 and 6 (ae_cl_sat_cumulative). Every barrier is unconditional (PoCL needs provably
   uniform barriers): every work-item calls every phase, and a tile without
   energy or without a deficit runs through with empty loops. n8: the
   entries [0, n8) go in chunks of 8 (AE_CL_BUILD_VEC). */

/* Phase 1: the n = w * h weights (pixels of a tile, or `weights` when
   non-zero), their bits parked in f; returns the group's maximum. */
AE_CL_INLINE double ae_cl_qs_weights(__global const float *pixels, uint width, uint channels,
                                     double c0, double c1, double c2,
                                     __global const double *row_omega,
                                     __global const double *weights, uint x0, uint y0, uint w,
                                     uint h, uint n8, __global ulong *f, __local double *lred) {
  const uint lid = get_local_id(0), L = get_local_size(0);
  const uint n = w * h;
  double mx = 0.0;
#if AE_CL_LANES == 8
  {
    ae_vd mx8 = 0.0;
    const uint sx = (8 * L) % w, sy = (8 * L) / w;
    uint xo = (8 * lid) % w, yo = (8 * lid) / w;
    for (uint k = 8 * lid; k < n8; k += 8 * L) {
      ae_vd v;
      if (weights) {
        v = vload8(0, weights + k);
      } else {
        /* maps hold 1 or 3 channels */
        ae_vd r, g = 0.0, b = 0.0, omega;
        if (xo + 8 <= w) {
          /* contiguous: vector loads (a CPU's gathers are slow), RGB split */
          __global const float *px = pixels + ((ulong)(y0 + yo) * width + x0 + xo) * channels;
          omega = row_omega[y0 + yo];
          if (channels == 1) {
            r = convert_double8(vload8(0, px));
          } else {
            const float8 p0 = vload8(0, px), p1 = vload8(1, px), p2 = vload8(2, px);
            r = convert_double8((float8)(p0.s036, p1.s147, p2.s25));
            g = convert_double8((float8)(p0.s147, p1.s25, p2.s036));
            b = convert_double8((float8)(p0.s25, p1.s036, p2.s147));
          }
        } else {
          /* the chunk wraps into the next row (once: w >= 8) */
          const uint8 xl = (uint8)xo + (uint8)(0, 1, 2, 3, 4, 5, 6, 7);
          const uint8 wrap = as_uint8(xl >= w);
          const uint8 yl = (uint8)(y0 + yo) - wrap, xs = (uint8)x0 + xl - (wrap & (uint8)w);
          const ulong8 i = (convert_ulong8(yl) * width + convert_ulong8(xs)) * channels;
          omega = AE_CL_GATHER8(double8, row_omega, yl);
          r = convert_double8(AE_CL_GATHER8(float8, pixels, i));
          if (channels != 1) {
            g = convert_double8(AE_CL_GATHER8(float8, pixels + 1, i));
            b = convert_double8(AE_CL_GATHER8(float8, pixels + 2, i));
          }
        }
        v = channels == 1 ? r * omega : ((c0 * r + c1 * g) + c2 * b) * omega;
        xo += sx;
        yo += sy;
        if (xo >= w) {
          xo -= w;
          ++yo;
        }
      }
      vstore8(as_ulong8(v), 0, f + k);
      mx8 = select(mx8, v, v > mx8);
    }
    AE_CL_LANES_MAX(mx, mx8);
  }
#endif
  /* pixel (x, y) of entry k, stepped along without a division per entry */
  const uint step_x = L % w, step_y = L / w;
  uint x = x0 + (n8 + lid) % w, y = y0 + (n8 + lid) / w;
  for (uint k = n8 + lid; k < n; k += L) {
    double v;
    if (weights) {
      v = weights[k];
    } else {
      __global const float *px = pixels + ((ulong)y * width + x) * channels;
      double omega = row_omega[y];
      v = channels == 1 ? (double)px[0] * omega
                        : ae_cl_importance_rgb(c0, c1, c2, (double)px[0], (double)px[1], (double)px[2]) * omega;
      x += step_x;
      y += step_y;
      if (x >= x0 + w) {
        x -= w;
        ++y;
      }
    }
    f[k] = as_ulong(v);
    mx = v > mx ? v : mx;
  }
  lred[lid] = mx;
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  if (lid == 0) {
    double m = 0.0;
    for (uint i = 0; i < L; ++i)
      m = lred[i] > m ? lred[i] : m;
    lred[0] = m;
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  return lred[0];
}

/* Phase 2: f becomes fixed point (with scale); returns the exact total,
   *positive the count of non-zero entries. */
AE_CL_INLINE ulong ae_cl_qs_fixed(__global ulong *f, uint n, uint n8, int live, double scale,
                                  __local ulong *lsum, __local uint *lcnt, __local ulong *lstate,
                                  uint *positive) {
  const uint lid = get_local_id(0), L = get_local_size(0);
  ulong tot = 0;
  uint pos = 0;
#if AE_CL_LANES == 8
  {
    ulong8 tot8 = 0;
    long8 pos8 = 0;
    for (uint k = 8 * lid; live && k < n8; k += 8 * L) {
      /* ae_cl_to_fixed, lane by lane */
      const ae_vd wv = as_double8(vload8(0, f + k));
      const ae_vd r = (wv * scale + 0x1p52) - 0x1p52;
      ulong8 fk = as_ulong8(convert_long8(r));
      fk = select((ulong8)1, fk, fk != 0);
      fk = select((ulong8)0, fk, wv > 0.0);
      vstore8(fk, 0, f + k);
      tot8 += fk;
      pos8 -= fk != 0;
    }
    AE_CL_LANES_SUM(tot, tot8);
    long p8 = 0;
    AE_CL_LANES_SUM(p8, pos8);
    pos += (uint)p8;
  }
#endif
  for (uint k = n8 + lid; live && k < n; k += L) {
    ulong fk = ae_cl_to_fixed(as_double(f[k]), scale);
    f[k] = fk;
    tot += fk;
    pos += fk != 0;
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  lsum[lid] = tot;
  lcnt[lid] = pos;
  barrier(CLK_LOCAL_MEM_FENCE);
  if (lid == 0) {
    ulong t = 0;
    uint p = 0;
    for (uint i = 0; i < L; ++i) {
      t += lsum[i];
      p += lcnt[i];
    }
    lstate[0] = t;
    lstate[1] = p;
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  *positive = (uint)lstate[1];
  return lstate[0];
}

/* Phase 3: floors into q, exact remainders into f; returns the deficit (the
   units left to hand out) and starts the selection's state in lstate. */
AE_CL_INLINE ulong ae_cl_qs_floors(__global ulong *f, __global uint *q, uint n, uint n8, int live,
                                   ulong total, ulong budget, double ratio, __local ulong *lsum,
                                   __local ulong *lstate) {
  const uint lid = get_local_id(0), L = get_local_size(0);
  const long big = (long)total;
  ulong floors = 0;
#if AE_CL_LANES == 8
  {
    ulong8 fl8 = 0;
    for (uint k = 8 * lid; k < n8; k += 8 * L) {
      /* ae_cl_floor_step, lane by lane */
      const ulong8 fk = vload8(0, f + k);
      long8 qk = convert_long8(convert_double8(as_long8(fk)) * ratio);
      long8 rem = as_long8(fk * budget - as_ulong8(qk) * total);
      const long8 neg = rem < 0;
      qk += neg;
      rem = select(rem, rem + big, neg);
      const long8 over = rem >= big;
      qk -= over;
      rem = select(rem, rem - big, over);
      qk = live ? qk : (long8)0;
      rem = live ? rem : (long8)0;
      vstore8(convert_uint8(qk), 0, q + k);
      vstore8(as_ulong8(rem), 0, f + k);
      fl8 += as_ulong8(qk);
    }
    AE_CL_LANES_SUM(floors, fl8);
  }
#endif
  for (uint k = n8 + lid; k < n; k += L) {
    if (!live) {
      q[k] = 0;
      f[k] = 0;
      continue;
    }
    ulong rem;
    const ulong qk = ae_cl_floor_step(f[k], budget, total, ratio, &rem);
    q[k] = (uint)qk;
    f[k] = rem;
    floors += qk;
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  lsum[lid] = floors;
  barrier(CLK_LOCAL_MEM_FENCE);
  if (lid == 0) {
    ulong t = 0;
    for (uint i = 0; i < L; ++i)
      t += lsum[i];
    const ulong deficit = live ? budget - t : 0;
    lstate[2] = deficit;
    lstate[3] = 0;       /* prefix */
    lstate[4] = 0;       /* mask */
    lstate[5] = deficit; /* rank */
    lstate[6] = deficit ? 0 : 1; /* done */
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  return lstate[2];
}

/* Phase 4: which remainders earn one more unit: those above the deficit-th
   largest, and of those equal to it the first `need` by index (entries whose
   bits under *mask_out equal *prefix_out). Radix selection on 8-bit digits
   from the top (at most 8 rounds); it stops early once a whole digit bucket
   is taken (the same outcome). The first digit is the top 8 bits of the
   remainders' bound, so that it spreads them over 128 buckets or more
   (byte-aligned digits could leave it 1 or 2, hence one more pass); where the
   last digit overlaps bits already fixed, the candidates share those and the
   bucket order is still theirs. */
AE_CL_INLINE void ae_cl_qs_select(__global const ulong *f, uint n, ulong total,
                                  __local ulong *lsum, __local uint *lcnt, __local uint *hist,
                                  __local uint *hrows, __local ulong *lstate, ulong *prefix_out,
                                  ulong *mask_out, ulong *need_out) {
  const uint lid = get_local_id(0), L = get_local_size(0);
  const uint bits = total ? 64 - (uint)clz(total) : 1;
  int shift = bits > 8 ? (int)bits - 8 : 0;
  for (int it = 0; it < 8; ++it) {
    const int done = lstate[6] != 0; /* uniform: written before the last barrier */
    const ulong prefix = lstate[3], mask = lstate[4];
#if AE_CL_HIST_ROWS
    /* the first AE_CL_HIST_ROWS work-items count a contiguous share each
       into a row of their own: plain increments, no atomics */
    const uint R = L < AE_CL_HIST_ROWS ? L : AE_CL_HIST_ROWS;
    if (lid < R && !done) {
      __local uint *row = hrows + lid * 256u;
      for (uint i = 0; i < 256; ++i)
        row[i] = 0;
      const uint k1 = (uint)(((ulong)n * (lid + 1)) / R);
      for (uint k = (uint)(((ulong)n * lid) / R); k < k1; ++k) {
        ulong r = f[k];
        if ((r & mask) == prefix)
          ++row[(r >> shift) & 255];
      }
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint i = lid; !done && i < 256; i += L) {
      uint c = 0;
      for (uint j = 0; j < R; ++j)
        c += hrows[j * 256u + i];
      hist[i] = c;
    }
#else
    for (uint i = lid; !done && i < 256; i += L)
      hist[i] = 0;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint k = lid; !done && k < n; k += L) {
      ulong r = f[k];
      if ((r & mask) == prefix)
        atomic_inc(&hist[(r >> shift) & 255]);
    }
#endif
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0 && !done) {
      ulong rank = lstate[5];
      uint d = 255;
      while (rank > hist[d]) {
        rank -= hist[d];
        --d;
      }
      lstate[3] = prefix | ((ulong)d << shift);
      lstate[4] = mask | ((ulong)255 << shift);
      lstate[5] = rank;
      lstate[6] = (rank == hist[d] || shift == 0) ? 1 : (hist[d] <= AE_CL_FEW ? 2 : 0);
      lcnt[AE_CL_SAT_WG - 1] = 0;
    }
    shift = shift >= 8 ? shift - 8 : 0;
    barrier(CLK_LOCAL_MEM_FENCE);
    /* A bucket of at most AE_CL_FEW candidates: the rank-th largest of them
       directly (gathered into lsum, each one's count of larger and of equal
       ones in lcnt and hist), instead of a pass over all n per digit left. */
    const int gather = lstate[6] == 2; /* uniform */
    const ulong fprefix = lstate[3], fmask = lstate[4];
    for (uint k = lid; gather && k < n; k += L) {
      ulong r = f[k];
      if ((r & fmask) == fprefix)
        lsum[atomic_inc(&lcnt[AE_CL_SAT_WG - 1])] = r;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    const uint c = gather ? lcnt[AE_CL_SAT_WG - 1] : 0;
    for (uint i = lid; i < c; i += L) {
      const ulong v = lsum[i];
      uint gt = 0, eq = 0;
      for (uint j = 0; j < c; ++j) {
        gt += lsum[j] > v;
        eq += lsum[j] == v;
      }
      lcnt[i] = gt;
      hist[i] = eq;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0 && gather) {
      const ulong rank = lstate[5];
      for (uint i = 0; i < c; ++i)
        if (lcnt[i] < rank && rank <= (ulong)lcnt[i] + hist[i]) {
          lstate[3] = lsum[i];
          lstate[4] = ~(ulong)0;
          lstate[5] = rank - lcnt[i];
          break;
        }
      lstate[6] = 1;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  *prefix_out = lstate[3];
  *mask_out = lstate[4];
  *need_out = lstate[5];
}

/* Phase 5: final rounding and row scans, rows strided over the work-items;
   the elements equal to the threshold are ranked in index order through
   per-row counts (parked in `rows`). q then holds each row's inclusive
   prefix sums. */
AE_CL_INLINE void ae_cl_qs_round_rows(__global const ulong *f, __global uint *q,
                                      __global uint *rows, uint w, uint h, uint w8,
                                      ulong deficit, ulong prefix, ulong mask, ulong need) {
  const uint lid = get_local_id(0), L = get_local_size(0);
  const int ranked = deficit != 0 && rows != 0;
  for (uint y = lid; ranked && y < h; y += L) {
    uint eq = 0;
#if AE_CL_LANES == 8
    long8 eq8 = 0;
    for (uint x = 0; x < w8; x += 8)
      eq8 -= (vload8(0, f + (ulong)y * w + x) & mask) == prefix;
    long e8 = 0;
    AE_CL_LANES_SUM(e8, eq8);
    eq = (uint)e8;
#endif
    for (uint x = w8; x < w; ++x)
      eq += (f[(ulong)y * w + x] & mask) == prefix;
    rows[y] = eq;
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  if (ranked && lid == 0) {
    uint run = 0;
    for (uint y = 0; y < h; ++y) {
      uint c = rows[y];
      rows[y] = run;
      run += c;
    }
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  for (uint y = lid; y < h; y += L) {
    ulong eqrank = ranked ? rows[y] : 0;
    uint run = 0;
#if AE_CL_LANES == 8
    /* the scalar loop below, 8 at a time: the equal ones ranked by an
       in-vector prefix count, the row's run by an in-vector prefix sum */
    for (uint x = 0; x < w8; x += 8) {
      const ulong k = (ulong)y * w + x;
      const ulong8 r = vload8(0, f + k);
      uint8 qq = vload8(0, q + k);
      const ulong8 m = r & mask;
      const long8 eq = deficit ? (m == prefix) : (long8)0;
      long8 ec = -eq; /* inclusive count of equal ones */
      AE_CL_SCAN8(ec, long);
      const long8 plus =
          deficit ? ((m > prefix) | (eq & ((long8)eqrank + ec + eq < (long8)need))) : (long8)0;
      qq += convert_uint8(-plus);
      qq = select(qq, (uint8)1, (qq == 0) & convert_int8(r != 0));
      AE_CL_SCAN8(qq, uint);
      qq += run;
      vstore8(qq, 0, q + k);
      run = qq.s7;
      eqrank += (ulong)ec.s7;
    }
#endif
    for (uint x = w8; x < w; ++x) {
      ulong k = (ulong)y * w + x;
      ulong r = f[k];
      uint qq = q[k];
      if (deficit) {
        ulong m = r & mask;
        if (m > prefix) {
          ++qq;
        } else if (m == prefix) {
          if (eqrank < need)
            ++qq;
          ++eqrank;
        }
      }
      if (qq == 0 && r != 0)
        qq = 1;
      run += qq;
      q[k] = run;
    }
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
}

/* Phase 6: column scans (q becomes the 2D prefix sums) and the row sums
   (the last column) into rows; returns the total. */
AE_CL_INLINE uint ae_cl_qs_columns(__global uint *q, __global uint *rows, uint w, uint h,
                                   uint w8) {
  const uint lid = get_local_id(0), L = get_local_size(0);
#if AE_CL_LANES == 8
  for (uint x = 8 * lid; x < w8; x += 8 * L) {
    uint8 acc = 0;
    for (uint y = 0; y < h; ++y) {
      __global uint *p = q + (ulong)y * w + x;
      acc += vload8(0, p);
      vstore8(acc, 0, p);
    }
  }
#endif
  for (uint x = w8 + lid; x < w; x += L) {
    uint acc = 0;
    for (uint y = 0; y < h; ++y) {
      ulong k = (ulong)y * w + x;
      acc += q[k];
      q[k] = acc;
    }
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  for (uint y = lid; rows && y < h; y += L)
    rows[y] = q[(ulong)y * w + w - 1];
  return q[(ulong)w * h - 1];
}

/* Quantizes n = w * h weights (pixels of a tile, or `weights` when non-zero)
   into q (inclusive 2D prefix sums, w a row) and rows (the last column; may be
   0 only when h == 1). Returns the integer total; *energy_out = F / scale. */
AE_CL_INLINE uint ae_cl_quantize_scan(__global const float *pixels, uint width, uint channels,
                                      double c0, double c1, double c2,
                                      __global const double *row_omega,
                                      __global const double *weights, uint x0, uint y0, uint w,
                                      uint h, __global ulong *f, __global uint *q,
                                      __global uint *rows, __local double *lred,
                                      __local ulong *lsum, __local uint *lcnt, __local uint *hist,
                                      __local uint *hrows, __local ulong *lstate,
                                      double *energy_out) {
  const uint n = w * h;
  const uint n8 = AE_CL_BUILD_VEC(n, w);
  const double mx = ae_cl_qs_weights(pixels, width, channels, c0, c1, c2, row_omega, weights, x0,
                                     y0, w, h, n8, f, lred);
  const int live = mx > 0.0; /* uniform */
  const double scale = ae_cl_fixed_scale(mx, ae_cl_fixed_bits(n));
  uint positive;
  const ulong total = ae_cl_qs_fixed(f, n, n8, live, scale, lsum, lcnt, lstate, &positive);
  *energy_out = live ? (double)total / scale : 0.0;
  const ulong budget = 0xFFFFFFFFul - positive;
  const double ratio = live ? (double)budget / (double)(long)total : 0.0;
  const ulong deficit =
      ae_cl_qs_floors(f, q, n, n8, live, total, budget, ratio, lsum, lstate);
  ulong prefix, mask, need;
  ae_cl_qs_select(f, n, total, lsum, lcnt, hist, hrows, lstate, &prefix, &mask, &need);
  const uint w8 = n8 ? w & ~7u : 0; /* a row's chunks of 8: [0, w8) */
  ae_cl_qs_round_rows(f, q, rows, w, h, w8, deficit, prefix, mask, need);
  return ae_cl_qs_columns(q, rows, w, h, w8);
}

/* The tile tables' own rule, the core's cumulative one (lib/tables/quantize.h,
   tile_table.c): C_k = floor(S_k B / F') + P_k over the tile in row-major
   order (S_k: the sum of the weights that are not small, F' its total, P_k:
   the small ones so far, B = 2^32 - 1 - P), each row's entries
   C - C(row start), then the column scans. After phases 1 and 2 (f the
   fixed-point weights): the rows' sums of the weights that are not small and
   counts of small ones, parked in the row's first two entries of q and in
   rows; work-item 0 turns them into each row's starting S and P and finds F'
   and B; each row is then one work-item's loop. A 1-pixel-wide tile has no
   room to park a sum: work-item 0 runs it alone. Every barrier is
   unconditional. */
AE_CL_INLINE uint ae_cl_sat_cumulative(__global const float *pixels, uint width, uint channels,
                                       double c0, double c1, double c2,
                                       __global const double *row_omega, uint x0, uint y0,
                                       uint w, uint h, __global ulong *f, __global uint *q,
                                       __global uint *rows, __local double *lred,
                                       __local ulong *lsum, __local uint *lcnt,
                                       __local ulong *lstate, double *energy_out) {
  const uint lid = get_local_id(0), L = get_local_size(0);
  const uint n = w * h;
  const uint n8 = AE_CL_BUILD_VEC(n, w);
  const double mx = ae_cl_qs_weights(pixels, width, channels, c0, c1, c2, row_omega, 0, x0, y0,
                                     w, h, n8, f, lred);
  const int live = mx > 0.0; /* uniform */
  const double scale = ae_cl_fixed_scale(mx, ae_cl_fixed_bits(n));
  uint positive;
  const ulong total = ae_cl_qs_fixed(f, n, n8, live, scale, lsum, lcnt, lstate, &positive);
  *energy_out = live ? (double)total / scale : 0.0;
  const ulong top = live ? ae_cl_to_fixed(mx, scale) : 0;
  const ulong c = live ? ae_cl_cum_small(n, total) : 0;
  const ulong small = c < top ? c : top;
  const int parked = live && w >= 2; /* uniform */
  for (uint y = lid; parked && y < h; y += L) {
    ulong sum = 0;
    uint cnt = 0;
    for (uint x = 0; x < w; ++x) {
      const ulong fk = f[(ulong)y * w + x];
      const int sm = fk != 0 && fk < small;
      sum += sm ? 0 : fk;
      cnt += sm;
    }
    q[(ulong)y * w] = (uint)sum;
    q[(ulong)y * w + 1] = (uint)(sum >> 32);
    rows[y] = cnt;
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  if (lid == 0 && live) {
    ulong sum = 0, rem;
    uint cnt = 0, prev = 0;
    if (parked) {
      for (uint y = 0; y < h; ++y) {
        const ulong s = (ulong)q[(ulong)y * w] | ((ulong)q[(ulong)y * w + 1] << 32);
        const uint k = rows[y];
        q[(ulong)y * w] = (uint)sum;
        q[(ulong)y * w + 1] = (uint)(sum >> 32);
        rows[y] = cnt;
        sum += s;
        cnt += k;
      }
      lstate[2] = sum;
      lstate[3] = 0xFFFFFFFFul - cnt;
    } else {
      ulong shared = 0;
      for (uint y = 0; y < h; ++y) {
        const int sm = f[y] != 0 && f[y] < small;
        shared += sm ? 0 : f[y];
        cnt += sm;
      }
      const ulong budget = 0xFFFFFFFFul - cnt;
      const double ratio = (double)budget / (double)(long)shared;
      cnt = 0;
      for (uint y = 0; y < h; ++y) {
        const int sm = f[y] != 0 && f[y] < small;
        sum += sm ? 0 : f[y];
        cnt += sm;
        const uint u = (uint)ae_cl_floor_step(sum, budget, shared, ratio, &rem) + cnt;
        q[y] = u - prev;
        prev = u;
      }
    }
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  const ulong shared = parked ? lstate[2] : 0, budget = parked ? lstate[3] : 0;
  const double ratio = parked ? (double)budget / (double)(long)shared : 0.0;
  for (uint y = lid; (parked || !live) && y < h; y += L) {
    const ulong k0 = (ulong)y * w;
    if (!live) {
      for (uint x = 0; x < w; ++x)
        q[k0 + x] = 0;
      continue;
    }
    ulong sum = (ulong)q[k0] | ((ulong)q[k0 + 1] << 32), rem;
    uint cnt = rows[y];
    const uint start = (uint)ae_cl_floor_step(sum, budget, shared, ratio, &rem) + cnt;
    for (uint x = 0; x < w; ++x) {
      const ulong fk = f[k0 + x];
      const int sm = fk != 0 && fk < small;
      sum += sm ? 0 : fk;
      cnt += sm;
      q[k0 + x] = (uint)ae_cl_floor_step(sum, budget, shared, ratio, &rem) + cnt - start;
    }
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  return ae_cl_qs_columns(q, rows, w, h, n8 ? w & ~7u : 0);
}

/* One work-group per tile: the tile's table, row sums, units and energy. */
__kernel void ae_k_sat_build(__global const float *pixels, uint width, uint channels, double c0,
                             double c1, double c2, __global const double *row_omega,
                             __global ae_cl_tile *tiles, __global uint *table,
                             __global uint *row_cdf, __global ulong *scratch,
                             __global double *energy) {
  __local double lred[AE_CL_SAT_WG];
  __local ulong lsum[AE_CL_SAT_WG];
  __local uint lcnt[AE_CL_SAT_WG];
  __local uint hist[256];
  __local uint hrows[AE_CL_HIST_ROWS ? AE_CL_HIST_ROWS * 256 : 1];
  __local ulong lstate[8];
  const uint ti = get_group_id(0);
  const ae_cl_tile t = tiles[ti];
  double e = 0.0;
  uint units = ae_cl_sat_cumulative(pixels, width, channels, c0, c1, c2, row_omega, t.x0, t.y0,
                                    t.w, t.h, scratch + t.offset, table + t.offset,
                                    row_cdf + t.row_offset, lred, lsum, lcnt, lstate, &e);
  if (get_local_id(0) == 0) {
    tiles[ti].units = units;
    energy[ti] = e;
  }
}

/* One work-group: the tile CDF from the tile energies (ae__quantize_weights):
   cdf[0] = 0, cdf[1 + t] = inclusive cumulative units. The host passes
   rows_count = 1 and pixels = NULL as arguments (not literals), which keeps
   PoCL's barrier analysis on the same code shape as ae_k_sat_build. */
__kernel void ae_k_tile_cdf(__global const double *energy, uint n, uint rows_count,
                            __global const float *pixels, __global ulong *scratch,
                            __global uint *cdf, __global double *tile_p) {
  __local double lred[AE_CL_SAT_WG];
  __local ulong lsum[AE_CL_SAT_WG];
  __local uint lcnt[AE_CL_SAT_WG];
  __local uint hist[256];
  __local uint hrows[AE_CL_HIST_ROWS ? AE_CL_HIST_ROWS * 256 : 1];
  __local ulong lstate[8];
  double e = 0.0;
  /* cdf[0] serves as the single row's scratch, then becomes 0. */
  (void)ae_cl_quantize_scan(pixels, n, 1, 0.0, 0.0, 0.0, 0, energy, 0, 0, n, rows_count, scratch,
                            cdf + 1, cdf, lred, lsum, lcnt, hist, hrows, lstate, &e);
  barrier(CLK_GLOBAL_MEM_FENCE);
  if (get_local_id(0) == 0)
    cdf[0] = 0;
  barrier(CLK_GLOBAL_MEM_FENCE);
  /* ae_k_pdf's P(t), the quotient ae_cl_pixel_probability computes */
  for (uint i = get_local_id(0); i < n; i += get_local_size(0))
    tile_p[i] = (double)(cdf[i + 1] - cdf[i]) / (double)cdf[n];
}

#ifndef AE_CL_NO_LEARNING
/* ---- the light grid's commit on the device ---------------------------------
   The arithmetic of lib/grid/light_grid_commit.c on the device accumulators, with
   the same operations in the same order (so the same doubles, hence the same
   integers): pooling over the 3 x 3 neighbourhood (columns wrap), the
   defensive mixture, the quantization of ae_k_tile_cdf, the estimated gain.
   Three kernels: classify the cells, commit the candidates (one work-group
   each), lay the adaptive cells' CDFs out in their slots. */

/* state[c]: unvisited, few points or candidate (the host lists the candidates). */
__kernel void ae_k_commit_classify(__global const ulong *restrict acc, uint num_tiles,
                                   uint num_cells, uint min_points,
                                   __global uint *restrict state) {
  uint c = get_global_id(0);
  if (c >= num_cells)
    return;
  ulong points = acc[(ulong)c * AE_CL_ACC_STRIDE(num_tiles)];
  state[c] = points == 0 ? AE_CL_CELL_UNVISITED
                         : (points < min_points ? AE_CL_CELL_FEW_POINTS : AE_CL_CELL_CANDIDATE);
}

/* Work-group g commits candidate first + g: cum (num_tiles entries a
   candidate) receives its inclusive cumulative units in tile order, result
   its state. own, w, f: num_tiles scratch entries a
   work-group of the launch; rows: one. pixels = NULL and rows_count = 1 come
   as arguments, as in ae_k_tile_cdf. Every barrier is unconditional. */
__kernel void ae_k_commit_cell(__global const ulong *acc, uint num_tiles, uint cells_x,
                               uint cells_y, __global const uint *cand, uint first,
                               double pool_k, double alpha, double min_gain,
                               __global const double *energy_share,
                               __global const double *base_prob, __global double *own_s,
                               __global double *w_s, __global ulong *f_s, __global uint *rows_s,
                               uint rows_count, __global const float *pixels,
                               __global uint *cum, __global uint *result) {
  __local double lred[AE_CL_SAT_WG];
  __local ulong lsum[AE_CL_SAT_WG];
  __local uint lcnt[AE_CL_SAT_WG];
  __local uint hist[256];
  __local uint hrows[AE_CL_HIST_ROWS ? AE_CL_HIST_ROWS * 256 : 1];
  __local ulong lstate[8];
  __local double lsumd[1];
  const uint lid = get_local_id(0), L = get_local_size(0);
  const uint gi = get_group_id(0), ci = first + gi;
  const uint nt = num_tiles, stride = AE_CL_ACC_STRIDE(num_tiles);
  const uint cell = cand[ci];
  const uint cx = cell % cells_x, cy = cell / cells_x;
  __global double *own = own_s + (ulong)gi * nt;
  __global double *w = w_s + (ulong)gi * nt;
  __global const ulong *a = acc + (ulong)cell * stride;
  /* The neighbourhood in the core's order: rows cy - 1 .. cy + 1, columns
     cx, cx + 1, cx - 1 (distinct, wrapping). */
  uint cols[3], ncols = 0;
  cols[ncols++] = cx;
  if (cells_x >= 2)
    cols[ncols++] = (cx + 1) % cells_x;
  if (cells_x >= 3)
    cols[ncols++] = (cx + cells_x - 1) % cells_x;
  uint nb[9], nn = 0;
  for (int dy = -1; dy <= 1; ++dy) {
    long y = (long)cy + dy;
    if (y < 0 || y >= (long)cells_y)
      continue;
    for (uint j = 0; j < ncols; ++j)
      nb[nn++] = (uint)y * cells_x + cols[j];
  }
  double scale = 0.0;
  if (pool_k > 0.0) {
    double pool_points = 0.0;
    for (uint j = 0; j < nn; ++j)
      pool_points += (double)acc[(ulong)nb[j] * stride];
    scale = pool_points > 0.0 ? pool_k / pool_points : 0.0;
  }
  for (uint t = lid; t < nt; t += L) {
    double o = (double)a[2 + t];
    if (pool_k > 0.0) {
      double p = 0.0;
      for (uint j = 0; j < nn; ++j)
        p += (double)acc[(ulong)nb[j] * stride + 2 + t];
      o += scale * p;
    }
    own[t] = o;
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  if (lid == 0) {
    double sum = 0.0;
    for (uint t = 0; t < nt; ++t)
      sum += own[t];
    lsumd[0] = sum;
  }
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  const double sum = lsumd[0];
  const int live = sum > 0.0; /* uniform */
  for (uint t = lid; t < nt; t += L)
    w[t] = live && base_prob[t] > 0.0
               ? (1.0 - alpha) * (own[t] / sum) + alpha * energy_share[t]
               : 0.0;
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  __global uint *q = cum + (ulong)ci * nt;
  double e = 0.0;
  const uint total = ae_cl_quantize_scan(pixels, nt, 1, 0.0, 0.0, 0.0, 0, w, 0, 0, nt, rows_count,
                                         f_s + (ulong)gi * nt, q, rows_s + gi, lred, lsum, lcnt,
                                         hist, hrows, lstate, &e);
  barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
  if (lid == 0) {
    uint st = AE_CL_CELL_OCCLUDED;
    if (live && total == 0) {
      st = AE_CL_CELL_FAILED;
    } else if (live) {
      double s_cell = 0.0, s_base = 0.0;
      for (uint t = 0; t < nt; ++t) {
        const uint units = q[t] - (t ? q[t - 1] : 0u);
        if (!(own[t] > 0.0) || units == 0)
          continue;
        double m = energy_share[t] * (own[t] / sum);
        s_cell += m / ((double)units / (double)total);
        s_base += m / base_prob[t];
      }
      st = !(s_cell <= (1.0 - min_gain) * s_base) ? AE_CL_CELL_NO_GAIN : AE_CL_CELL_ADAPTIVE;
    }
    result[ci] = st;
  }
}

/* Candidate i with slot[i] != AE_CL_NO_SLOT: its CDF in the two-level layout
   at cell_cdf + slot[i] * num_tiles. One work-item a (candidate, tile). */
__kernel void ae_k_commit_layout(uint num_tiles, ulong count, __global const uint *restrict slot,
                                 __global const uint *restrict cum,
                                 __global uint *restrict cell_cdf) {
  ulong k = get_global_id(0);
  if (k >= count)
    return;
  ulong i = k / num_tiles;
  uint t = (uint)(k % num_tiles), s = slot[i];
  if (s != AE_CL_NO_SLOT)
    cell_cdf[(ulong)s * num_tiles + ae_cl_lg_pos(num_tiles, t)] = cum[k];
}
#endif
