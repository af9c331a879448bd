// The "nerf" field (Mildenhall et al. 2020), one network of the coarse/fine pair:
//   x     = PE_10(pos) (+ a constant 1 when "bias")                         [n, 63 (+1)]
//   h     = relu(trunk_a(x))               skip_layer + 1 layers of width W    [n, W]
//   head  = trunk_b(concat(h, x))          the other layers, then one linear map
//                                          to (sigma_raw, feature[W])          [n, 1 + W]
//   sigma = activation(sigma_raw)          relu (paper), softplus or trunc_exp
//   rgb   = colour(concat(feature, PE_4(dir) (+1)))  colour_neurons relu -> 3 sigmoid
// With the defaults (W = 256, 8 layers, skip_layer 4) this is the paper's net: 5 layers, the
// input concatenated again, 3 layers, the sigma and 256-d feature heads, a 128-wide view layer.
// Positions enter as the box coordinates [0, 1]^3: with the scene box of the Blender scenes
// ([-1.5, 1.5]^3), sin(pi 2^k u) has the bandwidth of the paper code's sin(2^k x_world).
// "view_dependent": false leaves PE(dir) out (the colour layer sees the feature alone).
//
// Biases: the MLP module has none (core/nn/mlp.h). "bias": true appends a constant-1 input to each
// of the three MLPs (trunk input, skip input, colour input), which gives their first layers a
// bias and lets deeper layers build one from a unit carrying the constant.
//
// Hierarchical sampling (core/nerf/nerf_model.h) reads "sampling": n_coarse stratified samples for
// the coarse copy of this network, n_fine importance samples for the fine one, pdf_epsilon
// added to each coarse weight. "occupancy_grid" is always false: nerf marches no grid.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/nn/encoding_config.h"
#include "core/util/error.h"
#include "core/nerf/field.h"
#include "core/util/thread_pool.h"
#include "core/render/volume_renderer.h"

namespace pleno {
namespace {

enum class DensityActivation { kRelu, kSoftplus, kTruncExp };

float activate(DensityActivation a, float x) {
  switch (a) {
    case DensityActivation::kRelu:
      return std::max(x, 0.0f);
    case DensityActivation::kSoftplus:
      return x > 15.0f ? x : std::log1p(std::exp(x));
    case DensityActivation::kTruncExp:
      return density_activation(x);
  }
  return 0.0f;
}

float activate_grad(DensityActivation a, float x) {
  switch (a) {
    case DensityActivation::kRelu:
      return x > 0.0f ? 1.0f : 0.0f;
    case DensityActivation::kSoftplus:
      return 1.0f / (1.0f + std::exp(-x));
    case DensityActivation::kTruncExp:
      return density_activation_grad(x);
  }
  return 0.0f;
}

double activate_reference(DensityActivation a, double x) {
  switch (a) {
    case DensityActivation::kRelu:
      return std::max(x, 0.0);
    case DensityActivation::kSoftplus:
      return x > 30.0 ? x : std::log1p(std::exp(x));
    case DensityActivation::kTruncExp:
      return std::min(std::exp(x), double(std::numeric_limits<float>::max()));
  }
  return 0.0;
}

const char* activation_name(DensityActivation a) {
  switch (a) {
    case DensityActivation::kRelu:
      return "relu";
    case DensityActivation::kSoftplus:
      return "softplus";
    case DensityActivation::kTruncExp:
      return "trunc_exp";
  }
  return "relu";
}

struct NerfContext : FieldContext {
  std::vector<float> x;          // [n, n_x]: PE(pos) (+1), trunk_a's input
  std::vector<float> skip_in;    // [n, W + n_x]: relu(trunk_a), x
  std::vector<float> head;       // [n, 1 + W]: sigma_raw, feature
  std::vector<float> colour_in;  // [n, W + n_d]: feature, PE(dir) (+1)
  std::unique_ptr<ModuleContext> a_ctx, b_ctx, c_ctx;
};

class NerfField final : public Field {
 public:
  static constexpr int64_t kChunk = 8192;  // points per pass when no context is kept

