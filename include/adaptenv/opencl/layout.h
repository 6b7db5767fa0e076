/* adaptenv device layout: constants and buffer layouts shared by the C core
   and the OpenCL device code, and the dialect both compile (this file and
   <adaptenv/opencl/shared_math.h> are written in the common subset of C99,
   C++ and OpenCL C). The core includes them from lib/, the device code from
   opencl/ (ae_opencl_device_source() holds them, ready to prepend to a
   kernel).

   Everything here is plain data: no functions, no allocation. The structs
   are laid out with 4- and 8-byte members only, every 8-byte member on an
   8-byte boundary, so the host (C, x86-64 / AArch64 ABI) and OpenCL C agree
   on their layout; lib/opencl checks the sizes with static assertions. */
#ifndef ADAPTENV_OPENCL_LAYOUT_H
#define ADAPTENV_OPENCL_LAYOUT_H

/* ---- the dialect --------------------------------------------------------
   ae_u32 / ae_u64 / ae_i32 / ae_i64: fixed-width integers in both.
   AE_U64_C(c): a 64-bit unsigned literal.
   AE_GLOBAL: the address space of buffer pointers (__global on devices).
   AE_SHARED_FN: how shared functions are declared; AE_SHARED(name) names
   them ae__name in the C core (shared internal) and ae_cl_name on devices. */
#if defined(__OPENCL_C_VERSION__) || defined(__OPENCL_VERSION__)
#define AE_OPENCL_C 1
/* the layouts and the shared math are in double, computed without contraction */
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
typedef uint ae_u32;
typedef ulong ae_u64;
typedef int ae_i32;
typedef long ae_i64;
#define AE_GLOBAL __global
#define AE_U64_C(c) c##ul
/* Every device function is inlined: PoCL left the larger ones (pixel pick,
   direction mapping, sincos) as calls in the sample kernel, each a barrier
   to optimisation and, on any CPU runtime, to vectorising the work-item
   loop; GPU compilers inline them anyway. Define AE_CL_INLINE before
   including to override. */
#ifndef AE_CL_INLINE
#ifdef __clang__
#define AE_CL_INLINE inline __attribute__((always_inline))
#else
#define AE_CL_INLINE inline
#endif
#endif
#define AE_SHARED_FN AE_CL_INLINE
#define AE_SHARED(name) ae_cl_##name
#else
#include <stdint.h>
typedef uint32_t ae_u32;
typedef uint64_t ae_u64;
typedef int32_t ae_i32;
typedef int64_t ae_i64;
#define AE_GLOBAL
#define AE_U64_C(c) c##ull
#define AE_SHARED_FN static inline
#define AE_SHARED(name) ae__##name
#endif

/* ---- numeric constants of the sampling arithmetic ----------------------
   The same token sequences as the core's definitions, so that a second
   (identical) definition elsewhere is accepted and a diverging one is a
   compiler diagnostic. */
#define AE_PI 3.14159265358979323846
#define AE_TWO_POW_32 4294967296.0
#define AE_INV_TWO_POW_32 (1.0 / 4294967296.0)
/* u = 1 is treated as the largest float below 1 (1 - 2^-24, exactly; in
   decimal, which C++ before 17 also reads). */
#define AE_ONE_MINUS_ULP 0.999999940395355224609375f
#define AE_INV_4PI (1.0 / (4.0 * AE_PI))
/* The bits of u[1]'s uniform that also pick the tile and the row: 16-24 go
   into the low bits of u[0]'s (u_mix), 8-15 extend it below 2^-32 in the
   tile step (u_extra, u_scale). */
#define AE_U_MIX_SHIFT 16u
#define AE_U_MIX_MASK 0x1FFu
#define AE_U_EXTRA_SHIFT 8u
#define AE_U_EXTRA_BITS 8u

/* ---- quantization (lib/tables/quantize.h) ---- */
#define AE_FIXED_BITS 40u
#define AE_MAX_QUANTIZE_COUNT (1u << 31)

/* ---- kernel launch shape (lib/opencl/opencl.c, opencl/) ----
   Queries a work-item of the pdf kernels takes on CPU devices (with
   AE_CL_LANES 8): this many groups of 8, every group's table lines
   requested before any group reads them, so that the later groups'
   arithmetic covers the earlier ones' cache misses. */
#define AE_CL_PDF_GROUPS 4u

/* ---- light grid (lib/grid/light_grid_internal.h) ----
   Cell CDF layout: blocks of AE_LG_BLOCK tiles (see ae__lg_pos). Learning
   accumulators: 32.32 fixed point, ray weights at most AE_LG_MAX_WEIGHT. */
#define AE_LG_BLOCK 16u
#define AE_LG_FIXED_SCALE 4294967296.0
#define AE_LG_MAX_WEIGHT 32.0f
#define AE_CL_NO_SLOT 0xFFFFFFFFu /* = the core's AE_LG_NO_SLOT (UINT32_MAX) */

