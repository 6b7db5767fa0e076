/* Saving and loading a committed light grid as a versioned, checksummed blob.

   Layout (all integers little-endian, whatever the host):
     0   8  magic "AELGRID\0"
     8   4  format version (2; version 1 blobs still load)
     12  4  header size (48)
     16  8  fingerprint of map, tiling, grid size and camera (FNV-1a 64)
     24  4  cells_x       28  4  cells_y
     32  4  tile_rows     36  4  tile_cols
     40  4  number of adaptive cells A
     44  4  reserved (0)
     48     num_cells bytes: cell states (ae_cell_state)
            num_cells x 4: estimated gains (IEEE float bits)
            A x (4 + 8 + 4 * num_tiles): cell index, defensive share of its
              distribution (IEEE double bits), inclusive cumulative units
              (version 1: A x (4 + 4 * num_tiles), no defensive share)
     end-8  FNV-1a 64 of every byte before it
   The defensive share is already in the units (sampling never reads it);
   it is what ae_light_grid_get_cell_info reports. */
#include "grid/light_grid_internal.h"
#include "common/memory.h"
#include "tables/quantize.h"

#include <stdlib.h>
#include <string.h>

#define AE_LG_MAGIC "AELGRID"
#define AE_LG_VERSION 2u
#define AE_LG_VERSION_NO_ALPHA 1u /* still loaded: defensive shares unknown (0) */
#define AE_LG_HEADER 48u

static uint64_t fnv(uint64_t h, const void *data, size_t n) {
  const unsigned char *p = (const unsigned char *)data;
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 0x100000001B3ull;
  }
  return h;
}

static uint64_t fnv_u32(uint64_t h, uint32_t v) {
  unsigned char b[4] = {(unsigned char)v, (unsigned char)(v >> 8), (unsigned char)(v >> 16),
                        (unsigned char)(v >> 24)};
  return fnv(h, b, 4);
}

static uint64_t fnv_float(uint64_t h, float f) {
  uint32_t v;
  memcpy(&v, &f, 4);
  return fnv_u32(h, v);
}

uint64_t ae__lg_fingerprint(const ae_light_grid *g) {
  const ae_sampler *s = g->sampler;
  const ae__tables *tb = &s->tables;
  uint64_t h = 0xCBF29CE484222325ull;
  h = fnv_u32(h, tb->map->width);
  h = fnv_u32(h, tb->map->height);
  h = fnv_u32(h, tb->tile_rows);
  h = fnv_u32(h, tb->tile_cols);
  h = fnv_u32(h, (uint32_t)tb->constant);
  for (uint32_t t = 0; t <= tb->num_tiles; ++t)
    h = fnv_u32(h, tb->tile_cdf[t]);
  for (uint32_t t = 0; t < tb->num_tiles; ++t)
    h = fnv_u32(h, tb->tiles[t].units);
  h = fnv_u32(h, g->cells_x);
  h = fnv_u32(h, g->cells_y);
  for (int i = 0; i < 3; ++i)
    h = fnv_float(h, g->cfg.camera_position[i]);
  for (int i = 0; i < 9; ++i)
    h = fnv_float(h, g->cfg.world_to_camera[i]);
  return h;
}