  explicit NerfField(const nlohmann::json& cfg) {
    m_config = nerf_default_config();
    m_config.merge_patch(cfg);
    ConfigReader r(m_config, "nerf");
    r.reject_unknown({"position_encoding", "direction_encoding", "n_neurons", "n_layers", "skip_layer",
                      "colour_neurons", "density_activation", "bias", "view_dependent", "sampling"});
    m_width = int(r.get_int("n_neurons", 256, 1, 4096));
    m_layers = int(r.get_int("n_layers", 8, 2, 64));
    m_skip = int(r.get_int("skip_layer", 4, 0, m_layers - 2));
    const int colour_width = int(r.get_int("colour_neurons", 128, 1, 4096));
    m_bias = r.get_bool("bias", true);
    m_view_dependent = r.get_bool("view_dependent", true);
    const std::string act =
        m_config["density_activation"].is_string() ? m_config["density_activation"].get<std::string>() : "";
    if (act == "relu")
      m_act = DensityActivation::kRelu;
    else if (act == "softplus")
      m_act = DensityActivation::kSoftplus;
    else if (act == "trunc_exp")
      m_act = DensityActivation::kTruncExp;
    else
      r.fail("density_activation",
             "expected relu, softplus or trunc_exp, got " + m_config["density_activation"].dump());

    nlohmann::json pe = m_config["position_encoding"];
    pe["type"] = "frequency";
    pe["n_dims_in"] = 3;
    m_pos_enc = make_module(pe);
    m_n_x = m_pos_enc->n_outputs() + (m_bias ? 1 : 0);
    if (m_view_dependent) {
      nlohmann::json de = m_config["direction_encoding"];
      de["type"] = "frequency";
      de["n_dims_in"] = 3;
      m_dir_enc = make_module(de);
      m_config["direction_encoding"] = m_dir_enc->config();
    }
    m_n_d = (m_dir_enc ? m_dir_enc->n_outputs() : 0) + (m_bias ? 1 : 0);

    // trunk_a: layers 0..skip (each followed by ReLU, the last one applied here); trunk_b: the
    // remaining layers with ReLU, then the linear heads.
    m_trunk_a = make_module({{"type", "mlp"},
                             {"n_input_dims", m_n_x},
                             {"n_output_dims", m_width},
                             {"n_neurons", m_width},
                             {"n_hidden_layers", m_skip},
                             {"output_activation", "none"}});
    m_trunk_b = make_module({{"type", "mlp"},
                             {"n_input_dims", m_width + m_n_x},
                             {"n_output_dims", 1 + m_width},
                             {"n_neurons", m_width},
                             {"n_hidden_layers", m_layers - 1 - m_skip},
                             {"output_activation", "none"}});
    m_colour = make_module({{"type", "mlp"},
                            {"n_input_dims", m_width + m_n_d},
                            {"n_output_dims", 3},
                            {"n_neurons", colour_width},
                            {"n_hidden_layers", 1},
                            {"output_activation", "sigmoid"}});
    m_off_b = m_trunk_a->n_params();
    m_off_c = m_off_b + m_trunk_b->n_params();
    m_n_params = m_off_c + m_colour->n_params();

    const nlohmann::json& s = m_config["sampling"];
    ConfigReader sr(s, "nerf.sampling");
    sr.reject_unknown({"n_coarse", "n_fine", "pdf_epsilon", "occupancy_grid"});
    m_sampling.n_coarse = int(sr.get_int("n_coarse", 64, 1, 4096));
    m_sampling.n_fine = int(sr.get_int("n_fine", 128, 1, 4096));
    m_sampling.pdf_epsilon = float(sr.get_double("pdf_epsilon", 1e-5, 0.0, 1.0));
    if (sr.get_bool("occupancy_grid", false))
      sr.fail("occupancy_grid", "expected false: nerf samples hierarchically, the occupancy grid is ngp's");

    m_config["position_encoding"] = m_pos_enc->config();
    m_config["density_activation"] = activation_name(m_act);
    m_config["sampling"] = {{"n_coarse", m_sampling.n_coarse},
                            {"n_fine", m_sampling.n_fine},
                            {"pdf_epsilon", m_sampling.pdf_epsilon},
                            {"occupancy_grid", false}};
  }

