/* The example path tracer: Embree 3 for rays, diffuse + one glossy lobe,
   next-event estimation of the environment with MIS against BSDF (or phase
   function) sampling, optional homogeneous fog (light samples along every
   medium segment), multithreaded over tiles whose paths advance together so
   that the light is queried in batches, deterministic for a seed. */
#ifndef AE_RT_RENDER_H
#define AE_RT_RENDER_H

#include <stdint.h>

#include "env_light.h"
#include "scene.h"

typedef struct rt_settings {
  uint32_t width, height;
  uint32_t spp;          /* samples per pixel (ignored when time_budget > 0) */
  double time_budget;    /* > 0: render 1-spp passes until learning + render >= this (s) */
  uint32_t max_depth;    /* bounces with light gathered: 1 = direct light only; default 3 */
  uint32_t light_samples; /* environment samples per vertex (next-event estimation); default 1 */
  /* fog: distance samples per medium segment, each with light_samples
     light samples, taken whether the path scatters there or not; 0 = light
     samples only at the free-flight scattering point; default 1 */
  uint32_t volume_samples;
  uint64_t seed;
  uint32_t threads;      /* 0 = all cores */
  int progress;          /* progress bar on stderr */
  /* learning (adaptive mode) */
  double learn_rays_per_cell; /* learning rays per cell at most (primary vertices); default 4096 */
  uint32_t learn_secondary_points; /* per-cell cap for vertices after the first; default 2 */
  double learn_spp;           /* learning paths per pixel (each vertex a learning point, capped per cell); default 0.125 */
  /* progressive learning: the passes' own light samples are reported and
     committed after 1, 2, 4 and 8 more passes while at least as many passes
     follow (each pass samples what was committed before it) */
  int progressive;
} rt_settings;

void rt_settings_init(rt_settings *s);

typedef struct rt_renderer rt_renderer;

typedef struct rt_render_stats {
  uint32_t spp;
  double learn_seconds;   /* learning paths and rays, plus commit */
  double render_seconds;
  double total_seconds;   /* learn + render (what the benchmark compares) */
  /* CPU time of the process over the same phases: steadier than the wall
     clock on a shared machine */
  double learn_cpu_seconds, render_cpu_seconds;
  uint64_t learn_paths;
  uint64_t camera_rays, shadow_rays, learning_rays;
  /* The render passes' CPU time inside: the sampler's own calls (cell
     lookup + sampling + pdf), the map's radiance lookups, and the shadow
     rays (transmittance included); from the calls' shares of the workers'
     time on a cheap clock. */
  double sampler_seconds, cell_seconds, sample_seconds, pdf_seconds;
  double eval_seconds, shadow_seconds;
  /* progressive learning: reporting the light samples (CPU seconds, as
     above) and the commits between passes (wall seconds) */
  double report_seconds, progressive_commit_seconds;
  /* the same on the CPU clocks: the reporting threads' CPU time inside the
     report calls, and the process's CPU time inside the commits */
  double report_cpu_seconds, progressive_commit_cpu_seconds;
  env_light_stats env;
} rt_render_stats;

rt_renderer *rt_renderer_create(const rt_scene_desc *scene, env_light *env, const rt_settings *s, char *err,
                                size_t err_size);
void rt_renderer_release(rt_renderer *r);
/* Learning (if the light wants it) then rendering; rgb gets width x height x 3
   floats (top row first). */
int rt_render(rt_renderer *r, float *rgb, rt_render_stats *stats, char *err, size_t err_size);

/* World-to-camera rotation (rows: -right, up, forward; det +1) of a camera. */
void rt_camera_frame(const rt_camera *c, float out_rows[9]);

#endif
