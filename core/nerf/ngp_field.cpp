// The "ngp" field (instant-ngp's NeRF recipe, docs/ARCHITECTURE.md section 6):
//   features = hash_grid(pos)                      [n, L*F]
//   h        = density_mlp(features)               [n, 16], sigma = trunc_exp(h[:, 0])
//   rgb      = colour_mlp(concat(h, sh(dir)))      [n, 3], sigmoid
// With "view_dependent": false the SH part is left out and the colour net sees h alone.
// With "appearance_embedding": {"dim": D > 0, "n_images": N} (nerfacto's per-image appearance
// embedding) the colour net also sees a learned D-vector of the sample's training image
// (SampleConditioning::image), appended after sh(dir); samples without an image (novel views,
// renders, evaluation) get the mean of the N embeddings. The table [N, D] follows the colour
// net's parameters, so with D = 0 the layout and every output are exactly those of the field
// without it.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/util/error.h"
#include "core/nerf/field.h"
#include "core/nn/mlp.h"
#include "core/util/thread_pool.h"
#include "core/util/uninit_vector.h"
#include "core/render/volume_renderer.h"

namespace pleno {
namespace {

struct NgpContext : FieldContext {
  // Written completely by forward before they are read (no zero fill).
  UninitVector<float> features, h, sh, colour_in;
  std::unique_ptr<ModuleContext> grid_ctx, density_ctx, sh_ctx, colour_ctx;
  std::vector<int32_t> image;  // appearance embedding: each sample's image (empty: the mean embedding)
};

class NgpField final : public Field {
 public:
  explicit NgpField(const nlohmann::json& cfg) {
    m_config = ngp_default_config();
    for (auto it = cfg.begin(); it != cfg.end(); ++it) m_config[it.key()] = it.value();
    m_view_dependent = m_config.value("view_dependent", true);
    m_grid = make_module(m_config["grid"]);
    if (m_grid->n_inputs() != 3) throw Error(error_text("", "grid", "expected a 3D encoding"));
    nlohmann::json dcfg = m_config["density_mlp"];
    dcfg["type"] = "mlp";
    dcfg["n_input_dims"] = m_grid->n_outputs();
    m_density = make_module(dcfg);
    m_geo = m_density->n_outputs();
    if (m_view_dependent) {
      m_sh = make_module(m_config["direction_encoding"]);
      if (m_sh->n_inputs() != 3) throw Error(error_text("", "direction_encoding", "expected 3 inputs"));
    }
    const nlohmann::json& app = m_config["appearance_embedding"];
    if (!app.is_object()) throw Error(error_text("", "appearance_embedding", "expected {\"dim\": D, \"n_images\": N}"));
    m_app_dim = app.value("dim", 0);
    m_app_images = app.value("n_images", 0);
    if (m_app_dim < 0 || m_app_dim > 256)
      throw Error(error_text("", "appearance_embedding.dim", "expected an integer in [0, 256], got " + std::to_string(m_app_dim)));
    if (m_app_dim > 0 && m_app_images < 1)
      throw Error(error_text("", "appearance_embedding.n_images", "expected at least 1 training image, got " +
                                                                     std::to_string(m_app_images)));
    if (m_app_dim == 0) m_app_images = 0;
    m_config["appearance_embedding"] = {{"dim", m_app_dim}, {"n_images", m_app_images}};
    nlohmann::json ccfg = m_config["colour_mlp"];
    ccfg["type"] = "mlp";
    ccfg["n_input_dims"] = m_geo + (m_sh ? m_sh->n_outputs() : 0) + m_app_dim;
    ccfg["n_output_dims"] = 3;
    m_colour = make_module(ccfg);
    m_config["grid"] = m_grid->config();
    m_config["density_mlp"] = m_density->config();
    m_config["colour_mlp"] = m_colour->config();
    if (m_sh) m_config["direction_encoding"] = m_sh->config();
    m_off_density = m_grid->n_params();
    m_off_colour = m_off_density + m_density->n_params();
    m_off_app = m_off_colour + m_colour->n_params();
    m_n_params = m_off_app + size_t(m_app_images) * size_t(m_app_dim);
  }

