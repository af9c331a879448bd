#include "core/study/image_fit.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/image/metrics.h"
#include "core/util/error.h"
#include "core/util/log.h"
#include "core/nn/mlp.h"
#include "core/util/random.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

// Per-encoding defaults (documented in the CLI help): the PE/none exercise is full batch on a
// 128-wide, 3-hidden-layer MLP; the hash grid follows instant-ngp (2 x 64, lr 1e-2) with random
// batches of 2^16 pixels (measured on starry_night.jpg at 1280x1028: 27.6 dB after 10 s with
// 2^16 against 18.7 dB with 2^18 - more, cheaper steps win early).
ImageFitConfig with_defaults(ImageFitConfig c) {
  const bool hash = c.encoding == FitEncoding::kHashGrid;
  if (c.hidden <= 0) c.hidden = hash ? 64 : 128;
  if (c.layers < 0) c.layers = hash ? 2 : 3;
  if (c.lr <= 0) c.lr = hash ? 1e-2f : 1e-3f;
  if (c.batch < 0) c.batch = hash ? (int64_t(1) << 16) : 0;
  if (!c.precision) c.precision = hash ? Precision::kFp32 : Precision::kBf16;
  return c;
}

constexpr int64_t kRenderChunk = 1 << 16;  // pixels per forward pass when rendering

}  // namespace

FitEncoding fit_encoding_from_string(const std::string& s) {
  if (s == "none") return FitEncoding::kNone;
  if (s == "pe" || s == "frequency") return FitEncoding::kFrequency;
  if (s == "hash" || s == "hash_grid") return FitEncoding::kHashGrid;
  throw Error(error_text("", "encoding", "expected none, pe or hash, got \"" + s + "\""));
}

const char* fit_encoding_name(FitEncoding e) {
  switch (e) {
    case FitEncoding::kNone: return "none";
    case FitEncoding::kFrequency: return "pe";
    case FitEncoding::kHashGrid: return "hash";
  }
  return "none";
}

nlohmann::json ImageFitConfig::to_json() const {
  return {{"encoding", fit_encoding_name(encoding)},
          {"pe_octaves", pe_octaves},
          {"hidden", hidden},
          {"layers", layers},
          {"lr", lr},
          {"batch", batch},
          {"seed", seed},
          {"precision", precision ? precision_name(*precision) : "default"},
          {"loss", pleno::to_json(loss)},
          {"hash", {{"levels", hash_levels}, {"features", hash_features}, {"log2_size", hash_log2_size},
                    {"base", hash_base}, {"finest", hash_finest}}}};
}

ImageF rgb_target_for_fit(const ImageF& img, float* scale_out) {
  if (img.empty() || img.channels < 1) throw Error("image fit: empty image");
  ImageF rgb(img.width, img.height, 3);
  float vmax = 0;
  for (size_t p = 0; p < img.pixel_count(); ++p)
    for (int c = 0; c < 3; ++c) {
      const int src = img.channels >= 3 ? c : 0;  // grey (+alpha) replicated; alpha dropped
      const float v = std::max(0.0f, img.data[p * img.channels + src]);
      rgb.data[p * 3 + c] = v;
      vmax = std::max(vmax, v);
    }
  const float s = vmax > 1.0f ? vmax : 1.0f;
  if (s != 1.0f)
    for (float& v : rgb.data) v /= s;
  if (scale_out) *scale_out = s;
  return rgb;
}

