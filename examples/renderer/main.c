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
#include "image_io.h"
#include "render.h"
#include "scene.h"

static void usage(void) {
  printf(
      "usage: ae_render [options]\n"
      "scene:\n"
      "  --scene NAME          preset (%s), generated as OBJ under --scene-dir\n"
      "  --obj FILE.obj        any Wavefront OBJ (+MTL); camera from FILE.cam or --cam\n"
      "  --cam FILE.cam        camera/fog/sun file (eye, target, up, vfov, sun, sky, fog lines)\n"
      "  --scene-dir DIR       where presets and their skies are written (default out/scenes)\n"
      "  --env FILE            environment map, OpenEXR (.exr) or Radiance (.hdr) lat-long\n"
      "                        (default: a generated sun-and-sky map)\n"
      "  --sky WxH             resolution of the generated sky (default: the scene's)\n"
      "  --sun-ratio R         sun / zenith-sky radiance of the generated sky (default 2e5)\n"
      "  --sun X,Y,Z           sun direction of the generated sky (default: the scene's)\n"
      "sampling:\n"
      "  --mode M              uniform | classical | classical-comp | adaptive | adaptive-comp\n"
      "                        (-comp: MIS compensation); default adaptive\n"
      "  --tiles-u T           tile rows T_u (T_v = 2 T_u; default 16)\n"
      "  --grid-y G            light-grid rows G_y (G_x = 2 G_y; default 50)\n"
      "  --alpha A --pool K    light-grid defensive share / pooling pseudo-points (library defaults)\n"
      "  --estimator E         all | blocks | naive (library default: all)\n"
      "  --learn-rays-per-cell R  learning rays per visited cell at most (default 4096)\n"
      "  --learn-spp F         learning paths per pixel (default 0.125)\n"
      "  --learn-secondary-points N  learning points per cell from bounces (default 2)\n"
      "rendering:\n"
      "  --width W --height H  (default 640 x 360)\n"
      "  --spp N               samples per pixel (default 16)\n"
      "  --time S              equal-time mode: learning + 1-spp passes until S seconds\n"
      "  --depth D             bounces with light gathered (1 = direct light only; default 3)\n"
      "  --light-samples K     environment samples per vertex, MIS-weighted (default 1)\n"
      "  --seed S --threads N --quiet (no progress bar)\n"
      "output:\n"
      "  --out PREFIX          writes PREFIX.exr and PREFIX.png (default out/render)\n"
      "  --pfm PATH            also raw floats (PFM)\n"
      "  --exposure E          PNG exposure (default 1)\n"
      "  --json                one JSON line with the timings and statistics on stdout\n",
      rt_scene_preset_names());
}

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
  const char *scene_name = NULL, *obj = NULL, *cam = NULL, *scene_dir = "out/scenes", *env_path = NULL;
  const char *out = "out/render", *pfm = NULL, *mode = "adaptive";
  uint32_t sky_w = 0, sky_h = 0;
  float sun_ratio = 2e5f, exposure = 1.0f;
  int json = 0, have_sun = 0;
  vec3 sun_override = v3(0, 1, 0);
  rt_settings s;
  rt_settings_init(&s);
  env_light_config ec;
  env_light_config_init(&ec);
  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : "";
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage();
      return 0;
    }
    if (!strcmp(a, "--quiet")) {
      s.progress = 0;
      continue;
    }
    if (!strcmp(a, "--json")) {
      json = 1;
      continue;
    }
    if (i + 1 >= argc) {
      fprintf(stderr, "ae_render: %s needs a value (--help)\n", a);
      return 2;
    }
    ++i;
    if (!strcmp(a, "--scene")) scene_name = v;
    else if (!strcmp(a, "--obj")) obj = v;
    else if (!strcmp(a, "--cam")) cam = v;
    else if (!strcmp(a, "--scene-dir")) scene_dir = v;
    else if (!strcmp(a, "--env")) env_path = v;
    else if (!strcmp(a, "--sky")) {
      if (sscanf(v, "%ux%u", &sky_w, &sky_h) != 2) return 2;
    } else if (!strcmp(a, "--sun-ratio")) sun_ratio = strtof(v, NULL);
    else if (!strcmp(a, "--sun")) {
      if (sscanf(v, "%f,%f,%f", &sun_override.x, &sun_override.y, &sun_override.z) != 3) return 2;
      have_sun = 1;
    }
    else if (!strcmp(a, "--mode")) mode = v;
    else if (!strcmp(a, "--tiles-u")) ec.tile_rows = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--grid-y")) ec.grid_rows = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--alpha")) ec.alpha = strtof(v, NULL);
    else if (!strcmp(a, "--pool")) ec.pool_points = strtof(v, NULL);
    else if (!strcmp(a, "--estimator")) {
      if (!strcmp(v, "all")) ec.estimator = AE_LEARN_PER_TILE_ALL;
      else if (!strcmp(v, "blocks")) ec.estimator = AE_LEARN_PER_TILE_BLOCKS;
      else if (!strcmp(v, "naive")) ec.estimator = AE_LEARN_NAIVE;
      else return 2;
    } else if (!strcmp(a, "--learn-rays-per-cell")) s.learn_rays_per_cell = strtod(v, NULL);
    else if (!strcmp(a, "--learn-spp")) s.learn_spp = strtod(v, NULL);
    else if (!strcmp(a, "--learn-secondary-points")) s.learn_secondary_points = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--width")) s.width = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--height")) s.height = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--spp")) s.spp = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--time")) s.time_budget = strtod(v, NULL);
    else if (!strcmp(a, "--depth")) s.max_depth = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--light-samples")) s.light_samples = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--seed")) s.seed = strtoull(v, NULL, 10);
    else if (!strcmp(a, "--threads")) s.threads = (uint32_t)strtoul(v, NULL, 10);
    else if (!strcmp(a, "--out")) out = v;
    else if (!strcmp(a, "--pfm")) pfm = v;
    else if (!strcmp(a, "--exposure")) exposure = strtof(v, NULL);
    else {
      fprintf(stderr, "ae_render: unknown option %s (--help)\n", a);
      return 2;
    }
  }
  if (!strcmp(mode, "uniform")) ec.mode = ENV_UNIFORM;
  else if (!strcmp(mode, "classical")) ec.mode = ENV_CLASSICAL;
  else if (!strcmp(mode, "classical-comp")) ec.mode = ENV_CLASSICAL, ec.mis_compensation = 1;
  else if (!strcmp(mode, "adaptive")) ec.mode = ENV_ADAPTIVE;
  else if (!strcmp(mode, "adaptive-comp")) ec.mode = ENV_ADAPTIVE, ec.mis_compensation = 1;
  else {
    fprintf(stderr, "ae_render: unknown mode %s\n", mode);
    return 2;
  }
  if (!s.light_samples || s.light_samples > 1024) {
    fprintf(stderr, "ae_render: --light-samples must be in [1, 1024]\n");
    return 2;
  }
  if (!s.width || !s.height || s.width > 16384 || s.height > 16384 || (!s.spp && s.time_budget <= 0)) {
    fprintf(stderr, "ae_render: bad image size or sample count\n");
    return 2;
  }
  if (!scene_name && !obj) scene_name = "interior";

  /* ---- scene: presets are written as OBJ and read back like any OBJ ---- */
  rt_scene_desc scene;
  memset(&scene, 0, sizeof scene);
  char obj_path[1100], cam_path[1100], err[1024] = "";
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

  /* ---- environment map ---- */
  char sky_path[1024];
  if (!env_path) {
    if (sky_w) {
      scene.sky_width = sky_w;
      scene.sky_height = sky_h;
    }
    if (mkdirs(scene_dir)) return 1;
    snprintf(sky_path, sizeof sky_path, "%s/sky_%s_%ux%u_%g_%.4f_%.4f_%.4f.exr", scene_dir, sky_tag,
             scene.sky_width, scene.sky_height, (double)sun_ratio, (double)scene.sun_dir.x,
             (double)scene.sun_dir.y, (double)scene.sun_dir.z);
    if (!file_exists(sky_path) || !scene_name) {
      ae_sky_params sp;
      ae_sky_params_init(&sp);
      sp.sun_dir[0] = scene.sun_dir.x;
      sp.sun_dir[1] = scene.sun_dir.y;
      sp.sun_dir[2] = scene.sun_dir.z;
      sp.sun_ratio = sun_ratio;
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
    printf("{\"scene\": \"%s\", \"mode\": \"%s\", \"width\": %u, \"height\": %u, \"spp\": %u, \"depth\": %u, \"light_samples\": %u, "
           "\"seed\": %llu, \"learn_s\": %.6f, \"render_s\": %.6f, \"time_s\": %.6f, \"build_s\": %.6f, "
           "\"learn_cpu_s\": %.6f, \"render_cpu_s\": %.6f, \"cpu_s\": %.6f, "
           "\"camera_rays\": %llu, \"shadow_rays\": %llu, \"learning_rays_traced\": %llu, "
           "\"learning_points\": %llu, \"learning_rays\": %llu, \"cells_visited\": %u, \"cells_adaptive\": %u, "
           "\"rays_per_visited_cell\": %.1f, \"rays_per_adaptive_cell\": %.1f, \"grid_bytes\": %zu}\n",
           scene_name ? scene_name : obj_path, mode, s.width, s.height, rs.spp, s.max_depth, s.light_samples,
           (unsigned long long)s.seed, rs.learn_seconds, rs.render_seconds, rs.total_seconds, es->build_seconds,
           rs.learn_cpu_seconds, rs.render_cpu_seconds, rs.learn_cpu_seconds + rs.render_cpu_seconds,
           (unsigned long long)rs.camera_rays, (unsigned long long)rs.shadow_rays,
           (unsigned long long)rs.learning_rays, (unsigned long long)es->learning_points,
           (unsigned long long)es->learning_rays, es->cells_visited, es->cells_adaptive, es->rays_per_visited_cell,
           es->rays_per_adaptive_cell, es->bytes);
  free(rgb);
  rt_renderer_release(r);
  env_light_release(env);
  ae_envmap_release(map);
  rt_mesh_free(&scene.mesh);
  return rc ? 1 : 0;
}