  nlohmann::json config() const override { return m_config; }
  size_t n_params() const override { return m_n_params; }
  bool view_dependent() const override { return m_view_dependent; }
  FieldConditioning conditioning() const override { return {m_app_images, m_app_dim}; }

  std::vector<ParamGroup> param_groups() const override {
    std::vector<ParamGroup> out;
    append_param_groups(&out, m_grid->param_groups(), 0, "grid");
    append_param_groups(&out, m_density->param_groups(), m_off_density, "density_mlp");
    append_param_groups(&out, m_colour->param_groups(), m_off_colour, "colour_mlp");
    // Every image's row gets a gradient in most steps; no weight decay (it would pull the
    // embeddings, and so the mean that novel views use, towards zero for no reason).
    if (m_app_dim > 0) out.push_back(ParamGroup{m_off_app, m_n_params - m_off_app, false, false, "appearance_embedding"});
    return out;
  }

  void init_params(float* params, uint64_t seed) const override {
    m_grid->init_params(params, seed);
    m_density->init_params(params + m_off_density, seed + 1);
    m_colour->init_params(params + m_off_colour, seed + 2);
    // Zero: every image starts at the mean, and the field at the start is the field without
    // the embedding (its columns of the colour net's first layer see zeros).
    std::fill(params + m_off_app, params + m_n_params, 0.0f);
  }

  std::unique_ptr<FieldContext> forward(const float* pos, const float* dir, int64_t n, const float* params,
                                        float* sigma, float* rgb, bool need_context) const override {
    if (!need_context && n > kInferenceChunk) {
      // Renders: in chunks, so the intermediate buffers (96 floats a point) stay a few MB and
      // are reused instead of being mapped, faulted in and zeroed for every batch. Measured in
      // the viewer, whose render thread allocates from a thread arena where buffers above 64 MB
      // are always fresh mappings: memset and page faults were 37% of its time.
      NgpContext scratch;
      for (int64_t b = 0; b < n; b += kInferenceChunk)
        forward_into(&scratch, pos + 3 * b, dir + 3 * b, std::min(kInferenceChunk, n - b), params, sigma + b,
                     rgb + 3 * b, false);
      return nullptr;
    }
    auto ctx = std::make_unique<NgpContext>();
    forward_into(ctx.get(), pos, dir, n, params, sigma, rgb, need_context);
    if (!need_context) return nullptr;
    return ctx;
  }

  int encoding_width() const override { return m_grid->n_outputs(); }

  std::unique_ptr<FieldContext> forward_encoded(const float* encoding, const int64_t* rows, const float* pos,
                                                const float* dir, const SampleConditioning* cond, int64_t n,
                                                const float* params, float* sigma, float* rgb,
                                                bool need_context) const override {
    const int32_t* image = m_app_dim > 0 && cond ? cond->image : nullptr;
    if (!encoding && !image) return forward(pos, dir, n, params, sigma, rgb, need_context);
    auto ctx = std::make_unique<NgpContext>();
    forward_into(ctx.get(), pos, dir, n, params, sigma, rgb, need_context, encoding, rows, image);
    if (!need_context) return nullptr;
    return ctx;
  }