ImageFitter::ImageFitter(const ImageF& target, const ImageFitConfig& config)
    : m_target(target), m_cfg(with_defaults(config)) {
  if (target.empty() || target.channels != 3) throw Error("image fit: expected a non-empty RGB target");
  if (m_cfg.pe_octaves < 1 || m_cfg.pe_octaves > 20) throw Error(error_text("", "pe", "expected 1..20 octaves"));
  const int64_t n = int64_t(target.pixel_count());
  m_coords.resize(size_t(n) * 2);
  for (int y = 0; y < target.height; ++y)
    for (int x = 0; x < target.width; ++x) {
      const size_t i = size_t(y) * target.width + x;
      m_coords[2 * i] = (x + 0.5f) / float(target.width);
      m_coords[2 * i + 1] = (y + 0.5f) / float(target.height);
    }
  switch (m_cfg.encoding) {
    case FitEncoding::kNone: m_enc_out = 2; break;
    case FitEncoding::kFrequency:
      m_encoding = make_module(
          {{"type", "frequency"}, {"n_dims_in", 2}, {"n_frequencies", m_cfg.pe_octaves}, {"include_input", true}});
      break;
    case FitEncoding::kHashGrid: {
      const int finest = m_cfg.hash_finest > 0 ? m_cfg.hash_finest : std::max(target.width, target.height);
      m_encoding = make_module({{"type", "hash_grid"},
                                {"n_dims_in", 2},
                                {"n_levels", m_cfg.hash_levels},
                                {"n_features_per_level", m_cfg.hash_features},
                                {"log2_hashmap_size", m_cfg.hash_log2_size},
                                {"base_resolution", m_cfg.hash_base},
                                {"finest_resolution", std::max(finest, m_cfg.hash_base)}});
      break;
    }
  }
  if (m_encoding) m_enc_out = m_encoding->n_outputs();
  m_constant_input = m_cfg.encoding != FitEncoding::kHashGrid;
  m_mlp_in = m_enc_out + (m_constant_input ? 1 : 0);
  m_mlp = make_module({{"type", "mlp"},
                       {"n_input_dims", m_mlp_in},
                       {"n_output_dims", 3},
                       {"n_neurons", m_cfg.hidden},
                       {"n_hidden_layers", m_cfg.layers},
                       {"output_activation", "sigmoid"},
                       {"precision", precision_name(*m_cfg.precision)}});
  const size_t ne = m_encoding ? m_encoding->n_params() : 0;
  m_params.assign(ne + m_mlp->n_params(), 0.0f);
  m_grads.assign(m_params.size(), 0.0f);
  if (m_encoding) m_encoding->init_params(m_params.data(), m_cfg.seed);
  m_mlp->init_params(m_params.data() + ne, m_cfg.seed + 1);
  std::vector<ParamGroup> groups;
  if (m_encoding) groups = m_encoding->param_groups();
  for (ParamGroup g : m_mlp->param_groups()) {
    g.offset += ne;
    g.name = "mlp." + g.name;
    groups.push_back(g);
  }
  AdamConfig ac;
  ac.lr = m_cfg.lr;
  m_adam = std::make_unique<Adam>(m_params.size(), groups, ac);
  if (m_cfg.batch == 0 && (!m_encoding || m_encoding->n_params() == 0)) {
    // The encoding has no parameters: the full-batch MLP input never changes.
    m_static_input.resize(size_t(n) * m_mlp_in);
    mlp_input(nullptr, n, m_static_input.data(), nullptr, m_coords.data());
  }
}

ImageFitter::~ImageFitter() = default;

nlohmann::json ImageFitter::model_config() const {
  return {{"encoding", m_encoding ? m_encoding->config() : nlohmann::json{{"type", "identity"}}},
          {"constant_input", m_constant_input},
          {"mlp", m_mlp->config()},
          {"fit", m_cfg.to_json()}};
}

double ImageFitter::flops_per_pixel_step() const {
  const auto* mlp = dynamic_cast<const Mlp*>(m_mlp.get());
  return mlp->flops_per_point_forward() + mlp->flops_per_point_backward(m_cfg.encoding == FitEncoding::kHashGrid);
}

Precision ImageFitter::mlp_precision() const { return dynamic_cast<const Mlp*>(m_mlp.get())->precision(); }

void ImageFitter::mlp_input(const uint32_t*, int64_t n, float* out, std::unique_ptr<ModuleContext>* enc_ctx,
                            const float* coords) const {
  const float* enc_params = m_params.data();
  if (!m_encoding) {
    for (int64_t i = 0; i < n; ++i) {
      out[i * 3] = coords[2 * i];
      out[i * 3 + 1] = coords[2 * i + 1];
      out[i * 3 + 2] = 1.0f;
    }
    return;
  }
  if (!m_constant_input) {
    auto ctx = m_encoding->forward(coords, n, enc_params, out, enc_ctx != nullptr);
    if (enc_ctx) *enc_ctx = std::move(ctx);
    return;
  }
  std::vector<float> tmp(size_t(n) * m_enc_out);
  auto ctx = m_encoding->forward(coords, n, enc_params, tmp.data(), enc_ctx != nullptr);
  if (enc_ctx) *enc_ctx = std::move(ctx);
  for (int64_t i = 0; i < n; ++i) {
    std::memcpy(out + i * m_mlp_in, tmp.data() + i * m_enc_out, sizeof(float) * m_enc_out);
    out[i * m_mlp_in + m_enc_out] = 1.0f;
  }
}