static void put32(unsigned char *p, uint32_t v) {
  for (int i = 0; i < 4; ++i)
    p[i] = (unsigned char)(v >> (8 * i));
}
static void put64(unsigned char *p, uint64_t v) {
  for (int i = 0; i < 8; ++i)
    p[i] = (unsigned char)(v >> (8 * i));
}
static uint32_t get32(const unsigned char *p) {
  return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static uint64_t get64(const unsigned char *p) {
  return (uint64_t)get32(p) | (uint64_t)get32(p + 4) << 32;
}

/* Bytes of one adaptive cell's record in a blob of `version`. */
static uint64_t lg_record_size(uint32_t version, uint64_t tiles) {
  return 4u + (version == AE_LG_VERSION_NO_ALPHA ? 0u : 8u) + 4u * tiles;
}

/* Bytes of a blob, or 0 if the sizes overflow. */
static size_t lg_blob_size(uint32_t version, uint64_t cells, uint64_t tiles, uint64_t active) {
  if (cells > AE_MAX_GRID_CELLS || tiles > AE_MAX_QUANTIZE_COUNT || active > cells)
    return 0;
  uint64_t per = lg_record_size(version, tiles);
  uint64_t n = (uint64_t)AE_LG_HEADER + cells * 5u + active * per + 8u;
  if (active && per > (UINT64_MAX - n) / active)
    return 0;
  if (n > (uint64_t)SIZE_MAX)
    return 0;
  return (size_t)n;
}

ae_status ae_light_grid_save(const ae_light_grid *grid, void *buffer, size_t capacity,
                             size_t *out_size) {
  if (!grid || !out_size)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_save: NULL argument");
  if (!grid->committed)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_save: nothing committed (call ae_light_grid_commit)");
  if (grid->num_splits)
    return ae_report_error(AE_ERROR_UNSUPPORTED,
                           "ae_light_grid_save: %u split tiles are not part of the blob format "
                           "(create the grid with split_tiles = 0 to save it)",
                           grid->num_splits);
  const uint32_t nc = grid->num_cells, nt = grid->num_tiles;
  size_t size = lg_blob_size(AE_LG_VERSION, nc, nt, grid->num_active);
  *out_size = size;
  if (!buffer)
    return AE_SUCCESS;
  if (capacity < size)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_save: capacity %zu < blob size %zu", capacity, size);
  unsigned char *p = (unsigned char *)buffer;
  memset(p, 0, AE_LG_HEADER);
  memcpy(p, AE_LG_MAGIC, 8);
  put32(p + 8, AE_LG_VERSION);
  put32(p + 12, AE_LG_HEADER);
  put64(p + 16, ae__lg_fingerprint(grid));
  put32(p + 24, grid->cells_x);
  put32(p + 28, grid->cells_y);
  put32(p + 32, grid->sampler->tables.tile_rows);
  put32(p + 36, grid->sampler->tables.tile_cols);
  put32(p + 40, grid->num_active);
  unsigned char *q = p + AE_LG_HEADER;
  memcpy(q, grid->state, nc);
  q += nc;
  for (uint32_t c = 0; c < nc; ++c, q += 4) {
    uint32_t v;
    memcpy(&v, &grid->gain[c], 4);
    put32(q, v);
  }
  for (uint32_t c = 0; c < nc; ++c) {
    if (grid->slot[c] == AE_LG_NO_SLOT)
      continue;
    put32(q, c);
    q += 4;
    uint64_t alpha_bits;
    const double alpha = grid->alpha ? grid->alpha[c] : 0.0;
    memcpy(&alpha_bits, &alpha, 8);
    put64(q, alpha_bits);
    q += 8;
    const uint32_t *cdf = grid->cdf + ae__lg_layout_offset(nt, grid->slot[c]);
    for (uint32_t t = 0; t < nt; ++t, q += 4)
      put32(q, ae__lg_cum(cdf, nt, t)); /* the plain CDF: independent of the layout */
  }
  put64(q, fnv(0xCBF29CE484222325ull, p, (size_t)(q - p)));
  return AE_SUCCESS;
}

ae_status ae_light_grid_load(ae_light_grid *grid, const void *blob, size_t size) {
  const char *fn = "ae_light_grid_load";
  if (!grid || !blob)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
  const unsigned char *p = (const unsigned char *)blob;
  if (size < AE_LG_HEADER + 8u)
    return ae_report_error(AE_ERROR_CORRUPT_DATA, "%s: %zu bytes is too short for a light grid",
                           fn, size);
  if (memcmp(p, AE_LG_MAGIC, 8) != 0)
    return ae_report_error(AE_ERROR_CORRUPT_DATA, "%s: not a light grid blob (bad magic)", fn);
  uint32_t version = get32(p + 8);
  if (version != AE_LG_VERSION && version != AE_LG_VERSION_NO_ALPHA)
    return ae_report_error(AE_ERROR_MISMATCH,
                           "%s: blob format version %u, this library reads versions %u and %u",
                           fn, version, AE_LG_VERSION_NO_ALPHA, AE_LG_VERSION);
  if (get32(p + 12) != AE_LG_HEADER)
    return ae_report_error(AE_ERROR_CORRUPT_DATA, "%s: bad header size %u", fn, get32(p + 12));
  uint32_t cx = get32(p + 24), cy = get32(p + 28), tr = get32(p + 32),
           tc = get32(p + 36), active = get32(p + 40);
  uint64_t cells = (uint64_t)cx * cy, tiles = (uint64_t)tr * tc;
  size_t expected = lg_blob_size(version, cells, tiles, active);
  if (expected == 0 || size != expected)
    return ae_report_error(AE_ERROR_CORRUPT_DATA,
                           "%s: blob is %zu bytes, its header implies %zu (truncated or broken)",
                           fn, size, expected);
  if (get64(p + size - 8) != fnv(0xCBF29CE484222325ull, p, size - 8))
    return ae_report_error(AE_ERROR_CORRUPT_DATA, "%s: checksum mismatch (corrupt blob)", fn);
  if (cx != grid->cells_x || cy != grid->cells_y || tr != grid->sampler->tables.tile_rows ||
      tc != grid->sampler->tables.tile_cols)
    return ae_report_error(AE_ERROR_MISMATCH,
                           "%s: blob is for %ux%u cells and %ux%u tiles, the grid has %ux%u cells "
                           "and %ux%u tiles",
                           fn, cx, cy, tr, tc, grid->cells_x, grid->cells_y,
                           grid->sampler->tables.tile_rows, grid->sampler->tables.tile_cols);
  if (get64(p + 16) != ae__lg_fingerprint(grid))
    return ae_report_error(AE_ERROR_MISMATCH,
                           "%s: blob was learned for another map or camera (fingerprint differs)",
                           fn);
  const uint32_t nc = grid->num_cells, nt = grid->num_tiles;
  uint8_t *state = (uint8_t *)malloc(nc);
  float *gain = (float *)malloc(sizeof(float) * nc);
  uint32_t *slot = (uint32_t *)malloc(sizeof(uint32_t) * nc);
  double *alpha = (double *)calloc(nc, sizeof(double));
  /* huge pages, as at commit (light_grid_commit.c) */
  uint32_t *cdf = active ? (uint32_t *)ae__alloc_large(sizeof(uint32_t) *
                                                       ae__lg_layout_entries(nt, active))
                         : NULL;
  if (!state || !gain || !slot || !alpha || (active && !cdf)) {
    free(state); free(gain); free(slot); free(alpha); free(cdf);
    return ae_report_error(AE_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
  }
  if (cdf)
    ae__lg_clear_spare_lines(cdf, nt, active);
  ae_status st = AE_SUCCESS;
  const unsigned char *q = p + AE_LG_HEADER;
  uint32_t adaptive = 0;
  for (uint32_t c = 0; c < nc; ++c) {
    state[c] = q[c];
    slot[c] = AE_LG_NO_SLOT;
    if ((state[c] > AE_CELL_NO_PAYOFF || state[c] == AE_CELL_UNCOMMITTED) && st == AE_SUCCESS)
      st = ae_report_error(AE_ERROR_CORRUPT_DATA, "%s: cell %u has bad state %u", fn, c, state[c]);
    adaptive += state[c] == AE_CELL_ADAPTIVE;
  }
  q += nc;
  for (uint32_t c = 0; c < nc; ++c, q += 4) {
    uint32_t v = get32(q);
    memcpy(&gain[c], &v, 4);
  }
  if (st == AE_SUCCESS && adaptive != active)
    st = ae_report_error(AE_ERROR_CORRUPT_DATA, "%s: %u adaptive cells, header says %u", fn,
                         adaptive, active);
  int64_t last = -1;
  for (uint32_t i = 0; i < active && st == AE_SUCCESS; ++i) {
    uint32_t c = get32(q);
    q += 4;
    if ((int64_t)c <= last || c >= nc || state[c] != AE_CELL_ADAPTIVE) {
      st = ae_report_error(AE_ERROR_CORRUPT_DATA, "%s: bad adaptive cell index %u", fn, c);
      break;
    }
    last = c;
    slot[c] = i;
    if (version != AE_LG_VERSION_NO_ALPHA) {
      const uint64_t bits = get64(q);
      q += 8;
      memcpy(&alpha[c], &bits, 8);
      if (!(alpha[c] > 0.0 && alpha[c] <= 1.0)) {
        st = ae_report_error(AE_ERROR_CORRUPT_DATA,
                             "%s: cell %u: defensive share %g outside (0, 1]", fn, c, alpha[c]);
        break;
      }
    }
    uint32_t *out = cdf + ae__lg_layout_offset(nt, i), prev = 0;
    for (uint32_t t = 0; t < nt; ++t, q += 4) {
      uint32_t cum = get32(q);
      out[ae__lg_pos(nt, t)] = cum;
      uint32_t u = cum - prev;
      /* Unbiasedness: exactly the tiles with energy have units. */
      int has_energy = grid->base_prob[t] > 0.0;
      if (cum < prev || (u > 0) != has_energy) {
        st = ae_report_error(AE_ERROR_CORRUPT_DATA,
                             "%s: cell %u: tile %u units inconsistent with the map", fn, c, t);
        break;
      }
      prev = cum;
    }
  }
  if (st != AE_SUCCESS) {
    free(state); free(gain); free(slot); free(alpha); free(cdf);
    return st;
  }
  ae__lg_free_committed(grid);
  grid->state = state;
  grid->gain = gain;
  grid->slot = slot;
  grid->alpha = alpha;
  grid->cdf = cdf;
  grid->num_active = active;
  grid->committed = 1;
  grid->force_full = 1; /* the loaded cells did not come from the accumulators */
  ae__lg_build_search_hints(grid);
  return AE_SUCCESS;
}