  // features: the hash-grid features of pos (density_encoded), point i's in row rows[i] (row i
  // when rows is null), or null to compute them. image: each point's training image (the
  // appearance embedding's row), or null for the mean embedding.
  void forward_into(NgpContext* ctx, const float* pos, const float* dir, int64_t n, const float* params, float* sigma,
                    float* rgb, bool need_context, const float* features = nullptr,
                    const int64_t* rows = nullptr, const int32_t* image = nullptr) const {
    const int nf = m_grid->n_outputs();
    ctx->features.resize(size_t(n) * nf);
    ctx->h.resize(size_t(n) * m_geo);
    if (features) {
      // The hash grid keeps no context of its own (its backward recomputes the corners from pos).
      float* dst = ctx->features.data();
      ThreadPool::global().parallel_for(n, [&](int64_t b, int64_t e, int) {
        for (int64_t i = b; i < e; ++i)
          std::memcpy(dst + size_t(i) * nf, features + size_t(rows ? rows[i] : i) * nf, sizeof(float) * size_t(nf));
      }, 1024);
      ctx->grid_ctx = need_context ? std::make_unique<ModuleContext>() : nullptr;
    } else {
      ctx->grid_ctx = m_grid->forward(pos, n, params, ctx->features.data(), need_context);
    }
    ctx->density_ctx =
        m_density->forward(ctx->features.data(), n, params + m_off_density, ctx->h.data(), need_context);
    const int nc = m_colour->n_inputs();
    ctx->colour_in.resize(size_t(n) * nc);
    if (m_sh) {
      const int ns = m_sh->n_outputs();
      ctx->sh.resize(size_t(n) * ns);
      // The SH encoding takes unit directions as they are (core/nn/spherical_harmonics.h).
      ctx->sh_ctx = m_sh->forward(dir, n, nullptr, ctx->sh.data(), need_context);
    }
    // The appearance embedding of each point: its image's row of the table, or their mean.
    const float* table = params + m_off_app;
    std::vector<float> mean;
    if (m_app_dim > 0) {
      if (image) {
        for (int64_t i = 0; i < n; ++i)
          if (image[i] < 0 || image[i] >= m_app_images)
            throw Error(error_text("", "appearance_embedding", "sample image index " + std::to_string(image[i]) +
                                                                   " outside [0, " + std::to_string(m_app_images) + ")"));
        if (need_context) ctx->image.assign(image, image + n);
      } else {
        mean = mean_embedding(table);
        ctx->image.clear();
      }
    }
    ThreadPool::global().parallel_for(n, [&](int64_t b, int64_t e, int) {
      const int ns = m_sh ? m_sh->n_outputs() : 0;
      for (int64_t i = b; i < e; ++i) {
        sigma[i] = density_activation(ctx->h[size_t(i) * m_geo]);
        float* ci = &ctx->colour_in[size_t(i) * nc];
        std::memcpy(ci, &ctx->h[size_t(i) * m_geo], sizeof(float) * m_geo);
        if (ns) std::memcpy(ci + m_geo, &ctx->sh[size_t(i) * ns], sizeof(float) * ns);
        if (m_app_dim > 0)
          std::memcpy(ci + m_geo + ns, image ? table + size_t(image[i]) * m_app_dim : mean.data(),
                      sizeof(float) * m_app_dim);
      }
    }, 256);
    ctx->colour_ctx = m_colour->forward(ctx->colour_in.data(), n, params + m_off_colour, rgb, need_context);
  }

  void backward(const FieldContext* base, const float* pos, const float* dir, int64_t n, const float* params,
                const float* d_sigma, const float* d_rgb, float* d_params) const override {
    const auto* ctx = static_cast<const NgpContext*>(base);
    const int nc = m_colour->n_inputs();
    UninitVector<float> d_cin(size_t(n) * nc);  // backward writes every d_x
    m_colour->backward(ctx->colour_ctx.get(), ctx->colour_in.data(), n, params + m_off_colour, d_rgb,
                       d_params + m_off_colour, d_cin.data());
    UninitVector<float> d_h(size_t(n) * m_geo);
    ThreadPool::global().parallel_for(n, [&](int64_t b, int64_t e, int) {
      for (int64_t i = b; i < e; ++i) {
        std::memcpy(&d_h[size_t(i) * m_geo], &d_cin[size_t(i) * nc], sizeof(float) * m_geo);
        d_h[size_t(i) * m_geo] += d_sigma[i] * density_activation_grad(ctx->h[size_t(i) * m_geo]);
      }
    }, 256);
    if (m_app_dim > 0) accumulate_embedding_grad(ctx, d_cin.data(), n, d_params + m_off_app);
    UninitVector<float> d_features(size_t(n) * m_grid->n_outputs());
    m_density->backward(ctx->density_ctx.get(), ctx->features.data(), n, params + m_off_density, d_h.data(),
                        d_params + m_off_density, d_features.data());
    m_grid->backward(ctx->grid_ctx.get(), pos, n, params, d_features.data(), d_params, nullptr);
  }

  void density(const float* pos, int64_t n, const float* params, float* sigma) const override {
    density_encoded(pos, n, params, sigma, nullptr);
  }

