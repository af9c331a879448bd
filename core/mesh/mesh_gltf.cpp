// glTF binary (.glb) writing and reading through tinygltf (Debian libtinygltf-dev, header-only
// here: this file holds its implementation, without its image codecs: images travel as their
// encoded bytes, which the callers encode and decode).
#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <functional>
#include <nlohmann/json.hpp>

#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/mesh/mesh.h"

#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wunused-variable"
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wimplicit-fallthrough"
#include <tiny_gltf.h>
#pragma GCC diagnostic pop

namespace pleno {

namespace {

constexpr const char* kRootName = "pleno_world";
// -90 degrees about x: (x, y, z) -> (x, z, -y), z-up to y-up.
const Eigen::Quaterniond kZupToYup(Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX()));

// Appends a tightly packed array to the buffer as one view + accessor; returns the accessor.
int add_array(tinygltf::Model& model, const void* data, size_t bytes, int count, int component, int type, int target) {
  tinygltf::Buffer& buf = model.buffers[0];
  const size_t offset = buf.data.size();
  buf.data.resize(offset + ((bytes + 3) & ~size_t(3)), 0);  // views stay 4-byte aligned
  std::memcpy(buf.data.data() + offset, data, bytes);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = offset;
  view.byteLength = bytes;
  view.target = target;
  model.bufferViews.push_back(view);
  tinygltf::Accessor acc;
  acc.bufferView = int(model.bufferViews.size()) - 1;
  acc.byteOffset = 0;
  acc.componentType = component;
  acc.type = type;
  acc.count = size_t(count);
  model.accessors.push_back(acc);
  return int(model.accessors.size()) - 1;
}

tinygltf::Value to_value(const nlohmann::json& j) {
  if (j.is_object()) {
    tinygltf::Value::Object o;
    for (auto it = j.begin(); it != j.end(); ++it) o[it.key()] = to_value(it.value());
    return tinygltf::Value(std::move(o));
  }
  if (j.is_array()) {
    tinygltf::Value::Array a;
    for (const auto& e : j) a.push_back(to_value(e));
    return tinygltf::Value(std::move(a));
  }
  if (j.is_boolean()) return tinygltf::Value(j.get<bool>());
  if (j.is_number_integer() || j.is_number_unsigned()) return tinygltf::Value(j.get<int>());
  if (j.is_number()) return tinygltf::Value(j.get<double>());
  if (j.is_string()) return tinygltf::Value(j.get<std::string>());
  return tinygltf::Value();
}

nlohmann::json from_value(const tinygltf::Value& v) {
  if (v.IsObject()) {
    nlohmann::json o = nlohmann::json::object();
    for (const std::string& k : v.Keys()) o[k] = from_value(v.Get(k));
    return o;
  }
  if (v.IsArray()) {
    nlohmann::json a = nlohmann::json::array();
    for (size_t i = 0; i < v.ArrayLen(); ++i) a.push_back(from_value(v.Get(int(i))));
    return a;
  }
  if (v.IsBool()) return v.Get<bool>();
  if (v.IsInt()) return v.Get<int>();
  if (v.IsNumber()) return v.GetNumberAsDouble();
  if (v.IsString()) return v.Get<std::string>();
  return nullptr;
}

// Keeps an embedded image's encoded bytes as they are (no codec is compiled in).
bool keep_image_bytes(tinygltf::Image* image, const int, std::string*, std::string*, int, int,
                      const unsigned char* bytes, int size, void*) {
  image->image.assign(bytes, bytes + size);
  image->width = image->height = -1;
  image->as_is = true;
  return true;
}

}  // namespace

