// OBJ/MTL loading through Debian's tinyobjloader, behind a C interface.
#include <tiny_obj_loader.h>

#include <cstdio>
#include <string>
#include <vector>

#include "scene.h"

extern "C" int rt_load_obj(const char *path, rt_mesh *mesh, char *err, size_t err_size) {
  tinyobj::ObjReaderConfig config;
  config.triangulate = true;
  config.vertex_color = false;
  std::string p(path);
  size_t slash = p.find_last_of('/');
  config.mtl_search_path = slash == std::string::npos ? std::string("./") : p.substr(0, slash + 1);
  tinyobj::ObjReader reader;
  if (!reader.ParseFromFile(p, config)) {
    std::snprintf(err, err_size, "%s: %s", path, reader.Error().c_str());
    return -1;
  }
  const tinyobj::attrib_t &attrib = reader.GetAttrib();
  const std::vector<tinyobj::material_t> &mats = reader.GetMaterials();
  uint32_t mat_base = mesh->num_mats;
  for (const tinyobj::material_t &m : mats) {
    vec3 kd = v3(m.diffuse[0], m.diffuse[1], m.diffuse[2]);
    vec3 ks = v3(m.specular[0], m.specular[1], m.specular[2]);
    rt_mesh_add_material(mesh, m.name.c_str(), kd, ks, m.shininess > 1.0f ? m.shininess : 1.0f);
  }
  uint32_t default_mat = UINT32_MAX;
  uint32_t vbase = mesh->num_vertices;
  size_t nv = attrib.vertices.size() / 3;
  for (size_t i = 0; i < nv; ++i)
    rt_mesh_add_vertex(mesh, v3(attrib.vertices[3 * i], attrib.vertices[3 * i + 1], attrib.vertices[3 * i + 2]));
  for (const tinyobj::shape_t &s : reader.GetShapes()) {
    const tinyobj::mesh_t &m = s.mesh;
    for (size_t f = 0; f < m.num_face_vertices.size(); ++f) {
      if (m.num_face_vertices[f] != 3) continue;
      int mid = f < m.material_ids.size() ? m.material_ids[f] : -1;
      uint32_t mat;
      if (mid >= 0 && (size_t)mid < mats.size()) {
        mat = mat_base + (uint32_t)mid;
      } else {
        if (default_mat == UINT32_MAX)
          default_mat = rt_mesh_add_material(mesh, "default", v3(0.7f, 0.7f, 0.7f), v3(0, 0, 0), 1.0f);
        mat = default_mat;
      }
      rt_mesh_add_triangle(mesh, vbase + (uint32_t)m.indices[3 * f].vertex_index,
                           vbase + (uint32_t)m.indices[3 * f + 1].vertex_index,
                           vbase + (uint32_t)m.indices[3 * f + 2].vertex_index, mat);
    }
  }
  if (mesh->num_triangles == 0) {
    std::snprintf(err, err_size, "%s: no triangles", path);
    return -1;
  }
  return 0;
}
