/* The light grid's queries: sampling a cell's distribution, its pdf for any
   direction, its tile probabilities. Cells without their own distribution are
   answered by the classical sampler itself. */
#include "grid/light_grid_internal.h"

ae_status ae_light_grid_sample(const ae_light_grid *grid, uint32_t cell, const float u[2],
                               ae_sample *out_sample) {
  if (!grid || !u || !out_sample)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_sample: NULL argument");
  if (cell >= grid->num_cells)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_light_grid_sample: cell %u >= %u", cell,
                           grid->num_cells);
  uint32_t U[2] = {0, 0};
  ae_status st = ae__read_u(u, U, "ae_light_grid_sample");
  if (st != AE_SUCCESS)
    return st;
  ae__lg_sample_bits(grid, cell, U[0], U[1], out_sample);
  return AE_SUCCESS;
}

void ae_light_grid_prefetch(const ae_light_grid *grid, uint32_t cell, const float u[2]) {
  if (grid && u && cell < grid->num_cells && ae__u_ok(u[0]) && ae__u_ok(u[1])) {
    uint32_t U[2];
    ae__u_pair(u[0], u[1], U);
    ae__lg_prefetch_sample(grid, cell, U[0]);
  }
}

ae_status ae_light_grid_pdf(const ae_light_grid *grid, uint32_t cell, const float dir[3],
                            float *out_pdf) {
  if (!grid || !dir || !out_pdf)
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT, "ae_light_grid_pdf: NULL argument");
  if (cell >= grid->num_cells)
    return ae_report_error(AE_ERROR_OUT_OF_RANGE, "ae_light_grid_pdf: cell %u >= %u", cell,
                           grid->num_cells);
  if (!ae__direction_ok(dir))
    return ae_report_error(AE_ERROR_INVALID_ARGUMENT,
                           "ae_light_grid_pdf: direction (%g, %g, %g) is zero or not finite",
                           (double)dir[0], (double)dir[1], (double)dir[2]);
  *out_pdf = ae__lg_pdf_of(grid, cell, dir);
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
    out_probabilities[t] = cdf ? ae__lg_tile_prob(cdf, grid->num_tiles, t) : grid->base_prob[t];
  return AE_SUCCESS;
}