void write_glb(const std::string& path, const Mesh& mesh, const GlbOptions& options) {
  validate_mesh(mesh, path);
  const int nv = int(mesh.vertex_count());
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "pleno";
  model.buffers.resize(1);
  model.scenes.resize(1);
  model.defaultScene = 0;

  int root = -1;
  if (options.z_up) {
    tinygltf::Node r;
    r.name = kRootName;
    r.rotation = {kZupToYup.x(), kZupToYup.y(), kZupToYup.z(), kZupToYup.w()};
    model.nodes.push_back(r);
    root = 0;
    model.scenes[0].nodes.push_back(root);
  }
  auto add_node = [&](tinygltf::Node n) {
    model.nodes.push_back(std::move(n));
    const int id = int(model.nodes.size()) - 1;
    if (root >= 0)
      model.nodes[size_t(root)].children.push_back(id);
    else
      model.scenes[0].nodes.push_back(id);
  };

  if (nv > 0) {
    tinygltf::Primitive prim;
    const int pos = add_array(model, mesh.positions.data(), mesh.positions.size() * 4, nv,
                              TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER);
    // glTF requires POSITION bounds.
    std::vector<double> lo(3, INFINITY), hi(3, -INFINITY);
    for (int i = 0; i < nv; ++i)
      for (int a = 0; a < 3; ++a) {
        lo[size_t(a)] = std::min(lo[size_t(a)], double(mesh.positions[size_t(i) * 3 + a]));
        hi[size_t(a)] = std::max(hi[size_t(a)], double(mesh.positions[size_t(i) * 3 + a]));
      }
    model.accessors[size_t(pos)].minValues = lo;
    model.accessors[size_t(pos)].maxValues = hi;
    prim.attributes["POSITION"] = pos;
    if (!mesh.normals.empty())
      prim.attributes["NORMAL"] =
          add_array(model, mesh.normals.data(), mesh.normals.size() * 4, nv, TINYGLTF_COMPONENT_TYPE_FLOAT,
                    TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER);
    if (!mesh.colours.empty()) {
      std::vector<float> linear(mesh.colours.size());
      for (size_t i = 0; i < linear.size(); ++i) linear[i] = srgb_to_linear(mesh.colours[i]);
      prim.attributes["COLOR_0"] = add_array(model, linear.data(), linear.size() * 4, nv, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                             TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER);
    }
    if (mesh.triangle_count() > 0) {
      prim.indices =
          add_array(model, mesh.indices.data(), mesh.indices.size() * 4, int(mesh.indices.size()),
                    TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
      prim.mode = TINYGLTF_MODE_TRIANGLES;
    } else {
      prim.mode = TINYGLTF_MODE_POINTS;
    }
    // Vertex colours only show with a material; a plain rough dielectric lets them through.
    tinygltf::Material mat;
    mat.name = "vertex_colour";
    mat.pbrMetallicRoughness.metallicFactor = 0.0;
    mat.pbrMetallicRoughness.roughnessFactor = 1.0;
    mat.doubleSided = mesh.triangle_count() == 0;
    const GlbMaterial& gm = options.material;
    if (!gm.uvs.empty() || !gm.images.empty()) {
      mat.name = "textured";
      if (!gm.uvs.empty()) {
        if (gm.uvs.size() != size_t(nv) * 2) throw_error(path, "TEXCOORD_0", "expected 2 texture coordinates per vertex");
        prim.attributes["TEXCOORD_0"] = add_array(model, gm.uvs.data(), gm.uvs.size() * 4, nv,
                                                  TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2,
                                                  TINYGLTF_TARGET_ARRAY_BUFFER);
      }
      tinygltf::Sampler sampler;
      const int filter = gm.nearest_filter ? TINYGLTF_TEXTURE_FILTER_NEAREST : TINYGLTF_TEXTURE_FILTER_LINEAR;
      sampler.magFilter = filter;
      sampler.minFilter = filter;
      sampler.wrapS = sampler.wrapT = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
      model.samplers.push_back(sampler);
      for (size_t i = 0; i < gm.images.size(); ++i) {
        const GlbImage& gi = gm.images[i];
        if (gi.bytes.empty()) throw_error(path, "image " + gi.name, "an embedded image has no bytes");
        tinygltf::BufferView view;
        view.buffer = 0;
        view.byteOffset = model.buffers[0].data.size();
        view.byteLength = gi.bytes.size();
        model.buffers[0].data.insert(model.buffers[0].data.end(), gi.bytes.begin(), gi.bytes.end());
        model.buffers[0].data.resize((model.buffers[0].data.size() + 3) & ~size_t(3), 0);
        model.bufferViews.push_back(view);
        tinygltf::Image img;
        img.name = gi.name;
        img.mimeType = gi.mime_type;
        img.bufferView = int(model.bufferViews.size()) - 1;
        model.images.push_back(img);
        tinygltf::Texture tex;
        tex.source = int(i);
        tex.sampler = 0;
        tex.name = gi.name;
        model.textures.push_back(tex);
      }
      if (gm.base_colour >= 0) {
        if (size_t(gm.base_colour) >= gm.images.size()) throw_error(path, "baseColorTexture", "image index out of range");
        mat.pbrMetallicRoughness.baseColorTexture.index = gm.base_colour;
        mat.pbrMetallicRoughness.baseColorTexture.texCoord = 0;
      }
      if (gm.unlit) {
        mat.extensions["KHR_materials_unlit"] = tinygltf::Value(tinygltf::Value::Object());
        model.extensionsUsed.push_back("KHR_materials_unlit");
      }
      if (!gm.extension_name.empty()) {
        nlohmann::json ext = nlohmann::json::parse(gm.extension_json, nullptr, false);
        if (!ext.is_object()) throw_error(path, gm.extension_name, "the extension must be a JSON object");
        mat.extensions[gm.extension_name] = to_value(ext);
        model.extensionsUsed.push_back(gm.extension_name);
      }
    }
    model.materials.push_back(mat);
    prim.material = 0;
    tinygltf::Mesh m;
    m.name = mesh.triangle_count() > 0 ? "mesh" : "points";
    m.primitives.push_back(prim);
    model.meshes.push_back(m);
    tinygltf::Node n;
    n.name = m.name;
    n.mesh = 0;
    add_node(n);
  }

  for (size_t c = 0; c < options.cameras.size(); ++c) {
    const GltfCamera& gc = options.cameras[c];
    tinygltf::Camera cam;
    cam.type = "perspective";
    cam.name = gc.name;
    cam.perspective.yfov = gc.yfov;
    cam.perspective.aspectRatio = gc.aspect;
    cam.perspective.znear = gc.znear;
    if (!(gc.znear > 0) || !(gc.zfar > gc.znear) || !(gc.yfov > 0) || !(gc.aspect > 0))
      throw_error(path, "camera " + gc.name, "expected yfov > 0, aspect > 0 and 0 < znear < zfar");
    cam.perspective.zfar = gc.zfar;
    model.cameras.push_back(cam);
    tinygltf::Node n;
    n.name = gc.name.empty() ? "camera_" + std::to_string(c) : gc.name;
    n.camera = int(model.cameras.size()) - 1;
    // Orthonormalise: dataset rotations are only float-exact.
    const Eigen::Quaterniond q(Eigen::Matrix3d(gc.c2w.leftCols<3>()));
    const Eigen::Quaterniond qn = q.normalized();
    n.rotation = {qn.x(), qn.y(), qn.z(), qn.w()};
    n.translation = {gc.c2w(0, 3), gc.c2w(1, 3), gc.c2w(2, 3)};
    add_node(n);
  }

  ensure_parent_dir(path);
  const std::string tmp = temp_path_for(path);
  tinygltf::TinyGLTF io;
  if (!io.WriteGltfSceneToFile(&model, tmp, true, true, false, true)) {
    std::remove(tmp.c_str());
    throw_error(path, "", "cannot write the glTF binary file");
  }
  commit_temp_file(tmp, path);
}

namespace {

// Reads accessor `index` as floats (normalised integers mapped to [0, 1]); `comps` per element.
std::vector<float> read_floats(const tinygltf::Model& model, int index, int comps, const std::string& path,
                               const std::string& what) {
  if (index < 0 || size_t(index) >= model.accessors.size()) throw_error(path, what, "accessor out of range");
  const tinygltf::Accessor& acc = model.accessors[size_t(index)];
  if (tinygltf::GetNumComponentsInType(uint32_t(acc.type)) != comps)
    throw_error(path, what, "expected " + std::to_string(comps) + " components");
  if (acc.bufferView < 0 || size_t(acc.bufferView) >= model.bufferViews.size())
    throw_error(path, what, "buffer view out of range");
  const tinygltf::BufferView& view = model.bufferViews[size_t(acc.bufferView)];
  const tinygltf::Buffer& buf = model.buffers.at(size_t(view.buffer));
  const int csize = tinygltf::GetComponentSizeInBytes(uint32_t(acc.componentType));
  if (csize <= 0) throw_error(path, what, "bad component type");
  const size_t stride = view.byteStride ? view.byteStride : size_t(csize) * size_t(comps);
  const size_t begin = view.byteOffset + acc.byteOffset;
  if (acc.count > 0 && begin + stride * (acc.count - 1) + size_t(csize) * size_t(comps) > buf.data.size())
    throw_error(path, what, "accessor runs past the end of its buffer");
  std::vector<float> out(acc.count * size_t(comps));
  for (size_t i = 0; i < acc.count; ++i)
    for (int c = 0; c < comps; ++c) {
      const unsigned char* p = buf.data.data() + begin + stride * i + size_t(csize) * size_t(c);
      float v = 0;
      switch (acc.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT:
          std::memcpy(&v, p, 4);
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          v = p[0] / (acc.normalized ? 255.0f : 1.0f);
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t s;
          std::memcpy(&s, p, 2);
          v = s / (acc.normalized ? 65535.0f : 1.0f);
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
          uint32_t u;
          std::memcpy(&u, p, 4);
          v = float(u);
          break;
        }
        default:
          throw_error(path, what, "unsupported component type " + std::to_string(acc.componentType));
      }
      out[i * size_t(comps) + size_t(c)] = v;
    }
  return out;
}

std::vector<uint32_t> read_indices(const tinygltf::Model& model, int index, const std::string& path) {
  const tinygltf::Accessor& acc = model.accessors.at(size_t(index));
  if (acc.bufferView < 0 || size_t(acc.bufferView) >= model.bufferViews.size())
    throw_error(path, "indices", "buffer view out of range");
  const tinygltf::BufferView& view = model.bufferViews[size_t(acc.bufferView)];
  const tinygltf::Buffer& buf = model.buffers.at(size_t(view.buffer));
  const int csize = tinygltf::GetComponentSizeInBytes(uint32_t(acc.componentType));
  const size_t stride = view.byteStride ? view.byteStride : size_t(csize);
  const size_t begin = view.byteOffset + acc.byteOffset;
  if (acc.count > 0 && begin + stride * (acc.count - 1) + size_t(csize) > buf.data.size())
    throw_error(path, "indices", "accessor runs past the end of its buffer");
  std::vector<uint32_t> out(acc.count);
  for (size_t i = 0; i < acc.count; ++i) {
    const unsigned char* p = buf.data.data() + begin + stride * i;
    switch (acc.componentType) {
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
        out[i] = p[0];
        break;
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t s;
        std::memcpy(&s, p, 2);
        out[i] = s;
        break;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
        std::memcpy(&out[i], p, 4);
        break;
      default:
        throw_error(path, "indices", "unsupported component type " + std::to_string(acc.componentType));
    }
  }
  return out;
}

Eigen::Isometry3d node_transform(const tinygltf::Node& n) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  if (n.matrix.size() == 16) {
    Eigen::Matrix4d m;
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) m(r, c) = n.matrix[size_t(c * 4 + r)];  // column-major
    t.matrix() = m;
    return t;
  }
  if (n.translation.size() == 3)
    t.translation() = Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
  if (n.rotation.size() == 4)
    t.linear() =
        Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]).normalized().toRotationMatrix();
  return t;
}

}  // namespace

