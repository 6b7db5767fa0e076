/* adaptenv's own kernels (the host library's batch queries, the device table
   build, learning). Built by lib/opencl from ae_opencl_device_source() plus
   this file; renderers need only adaptenv.cl. */
#ifndef ADAPTENV_CL
#include "adaptenv.cl"
#endif

#define AE_CL_SAMPLER_ARGS                                                              \
  __global const ae_cl_map *map, __global const ae_cl_tile *tiles,                      \
      __global const uint *tile_cdf, __global const uint *table,                        \
      __global const uint *row_cdf, __global const double *cos_edge,                    \
      __global const double *row_omega
#define AE_CL_SAMPLER_INIT(s)                                                           \
  ae_cl_sampler s;                                                                      \
  s.map = map; s.tiles = tiles; s.tile_cdf = tile_cdf; s.table = table;                 \
  s.row_cdf = row_cdf; s.cos_edge = cos_edge; s.row_omega = row_omega
#define AE_CL_GRID_ARGS                                                                 \
  __global const ae_cl_grid *grid, __global const uint *slot, __global const uint *cell_cdf
#define AE_CL_GRID_INIT(g)                                                              \
  ae_cl_light_grid g;                                                                   \
  g.grid = grid; g.slot = slot; g.cell_cdf = cell_cdf