  nlohmann::json config() const override { return m_config; }
  size_t n_params() const override { return m_n_params; }
  bool view_dependent() const override { return m_view_dependent; }
  FieldSampling sampling() const override { return m_sampling; }

  std::vector<ParamGroup> param_groups() const override {
    std::vector<ParamGroup> out;
    append_param_groups(&out, m_trunk_a->param_groups(), 0, "trunk_a");
    append_param_groups(&out, m_trunk_b->param_groups(), m_off_b, "trunk_b");
    append_param_groups(&out, m_colour->param_groups(), m_off_c, "colour");
    return out;
  }

  void init_params(float* params, uint64_t seed) const override {
    m_trunk_a->init_params(params, seed);
    m_trunk_b->init_params(params + m_off_b, seed + 1);
    m_colour->init_params(params + m_off_c, seed + 2);
  }

  std::unique_ptr<FieldContext> forward(const float* pos, const float* dir, int64_t n, const float* params,
                                        float* sigma, float* rgb, bool need_context) const override {
    if (!need_context) {
      // Rendering: chunks bound the temporaries (~5 kB per point at the default width).
      for (int64_t b = 0; b < n; b += kChunk) {
        const int64_t m = std::min(kChunk, n - b);
        forward_all(pos + b * 3, dir + b * 3, m, params, sigma + b, rgb + b * 3, false);
      }
      return nullptr;
    }
    return forward_all(pos, dir, n, params, sigma, rgb, true);
  }

  std::unique_ptr<FieldContext> forward_all(const float* pos, const float* dir, int64_t n, const float* params,
                                            float* sigma, float* rgb, bool need_context) const {
    auto ctx = std::make_unique<NerfContext>();
    const int nb = m_width + m_n_x, nh = 1 + m_width, nc = m_width + m_n_d;
    ctx->skip_in.resize(size_t(n) * nb);
    trunk_a_forward(pos, n, params, &ctx->x, ctx->skip_in.data(), need_context ? &ctx->a_ctx : nullptr);
    ctx->head.resize(size_t(n) * nh);
    ctx->b_ctx = m_trunk_b->forward(ctx->skip_in.data(), n, params + m_off_b, ctx->head.data(), need_context);
    ctx->colour_in.resize(size_t(n) * nc);
    std::vector<float> d_enc;
    const int ne = m_dir_enc ? m_dir_enc->n_outputs() : 0;
    if (m_dir_enc) {
      d_enc.resize(size_t(n) * ne);
      m_dir_enc->forward(dir, n, nullptr, d_enc.data(), false);
    }
    ThreadPool::global().parallel_for(
        n,
        [&](int64_t b, int64_t e, int) {
          for (int64_t i = b; i < e; ++i) {
            const float* h = &ctx->head[size_t(i) * nh];
            sigma[i] = activate(m_act, h[0]);
            float* c = &ctx->colour_in[size_t(i) * nc];
            std::memcpy(c, h + 1, sizeof(float) * m_width);
            if (ne) std::memcpy(c + m_width, &d_enc[size_t(i) * ne], sizeof(float) * ne);
            if (m_bias) c[nc - 1] = 1.0f;
          }
        },
        256);
    ctx->c_ctx = m_colour->forward(ctx->colour_in.data(), n, params + m_off_c, rgb, need_context);
    if (!need_context) return nullptr;
    return ctx;
  }

