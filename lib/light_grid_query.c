/* The light grid's queries: sampling a cell's distribution, its pdf for any
   direction, its tile probabilities. Cells without their own distribution are
   answered by the classical sampler itself. */
#include "light_grid_internal.h"

#include <string.h>

static inline double ae_lg_cell_tile_prob(const uint32_t *cdf, uint32_t n, uint32_t t) {
  uint32_t below = t ? ae__lg_cum(cdf, n, t - 1) : 0u;
  return (double)(ae__lg_cum(cdf, n, t) - below) / (double)cdf[ae__lg_nblocks(n) - 1];
}

ae_status ae_light_grid_sample(const ae_light_grid *grid, uint32_t cell, const float u[2],
                               ae_sample *out_sample) {
  if (!grid || !u || !out_sample)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_sample: NULL argument");
  if (cell >= grid->num_cells)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_light_grid_sample: cell %u >= %u", cell,
                           grid->num_cells);
  const uint32_t *cdf = ae__lg_cell_cdf(grid, cell);
  if (!cdf)
    return ae_sampler_sample(grid->sampler, u, out_sample);
  uint32_t U[2] = {0, 0};
  ae_status st = ae__read_u(u, U, "ae_light_grid_sample");
  if (st != AE_SUCCESS)
    return st;
  const ae_sampler *s = grid->sampler;
  uint32_t rest, width, total;
  uint32_t tile = ae__lg_pick_layout_w(cdf, grid->num_tiles, U[0], ae__lg_cell_guide(grid, cell),
                                       &rest, &width, &total);
  uint32_t x, y;
  uint64_t q;
  ae__lg_sample_in_tile(s, tile, rest, U[1], out_sample->direction, &x, &y, &q);
  /* ae_lg_cell_tile_prob's operands, as the search found them */
  double p = (double)width / (double)total;
  if (s->constant) {
    /* The direction may round onto a neighbouring tile's edge: the pdf is the
       one of the tile it lies in, as ae_light_grid_pdf computes it. */
    uint32_t in = ae__tile_of(s, x, y);
    p = ae_lg_cell_tile_prob(cdf, grid->num_tiles, in);
    out_sample->pdf = (float)(p * ae__lg_in_tile_density(s, in, 0, y));
    tile = in;
  } else {
    out_sample->pdf = (float)(p * ae__lg_in_tile_density(s, tile, q, y));
  }
  out_sample->tile = tile;
  out_sample->pixel_x = x;
  out_sample->pixel_y = y;
  return AE_SUCCESS;
}

ae_status ae_light_grid_pdf(const ae_light_grid *grid, uint32_t cell, const float dir[3],
                            float *out_pdf) {
  if (!grid || !dir || !out_pdf)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_pdf: NULL argument");
  if (cell >= grid->num_cells)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_light_grid_pdf: cell %u >= %u", cell,
                           grid->num_cells);
  const uint32_t *cdf = ae__lg_cell_cdf(grid, cell);
  if (!cdf)
    return ae_sampler_pdf(grid->sampler, dir, out_pdf);
  if (!ae__direction_ok(dir))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_pdf: direction (%g, %g, %g) is zero or not finite",
                           (double)dir[0], (double)dir[1], (double)dir[2]);
  /* The cell's first CDF level (block totals and the cell total) does not
     depend on the direction: start loading it while the pixel is computed. */
  __builtin_prefetch(cdf);
  __builtin_prefetch(cdf + ae__lg_nblocks(grid->num_tiles) - 1);
  const ae_sampler *s = grid->sampler;
  uint32_t x, y;
  ae__world_dir_to_pixel(s->map, dir, &x, &y);
  uint32_t tile = ae__tile_of(s, x, y);
  double p = ae_lg_cell_tile_prob(cdf, grid->num_tiles, tile);
  if (s->constant) {
    *out_pdf = (float)(p * ae__lg_in_tile_density(s, tile, 0, y));
    return AE_SUCCESS;
  }
  const ae_tile *t = &s->tiles[tile];
  if (t->units == 0 || !(p > 0.0)) {
    *out_pdf = 0.0f;
    return AE_SUCCESS;
  }
  uint32_t lx = x - t->x0, ly = y - t->y0;
  uint64_t q = ae__rect_units(s, t, lx, ly, lx + 1, ly + 1);
  *out_pdf = (float)(p * ae__lg_in_tile_density(s, tile, q, y));
  return AE_SUCCESS;
}

ae_status ae_light_grid_tile_probabilities(const ae_light_grid *grid, uint32_t cell,
                                           double *out_probabilities, uint32_t count) {
  if (!grid || !out_probabilities)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_tile_probabilities: NULL argument");
  if (cell >= grid->num_cells)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_light_grid_tile_probabilities: cell %u >= %u",
                           cell, grid->num_cells);
  if (count < grid->num_tiles)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_tile_probabilities: count %u < %u tiles", count,
                           grid->num_tiles);
  const uint32_t *cdf = ae__lg_cell_cdf(grid, cell);
  for (uint32_t t = 0; t < grid->num_tiles; ++t)
    out_probabilities[t] = cdf ? ae_lg_cell_tile_prob(cdf, grid->num_tiles, t) : grid->base_prob[t];
  return AE_SUCCESS;
}