GlbContents read_glb(const std::string& path, const std::string& extension_name) {
  tinygltf::Model model;
  tinygltf::TinyGLTF io;
  io.SetImageLoader(keep_image_bytes, nullptr);
  std::string err, warn;
  if (!io.LoadBinaryFromFile(&model, &err, &warn, path))
    throw_error(path, "", "cannot read as glTF binary: " + (err.empty() ? std::string("unknown error") : err));
  GlbContents out;
  if (!model.meshes.empty() && !model.meshes[0].primitives.empty()) {
    const tinygltf::Primitive& prim = model.meshes[0].primitives[0];
    auto attr = [&](const char* name) {
      auto it = prim.attributes.find(name);
      return it == prim.attributes.end() ? -1 : it->second;
    };
    if (attr("POSITION") < 0) throw_error(path, "POSITION", "the first mesh primitive has no positions");
    out.mesh.positions = read_floats(model, attr("POSITION"), 3, path, "POSITION");
    if (attr("NORMAL") >= 0) out.mesh.normals = read_floats(model, attr("NORMAL"), 3, path, "NORMAL");
    if (attr("COLOR_0") >= 0) {
      const int idx = attr("COLOR_0");
      const int comps = tinygltf::GetNumComponentsInType(uint32_t(model.accessors.at(size_t(idx)).type));
      std::vector<float> c = read_floats(model, idx, comps, path, "COLOR_0");
      out.mesh.colours.resize(size_t(out.mesh.vertex_count()) * 3);
      for (size_t i = 0; i < size_t(out.mesh.vertex_count()); ++i)
        for (int a = 0; a < 3; ++a)
          out.mesh.colours[i * 3 + size_t(a)] = linear_to_srgb(c.at(i * size_t(comps) + size_t(a)));
    }
    if (prim.indices >= 0) out.mesh.indices = read_indices(model, prim.indices, path);
    validate_mesh(out.mesh, path);
    GlbMaterial& gm = out.material;
    if (attr("TEXCOORD_0") >= 0) {
      gm.uvs = read_floats(model, attr("TEXCOORD_0"), 2, path, "TEXCOORD_0");
      if (gm.uvs.size() != size_t(out.mesh.vertex_count()) * 2)
        throw_error(path, "TEXCOORD_0", "expected one texture coordinate per vertex");
    }
    for (const tinygltf::Image& img : model.images) {
      GlbImage gi;
      gi.name = img.name;
      gi.mime_type = img.mimeType;
      gi.bytes = img.image;
      gm.images.push_back(std::move(gi));
    }
    // Texture index -> image index.
    auto image_of = [&](int texture) {
      if (texture < 0 || size_t(texture) >= model.textures.size()) return -1;
      const int src = model.textures[size_t(texture)].source;
      return src >= 0 && size_t(src) < model.images.size() ? src : -1;
    };
    if (prim.material >= 0 && size_t(prim.material) < model.materials.size()) {
      const tinygltf::Material& mat = model.materials[size_t(prim.material)];
      gm.base_colour = image_of(mat.pbrMetallicRoughness.baseColorTexture.index);
      gm.unlit = mat.extensions.count("KHR_materials_unlit") > 0;
      if (!extension_name.empty()) {
        auto it = mat.extensions.find(extension_name);
        if (it != mat.extensions.end()) {
          gm.extension_name = extension_name;
          gm.extension_json = from_value(it->second).dump();
        }
      }
      if (gm.base_colour >= 0) {
        const int tex = mat.pbrMetallicRoughness.baseColorTexture.index;
        const int smp = model.textures[size_t(tex)].sampler;
        if (smp >= 0 && size_t(smp) < model.samplers.size())
          gm.nearest_filter = model.samplers[size_t(smp)].magFilter == TINYGLTF_TEXTURE_FILTER_NEAREST;
      }
    }
  }
  // Cameras anywhere in the default scene; Pleno world = the frame under the root rotation node.
  Eigen::Isometry3d world_from_gltf = Eigen::Isometry3d::Identity();
  std::function<void(int, const Eigen::Isometry3d&, int)> visit = [&](int id, const Eigen::Isometry3d& parent,
                                                                      int depth) {
    if (id < 0 || size_t(id) >= model.nodes.size() || depth > 64) throw_error(path, "nodes", "bad node hierarchy");
    const tinygltf::Node& n = model.nodes[size_t(id)];
    Eigen::Isometry3d t = parent * node_transform(n);
    if (depth == 0 && n.name == kRootName) {
      out.z_up = true;
      world_from_gltf = node_transform(n).inverse();
    }
    if (n.camera >= 0 && size_t(n.camera) < model.cameras.size()) {
      const tinygltf::Camera& c = model.cameras[size_t(n.camera)];
      GltfCamera gc;
      gc.name = n.name;
      const Eigen::Isometry3d w = world_from_gltf * t;
      gc.c2w = w.matrix().topRows<3>();
      gc.yfov = c.perspective.yfov;
      gc.aspect = c.perspective.aspectRatio;
      gc.znear = c.perspective.znear;
      gc.zfar = c.perspective.zfar;
      out.cameras.push_back(gc);
    }
    for (int ch : n.children) visit(ch, t, depth + 1);
  };
  const int scene = model.defaultScene >= 0 ? model.defaultScene : 0;
  if (size_t(scene) < model.scenes.size())
    for (int id : model.scenes[size_t(scene)].nodes) visit(id, Eigen::Isometry3d::Identity(), 0);
  return out;
}

}  // namespace pleno