  void backward(const FieldContext* base, const float* pos, const float* dir, int64_t n, const float* params,
                const float* d_sigma, const float* d_rgb, float* d_params) const override {
    const auto* ctx = static_cast<const NerfContext*>(base);
    const int nb = m_width + m_n_x, nh = 1 + m_width, nc = m_width + m_n_d;
    std::vector<float> d_cin(size_t(n) * nc);
    m_colour->backward(ctx->c_ctx.get(), ctx->colour_in.data(), n, params + m_off_c, d_rgb, d_params + m_off_c,
                       d_cin.data());
    std::vector<float> d_head(size_t(n) * nh);
    ThreadPool::global().parallel_for(
        n,
        [&](int64_t b, int64_t e, int) {
          for (int64_t i = b; i < e; ++i) {
            float* dh = &d_head[size_t(i) * nh];
            dh[0] = d_sigma[i] * activate_grad(m_act, ctx->head[size_t(i) * nh]);
            std::memcpy(dh + 1, &d_cin[size_t(i) * nc], sizeof(float) * m_width);
          }
        },
        256);
    std::vector<float> d_skip(size_t(n) * nb);
    m_trunk_b->backward(ctx->b_ctx.get(), ctx->skip_in.data(), n, params + m_off_b, d_head.data(), d_params + m_off_b,
                        d_skip.data());
    // Through the ReLU after trunk_a (skip_in holds its output: > 0 exactly where it passes);
    // the re-concatenated encoding has no parameters, so its gradient ends here.
    std::vector<float> d_a(size_t(n) * m_width);
    ThreadPool::global().parallel_for(
        n,
        [&](int64_t b, int64_t e, int) {
          for (int64_t i = b; i < e; ++i) {
            const float* h = &ctx->skip_in[size_t(i) * nb];
            const float* g = &d_skip[size_t(i) * nb];
            float* o = &d_a[size_t(i) * m_width];
            for (int k = 0; k < m_width; ++k) o[k] = h[k] > 0.0f ? g[k] : 0.0f;
          }
        },
        256);
    m_trunk_a->backward(ctx->a_ctx.get(), ctx->x.data(), n, params, d_a.data(), d_params, nullptr);
  }

  void density(const float* pos, int64_t n, const float* params, float* sigma) const override {
    const int nb = m_width + m_n_x, nh = 1 + m_width;
    std::vector<float> x, skip_in, head;
    for (int64_t b = 0; b < n; b += kChunk) {
      const int64_t m = std::min(kChunk, n - b);
      skip_in.resize(size_t(m) * nb);
      head.resize(size_t(m) * nh);
      trunk_a_forward(pos + b * 3, m, params, &x, skip_in.data(), nullptr);
      m_trunk_b->forward(skip_in.data(), m, params + m_off_b, head.data(), false);
      for (int64_t i = 0; i < m; ++i) sigma[b + i] = activate(m_act, head[size_t(i) * nh]);
    }
  }

  // No per-sample conditioning (the original NeRF has no appearance input): cond is ignored.
  void forward_reference(const double* pos, const double* dir, const SampleConditioning* /*cond*/, int64_t n,
                         const double* params, double* sigma, double* rgb) const override {
    const int np = m_pos_enc->n_outputs(), ne = m_dir_enc ? m_dir_enc->n_outputs() : 0;
    const int nb = m_width + m_n_x, nh = 1 + m_width, nc = m_width + m_n_d;
    std::vector<double> pe(size_t(n) * np), x(size_t(n) * m_n_x), a(size_t(n) * m_width);
    m_pos_enc->forward_reference(pos, n, nullptr, pe.data());
    for (int64_t i = 0; i < n; ++i) {
      std::copy_n(&pe[size_t(i) * np], np, &x[size_t(i) * m_n_x]);
      if (m_bias) x[size_t(i) * m_n_x + np] = 1.0;
    }
    m_trunk_a->forward_reference(x.data(), n, params, a.data());
    std::vector<double> skip_in(size_t(n) * nb), head(size_t(n) * nh);
    for (int64_t i = 0; i < n; ++i) {
      for (int k = 0; k < m_width; ++k) skip_in[size_t(i) * nb + k] = std::max(a[size_t(i) * m_width + k], 0.0);
      std::copy_n(&x[size_t(i) * m_n_x], m_n_x, &skip_in[size_t(i) * nb + m_width]);
    }
    m_trunk_b->forward_reference(skip_in.data(), n, params + m_off_b, head.data());
    std::vector<double> d_enc(size_t(n) * ne), colour_in(size_t(n) * nc);
    if (m_dir_enc) m_dir_enc->forward_reference(dir, n, nullptr, d_enc.data());
    for (int64_t i = 0; i < n; ++i) {
      sigma[i] = activate_reference(m_act, head[size_t(i) * nh]);
      std::copy_n(&head[size_t(i) * nh + 1], m_width, &colour_in[size_t(i) * nc]);
      std::copy_n(d_enc.data() + size_t(i) * ne, ne, &colour_in[size_t(i) * nc + m_width]);
      if (m_bias) colour_in[size_t(i) * nc + nc - 1] = 1.0;
    }
    m_colour->forward_reference(colour_in.data(), n, params + m_off_c, rgb);
  }