  void density_encoded(const float* pos, int64_t n, const float* params, float* sigma,
                       float* encoding) const override {
    // In chunks, as forward: the grid update asks for all 128^3 cells at once.
    const int nf = m_grid->n_outputs();
    const int64_t chunk = std::min(n, kInferenceChunk);
    UninitVector<float> scratch(encoding ? 0 : size_t(chunk) * nf), h(size_t(chunk) * m_geo);
    for (int64_t b = 0; b < n; b += chunk) {
      const int64_t m = std::min(chunk, n - b);
      float* features = encoding ? encoding + size_t(b) * nf : scratch.data();
      m_grid->forward(pos + 3 * b, m, params, features, false);
      m_density->forward(features, m, params + m_off_density, h.data(), false);
      for (int64_t i = 0; i < m; ++i) sigma[b + i] = density_activation(h[size_t(i) * m_geo]);
    }
  }

  void forward_reference(const double* pos, const double* dir, const SampleConditioning* cond, int64_t n,
                         const double* params, double* sigma, double* rgb) const override {
    std::vector<double> features(size_t(n) * m_grid->n_outputs()), h(size_t(n) * m_geo);
    m_grid->forward_reference(pos, n, params, features.data());
    m_density->forward_reference(features.data(), n, params + m_off_density, h.data());
    const int nc = m_colour->n_inputs(), ns = m_sh ? m_sh->n_outputs() : 0;
    std::vector<double> sh(size_t(n) * ns), colour_in(size_t(n) * nc);
    if (m_sh) m_sh->forward_reference(dir, n, nullptr, sh.data());
    const double* table = params + m_off_app;
    const int32_t* image = cond ? cond->image : nullptr;
    std::vector<double> mean(size_t(m_app_dim), 0.0);
    for (int k = 0; k < m_app_images; ++k)
      for (int c = 0; c < m_app_dim; ++c) mean[size_t(c)] += table[size_t(k) * m_app_dim + c] / m_app_images;
    for (int64_t i = 0; i < n; ++i) {
      sigma[i] = std::min(std::exp(h[size_t(i) * m_geo]), double(std::numeric_limits<float>::max()));
      std::copy_n(&h[size_t(i) * m_geo], m_geo, &colour_in[size_t(i) * nc]);
      std::copy_n(sh.data() + size_t(i) * ns, ns, &colour_in[size_t(i) * nc + m_geo]);
      std::copy_n(image ? table + size_t(image[i]) * m_app_dim : mean.data(), m_app_dim,
                  &colour_in[size_t(i) * nc + m_geo + ns]);
    }
    m_colour->forward_reference(colour_in.data(), n, params + m_off_colour, rgb);
  }

 private:
  // The mean of the table's rows: the embedding of a view that is not a training image.
  std::vector<float> mean_embedding(const float* table) const {
    std::vector<double> sum(size_t(m_app_dim), 0.0);
    for (int k = 0; k < m_app_images; ++k)
      for (int c = 0; c < m_app_dim; ++c) sum[size_t(c)] += table[size_t(k) * m_app_dim + c];
    std::vector<float> mean(static_cast<size_t>(m_app_dim));
    for (int c = 0; c < m_app_dim; ++c) mean[size_t(c)] = float(sum[size_t(c)] / m_app_images);
    return mean;
  }

