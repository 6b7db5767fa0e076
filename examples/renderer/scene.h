/* Scene description of the example renderer: a triangle mesh with per-face
   materials (loaded from Wavefront OBJ/MTL), a camera and optional fog. */
#ifndef AE_RT_SCENE_H
#define AE_RT_SCENE_H

#include <stddef.h>
#include <stdint.h>

#include "rt_math.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Diffuse albedo kd plus an optional glossy lobe (modified Phong, exponent,
   albedo ks); kd + ks <= 1 per channel. From MTL: Kd, Ks, Ns. */
typedef struct rt_material {
  vec3 kd;
  vec3 ks;
  float exponent;
  char name[64];
} rt_material;

typedef struct rt_mesh {
  float *positions;   /* 3 per vertex */
  uint32_t num_vertices;
  uint32_t *indices;  /* 3 per triangle */
  uint32_t *materials; /* 1 per triangle */
  uint32_t num_triangles;
  rt_material *mats;
  uint32_t num_mats;
  uint32_t cap_vertices, cap_triangles, cap_mats;
} rt_mesh;

typedef struct rt_camera {
  vec3 eye, target, up;
  float vfov_deg;
} rt_camera;

/* Homogeneous fog inside a sphere (the camera is inside it). */
typedef struct rt_fog {
  int enabled;
  vec3 center;
  float radius;
  float sigma_s, sigma_a;
} rt_fog;

typedef struct rt_scene_desc {
  rt_mesh mesh;
  rt_camera camera;
  rt_fog fog;
  /* Sun direction (towards the sun, world space) and the map's resolution the
     preset asks for; used to generate its sky. */
  vec3 sun_dir;
  uint32_t sky_width, sky_height;
} rt_scene_desc;

/* ---- mesh building (scenes.c) ---- */
void rt_mesh_free(rt_mesh *m);
uint32_t rt_mesh_add_material(rt_mesh *m, const char *name, vec3 kd, vec3 ks, float exponent);
uint32_t rt_mesh_add_vertex(rt_mesh *m, vec3 p);
void rt_mesh_add_triangle(rt_mesh *m, uint32_t a, uint32_t b, uint32_t c, uint32_t mat);
/* Quad p0 p1 p2 p3 (counter-clockwise seen from its front). */
void rt_mesh_add_quad(rt_mesh *m, vec3 p0, vec3 p1, vec3 p2, vec3 p3, uint32_t mat);
/* Axis-aligned box. */
void rt_mesh_add_box(rt_mesh *m, vec3 lo, vec3 hi, uint32_t mat);
void rt_mesh_add_sphere(rt_mesh *m, vec3 c, float r, uint32_t segments, uint32_t mat);

/* ---- scene presets ---- */
/* Names: "interior" (room lit through two windows), "exterior" (ground, house,
   a few objects), "fog" (exterior in homogeneous fog), "blinds" (room behind
   a window with louvres: visibility changing faster than the light grid's
   cells), "plane" (white diffuse plane, test), "occluded" (plane under a roof
   with an opening, test). Returns 0 on success, -1 for an unknown name. */
int rt_scene_preset(const char *name, rt_scene_desc *out);
/* Comma-separated list of the preset names. */
const char *rt_scene_preset_names(void);

/* Writes mesh as OBJ + MTL (path.obj, path.mtl) and the camera/fog/sun as a
   text file path.cam. Returns 0 on success. */
int rt_scene_write(const rt_scene_desc *scene, const char *path_noext);
/* Reads path.cam into camera, fog, sun (mesh untouched). Returns 0 on success. */
int rt_scene_read_cam(const char *cam_path, rt_scene_desc *scene);

/* ---- OBJ loading through tinyobjloader (obj_load.cpp) ---- */
/* Appends the OBJ's triangles and its MTL materials to mesh. Returns 0 on
   success, else writes a message to err. */
int rt_load_obj(const char *path, rt_mesh *mesh, char *err, size_t err_size);

#ifdef __cplusplus
}
#endif

#endif
