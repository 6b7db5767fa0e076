/* adaptenv_opencl: device samplers, the tables uploaded from a CPU sampler or
   built on the device from the map. */
#include "opencl/opencl_internal.h"

/* ---- device samplers ------------------------------------------------------ */

static void fill_map(const ae_envmap *m, uint32_t rows, uint32_t cols, int constant,
                     ae_cl_map *out) {
  memset(out, 0, sizeof *out);
  out->width = m->width;
  out->height = m->height;
  out->tile_rows = rows;
  out->tile_cols = cols;
  out->num_tiles = rows * cols;
  out->is_constant = (ae_u32)constant;
  out->rotated = (ae_u32)m->rotated;
  out->channels = m->channels;
  memcpy(out->world_to_map, m->world_to_map, sizeof out->world_to_map);
}

static ae_opencl_sampler *sampler_new(ae_opencl *cl) {
  ae_opencl_sampler *s = (ae_opencl_sampler *)calloc(1, sizeof *s);
  if (s)
    s->cl = cl;
  return s;
}

/* Common buffers: map, cos_edge, row_omega, tile_look. */
static ae_status sampler_common(ae_opencl_sampler *d, const ae_envmap *m, const char *fn) {
  ae_status st = ae__cl_buffer(d->cl, fn, CL_MEM_READ_ONLY, sizeof d->host_map, &d->host_map,
                               &d->map, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(d->cl, fn, CL_MEM_READ_ONLY, sizeof(double) * ((size_t)m->height + 1),
                       m->cos_edge, &d->cos_edge, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(d->cl, fn, CL_MEM_READ_ONLY, sizeof(double) * m->height, m->row_omega,
                       &d->row_omega, &d->bytes);
  if (st == AE_SUCCESS) { /* ae_k_pdf's tile of (x, y): look[x] + look[W + y] */
    const ae_cl_map *hm = &d->host_map;
    const size_t n = (size_t)m->width + m->height;
    uint32_t *look = (uint32_t *)malloc(sizeof(uint32_t) * n);
    if (!look)
      return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    for (uint32_t x = 0; x < m->width; ++x)
      look[x] = ae__tile_index(x, 0, hm->tile_rows, hm->tile_cols, m->width, m->height);
    for (uint32_t y = 0; y < m->height; ++y)
      look[m->width + y] = ae__tile_index(0, y, hm->tile_rows, hm->tile_cols, m->width, m->height);
    st = ae__cl_buffer(d->cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * n, look, &d->tile_look,
                       &d->bytes);
    free(look);
  }
  return st;
}

ae_status ae_opencl_sampler_upload(ae_opencl *cl, const ae_sampler *s, ae_opencl_sampler **out) {
  const char *fn = "ae_opencl_sampler_upload";
  if (!out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
  *out = NULL;
  if (!cl || !s)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  const ae__tables *tb = &s->tables;
  if (s->info.table_bits != 32)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "%s: the sampler has %u-bit tables; the device code reads 32-bit "
                           "tables only (create the sampler with table_bits 32)",
                           fn, s->info.table_bits);
  ae_opencl_sampler *d = sampler_new(cl);
  if (!d)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  const ae_envmap *m = tb->map;
  fill_map(m, tb->tile_rows, tb->tile_cols, tb->constant, &d->host_map);
  d->num_tiles = tb->num_tiles;
  d->table_entries = tb->table_entries;
  d->row_entries = tb->row_entries;
  ae_cl_tile *tiles = (ae_cl_tile *)calloc(tb->num_tiles, sizeof *tiles);
  ae_status st = tiles ? AE_SUCCESS : ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  for (uint32_t i = 0; tiles && i < tb->num_tiles; ++i) {
    const ae__tile *t = &tb->tiles[i];
    tiles[i].x0 = t->x0;
    tiles[i].y0 = t->y0;
    tiles[i].w = t->w;
    tiles[i].h = t->h;
    tiles[i].units = tb->constant ? 0 : t->units;
    tiles[i].offset = t->offset == AE_NO_TABLE ? 0 : t->offset;
    tiles[i].row_offset = t->row_offset;
  }
  if (st == AE_SUCCESS)
    st = sampler_common(d, m, fn);
  /* ae_k_pdf's P(t) per tile, rounded as ae_cl_pixel_probability rounds it */
  if (st == AE_SUCCESS && !tb->constant) {
    double *tp = (double *)malloc(sizeof(double) * tb->num_tiles);
    if (!tp)
      st = ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    for (uint32_t i = 0; tp && i < tb->num_tiles; ++i)
      tp[i] = (double)(uint32_t)(tb->tile_cdf[i + 1] - tb->tile_cdf[i]) /
              (double)(uint32_t)tb->tile_cdf[tb->num_tiles];
    if (tp)
      st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(double) * tb->num_tiles, tp,
                         &d->tile_p, &d->bytes);
    free(tp);
  }
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof *tiles * tb->num_tiles, tiles, &d->tiles,
                       &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * ((size_t)tb->num_tiles + 1),
                       tb->tile_cdf, &d->tile_cdf, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * tb->table_entries,
                       tb->table_entries ? tb->table : NULL, &d->table, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY, sizeof(uint32_t) * tb->row_entries,
                       tb->row_entries ? tb->row_cdf : NULL, &d->row_cdf, &d->bytes);
  free(tiles);
  if (st != AE_SUCCESS) {
    ae_opencl_sampler_release(d);
    return st;
  }
  *out = d;
  return AE_SUCCESS;
}

