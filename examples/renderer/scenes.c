/* Procedural scene presets, written out as Wavefront OBJ/MTL (the renderer
   loads them back through tinyobjloader like any other OBJ). */
#include "scene.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void *grow(void *p, uint32_t *cap, uint32_t need, size_t elem) {
  if (need <= *cap) return p;
  uint32_t c = *cap ? *cap : 64;
  while (c < need) c *= 2;
  void *q = realloc(p, (size_t)c * elem);
  if (!q) {
    fprintf(stderr, "out of memory\n");
    exit(1);
  }
  *cap = c;
  return q;
}

void rt_mesh_free(rt_mesh *m) {
  free(m->positions);
  free(m->indices);
  free(m->materials);
  free(m->mats);
  memset(m, 0, sizeof *m);
}

uint32_t rt_mesh_add_material(rt_mesh *m, const char *name, vec3 kd, vec3 ks, float exponent) {
  m->mats = grow(m->mats, &m->cap_mats, m->num_mats + 1, sizeof *m->mats);
  rt_material *t = &m->mats[m->num_mats];
  memset(t, 0, sizeof *t);
  t->kd = kd;
  t->ks = ks;
  t->exponent = exponent;
  snprintf(t->name, sizeof t->name, "%s", name);
  return m->num_mats++;
}

uint32_t rt_mesh_add_vertex(rt_mesh *m, vec3 p) {
  uint32_t cap = m->cap_vertices;
  m->positions = grow(m->positions, &cap, m->num_vertices + 1, 3 * sizeof(float));
  m->cap_vertices = cap;
  float *d = m->positions + 3 * (size_t)m->num_vertices;
  d[0] = p.x;
  d[1] = p.y;
  d[2] = p.z;
  return m->num_vertices++;
}

void rt_mesh_add_triangle(rt_mesh *m, uint32_t a, uint32_t b, uint32_t c, uint32_t mat) {
  uint32_t cap = m->cap_triangles;
  m->indices = grow(m->indices, &cap, m->num_triangles + 1, 3 * sizeof(uint32_t));
  uint32_t cap2 = m->cap_triangles;
  m->materials = grow(m->materials, &cap2, m->num_triangles + 1, sizeof(uint32_t));
  m->cap_triangles = cap < cap2 ? cap : cap2;
  uint32_t *d = m->indices + 3 * (size_t)m->num_triangles;
  d[0] = a;
  d[1] = b;
  d[2] = c;
  m->materials[m->num_triangles++] = mat;
}

void rt_mesh_add_quad(rt_mesh *m, vec3 p0, vec3 p1, vec3 p2, vec3 p3, uint32_t mat) {
  uint32_t a = rt_mesh_add_vertex(m, p0), b = rt_mesh_add_vertex(m, p1);
  uint32_t c = rt_mesh_add_vertex(m, p2), d = rt_mesh_add_vertex(m, p3);
  rt_mesh_add_triangle(m, a, b, c, mat);
  rt_mesh_add_triangle(m, a, c, d, mat);
}