/* Outputs: dir 3 floats a sample (or 0), pdf, tile, pixel 2 uints (each may be 0). */
inline void ae_cl_store_sample(const ae_cl_result *r, uint i, __global float *dir,
                               __global float *pdf, __global uint *tile, __global uint *pixel) {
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

/* u: 2 floats a sample in [0, 1] (checked by the host API). */
__kernel void ae_k_sample(AE_CL_SAMPLER_ARGS, uint count, __global const float *u,
                          __global float *dir, __global float *pdf, __global uint *tile,
                          __global uint *pixel) {
  uint i = get_global_id(0);
  if (i >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  ae_cl_result r;
  ae_cl_sample(&s, u[2 * (ulong)i], u[2 * (ulong)i + 1], &r);
  ae_cl_store_sample(&r, i, dir, pdf, tile, pixel);
}

/* pdf in two passes: the fast direction -> pixel mapping here; the few
   directions near a pixel edge are appended to fix (fix[0] = their number)
   and done by ae_k_pdf_fix with the builtin atan2. (On CPU devices the
   vectorised work-item loop would otherwise evaluate both paths.) */
__kernel void ae_k_pdf(AE_CL_SAMPLER_ARGS, uint count, __global const float *dir,
                       __global float *pdf, __global uint *pixel, __global uint *fix) {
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
  pdf[i] = ae_cl_pdf_of_pixel(&s, x, y);
  if (pixel) {
    pixel[2 * (ulong)i] = x;
    pixel[2 * (ulong)i + 1] = y;
  }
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

__kernel void ae_k_grid_pdf(AE_CL_SAMPLER_ARGS, AE_CL_GRID_ARGS, uint count,
                            __global const uint *cells, __global const float *dir,
                            __global float *pdf) {
  uint i = get_global_id(0);
  if (i >= count)
    return;
  AE_CL_SAMPLER_INIT(s);
  AE_CL_GRID_INIT(g);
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
#endif

/* ---- the table build ------------------------------------------------------
   One work-group per tile (local size a power of two <= AE_CL_SAT_WG). The
   quantization of lib/quantize.c, reproduced integer for integer:
   fixed point relative to a power of two above the tile maximum, exact
   integer total, floors q = floor(f * B / F), the deficit handed to the
   largest remainders (ties: lower index first; found by a radix selection on
   8-bit digits), +1 for positive weights left at 0, then the inclusive 2D
   prefix sums (rows in parallel, then columns in parallel). */
#define AE_CL_SAT_WG 256

inline uint ae_cl_fixed_bits(ulong n) {
  uint log2n = 0;
  while (log2n < 62 && ((ulong)1 << log2n) < n)
    ++log2n;
  uint room = 62u - log2n;
  return room < AE_FIXED_BITS ? room : AE_FIXED_BITS;
}

inline ulong ae_cl_to_fixed(double w, double scale) {
  if (!(w > 0.0))
    return 0;
  const double big = 0x1p52;
  double r = (w * scale + big) - big;
  ulong f = (ulong)(long)r;
  return f ? f : (ulong)1;
}

/* Quantizes n = w * h weights (pixels of a tile, or `weights` when non-zero)
   into q (inclusive 2D prefix sums, w a row) and rows (the last column; may be
   0 only when h == 1). Returns the integer total; *energy_out = F / scale.
   Every barrier is unconditional (PoCL needs provably uniform barriers):
   a tile without energy or without a deficit runs through with empty loops. */
inline uint ae_cl_quantize_scan(__global const float *pixels, uint width, uint channels, double c0,
                                double c1, double c2, __global const double *row_omega,
                                __global const double *weights, uint x0, uint y0, uint w, uint h,
                                __global ulong *f, __global uint *q, __global uint *rows,
                                __local double *lred, __local ulong *lsum, __local uint *lcnt,
                                __local uint *hist, __local ulong *lstate, double *energy_out) {
  const uint lid = get_local_id(0), L = get_local_size(0);
  const uint n = w * h;
  /* 1. weights (their bits parked in f) and the maximum */
  double mx = 0.0;
  for (uint k = lid; k < n; k += L) {
    double v;
    if (weights) {
      v = weights[k];
    } else {
      uint x = x0 + k % w, y = y0 + k / w;
      __global const float *px = pixels + ((ulong)y * width + x) * channels;
      double omega = row_omega[y];
      v = channels == 1 ? (double)px[0] * omega
                        : ((c0 * (double)px[0] + c1 * (double)px[1]) + c2 * (double)px[2]) * omega;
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
  mx = lred[0];
  const int live = mx > 0.0; /* uniform */
  int e = 0;
  if (live)
    (void)frexp(mx, &e);
  const double scale = ldexp(1.0, (int)ae_cl_fixed_bits(n) - e);
  /* 2. fixed point, exact total, positive count */
  ulong tot = 0;
  uint pos = 0;
  for (uint k = lid; live && k < n; k += L) {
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
  const ulong total = lstate[0];
  const uint positive = (uint)lstate[1];
  *energy_out = live ? (double)total / scale : 0.0;
  /* 3. floors and exact remainders */
  const ulong budget = 0xFFFFFFFFul - positive;
  const double ratio = live ? (double)budget / (double)(long)total : 0.0;
  const long big = (long)total;
  ulong floors = 0;
  for (uint k = lid; k < n; k += L) {
    if (!live) {
      q[k] = 0;
      f[k] = 0;
      continue;
    }
    ulong fk = f[k];
    long qk = (long)((double)(long)fk * ratio);
    long rem = (long)(fk * budget - (ulong)qk * total);
    if (rem < 0) {
      --qk;
      rem += big;
    } else if (rem >= big) {
      ++qk;
      rem -= big;
    }
    q[k] = (uint)qk;
    f[k] = (ulong)rem;
    floors += (ulong)qk;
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
  const ulong deficit = lstate[2];
  /* 4. which remainders earn one more unit: those above the deficit-th
     largest, and of those equal to it the first `need` by index. Radix
     selection on 8-bit digits from the top (at most 8 rounds); it stops early
     once a whole digit bucket is taken (the same outcome). */
  const uint bits = total ? 64 - (uint)clz(total) : 1;
  int shift = (int)(((bits - 1) / 8) * 8);
  for (int it = 0; it < 8; ++it) {
    for (uint i = lid; i < 256; i += L)
      hist[i] = 0;
    barrier(CLK_LOCAL_MEM_FENCE);
    const int done = lstate[6] != 0;
    const ulong prefix = lstate[3], mask = lstate[4];
    for (uint k = lid; !done && k < n; k += L) {
      ulong r = f[k];
      if ((r & mask) == prefix)
        atomic_inc(&hist[(r >> shift) & 255]);
    }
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
      lstate[6] = (rank == hist[d] || shift == 0) ? 1 : 0;
    }
    shift = shift >= 8 ? shift - 8 : 0;
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  const ulong prefix = lstate[3], mask = lstate[4], need = lstate[5];
  /* 5. final rounding and row scans, rows strided over the work-items; the
     elements equal to the threshold are ranked in index order through
     per-row counts (parked in `rows`). */
  const int ranked = deficit != 0 && rows != 0;
  for (uint y = lid; ranked && y < h; y += L) {
    uint eq = 0;
    for (uint x = 0; x < w; ++x)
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
    for (uint x = 0; x < w; ++x) {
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
  for (uint x = lid; x < w; x += L) {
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
  return q[(ulong)n - 1];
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
  __local ulong lstate[8];
  const uint ti = get_group_id(0);
  const ae_cl_tile t = tiles[ti];
  double e = 0.0;
  uint units = ae_cl_quantize_scan(pixels, width, channels, c0, c1, c2, row_omega, 0, t.x0, t.y0,
                                   t.w, t.h, scratch + t.offset, table + t.offset,
                                   row_cdf + t.row_offset, lred, lsum, lcnt, hist, lstate, &e);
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
                            __global uint *cdf) {
  __local double lred[AE_CL_SAT_WG];
  __local ulong lsum[AE_CL_SAT_WG];
  __local uint lcnt[AE_CL_SAT_WG];
  __local uint hist[256];
  __local ulong lstate[8];
  double e = 0.0;
  /* cdf[0] serves as the single row's scratch, then becomes 0. */
  (void)ae_cl_quantize_scan(pixels, n, 1, 0.0, 0.0, 0.0, 0, energy, 0, 0, n, rows_count, scratch,
                            cdf + 1, cdf, lred, lsum, lcnt, hist, lstate, &e);
  barrier(CLK_GLOBAL_MEM_FENCE);
  if (get_local_id(0) == 0)
    cdf[0] = 0;
}