  // ADDS the table's gradient from the colour net's input gradient d_cin [n, nc] (the
  // embedding's columns are its last m_app_dim). Sums in fixed blocks of points, then over the
  // blocks in order: deterministic whatever the thread count, and no two threads share a row.
  void accumulate_embedding_grad(const NgpContext* ctx, const float* d_cin, int64_t n, float* d_table) const {
    const int nc = m_colour->n_inputs(), c0 = nc - m_app_dim;
    const size_t table = size_t(m_app_images) * size_t(m_app_dim);
    constexpr int64_t kBlock = 4096;
    const int64_t n_blocks = (n + kBlock - 1) / kBlock;
    const bool per_image = !ctx->image.empty();
    std::vector<double> partial(size_t(n_blocks) * (per_image ? table : size_t(m_app_dim)), 0.0);
    ThreadPool::global().parallel_for(n_blocks, [&](int64_t b, int64_t e, int) {
      for (int64_t blk = b; blk < e; ++blk) {
        double* acc = partial.data() + size_t(blk) * (per_image ? table : size_t(m_app_dim));
        for (int64_t i = blk * kBlock; i < std::min(n, (blk + 1) * kBlock); ++i) {
          double* row = per_image ? acc + size_t(ctx->image[size_t(i)]) * m_app_dim : acc;
          const float* g = d_cin + size_t(i) * nc + c0;
          for (int c = 0; c < m_app_dim; ++c) row[c] += g[c];
        }
      }
    }, 1);
    if (per_image) {
      for (int64_t blk = 0; blk < n_blocks; ++blk)
        for (size_t k = 0; k < table; ++k) d_table[k] += float(partial[size_t(blk) * table + k]);
    } else {
      // The mean embedding: each row gets 1 / N of the mean's gradient.
      for (int c = 0; c < m_app_dim; ++c) {
        double g = 0;
        for (int64_t blk = 0; blk < n_blocks; ++blk) g += partial[size_t(blk) * m_app_dim + c];
        for (int k = 0; k < m_app_images; ++k) d_table[size_t(k) * m_app_dim + c] += float(g / m_app_images);
      }
    }
  }

  static constexpr int64_t kInferenceChunk = 1 << 16;
  nlohmann::json m_config;
  bool m_view_dependent = true;
  std::unique_ptr<Module> m_grid, m_density, m_sh, m_colour;
  int m_geo = 16;
  int m_app_dim = 0, m_app_images = 0;  // appearance embedding: width, rows
  size_t m_off_density = 0, m_off_colour = 0, m_off_app = 0, m_n_params = 0;
};

}  // namespace

nlohmann::json ngp_default_config() {
  return {
      {"type", "ngp"},
      {"view_dependent", true},
      {"grid",
       {{"type", "hash_grid"},
        {"n_dims_in", 3},
        // instant-ngp's current default (8 x 4 instead of the paper's 16 x 2): half the random
        // table gathers for the same table size and MLP input width. lego_half, 60 s, 2^17
        // samples a step: 426 steps and 25.49 dB against 371 and 25.23 (bench/RESULTS.md).
        {"n_levels", 8},
        {"n_features_per_level", 4},
        // 2^18 entries a level instead of the paper's 2^19: the same PSNR per step on lego_half
        // (23.84 / 25.76 / 27.21 dB at 250 / 500 / 1000 steps against 23.83 / 25.75 / 27.15),
        // half the table bytes for the cache, the Adam pass and the gradient reset. Late in a
        // long run 2^19 learns a little more per step but costs ~17% a step: 34.86 / 34.86 / 34.87
        // dB at 1,800 s against 34.81 / 34.74 / 34.73, and 0.2-0.4 dB less at 60 s
        // (bench/RESULTS.md, sixteenth and seventeenth sessions).
        {"log2_hashmap_size", 18},
        {"base_resolution", 16},
        {"finest_resolution", 2048}}},
      // The MLPs' products in bf16 (fp32 accumulation, fp32 master weights; core/nn/mlp_bf16.h)
      // where the CPU has avx512_bf16, as instant-ngp runs its MLPs in fp16: lego_half trains
      // the same per step (25.82 dB at 500 steps against 25.75 in fp32) and ~10% faster.
      {"density_mlp",
       {{"n_neurons", 64}, {"n_hidden_layers", 1}, {"n_output_dims", 16}, {"output_activation", "none"},
        {"precision", bf16_available() ? "bf16" : "fp32"}}},
      {"direction_encoding", {{"type", "spherical_harmonics"}, {"degree", 4}}},
      {"colour_mlp",
       {{"n_neurons", 64}, {"n_hidden_layers", 2}, {"output_activation", "sigmoid"},
        {"precision", bf16_available() ? "bf16" : "fp32"}}},
      // Off in the field's own default; the trainer sets it per dataset
      // (TrainerOptions::appearance_embedding, core/nerf/appearance_choice.h).
      {"appearance_embedding", {{"dim", 0}, {"n_images", 0}}},
  };
}

std::unique_ptr<Field> make_ngp_field(const nlohmann::json& config) {
  return std::make_unique<NgpField>(config);
}

}  // namespace pleno
