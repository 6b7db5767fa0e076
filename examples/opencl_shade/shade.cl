/* A renderer's kernel embedding adaptenv's device code (examples/opencl_shade).
   The host builds this file after ae_opencl_device_source() in one program:
   the ae_cl_* functions and the buffer layouts come from there.

   One work-item shades one point (diffuse, albedo rho, normal n) with S
   environment samples from the adaptive light grid: x's cell, then
   L(omega) * rho / pi * max(0, n . omega) / pdf(omega), averaged. The radiance
   is the renderer's own lookup (here: the map's RGB pixels, nearest pixel,
   using the pixel the sample landed in). Visibility is left out (no scene). */

inline float ae_ex_hash(uint a, uint b) {
  uint h = a * 0x9E3779B9u ^ (b + 0x7F4A7C15u) * 0x85EBCA6Bu;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return (float)(h >> 8) * 0x1p-24f; /* [0, 1) */
}

__kernel void shade_points(
    /* adaptenv's buffers: ae_opencl_sampler_set_args(.., 0), ae_opencl_grid_set_args(.., 7) */
    __global const ae_cl_map *map, __global const ae_cl_tile *tiles,
    __global const uint *tile_cdf, __global const uint *table, __global const uint *row_cdf,
    __global const double *cos_edge, __global const double *row_omega,
    __global const ae_cl_grid *grid, __global const uint *slot, __global const uint *cell_cdf,
    /* the renderer's own data */
    uint count, uint samples, __global const float *positions, __global const float *normals,
    __global const float *albedo, __global const float *env_rgb, __global float *out_rgb) {
  uint i = get_global_id(0);
  if (i >= count)
    return;
  ae_cl_sampler s;
  s.map = map; s.tiles = tiles; s.tile_cdf = tile_cdf; s.table = table;
  s.row_cdf = row_cdf; s.cos_edge = cos_edge; s.row_omega = row_omega;
  ae_cl_light_grid g;
  g.grid = grid; g.slot = slot; g.cell_cdf = cell_cdf;

  float p[3] = {positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]};
  float3 n = vload3(i, normals);
  uint cell = ae_cl_cell_of_point(&g, p);
  float3 sum = (float3)(0.0f);
  for (uint k = 0; k < samples; ++k) {
    ae_cl_result r;
    ae_cl_grid_sample(&s, &g, cell, ae_ex_hash(i, 2 * k), ae_ex_hash(i, 2 * k + 1), &r);
    if (!(r.pdf > 0.0f))
      continue;
    float3 w = (float3)(r.dir[0], r.dir[1], r.dir[2]);
    float c = dot(n, w);
    if (c <= 0.0f)
      continue;
    ulong px = (ulong)r.pixel_y * map->width + r.pixel_x;
    float3 L = vload3(px, env_rgb);
    sum += L * (c / r.pdf);
  }
  float3 rho = vload3(i, albedo);
  vstore3(sum * rho * (float)(1.0 / AE_PI) / (float)samples, i, out_rgb);
}