ImageFitStepResult ImageFitter::step() {
  const auto t0 = std::chrono::steady_clock::now();
  const int64_t n_pix = int64_t(m_target.pixel_count());
  const size_t ne = m_encoding ? m_encoding->n_params() : 0;
  const float* in = nullptr;
  const float* coords = m_coords.data();
  const float* target = m_target.data.data();
  int64_t n = n_pix;
  std::unique_ptr<ModuleContext> enc_ctx;
  if (m_cfg.batch > 0) {
    n = m_cfg.batch;
    m_idx.resize(size_t(n));
    SplitMix64 rng{m_cfg.seed * kSplitMixGamma + uint64_t(m_iteration) * 0xD1B54A32D192ED03ull};
    for (auto& i : m_idx) i = uint32_t(rng.next() % uint64_t(n_pix));
    m_batch_coords.resize(size_t(n) * 2);
    m_batch_target.resize(size_t(n) * 3);
    for (int64_t k = 0; k < n; ++k) {
      const uint32_t i = m_idx[k];
      m_batch_coords[2 * k] = m_coords[2 * size_t(i)];
      m_batch_coords[2 * k + 1] = m_coords[2 * size_t(i) + 1];
      for (int c = 0; c < 3; ++c) m_batch_target[3 * k + c] = m_target.data[3 * size_t(i) + c];
    }
    coords = m_batch_coords.data();
    target = m_batch_target.data();
  }
  if (!m_static_input.empty()) {
    in = m_static_input.data();
  } else {
    m_in.resize(size_t(n) * m_mlp_in);
    mlp_input(nullptr, n, m_in.data(), ne > 0 ? &enc_ctx : nullptr, coords);
    in = m_in.data();
  }
  const float* mlp_params = m_params.data() + ne;
  m_pred.resize(size_t(n) * 3);
  m_dpred.resize(m_pred.size());
  auto ctx = m_mlp->forward(in, n, mlp_params, m_pred.data(), true);
  ImageFitStepResult r;
  r.loss = compute_loss(m_cfg.loss, m_pred.data(), target, n * 3, m_dpred.data());
  const double batch_mse = m_cfg.loss.type == LossType::kL2 ? r.loss : mse(m_pred.data(), target, n * 3);
  r.batch_psnr = psnr_from_mse(batch_mse);
  std::fill(m_grads.begin(), m_grads.end(), 0.0f);
  if (ne > 0) m_din.resize(size_t(n) * m_mlp_in);
  m_mlp->backward(ctx.get(), in, n, mlp_params, m_dpred.data(), m_grads.data() + ne, ne > 0 ? m_din.data() : nullptr);
  ctx.reset();
  if (ne > 0) {
    // The hash grid feeds the MLP directly (no constant column), so d(MLP input) = d(encoding).
    m_encoding->backward(enc_ctx.get(), coords, n, m_params.data(), m_din.data(), m_grads.data(), nullptr);
  }
  r.skipped = !m_adam->step(m_params.data(), m_grads.data());
  ++m_iteration;
  m_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.iteration = m_iteration;
  r.seconds = m_seconds;
  return r;
}

void ImageFitter::predict_all(float* rgb) const {
  const int64_t n_pix = int64_t(m_target.pixel_count());
  const size_t ne = m_encoding ? m_encoding->n_params() : 0;
  std::vector<float> in;
  for (int64_t p0 = 0; p0 < n_pix; p0 += kRenderChunk) {
    const int64_t n = std::min(kRenderChunk, n_pix - p0);
    const float* x;
    if (!m_static_input.empty()) {
      x = m_static_input.data() + p0 * m_mlp_in;
    } else {
      in.resize(size_t(n) * m_mlp_in);
      mlp_input(nullptr, n, in.data(), nullptr, m_coords.data() + 2 * p0);
      x = in.data();
    }
    m_mlp->forward(x, n, m_params.data() + ne, rgb + 3 * p0, false);
  }
}

ImageF ImageFitter::render() const {
  ImageF out(m_target.width, m_target.height, 3);
  predict_all(out.data.data());
  for (float& v : out.data) v = std::clamp(v, 0.0f, 1.0f);
  return out;
}

double ImageFitter::evaluate_psnr() const {
  const ImageF r = render();
  return psnr_from_mse(mse(r.data.data(), m_target.data.data(), int64_t(r.data.size())));
}

}  // namespace pleno