/* The tile CDF from a device array of tile energies (one work-group). */
static ae_status run_tile_cdf(ae_opencl_sampler *d, cl_mem energy, cl_mem scratch,
                              const char *fn) {
  ae_opencl *cl = d->cl;
  cl_kernel k = cl->kernels[AE_K_TILE_CDF];
  cl_uint n = d->num_tiles, one = 1;
  ae_status st = ae__cl_set_mem(k, 0, energy, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 1, sizeof n, &n, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 2, sizeof one, &one, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 3, NULL, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 4, scratch, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 5, d->tile_cdf, fn);
  if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 6, d->tile_p, fn);
  uint32_t L = ae__cl_wg(cl, k);
  if (st == AE_SUCCESS) st = ae__cl_run(cl, k, L, L, fn);
  return st;
}

/* dev_pixels: the map's pixels already on the device, or NULL to upload them. */
static ae_status sampler_build_impl(ae_opencl *cl, const ae_envmap *m,
                                    const ae_sampler_config *config, cl_mem dev_pixels,
                                    const char *fn, ae_opencl_sampler **out) {
  if (!out)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
  *out = NULL;
  if (!cl || !m)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  if (m->info.positive_pixels == 0)
    return ae_report_error(AE_ERROR_ZERO_ENERGY,
                           "%s: the %ux%u map has no pixel with positive importance", fn,
                           m->width, m->height);
  uint32_t rows = config ? config->tile_rows : 0, cols = config ? config->tile_cols : 0;
  if (config && config->struct_size != sizeof *config)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: bad ae_sampler_config.struct_size", fn);
  if (config && config->table_bits != 32 && config->table_bits != 0)
    return ae_report_error(config->table_bits == 64 ? AE_ERROR_UNSUPPORTED
                                                    : AE_ERROR_INVALID_ARGUMENT,
                           "%s: table_bits %u: the device builds 32-bit tables only", fn,
                           config->table_bits);
  if (rows == 0)
    rows = AE_DEFAULT_TILE_ROWS < m->height ? AE_DEFAULT_TILE_ROWS : m->height;
  if (cols == 0)
    cols = AE_DEFAULT_TILE_COLS < m->width ? AE_DEFAULT_TILE_COLS : m->width;
  if (rows > m->height || cols > m->width) /* the rule of ae_sampler_create */
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: %ux%u tiles do not fit a %ux%u map", fn,
                           rows, cols, m->width, m->height);
  if ((uint64_t)rows * cols > AE_MAX_QUANTIZE_COUNT)
    return ae_report_error(AE_ERROR_TOO_LARGE, "%s: %ux%u tiles exceed 2^31", fn, rows, cols);
  const uint32_t nt = rows * cols;
  ae_opencl_sampler *d = sampler_new(cl);
  if (!d)
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  const int constant = m->info.is_constant != 0;
  fill_map(m, rows, cols, constant, &d->host_map);
  d->num_tiles = nt;
  ae_cl_tile *tiles = (ae_cl_tile *)calloc(nt, sizeof *tiles);
  double *energy = (double *)calloc(nt, sizeof(double));
  cl_mem pixels = NULL, scratch = NULL, denergy = NULL;
  ae_status st = tiles && energy ? AE_SUCCESS
                                 : ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  uint64_t offset = 0, row_offset = 0, largest = 0;
  for (uint32_t r = 0; st == AE_SUCCESS && r < rows; ++r) {
    uint32_t y0 = (uint32_t)((uint64_t)r * m->height / rows);
    uint32_t y1 = (uint32_t)((uint64_t)(r + 1) * m->height / rows);
    for (uint32_t c = 0; c < cols; ++c) {
      uint32_t x0 = (uint32_t)((uint64_t)c * m->width / cols);
      uint32_t x1 = (uint32_t)((uint64_t)(c + 1) * m->width / cols);
      ae_cl_tile *t = &tiles[r * cols + c];
      t->x0 = x0;
      t->y0 = y0;
      t->w = x1 - x0;
      t->h = y1 - y0;
      t->offset = constant ? 0 : offset;
      t->row_offset = constant ? 0 : row_offset;
      uint64_t n = (uint64_t)t->w * t->h;
      largest = n > largest ? n : largest;
      if (!constant) {
        offset += n;
        row_offset += t->h;
      } else {
        /* Same expression as the core's constant-map tile energy. */
        double value = ae__importance(m, m->pixels);
        energy[r * cols + c] =
            ae__band_energy(value, m->cos_edge[t->y0], m->cos_edge[t->y0 + t->h], t->w, m->width);
      }
    }
  }
  if (st == AE_SUCCESS && largest > AE_MAX_QUANTIZE_COUNT)
    st = ae_report_error(AE_ERROR_TOO_LARGE, "%s: a tile of %llu pixels exceeds 2^31; use more tiles",
                         fn, (unsigned long long)largest);
  d->table_entries = offset;
  d->row_entries = row_offset;
  if (st == AE_SUCCESS)
    st = sampler_common(d, m, fn);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof *tiles * nt, tiles, &d->tiles, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(uint32_t) * ((size_t)nt + 1), NULL,
                       &d->tile_cdf, &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(double) * nt, NULL, &d->tile_p,
                       &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(uint32_t) * offset, NULL, &d->table,
                       &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(uint32_t) * row_offset, NULL, &d->row_cdf,
                       &d->bytes);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE, sizeof(double) * nt, constant ? energy : NULL,
                       &denergy, NULL);
  if (st == AE_SUCCESS)
    st = ae__cl_buffer(cl, fn, CL_MEM_READ_WRITE,
                       sizeof(uint64_t) * (offset > nt ? offset : nt), NULL, &scratch, NULL);
  const size_t pixel_bytes = sizeof(float) * (size_t)m->width * m->height * m->channels;
  if (st == AE_SUCCESS && !constant && dev_pixels) {
    size_t have = 0;
    cl_int e = clGetMemObjectInfo(dev_pixels, CL_MEM_SIZE, sizeof have, &have, NULL);
    if (e != CL_SUCCESS)
      st = ae__cl_fail(e, fn, "clGetMemObjectInfo(pixels)");
    else if (have < pixel_bytes)
      st = ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "%s: the pixel buffer holds %zu bytes, the %ux%u map with %u channels "
                           "needs %zu",
                           fn, have, m->width, m->height, m->channels, pixel_bytes);
  }
  if (st == AE_SUCCESS && !constant) {
    /* A CPU device reads the map where it is (the buffer is gone before
       this returns); a GPU gets a copy. */
    if (!dev_pixels)
      st = ae__cl_buffer(cl, fn, CL_MEM_READ_ONLY | (cl->host_memory ? CL_MEM_USE_HOST_PTR : 0),
                         pixel_bytes, m->pixels, &pixels, NULL);
    cl_kernel k = cl->kernels[AE_K_SAT_BUILD];
    cl_uint width = m->width, channels = m->channels;
    double c0 = m->coeff[0], c1 = m->coeff[1], c2 = m->coeff[2];
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 0, dev_pixels ? dev_pixels : pixels, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 1, sizeof width, &width, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 2, sizeof channels, &channels, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 3, sizeof c0, &c0, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 4, sizeof c1, &c1, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_arg(k, 5, sizeof c2, &c2, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 6, d->row_omega, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 7, d->tiles, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 8, d->table, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 9, d->row_cdf, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 10, scratch, fn);
    if (st == AE_SUCCESS) st = ae__cl_set_mem(k, 11, denergy, fn);
    uint32_t L = ae__cl_wg(cl, k);
    if (st == AE_SUCCESS) st = ae__cl_run(cl, k, (size_t)nt * L, L, fn);
  }
  if (st == AE_SUCCESS)
    st = run_tile_cdf(d, denergy, scratch, fn);
  ae__cl_release_mem(cl, &pixels);
  ae__cl_release_mem(cl, &scratch);
  ae__cl_release_mem(cl, &denergy);
  free(tiles);
  free(energy);
  if (st != AE_SUCCESS) {
    ae_opencl_sampler_release(d);
    return st;
  }
  *out = d;
  return AE_SUCCESS;
}

