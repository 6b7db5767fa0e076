#define _DEFAULT_SOURCE
/* ae_render: the example path tracer on Embree with adaptenv's environment
   sampling (uniform, classical, adaptive; with or without MIS compensation). */
#include <adaptenv/adaptenv.h>
#include <adaptenv/exr.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "../sky/sky.h"
#include "cli.h"
#include "image_io.h"
#include "render.h"
#include "scene.h"

static int file_exists(const char *p) {
  struct stat st;
  return stat(p, &st) == 0;
}

static int mkdirs(const char *path) {
  char buf[1024];
  snprintf(buf, sizeof buf, "%s", path);
  for (char *p = buf + 1; *p; ++p)
    if (*p == '/') {
      *p = 0;
      if (mkdir(buf, 0777) && errno != EEXIST) return -1;
      *p = '/';
    }
  if (mkdir(buf, 0777) && errno != EEXIST) return -1;
  return 0;
}

int main(int argc, char **argv) {
  rt_cli cli;
  rt_cli_init(&cli);
  char err[1024] = "";
  int pr = rt_cli_parse(&cli, argc, argv, err, sizeof err);
  if (pr == 1) {
    rt_cli_usage(stdout);
    return 0;
  }
  if (pr) {
    fprintf(stderr, "ae_render: %s\n", err);
    return 2;
  }
  const char *scene_name = cli.scene_name, *obj = cli.obj, *cam = cli.cam, *scene_dir = cli.scene_dir;
  const char *env_path = cli.env_path, *out = cli.out, *pfm = cli.pfm, *mode = cli.mode;
  uint32_t sky_w = cli.sky_size[0], sky_h = cli.sky_size[1];
  float sun_ratio = cli.sun_ratio, exposure = cli.exposure;
  int json = cli.json, have_sun = rt_cli_given(&cli, "--sun");
  vec3 sun_override = cli.sun;
  rt_settings s = cli.s;
  env_light_config ec = cli.ec;

  /* ---- scene: presets are written as OBJ and read back like any OBJ ---- */
  rt_scene_desc scene;
  memset(&scene, 0, sizeof scene);
  char obj_path[1100], cam_path[1100];
  const char *sky_tag = "custom";
  if (scene_name) {
    rt_scene_desc gen;
    if (rt_scene_preset(scene_name, &gen)) {
      fprintf(stderr, "ae_render: unknown scene %s (presets: %s)\n", scene_name, rt_scene_preset_names());
      return 2;
    }
    if (mkdirs(scene_dir)) {
      fprintf(stderr, "ae_render: cannot create %s\n", scene_dir);
      return 1;
    }
    char base[1024];
    snprintf(base, sizeof base, "%s/%s", scene_dir, scene_name);
    if (rt_scene_write(&gen, base)) {
      fprintf(stderr, "ae_render: cannot write %s.obj\n", base);
      return 1;
    }
    rt_mesh_free(&gen.mesh);
    snprintf(obj_path, sizeof obj_path, "%s.obj", base);
    snprintf(cam_path, sizeof cam_path, "%s.cam", base);
    sky_tag = scene_name;
  } else {
    snprintf(obj_path, sizeof obj_path, "%s", obj);
    if (cam) snprintf(cam_path, sizeof cam_path, "%s", cam);
    else {
      snprintf(cam_path, sizeof cam_path, "%s", obj);
      size_t n = strlen(cam_path);
      if (n > 4 && !strcmp(cam_path + n - 4, ".obj")) strcpy(cam_path + n - 4, ".cam");
    }
  }
  scene.camera.up = v3(0, 1, 0);
  scene.camera.vfov_deg = 50.0f;
  scene.camera.eye = v3(0, 1, 5);
  scene.sun_dir = v_norm(v3(0.5f, 0.6f, 0.3f));
  scene.sky_width = 1024;
  scene.sky_height = 512;
  if (file_exists(cam_path) && rt_scene_read_cam(cam_path, &scene)) {
    fprintf(stderr, "ae_render: bad camera file %s\n", cam_path);
    return 1;
  }
  if (have_sun) scene.sun_dir = v_norm(sun_override);
  if (rt_load_obj(obj_path, &scene.mesh, err, sizeof err)) {
    fprintf(stderr, "ae_render: %s\n", err);
    return 1;
  }

  if (!(cli.ground_albedo >= 0.0f) || !isfinite(cli.ground_albedo)) {
    fprintf(stderr, "ae_render: --ground %g: not a finite value >= 0\n", (double)cli.ground_albedo);
    return 2;
  }
  /* ---- environment map ---- */
  char sky_path[1024];
  if (!env_path) {
    if (sky_w) {
      scene.sky_width = sky_w;
      scene.sky_height = sky_h;
    }
    if (mkdirs(scene_dir)) return 1;
    /* the name holds every parameter of the map (the clear sky's as before) */
    char model_tag[64] = "";
    if (cli.sky_model != AE_SKY_CLEAR || cli.sky_lights)
      snprintf(model_tag, sizeof model_tag, "_m%d_l%u_%g", cli.sky_model, cli.sky_lights, (double)cli.sky_light_ratio);
    if (cli.ground_albedo != 0.15f) {
      size_t len = strlen(model_tag);
      snprintf(model_tag + len, sizeof model_tag - len, "_g%g", (double)cli.ground_albedo);
    }
    snprintf(sky_path, sizeof sky_path, "%s/sky_%s_%ux%u_%g_%.4f_%.4f_%.4f%s.exr", scene_dir, sky_tag,
             scene.sky_width, scene.sky_height, (double)sun_ratio, (double)scene.sun_dir.x,
             (double)scene.sun_dir.y, (double)scene.sun_dir.z, model_tag);
    if (!file_exists(sky_path) || !scene_name) {
      ae_sky_params sp;
      ae_sky_params_init(&sp);
      sp.sun_dir[0] = scene.sun_dir.x;
      sp.sun_dir[1] = scene.sun_dir.y;
      sp.sun_dir[2] = scene.sun_dir.z;
      sp.sun_ratio = sun_ratio;
      sp.model = (ae_sky_model)cli.sky_model;
      sp.num_lights = cli.sky_lights;
      sp.light_ratio = cli.sky_light_ratio;
      sp.ground_albedo = cli.ground_albedo;
      float *img = ae_sky_make(scene.sky_width, scene.sky_height, &sp);
      if (!img || rt_write_exr(sky_path, img, scene.sky_width, scene.sky_height)) {
        fprintf(stderr, "ae_render: cannot write %s\n", sky_path);
        return 1;
      }
      free(img);
    }
    env_path = sky_path;
  }
  ae_envmap *map = NULL;
  ae_status st;
  size_t plen = strlen(env_path);
  if (plen > 4 && (!strcmp(env_path + plen - 4, ".hdr") || !strcmp(env_path + plen - 4, ".HDR"))) {
    uint32_t hw = 0, hh = 0;
    float *px = rt_load_hdr(env_path, &hw, &hh);
    if (!px) {
      fprintf(stderr, "ae_render: cannot read %s\n", env_path);
      return 1;
    }
    ae_image_view view = {px, hw, hh, 3, 0};
    ae_envmap_options eo;
    ae_envmap_options_init(&eo);
    eo.nonfinite = AE_NONFINITE_ZERO;
    st = ae_envmap_create(&view, &eo, &map);
    free(px);
  } else {
    st = ae_envmap_load_exr(env_path, NULL, &map);
  }
  if (st != AE_SUCCESS) {
    fprintf(stderr, "ae_render: %s: %s %s\n", env_path, ae_status_string(st), ae_last_error_message());
    return 1;
  }

  /* ---- light and renderer ---- */
  ec.threads = s.threads;
  ec.camera_position = scene.camera.eye;
  rt_camera_frame(&scene.camera, ec.world_to_camera);
  env_light *env = env_light_create(map, &ec, err, sizeof err);
  if (!env) {
    fprintf(stderr, "ae_render: %s\n", err);
    ae_envmap_release(map);
    return 1;
  }
  rt_renderer *r = rt_renderer_create(&scene, env, &s, err, sizeof err);
  if (!r) {
    fprintf(stderr, "ae_render: %s\n", err);
    return 1;
  }
  float *rgb = (float *)malloc((size_t)s.width * s.height * 3 * sizeof(float));
  rt_render_stats rs;
  if (!rgb || rt_render(r, rgb, &rs, err, sizeof err)) {
    fprintf(stderr, "ae_render: %s\n", err);
    return 1;
  }
  int rc = 0;
  char path[1100];
  if (out && *out) {
    char dir[1024];
    snprintf(dir, sizeof dir, "%s", out);
    char *slash = strrchr(dir, '/');
    if (slash) {
      *slash = 0;
      mkdirs(dir);
    }
    snprintf(path, sizeof path, "%s.exr", out);
    rc |= rt_write_exr(path, rgb, s.width, s.height);
    snprintf(path, sizeof path, "%s.png", out);
    rc |= rt_write_png(path, rgb, s.width, s.height, exposure);
  }
  if (pfm) rc |= rt_write_pfm(pfm, rgb, s.width, s.height);
  const env_light_stats *es = &rs.env;
  fprintf(stderr,
          "ae_render: %s %s %ux%u spp %u depth %u: learn %.3fs + render %.3fs = %.3fs; rays: camera/bounce %llu, "
          "shadow %llu, learning %llu\n",
          scene_name ? scene_name : obj_path, mode, s.width, s.height, rs.spp, s.max_depth, rs.learn_seconds,
          rs.render_seconds, rs.total_seconds, (unsigned long long)rs.camera_rays,
          (unsigned long long)rs.shadow_rays, (unsigned long long)rs.learning_rays);
  {
    /* where the render's time per spp goes: the sampler's own calls, the
       shadow rays they cause, the map lookups (thread seconds per spp) */
    double per = rs.spp ? 1.0 / rs.spp : 0.0, rc_s = rs.render_cpu_seconds > 0 ? rs.render_cpu_seconds : 1e-30;
    fprintf(stderr,
            "ae_render: render cpu %.4fs per spp: sampler %.4fs (%.1f%%: cell %.4f, sample %.4f, pdf %.4f), "
            "shadow rays %.4fs (%.1f%%, %.2f per pixel per spp), env lookups %.4fs (%.1f%%)\n",
            rs.render_cpu_seconds * per, rs.sampler_seconds * per, 100.0 * rs.sampler_seconds / rc_s,
            rs.cell_seconds * per, rs.sample_seconds * per, rs.pdf_seconds * per, rs.shadow_seconds * per,
            100.0 * rs.shadow_seconds / rc_s, (double)rs.shadow_rays * per / ((double)s.width * s.height),
            rs.eval_seconds * per, 100.0 * rs.eval_seconds / rc_s);
  }
  if (es->adaptive)
    fprintf(stderr,
            "ae_render: light grid: %u cells visited, %u adaptive (%u few points, %u occluded, %u no gain), "
            "%llu learning points, %llu learning rays, %.0f rays per visited cell, %.0f per adaptive cell, "
            "%.2f learning rays per pixel, %zu bytes, commit %.3fs\n",
            es->cells_visited, es->cells_adaptive, es->cells_few_points, es->cells_occluded, es->cells_no_gain,
            (unsigned long long)es->learning_points, (unsigned long long)es->learning_rays,
            es->rays_per_visited_cell, es->rays_per_adaptive_cell,
            (double)es->learning_rays / ((double)s.width * s.height), es->bytes, es->commit_seconds);
  if (json)
    printf("{\"scene\": \"%s\", \"mode\": \"%s\", \"width\": %u, \"height\": %u, \"spp\": %u, \"depth\": %u, \"light_samples\": %u, \"volume_samples\": %u, "
           "\"seed\": %llu, \"learn_s\": %.6f, \"render_s\": %.6f, \"time_s\": %.6f, \"build_s\": %.6f, "
           "\"learn_cpu_s\": %.6f, \"render_cpu_s\": %.6f, \"cpu_s\": %.6f, "
           "\"camera_rays\": %llu, \"shadow_rays\": %llu, \"learning_rays_traced\": %llu, "
           "\"learning_points\": %llu, \"learning_rays\": %llu, \"cells_visited\": %u, \"cells_adaptive\": %u, "
           "\"rays_per_visited_cell\": %.1f, \"rays_per_adaptive_cell\": %.1f, \"grid_bytes\": %zu, "
           "\"sampler_s\": %.6f, \"cell_s\": %.6f, \"sample_s\": %.6f, \"pdf_s\": %.6f, \"env_eval_s\": %.6f, "
           "\"shadow_s\": %.6f, \"report_s\": %.6f, \"progressive_commit_s\": %.6f, \"report_cpu_s\": %.6f, "
           "\"progressive_commit_cpu_s\": %.6f, \"reports\": %llu, "
           "\"cells_unoccluded\": %u, \"cells_no_payoff\": %u}\n",
           scene_name ? scene_name : obj_path, mode, s.width, s.height, rs.spp, s.max_depth, s.light_samples,
           s.volume_samples, (unsigned long long)s.seed, rs.learn_seconds, rs.render_seconds, rs.total_seconds, es->build_seconds,
           rs.learn_cpu_seconds, rs.render_cpu_seconds, rs.learn_cpu_seconds + rs.render_cpu_seconds,
           (unsigned long long)rs.camera_rays, (unsigned long long)rs.shadow_rays,
           (unsigned long long)rs.learning_rays, (unsigned long long)es->learning_points,
           (unsigned long long)es->learning_rays, es->cells_visited, es->cells_adaptive, es->rays_per_visited_cell,
           es->rays_per_adaptive_cell, es->bytes, rs.sampler_seconds, rs.cell_seconds, rs.sample_seconds,
           rs.pdf_seconds, rs.eval_seconds, rs.shadow_seconds, rs.report_seconds, rs.progressive_commit_seconds,
           rs.report_cpu_seconds, rs.progressive_commit_cpu_seconds, (unsigned long long)es->reports, es->cells_unoccluded, es->cells_no_payoff);
  free(rgb);
  rt_renderer_release(r);
  env_light_release(env);
  ae_envmap_release(map);
  rt_mesh_free(&scene.mesh);
  return rc ? 1 : 0;
}