 private:
  // x = PE(pos) (+1) [n, n_x] into x_out and the skip columns of skip_in [n, W + n_x], then the
  // first skip_layer + 1 layers into its first W columns (ReLU applied). Keeps trunk_a's context
  // when ctx is given.
  void trunk_a_forward(const float* pos, int64_t n, const float* params, std::vector<float>* x_out, float* skip_in,
                       std::unique_ptr<ModuleContext>* ctx) const {
    const int np = m_pos_enc->n_outputs(), nb = m_width + m_n_x;
    std::vector<float> pe(size_t(n) * np), a(size_t(n) * m_width);
    m_pos_enc->forward(pos, n, nullptr, pe.data(), false);
    std::vector<float>& x = *x_out;
    x.resize(size_t(n) * m_n_x);
    ThreadPool::global().parallel_for(
        n,
        [&](int64_t b, int64_t e, int) {
          for (int64_t i = b; i < e; ++i) {
            float* xi = &x[size_t(i) * m_n_x];
            std::memcpy(xi, &pe[size_t(i) * np], sizeof(float) * np);
            if (m_bias) xi[np] = 1.0f;
          }
        },
        256);
    auto c = m_trunk_a->forward(x.data(), n, params, a.data(), ctx != nullptr);
    if (ctx) *ctx = std::move(c);
    ThreadPool::global().parallel_for(
        n,
        [&](int64_t b, int64_t e, int) {
          for (int64_t i = b; i < e; ++i) {
            float* s = skip_in + size_t(i) * nb;
            const float* ai = &a[size_t(i) * m_width];
            for (int k = 0; k < m_width; ++k) s[k] = std::max(ai[k], 0.0f);
            std::memcpy(s + m_width, &x[size_t(i) * m_n_x], sizeof(float) * m_n_x);
          }
        },
        256);
  }

  nlohmann::json m_config;
  int m_width = 256, m_layers = 8, m_skip = 4;
  int m_n_x = 64, m_n_d = 28;  // trunk input (PE + bias) and colour-side direction input widths
  bool m_bias = true, m_view_dependent = true;
  DensityActivation m_act = DensityActivation::kRelu;
  FieldSampling m_sampling;
  std::unique_ptr<Module> m_pos_enc, m_dir_enc, m_trunk_a, m_trunk_b, m_colour;
  size_t m_off_b = 0, m_off_c = 0, m_n_params = 0;
};

}  // namespace

nlohmann::json nerf_default_config() {
  return {
      {"type", "nerf"},
      {"position_encoding", {{"type", "frequency"}, {"n_dims_in", 3}, {"n_frequencies", 10}, {"include_input", true}}},
      {"direction_encoding", {{"type", "frequency"}, {"n_dims_in", 3}, {"n_frequencies", 4}, {"include_input", true}}},
      {"n_neurons", 256},
      {"n_layers", 8},
      {"skip_layer", 4},
      {"colour_neurons", 128},
      {"density_activation", "relu"},
      {"bias", true},
      {"view_dependent", true},
      {"sampling", {{"n_coarse", 64}, {"n_fine", 128}, {"pdf_epsilon", 1e-5}, {"occupancy_grid", false}}},
  };
}

std::unique_ptr<Field> make_nerf_field(const nlohmann::json& config) {
  return std::make_unique<NerfField>(config);
}

}  // namespace pleno