ae_status ae_opencl_sampler_build(ae_opencl *cl, const ae_envmap *m,
                                  const ae_sampler_config *config, ae_opencl_sampler **out) {
  return sampler_build_impl(cl, m, config, NULL, "ae_opencl_sampler_build", out);
}

ae_status ae_opencl_sampler_build_mem(ae_opencl *cl, const ae_envmap *m,
                                      const ae_sampler_config *config, cl_mem pixels,
                                      ae_opencl_sampler **out) {
  if (!pixels) {
    if (out)
      *out = NULL;
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_opencl_sampler_build_mem: pixels is NULL");
  }
  return sampler_build_impl(cl, m, config, pixels, "ae_opencl_sampler_build_mem", out);
}

void ae_opencl_sampler_release(ae_opencl_sampler *d) {
  if (!d)
    return;
  ae_opencl *cl = d->cl;
  ae__cl_io_free(cl, &d->io);
  ae__cl_release_mem(cl, &d->fix);
  ae__cl_release_mem(cl, &d->tile_p);
  ae__cl_release_mem(cl, &d->tile_look);
  cl_mem *ms[7] = {&d->map, &d->tiles, &d->tile_cdf, &d->table, &d->row_cdf, &d->cos_edge,
                   &d->row_omega};
  for (int i = 0; i < 7; ++i)
    ae__cl_release_mem(cl, ms[i]);
  free(d);
}