void rt_mesh_add_box(rt_mesh *m, vec3 lo, vec3 hi, uint32_t mat) {
  vec3 p[8];
  for (int i = 0; i < 8; ++i)
    p[i] = v3(i & 1 ? hi.x : lo.x, i & 2 ? hi.y : lo.y, i & 4 ? hi.z : lo.z);
  static const int f[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                              {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (int i = 0; i < 6; ++i) rt_mesh_add_quad(m, p[f[i][0]], p[f[i][1]], p[f[i][2]], p[f[i][3]], mat);
}

void rt_mesh_add_sphere(rt_mesh *m, vec3 c, float r, uint32_t segments, uint32_t mat) {
  uint32_t rings = segments / 2, base = m->num_vertices;
  for (uint32_t i = 0; i <= rings; ++i) {
    float th = RT_PI * (float)i / (float)rings;
    for (uint32_t j = 0; j < segments; ++j) {
      float ph = 2.0f * RT_PI * (float)j / (float)segments;
      rt_mesh_add_vertex(m, v3(c.x + r * sinf(th) * cosf(ph), c.y + r * cosf(th), c.z + r * sinf(th) * sinf(ph)));
    }
  }
  for (uint32_t i = 0; i < rings; ++i)
    for (uint32_t j = 0; j < segments; ++j) {
      uint32_t j1 = (j + 1) % segments;
      uint32_t a = base + i * segments + j, b = base + i * segments + j1;
      uint32_t cc = base + (i + 1) * segments + j1, d = base + (i + 1) * segments + j;
      if (i > 0) rt_mesh_add_triangle(m, a, b, cc, mat);
      if (i + 1 < rings) rt_mesh_add_triangle(m, a, cc, d, mat);
    }
}

/* A wall in the plane x = x0 from (z0, y0) to (z1, y1) with rectangular holes
   (z, y ranges), built from the cells of the grid the holes' edges make. */
typedef struct hole {
  float z0, z1, y0, y1;
} hole;

static int cmpf(const void *a, const void *b) {
  float x = *(const float *)a, y = *(const float *)b;
  return (x > y) - (x < y);
}

static void wall_x_with_holes(rt_mesh *m, float x0, float z0, float z1, float y0, float y1,
                              const hole *holes, int nholes, uint32_t mat) {
  float zs[34], ys[34];
  int nz = 0, ny = 0;
  zs[nz++] = z0;
  zs[nz++] = z1;
  ys[ny++] = y0;
  ys[ny++] = y1;
  for (int i = 0; i < nholes && i < 16; ++i) {
    zs[nz++] = holes[i].z0;
    zs[nz++] = holes[i].z1;
    ys[ny++] = holes[i].y0;
    ys[ny++] = holes[i].y1;
  }
  qsort(zs, (size_t)nz, sizeof(float), cmpf);
  qsort(ys, (size_t)ny, sizeof(float), cmpf);
  for (int i = 0; i + 1 < nz; ++i)
    for (int j = 0; j + 1 < ny; ++j) {
      if (zs[i + 1] <= zs[i] || ys[j + 1] <= ys[j]) continue;
      float zc = 0.5f * (zs[i] + zs[i + 1]), yc = 0.5f * (ys[j] + ys[j + 1]);
      int in = 0;
      for (int h = 0; h < nholes; ++h)
        if (zc > holes[h].z0 && zc < holes[h].z1 && yc > holes[h].y0 && yc < holes[h].y1) in = 1;
      if (in) continue;
      rt_mesh_add_quad(m, v3(x0, ys[j], zs[i]), v3(x0, ys[j], zs[i + 1]), v3(x0, ys[j + 1], zs[i + 1]),
                       v3(x0, ys[j + 1], zs[i]), mat);
    }
}

/* Room x in [-4, 4], y in [0, 3], z in [-3, 3]; the window wall is x = 4. */
static void room(rt_mesh *m, const hole *holes, int nholes) {
  uint32_t wall = rt_mesh_add_material(m, "wall", v3(0.75f, 0.73f, 0.7f), v3(0, 0, 0), 1.0f);
  uint32_t floor_m = rt_mesh_add_material(m, "floor", v3(0.42f, 0.28f, 0.18f), v3(0.15f, 0.15f, 0.15f), 40.0f);
  uint32_t ceil_m = rt_mesh_add_material(m, "ceiling", v3(0.8f, 0.8f, 0.8f), v3(0, 0, 0), 1.0f);
  uint32_t wood = rt_mesh_add_material(m, "wood", v3(0.35f, 0.2f, 0.1f), v3(0, 0, 0), 1.0f);
  uint32_t metal = rt_mesh_add_material(m, "metal", v3(0.05f, 0.05f, 0.05f), v3(0.7f, 0.6f, 0.4f), 60.0f);
  uint32_t fabric = rt_mesh_add_material(m, "fabric", v3(0.2f, 0.3f, 0.5f), v3(0, 0, 0), 1.0f);
  rt_mesh_add_quad(m, v3(-4, 0, -3), v3(-4, 0, 3), v3(4, 0, 3), v3(4, 0, -3), floor_m);
  rt_mesh_add_quad(m, v3(-4, 3, -3), v3(4, 3, -3), v3(4, 3, 3), v3(-4, 3, 3), ceil_m);
  rt_mesh_add_quad(m, v3(-4, 0, -3), v3(4, 0, -3), v3(4, 3, -3), v3(-4, 3, -3), wall);
  rt_mesh_add_quad(m, v3(-4, 0, 3), v3(-4, 3, 3), v3(4, 3, 3), v3(4, 0, 3), wall);
  rt_mesh_add_quad(m, v3(-4, 0, -3), v3(-4, 3, -3), v3(-4, 3, 3), v3(-4, 0, 3), wall);
  wall_x_with_holes(m, 4.0f, -3.0f, 3.0f, 0.0f, 3.0f, holes, nholes, wall);
  /* furniture: table, cabinet, sofa, a glossy sphere */
  rt_mesh_add_box(m, v3(-0.8f, 0.7f, -1.0f), v3(0.8f, 0.78f, 0.2f), wood);
  for (int i = 0; i < 4; ++i) {
    float x = i & 1 ? 0.7f : -0.7f, z = i & 2 ? 0.1f : -0.9f;
    rt_mesh_add_box(m, v3(x - 0.04f, 0, z - 0.04f), v3(x + 0.04f, 0.7f, z + 0.04f), wood);
  }
  rt_mesh_add_box(m, v3(-3.9f, 0, -2.9f), v3(-2.6f, 1.8f, -2.3f), metal);
  rt_mesh_add_box(m, v3(-1.5f, 0, 2.0f), v3(1.5f, 0.8f, 2.9f), fabric);
  rt_mesh_add_sphere(m, v3(0.2f, 1.0f, -0.4f), 0.22f, 32, metal);
}

static void exterior(rt_mesh *m) {
  uint32_t grass = rt_mesh_add_material(m, "grass", v3(0.2f, 0.35f, 0.12f), v3(0, 0, 0), 1.0f);
  uint32_t plaster = rt_mesh_add_material(m, "plaster", v3(0.7f, 0.65f, 0.6f), v3(0, 0, 0), 1.0f);
  uint32_t roof = rt_mesh_add_material(m, "roof", v3(0.4f, 0.12f, 0.08f), v3(0, 0, 0), 1.0f);
  uint32_t hedge = rt_mesh_add_material(m, "hedge", v3(0.1f, 0.25f, 0.08f), v3(0, 0, 0), 1.0f);
  uint32_t metal = rt_mesh_add_material(m, "metal", v3(0.05f, 0.05f, 0.05f), v3(0.7f, 0.7f, 0.7f), 80.0f);
  uint32_t stone = rt_mesh_add_material(m, "stone", v3(0.5f, 0.5f, 0.48f), v3(0, 0, 0), 1.0f);
  rt_mesh_add_quad(m, v3(-200, 0, -200), v3(-200, 0, 200), v3(200, 0, 200), v3(200, 0, -200), grass);
  /* a tall house with a pergola-like roof over a terrace */
  rt_mesh_add_box(m, v3(-6, 0, -14), v3(4, 10, -8), plaster);
  rt_mesh_add_box(m, v3(-6.5f, 10, -14.5f), v3(4.5f, 10.4f, -7.5f), roof);
  rt_mesh_add_box(m, v3(-5, 2.6f, -8), v3(3, 2.8f, -4), roof);
  for (int i = 0; i < 3; ++i)
    rt_mesh_add_box(m, v3(-5 + 4.0f * (float)i, 0, -4.2f), v3(-4.8f + 4.0f * (float)i, 2.6f, -4.0f), stone);
  /* hedges and objects on the lawn */
  rt_mesh_add_box(m, v3(6, 0, -12), v3(7, 1.6f, 4), hedge);
  rt_mesh_add_box(m, v3(-10, 0, -6), v3(-9, 1.4f, 6), hedge);
  rt_mesh_add_sphere(m, v3(1.5f, 0.7f, 0.5f), 0.7f, 40, metal);
  rt_mesh_add_box(m, v3(-3, 0, -1), v3(-1.8f, 1.2f, 0.2f), stone);
  rt_mesh_add_sphere(m, v3(-3.5f, 2.2f, -2.0f), 0.5f, 24, hedge);
  rt_mesh_add_box(m, v3(-3.55f, 0, -2.05f), v3(-3.45f, 1.8f, -1.95f), stone);
}

static rt_camera cam(vec3 eye, vec3 target, float fov) {
  rt_camera c;
  c.eye = eye;
  c.target = target;
  c.up = v3(0, 1, 0);
  c.vfov_deg = fov;
  return c;
}

const char *rt_scene_preset_names(void) { return "interior,exterior,fog,blinds,plane,occluded"; }

int rt_scene_preset(const char *name, rt_scene_desc *out) {
  memset(out, 0, sizeof *out);
  rt_mesh *m = &out->mesh;
  out->sky_width = 1024;
  out->sky_height = 512;
  if (!strcmp(name, "interior")) {
    hole h[2] = {{-2.3f, -1.1f, 0.8f, 2.2f}, {0.5f, 1.7f, 0.8f, 2.2f}};
    room(m, h, 2);
    out->camera = cam(v3(-3.6f, 1.6f, 2.6f), v3(1.5f, 0.8f, -0.9f), 55.0f);
    /* the sun is behind the building: the room sees the sky (and the ground)
       through its windows, while the sun holds most of the map's energy */
    out->sun_dir = v_norm(v3(-0.7f, 0.5f, 0.35f));
  } else if (!strcmp(name, "blinds")) {
    hole h[1] = {{-2.0f, 2.0f, 0.6f, 2.6f}};
    room(m, h, 1);
    uint32_t slat = rt_mesh_add_material(m, "slat", v3(0.8f, 0.8f, 0.78f), v3(0, 0, 0), 1.0f);
    for (int i = 0; i < 14; ++i) {
      float y = 0.65f + 0.14f * (float)i;
      /* tilted louvre: a thin quad leaning outwards, both sides */
      rt_mesh_add_quad(m, v3(3.96f, y, -2.0f), v3(3.96f, y, 2.0f), v3(4.04f, y + 0.09f, 2.0f),
                       v3(4.04f, y + 0.09f, -2.0f), slat);
    }
    out->camera = cam(v3(-3.6f, 1.6f, 2.6f), v3(1.5f, 0.8f, -0.9f), 55.0f);
    out->sun_dir = v_norm(v3(0.8f, 0.45f, 0.2f));
  } else if (!strcmp(name, "exterior") || !strcmp(name, "fog")) {
    exterior(m);
    out->camera = cam(v3(2.0f, 1.7f, 9.0f), v3(-1.0f, 1.6f, -4.0f), 50.0f);
    /* afternoon sun low behind the house: the garden in front of it lies in
       its shadow, the lawn and objects to the sides are sunlit */
    out->sun_dir = v_norm(v3(-0.137f, 0.375f, -0.917f));
    if (!strcmp(name, "fog")) {
      out->fog.enabled = 1;
      out->fog.center = v3(0, 0, 0);
      out->fog.radius = 60.0f;
      out->fog.sigma_s = 0.045f;
      out->fog.sigma_a = 0.005f;
    }
  } else if (!strcmp(name, "plane")) {
    uint32_t white = rt_mesh_add_material(m, "white", v3(0.8f, 0.8f, 0.8f), v3(0, 0, 0), 1.0f);
    rt_mesh_add_quad(m, v3(-1, 0, -1), v3(-1, 0, 1), v3(1, 0, 1), v3(1, 0, -1), white);
    out->camera = cam(v3(0, 2.0f, 0.01f), v3(0, 0, 0), 40.0f);
    out->sun_dir = v_norm(v3(0.3f, 0.6f, 0.2f));
    out->sky_width = 256;
    out->sky_height = 128;
  } else if (!strcmp(name, "occluded")) {
    uint32_t white = rt_mesh_add_material(m, "white", v3(0.8f, 0.8f, 0.8f), v3(0, 0, 0), 1.0f);
    rt_mesh_add_quad(m, v3(-1, 0, -1), v3(-1, 0, 1), v3(1, 0, 1), v3(1, 0, -1), white);
    hole h[1] = {{-0.3f, 0.5f, -0.4f, 0.3f}};
    /* a roof at y = 0.6 with one opening: built as a wall in x, then swapped */
    rt_mesh tmp;
    memset(&tmp, 0, sizeof tmp);
    wall_x_with_holes(&tmp, 0.6f, -2.0f, 2.0f, -2.0f, 2.0f, h, 1, white);
    for (uint32_t t = 0; t < tmp.num_triangles; ++t) {
      uint32_t v[3];
      for (int k = 0; k < 3; ++k) {
        const float *p = tmp.positions + 3 * (size_t)tmp.indices[3 * t + k];
        v[k] = rt_mesh_add_vertex(m, v3(p[2], p[0], p[1])); /* (x,y,z) <- (z,x,y): plane y = 0.6 */
      }
      rt_mesh_add_triangle(m, v[0], v[1], v[2], white);
    }
    rt_mesh_free(&tmp);
    out->camera = cam(v3(0, 0.5f, 1.4f), v3(0, 0, 0), 60.0f);
    out->sun_dir = v_norm(v3(0.2f, 0.8f, -0.3f));
    out->sky_width = 256;
    out->sky_height = 128;
  } else {
    return -1;
  }
  return 0;
}

int rt_scene_write(const rt_scene_desc *s, const char *path) {
  char buf[4096];
  const rt_mesh *m = &s->mesh;
  const char *base = strrchr(path, '/');
  base = base ? base + 1 : path;
  snprintf(buf, sizeof buf, "%s.mtl", path);
  FILE *f = fopen(buf, "w");
  if (!f) return -1;
  for (uint32_t i = 0; i < m->num_mats; ++i) {
    const rt_material *t = &m->mats[i];
    fprintf(f, "newmtl %s\nKd %g %g %g\nKs %g %g %g\nNs %g\n\n", t->name, t->kd.x, t->kd.y, t->kd.z,
            t->ks.x, t->ks.y, t->ks.z, t->exponent);
  }
  fclose(f);
  snprintf(buf, sizeof buf, "%s.obj", path);
  f = fopen(buf, "w");
  if (!f) return -1;
  fprintf(f, "# adaptenv example scene\nmtllib %s.mtl\n", base);
  for (uint32_t i = 0; i < m->num_vertices; ++i)
    fprintf(f, "v %.6g %.6g %.6g\n", m->positions[3 * i], m->positions[3 * i + 1], m->positions[3 * i + 2]);
  uint32_t cur = UINT32_MAX;
  for (uint32_t t = 0; t < m->num_triangles; ++t) {
    if (m->materials[t] != cur) {
      cur = m->materials[t];
      fprintf(f, "usemtl %s\n", m->mats[cur].name);
    }
    fprintf(f, "f %u %u %u\n", m->indices[3 * t] + 1, m->indices[3 * t + 1] + 1, m->indices[3 * t + 2] + 1);
  }
  int bad = ferror(f);
  fclose(f);
  if (bad) return -1;
  snprintf(buf, sizeof buf, "%s.cam", path);
  f = fopen(buf, "w");
  if (!f) return -1;
  const rt_camera *c = &s->camera;
  fprintf(f, "eye %.9g %.9g %.9g\ntarget %.9g %.9g %.9g\nup %.9g %.9g %.9g\nvfov %.9g\n", c->eye.x,
          c->eye.y, c->eye.z, c->target.x, c->target.y, c->target.z, c->up.x, c->up.y, c->up.z,
          c->vfov_deg);
  fprintf(f, "sun %.9g %.9g %.9g\nsky %u %u\n", s->sun_dir.x, s->sun_dir.y, s->sun_dir.z, s->sky_width,
          s->sky_height);
  if (s->fog.enabled)
    fprintf(f, "fog %.9g %.9g %.9g %.9g %.9g %.9g\n", s->fog.center.x, s->fog.center.y, s->fog.center.z,
            s->fog.radius, s->fog.sigma_s, s->fog.sigma_a);
  bad = ferror(f);
  fclose(f);
  return bad ? -1 : 0;
}

int rt_scene_read_cam(const char *cam_path, rt_scene_desc *s) {
  FILE *f = fopen(cam_path, "r");
  if (!f) return -1;
  char key[32];
  int ok = 1;
  while (ok && fscanf(f, "%31s", key) == 1) {
    rt_camera *c = &s->camera;
    if (!strcmp(key, "eye")) ok = fscanf(f, "%f %f %f", &c->eye.x, &c->eye.y, &c->eye.z) == 3;
    else if (!strcmp(key, "target")) ok = fscanf(f, "%f %f %f", &c->target.x, &c->target.y, &c->target.z) == 3;
    else if (!strcmp(key, "up")) ok = fscanf(f, "%f %f %f", &c->up.x, &c->up.y, &c->up.z) == 3;
    else if (!strcmp(key, "vfov")) ok = fscanf(f, "%f", &c->vfov_deg) == 1;
    else if (!strcmp(key, "sun")) ok = fscanf(f, "%f %f %f", &s->sun_dir.x, &s->sun_dir.y, &s->sun_dir.z) == 3;
    else if (!strcmp(key, "sky")) ok = fscanf(f, "%u %u", &s->sky_width, &s->sky_height) == 2;
    else if (!strcmp(key, "fog")) {
      s->fog.enabled = 1;
      ok = fscanf(f, "%f %f %f %f %f %f", &s->fog.center.x, &s->fog.center.y, &s->fog.center.z,
                  &s->fog.radius, &s->fog.sigma_s, &s->fog.sigma_a) == 6;
    } else ok = 0;
  }
  fclose(f);
  return ok ? 0 : -1;
}