/* ---- device buffers -----------------------------------------------------
   A sampler on the device is these buffers:
     map       1 x ae_cl_map
     tiles     num_tiles x ae_cl_tile (row-major tile index)
     tile_cdf  num_tiles + 1 x u32: exclusive-to-inclusive tile CDF,
               tile_cdf[0] = 0, tile_cdf[num_tiles] = total units
     table     u32: per tile (at tiles[t].offset, row-major inside the tile,
               tiles[t].w entries a row) the inclusive 2D prefix sums of the
               tile's integer units
     row_cdf   u32: per tile (at tiles[t].row_offset, tiles[t].h entries) the
               inclusive cumulative row sums (the table's last column)
     cos_edge  H + 1 x f64: cos(pi y / H)
     row_omega H x f64: solid angle of a pixel in row y
   A light grid adds:
     grid      1 x ae_cl_grid
     slot      num_cells x u32: index of the cell's CDF, AE_CL_NO_SLOT for a
               cell that samples the classical distribution (AE_CL_NO_SLOT)
     cell_cdf  num_active x num_tiles u32 in the two-level block layout
   Learning accumulators (device learning, ae_cl_learn_report):
     acc       num_cells x AE_CL_ACC_STRIDE(num_tiles) u64:
               [points, rays, a[0 .. num_tiles - 1]] (a in 32.32 fixed point) */
#define AE_CL_ACC_STRIDE(num_tiles) ((num_tiles) + 2u)

/* Next-event reports (ae_opencl_grid_report_samples): a buffer of
   ae_cl_report, and the device's sums of them:
     rep       num_cells x AE_CL_REP_COUNTERS u64 counters (AE_CL_REP_*),
               then num_cells x AE_CL_REP_STRIDE * num_tiles u64 per tile,
               32.32 fixed point: the two halves' estimate sums e0, e1, then
               their second-moment sums s0, s1 (the core's report
               accumulators, lib/grid/light_grid_internal.h)
     closed    num_cells bytes: 1 for a cell that stopped learning
               (AE_CELL_UNOCCLUDED at the last host commit) */
#define AE_CL_REP_COUNTERS 8u
#define AE_CL_REP_REPORTS0 0u /* reports of half 0 (then half 1) */
#define AE_CL_REP_OCCLUDED 2u /* reports with V < 1 or cos <= 0 */
#define AE_CL_REP_ADAPTIVE 3u /* reports drawn from a learned distribution */
#define AE_CL_REP_SKIPPED 4u  /* reports of cells that stopped learning */
#define AE_CL_REP_STRIDE 4u
#define AE_CL_REPORT_TILE_UNKNOWN 0xFFFFFFFFu /* = AE_REPORT_TILE_UNKNOWN */

/* Why a next-event report is refused (AE_SHARED(lg_report_check)). */
#define AE_LG_REPORT_OK 0u
#define AE_LG_REPORT_BAD_CELL 1u
#define AE_LG_REPORT_BAD_TILE 2u
#define AE_LG_REPORT_BAD_DIRECTION 3u
#define AE_LG_REPORT_BAD_PDF 4u
#define AE_LG_REPORT_BAD_VISIBILITY 5u
#define AE_LG_REPORT_BAD_VALUES 6u   /* cosine or contribution */
#define AE_LG_REPORT_BAD_RESERVED 7u

/* Cell states written by the device commit: the values of ae_cell_state
   (light_grid.h; lib/opencl checks them), plus two of its own. */
#define AE_CL_CELL_ADAPTIVE 0u
#define AE_CL_CELL_UNVISITED 1u
#define AE_CL_CELL_FEW_POINTS 2u
#define AE_CL_CELL_OCCLUDED 3u
#define AE_CL_CELL_NO_GAIN 4u
#define AE_CL_CELL_CANDIDATE 254u /* enough points: the commit decides */
#define AE_CL_CELL_FAILED 255u    /* nothing left after quantization (the core's error) */

typedef struct ae_cl_tile {
  ae_u32 x0, y0, w, h; /* pixels of the tile */
  ae_u32 units;        /* Q_t; 0: no energy (never sampled, table unused) */
  ae_u32 reserved;
  ae_u64 offset;       /* first entry of its table */
  ae_u64 row_offset;   /* first entry of its row sums */
} ae_cl_tile;             /* 40 bytes */

typedef struct ae_cl_map {
  ae_u32 width, height;
  ae_u32 tile_rows, tile_cols;
  ae_u32 num_tiles;
  ae_u32 is_constant;      /* 1: constant map, uniform sphere, no table */
  ae_u32 rotated;          /* world_to_map is not the identity */
  ae_u32 channels;         /* of the uploaded pixels (device SAT build) */
  float world_to_map[9];  /* row-major, map = R * world */
  ae_u32 reserved[3];
} ae_cl_map;                  /* 80 bytes */

/* One next-event report: ae_light_report's fields, in its layout. */
typedef struct ae_cl_report {
  float direction[3];  /* world space */
  float pdf;           /* solid-angle density it was drawn from */
  float visibility, cosine, contribution;
  ae_u32 cell;
  ae_u32 tile;         /* or AE_CL_REPORT_TILE_UNKNOWN */
  ae_u32 reserved;     /* 0 */
} ae_cl_report;               /* 40 bytes */

typedef struct ae_cl_grid {
  double world_to_camera[9]; /* row-major, as doubles (the core's w2c) */
  double camera_position[3];
  ae_u32 cells_x, cells_y, num_cells, num_tiles;
  ae_u32 rotated;            /* world_to_camera is not the identity */
  ae_u32 committed;          /* 0: every cell samples the classical distribution */
  ae_u32 num_active;         /* cells with their own CDF */
  ae_u32 reserved;
} ae_cl_grid;                   /* 128 bytes */

#endif
