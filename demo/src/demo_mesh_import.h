/* Meshes from files (OBJ, glTF 2.0 .gltf/.glb, PLY and whatever else
 * assimp reads) as demo_mesh: triangulated, node transforms applied, UVs in
 * btf_vk's convention (v = 0 is the image's top row), tangents that follow
 * the MikkTSpace convention btf_vk_vertex documents (the file's own when it
 * has them, generated otherwise). Part of btf_demo_support; used by
 * btf-demo --mesh, btf-view and the tests. */
#ifndef BTF_DEMO_MESH_IMPORT_H
#define BTF_DEMO_MESH_IMPORT_H

#include "demo_gpu.h"

#include <stddef.h>

typedef struct demo_mesh_import_info {
    float uv_scale[2]; /* multiplies the file's UVs; 0,0 means 1,1 */
    int normalise;     /* 1: centre the mesh and scale it uniformly into the unit sphere */
} demo_mesh_import_info;

/* 0 on success; otherwise 1 with a message in err that names the file and what is wrong
 * (missing, unreadable/truncated, no triangles, no UVs, ...). out is a demo_mesh
 * (demo/src/demo_gpu.h) freed by demo_mesh_free. */
int demo_mesh_import(const char *path, const demo_mesh_import_info *info, demo_mesh *out, char *err,
                     size_t err_size);

/* btfkit's own default mesh, the cushion (tests/data/meshes/cushion.gltf):
 * the build tree's copy (BTF_DEMO_MESH_DIR) when it exists, else the
 * installed one (BTF_DEMO_MESH_INSTALL_DIR, share/btfkit/meshes). Both are
 * compile definitions of btf_demo_support. */
const char *demo_mesh_default_path(void);

/* Replaces the tangents of mesh (positions, normals and UVs given) by ones
 * generated in the MikkTSpace convention of btf_vk_vertex: per triangle the
 * direction of +u, accumulated per vertex (weighted by the corner angle),
 * Gram-Schmidt against the normal; w = +1 where w * (normal x tangent)
 * points towards decreasing v, -1 on mirrored UV islands. A vertex shared by
 * mirrored and unmirrored triangles is split in two so the two are never
 * averaged together (n_vertices may grow). 0 on success, 1 when out of
 * memory or the split would exceed 32-bit indices. */
int demo_mesh_generate_tangents(demo_mesh *mesh);

#endif