ae_status ae_opencl_sampler_buffers_get(const ae_opencl_sampler *d, ae_opencl_sampler_buffers *o) {
  if (!d || !o)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_opencl_sampler_buffers_get: NULL argument");
  o->map = d->map;
  o->tiles = d->tiles;
  o->tile_cdf = d->tile_cdf;
  o->table = d->table;
  o->row_cdf = d->row_cdf;
  o->cos_edge = d->cos_edge;
  o->row_omega = d->row_omega;
  o->num_tiles = d->num_tiles;
  o->table_entries = d->table_entries;
  o->row_entries = d->row_entries;
  o->bytes = d->bytes;
  return AE_SUCCESS;
}

ae_status ae_opencl_sampler_set_args(const ae_opencl_sampler *d, cl_kernel k, cl_uint a) {
  const char *fn = "ae_opencl_sampler_set_args";
  if (!d || !k)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  const cl_mem ms[7] = {d->map, d->tiles, d->tile_cdf, d->table, d->row_cdf, d->cos_edge,
                        d->row_omega};
  for (cl_uint i = 0; i < 7; ++i) {
    ae_status st = ae__cl_set_mem(k, a + i, ms[i], fn);
    if (st != AE_SUCCESS)
      return st;
  }
  return AE_SUCCESS;
}
