#include "core/nn/mlp.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <mutex>

#include "core/util/error.h"
#include "core/util/json.h"
#include "core/util/log.h"
#include "core/nn/mlp_bf16.h"
#include "core/nn/mlp_kernels.h"
#include "core/util/random.h"
#include "core/util/thread_pool.h"

namespace pleno {

namespace {

using mlp_kernels::Epilogue;
using mlp_kernels::kTileRows;
static_assert(mlp_bf16::kTileRows == kTileRows, "the bf16 kernels use the same tiles");

// Recycles the large activation buffers of forward contexts. A training step allocates tens to
// hundreds of MB of activations; fresh allocations of that size are mmapped by glibc and every
// page faults and is zeroed again on each step (measured: forward+backward of 2^16 points at
// 32-64-64-3 took 10x the sum of its parts). Only memory is reused, never contents: a buffer is
// fully overwritten by the forward pass that takes it.
class BufferPool {
 public:
  static constexpr size_t kMaxRetainedBytes = size_t(1) << 30;
  struct Deleter {
    size_t capacity;
    void operator()(float* p) const { BufferPool::instance().give(p, capacity); }
  };
  using Buffer = std::unique_ptr<float[], Deleter>;

  static BufferPool& instance() {
    static BufferPool pool;
    return pool;
  }
  Buffer take(size_t n) {
    {
      std::lock_guard<std::mutex> lock(m_mutex);
      // Smallest free buffer that fits without wasting more than half of it.
      size_t best = m_free.size();
      for (size_t i = 0; i < m_free.size(); ++i)
        if (m_free[i].second >= n && m_free[i].second <= 2 * n + 4096 &&
            (best == m_free.size() || m_free[i].second < m_free[best].second))
          best = i;
      if (best != m_free.size()) {
        auto [p, cap] = m_free[best];
        m_free.erase(m_free.begin() + best);
        m_retained -= cap * sizeof(float);
        return Buffer(p, Deleter{cap});
      }
    }
    return Buffer(new float[std::max<size_t>(n, 1)], Deleter{std::max<size_t>(n, 1)});
  }
  ~BufferPool() {
    for (auto& [p, cap] : m_free) delete[] p;
  }

 private:
  void give(float* p, size_t cap) {
    std::lock_guard<std::mutex> lock(m_mutex);
    if (m_retained + cap * sizeof(float) > kMaxRetainedBytes) {
      delete[] p;
      return;
    }
    m_free.emplace_back(p, cap);
    m_retained += cap * sizeof(float);
  }
  std::mutex m_mutex;
  std::vector<std::pair<float*, size_t>> m_free;
  size_t m_retained = 0;
};

// Activations the forward pass saved. Arrays have n_pad = ceil(n / kTileRows) * kTileRows rows
// so every tile is full; rows >= n hold whatever the zero-padded inputs produced.
struct MlpContext final : ModuleContext {
  int64_t n = 0, n_pad = 0;
  bool bf16 = false;
  // fp32: [n_hidden][n_pad, n_neurons], after ReLU. bf16: [n_hidden][n_pad / 2, even(n_neurons)]
  // pairs of bf16 values (uint32_t) in float-sized storage, interleaved as core/nn/mlp_bf16.h lays
  // them out.
  std::vector<BufferPool::Buffer> hidden;
  BufferPool::Buffer z;                    // [n_pad, n_outputs], output before activation
};

const char* output_activation_name(OutputActivation a) {
  switch (a) {
    case OutputActivation::kNone: return "none";
    case OutputActivation::kSigmoid: return "sigmoid";
    case OutputActivation::kExp: return "exp";
  }
  return "none";
}

MlpConfig parse_config(const nlohmann::json& j) {
  if (!j.is_object()) throw Error(error_text("", "mlp", "expected a config object"));
  const JsonField f(j, "", "mlp");
  f.reject_unknown({"n_input_dims", "n_output_dims", "n_neurons", "n_hidden_layers", "activation",
                    "output_activation", "simd", "precision"},
                   "type", "unknown key");
  auto get_int = [&](const char* key, int def, int lo, int hi) {
    return j.contains(key) ? int(f.member(key).integer(lo, hi)) : def;
  };
  auto get_string = [&](const char* key, const char* def) { return j.contains(key) ? f.member(key).string() : std::string(def); };
  MlpConfig c;
  c.n_input_dims = get_int("n_input_dims", c.n_input_dims, 1, 1 << 16);
  c.n_output_dims = get_int("n_output_dims", c.n_output_dims, 1, 1 << 16);
  c.n_neurons = get_int("n_neurons", c.n_neurons, 1, 4096);
  c.n_hidden_layers = get_int("n_hidden_layers", c.n_hidden_layers, 0, 64);
  const std::string act = get_string("activation", "relu");
  if (act != "relu") throw Error(error_text("", "mlp.activation", "expected \"relu\", got \"" + act + "\""));
  const std::string out = get_string("output_activation", "none");
  if (out == "none")
    c.output_activation = OutputActivation::kNone;
  else if (out == "sigmoid")
    c.output_activation = OutputActivation::kSigmoid;
  else if (out == "exp")
    c.output_activation = OutputActivation::kExp;
  else
    throw Error(error_text("", "mlp.output_activation", "expected none, sigmoid or exp, got \"" + out + "\""));
  const std::string simd = get_string("simd", "auto");
  if (simd == "auto")
    c.simd = SimdPath::kAuto;
  else if (simd == "avx512")
    c.simd = SimdPath::kAvx512;
  else if (simd == "avx2")
    c.simd = SimdPath::kAvx2;
  else if (simd == "scalar")
    c.simd = SimdPath::kScalar;
  else
    throw Error(error_text("", "mlp.simd", "expected auto, avx512, avx2 or scalar, got \"" + simd + "\""));
  c.precision = precision_from_string(get_string("precision", "fp32"));
  return c;
}

// Output activation over a flat run of values (SIMD).
template <class S>
void apply_output_activation(OutputActivation act, int64_t n, const float* z, float* y) {
  using V = typename S::V;
  switch (act) {
    case OutputActivation::kNone: std::memcpy(y, z, sizeof(float) * size_t(n)); break;
    case OutputActivation::kSigmoid:
      mlp_kernels::map1<S>(n, z, y, [](V v) {
        return S::div(S::set1(1.0f), S::add(S::set1(1.0f), S::exp(S::sub(S::zero(), v))));
      });
      break;
    case OutputActivation::kExp: mlp_kernels::map1<S>(n, z, y, [](V v) { return S::exp(v); }); break;
  }
}

// dL/dz = dL/dy * act'(z) over a flat run of values.
template <class S>
void output_activation_backward(OutputActivation act, int64_t n, const float* z, const float* dy, float* dz) {
  using V = typename S::V;
  switch (act) {
    case OutputActivation::kNone: std::memcpy(dz, dy, sizeof(float) * size_t(n)); break;
    case OutputActivation::kSigmoid:
      mlp_kernels::map2<S>(n, z, dy, dz, [](V v, V g) {
        const V s = S::div(S::set1(1.0f), S::add(S::set1(1.0f), S::exp(S::sub(S::zero(), v))));
        return S::mul(g, S::mul(s, S::sub(S::set1(1.0f), s)));
      });
      break;
    case OutputActivation::kExp:
      mlp_kernels::map2<S>(n, z, dy, dz, [](V v, V g) {
        return S::mul(g, S::exp(S::min(S::max(v, S::set1(-15.0f)), S::set1(15.0f))));
      });
      break;
  }
}

// Input rows [p0, p0 + n_valid) of x [n, ld] as a full tile: x itself when the tile is full,
// else a zero-padded copy in `scratch` [kTileRows, ld].
const float* input_tile(const float* x, int64_t p0, int n_valid, int ld, float* scratch) {
  if (n_valid == kTileRows) return x + p0 * ld;
  std::memcpy(scratch, x + p0 * ld, sizeof(float) * size_t(n_valid) * ld);
  std::memset(scratch + size_t(n_valid) * ld, 0, sizeof(float) * size_t(kTileRows - n_valid) * ld);
  return scratch;
}

BufferPool::Buffer alloc_floats(size_t n) { return BufferPool::instance().take(n); }

}  // namespace

const char* simd_path_name(SimdPath p) {
  switch (p) {
    case SimdPath::kAuto: return "auto";
    case SimdPath::kAvx512: return "avx512";
    case SimdPath::kAvx2: return "avx2";
    case SimdPath::kScalar: return "scalar";
  }
  return "auto";
}

const char* precision_name(Precision p) { return p == Precision::kBf16 ? "bf16" : "fp32"; }

Precision precision_from_string(const std::string& s, const std::string& field) {
  if (s == "fp32") return Precision::kFp32;
  if (s == "bf16") return Precision::kBf16;
  throw Error(error_text("", field, "expected fp32 or bf16, got \"" + s + "\""));
}

bool bf16_available() { return mlp_bf16::available(); }

std::vector<SimdPath> available_simd_paths() {
  std::vector<SimdPath> p;
#if defined(__AVX512F__)
  if (__builtin_cpu_supports("avx512f")) p.push_back(SimdPath::kAvx512);
#endif
#if defined(__AVX2__) && defined(__FMA__)
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) p.push_back(SimdPath::kAvx2);
#endif
  p.push_back(SimdPath::kScalar);
  return p;
}

Mlp::Mlp(const nlohmann::json& config) : Mlp(parse_config(config)) {}

Mlp::Mlp(const MlpConfig& config) : m_cfg(config) {
  const std::vector<SimdPath> paths = available_simd_paths();
  if (m_cfg.simd == SimdPath::kAuto) {
    m_path = paths.front();
  } else {
    if (std::find(paths.begin(), paths.end(), m_cfg.simd) == paths.end())
      throw Error(error_text("", "mlp.simd",
                             std::string("path \"") + simd_path_name(m_cfg.simd) + "\" is not available in this build"));
    m_path = m_cfg.simd;
  }
  if (m_cfg.precision == Precision::kBf16) {
    if (bf16_available()) {
      m_precision = Precision::kBf16;
    } else {
      static std::once_flag warned;
      std::call_once(warned, [] {
        log_warn("mlp: precision bf16 needs a CPU with avx512_bf16; running the MLPs in fp32 instead");
      });
    }
  }
  m_dims.push_back(m_cfg.n_input_dims);
  for (int i = 0; i < m_cfg.n_hidden_layers; ++i) m_dims.push_back(m_cfg.n_neurons);
  m_dims.push_back(m_cfg.n_output_dims);
  for (int l = 0; l + 1 < int(m_dims.size()); ++l) {
    m_offsets.push_back(m_n_params);
    m_n_params += size_t(m_dims[l]) * m_dims[l + 1];
  }
}

nlohmann::json Mlp::config() const {
  return {{"type", "mlp"},
          {"n_input_dims", m_cfg.n_input_dims},
          {"n_output_dims", m_cfg.n_output_dims},
          {"n_neurons", m_cfg.n_neurons},
          {"n_hidden_layers", m_cfg.n_hidden_layers},
          {"activation", "relu"},
          {"output_activation", output_activation_name(m_cfg.output_activation)},
          {"simd", simd_path_name(m_cfg.simd)},
          {"precision", precision_name(m_cfg.precision)}};
}

void Mlp::init_params(float* params, uint64_t seed) const {
  SplitMix64 rng{seed * 0x2545F4914F6CDD1Dull + 0x1234567ull};
  for (int l = 0; l < n_layers(); ++l) {
    const int fan_in = m_dims[l], fan_out = m_dims[l + 1];
    const bool last = l == n_layers() - 1;
    const double a = last ? std::sqrt(6.0 / (fan_in + fan_out)) : std::sqrt(6.0 / fan_in);
    float* w = params + m_offsets[l];
    for (size_t i = 0; i < size_t(fan_in) * fan_out; ++i) w[i] = float((2.0 * rng.uniform() - 1.0) * a);
  }
}

double Mlp::flops_per_point_forward() const { return 2.0 * double(m_n_params); }

double Mlp::flops_per_point_backward(bool with_input_gradient) const {
  double f = 4.0 * double(m_n_params);  // dW and dIn of every layer
  if (!with_input_gradient) f -= 2.0 * double(m_dims[0]) * m_dims[1];
  return f;
}

std::vector<ParamGroup> Mlp::param_groups() const {
  std::vector<ParamGroup> g;
  for (int l = 0; l < n_layers(); ++l)
    g.push_back(ParamGroup{m_offsets[l], size_t(m_dims[l]) * m_dims[l + 1], true, false, "layer" + std::to_string(l)});
  return g;
}

void Mlp::random_inputs(double* x, int64_t n, uint64_t seed) const {
  // Encodings feed values in [-1, 1]; both signs exercise the ReLU pattern of the first layer.
  SplitMix64 rng{seed};
  for (int64_t i = 0; i < n * n_inputs(); ++i) x[i] = 2.0 * rng.uniform() - 1.0;
}

void Mlp::forward_reference(const double* x, int64_t n, const double* params, double* y) const {
  const int L = n_layers();
  int max_w = *std::max_element(m_dims.begin(), m_dims.end());
  std::vector<double> a(max_w), b(max_w);
  for (int64_t p = 0; p < n; ++p) {
    std::copy(x + p * m_dims[0], x + (p + 1) * m_dims[0], a.begin());
    for (int l = 0; l < L; ++l) {
      const int ni = m_dims[l], no = m_dims[l + 1];
      const double* w = params + m_offsets[l];
      for (int o = 0; o < no; ++o) {
        // Four partial sums: breaks the add latency chain (the finite-difference test calls this
        // thousands of times); in double the order does not matter at the tested tolerances.
        const double* wo = w + size_t(o) * ni;
        double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
        int i = 0;
        for (; i + 4 <= ni; i += 4) {
          s0 += wo[i] * a[i];
          s1 += wo[i + 1] * a[i + 1];
          s2 += wo[i + 2] * a[i + 2];
          s3 += wo[i + 3] * a[i + 3];
        }
        for (; i < ni; ++i) s0 += wo[i] * a[i];
        const double s = (s0 + s1) + (s2 + s3);
        if (l + 1 < L) {
          b[o] = std::max(s, 0.0);
        } else {
          switch (m_cfg.output_activation) {
            case OutputActivation::kNone: b[o] = s; break;
            case OutputActivation::kSigmoid: b[o] = 1.0 / (1.0 + std::exp(-s)); break;
            case OutputActivation::kExp: b[o] = std::exp(std::clamp(s, -87.0, 88.0)); break;
          }
        }
      }
      std::swap(a, b);
    }
    std::copy(a.begin(), a.begin() + m_dims[L], y + p * m_dims[L]);
  }
}

template <class S>
std::unique_ptr<ModuleContext> Mlp::forward_impl(const float* x, int64_t n, const float* params, float* y,
                                                 bool need_context) const {
  const int L = n_layers();
  const int n_in = m_dims[0], n_out = m_dims[L], width = m_cfg.n_neurons;
  const int64_t n_tiles = (n + kTileRows - 1) / kTileRows;
  // W_l^T [in_l, out_l]: forward vectors run along the outputs.
  std::vector<float> wt(m_n_params);
  for (int l = 0; l < L; ++l) {
    const int ni = m_dims[l], no = m_dims[l + 1];
    const float* w = params + m_offsets[l];
    float* t = wt.data() + m_offsets[l];
    for (int o = 0; o < no; ++o)
      for (int i = 0; i < ni; ++i) t[size_t(i) * no + o] = w[size_t(o) * ni + i];
  }
  std::unique_ptr<MlpContext> ctx;
  if (need_context) {
    ctx = std::make_unique<MlpContext>();
    ctx->n = n;
    ctx->n_pad = n_tiles * kTileRows;
    for (int l = 0; l + 1 < L; ++l) ctx->hidden.push_back(alloc_floats(size_t(ctx->n_pad) * width));
    ctx->z = alloc_floats(size_t(ctx->n_pad) * n_out);
  }
  ThreadPool::global().parallel_for(n_tiles, [&](int64_t t0, int64_t t1, int) {
    std::vector<float> xin(size_t(kTileRows) * n_in), ha, hb, zs(size_t(kTileRows) * n_out);
    if (!ctx) {
      ha.resize(size_t(kTileRows) * width);
      hb.resize(size_t(kTileRows) * width);
    }
    for (int64_t t = t0; t < t1; ++t) {
      const int64_t p0 = t * kTileRows;
      const int n_valid = int(std::min<int64_t>(kTileRows, n - p0));
      const float* in = input_tile(x, p0, n_valid, n_in, xin.data());
      int ld = n_in;
      for (int l = 0; l + 1 < L; ++l) {
        float* out = ctx ? ctx->hidden[l].get() + p0 * width : (l % 2 ? hb.data() : ha.data());
        mlp_kernels::gemm<S, Epilogue::kRelu>(kTileRows, in, ld, wt.data() + m_offsets[l], width, m_dims[l], width,
                                              out, width);
        in = out;
        ld = width;
      }
      float* z = ctx ? ctx->z.get() + p0 * n_out : zs.data();
      mlp_kernels::gemm<S, Epilogue::kNone>(kTileRows, in, ld, wt.data() + m_offsets[L - 1], n_out, m_dims[L - 1],
                                            n_out, z, n_out);
      apply_output_activation<S>(m_cfg.output_activation, int64_t(n_valid) * n_out, z, y + p0 * n_out);
    }
  });
  return ctx;
}

template <class S>
void Mlp::backward_impl(const ModuleContext* context, const float* x, int64_t n, const float* params,
                        const float* d_y, float* d_params, float* d_x) const {
  const auto* ctx = dynamic_cast<const MlpContext*>(context);
  if (!ctx || ctx->n != n || ctx->bf16)
    throw Error("mlp backward: expected the context of a forward pass over the same batch");
  const int L = n_layers();
  const int n_in = m_dims[0], n_out = m_dims[L], width = m_cfg.n_neurons;
  const int64_t n_tiles = (n + kTileRows - 1) / kTileRows;
  ThreadPool& pool = ThreadPool::global();
  const int n_threads = pool.size();
  // Per-thread weight-gradient partials [n_threads, n_params], reduced in thread order below.
  std::vector<float> partial(size_t(n_threads) * m_n_params, 0.0f);
  pool.parallel_for(n_tiles, [&](int64_t t0, int64_t t1, int tid) {
    float* dw = partial.data() + size_t(tid) * m_n_params;
    const int max_w = std::max(width, n_in);
    std::vector<float> xin(size_t(kTileRows) * n_in), dz_out(size_t(kTileRows) * n_out);
    std::vector<float> ga(size_t(kTileRows) * max_w), gb(size_t(kTileRows) * max_w), dxs(size_t(kTileRows) * n_in);
    for (int64_t t = t0; t < t1; ++t) {
      const int64_t p0 = t * kTileRows;
      const int n_valid = int(std::min<int64_t>(kTileRows, n - p0));
      output_activation_backward<S>(m_cfg.output_activation, int64_t(n_valid) * n_out, ctx->z.get() + p0 * n_out,
                                    d_y + p0 * n_out, dz_out.data());
      // Padded rows carry zero gradient so they add nothing to dW.
      std::fill(dz_out.begin() + size_t(n_valid) * n_out, dz_out.end(), 0.0f);
      const float* cur = dz_out.data();
      int ld_cur = n_out;
      bool use_a = true;
      for (int l = L - 1; l >= 0; --l) {
        const float* in = l == 0 ? input_tile(x, p0, n_valid, n_in, xin.data()) : ctx->hidden[l - 1].get() + p0 * width;
        const int ni = m_dims[l], no = m_dims[l + 1];
        mlp_kernels::gemm_atb<S>(kTileRows, cur, ld_cur, no, in, ni, ni, dw + m_offsets[l], ni);
        if (l > 0) {
          float* next = use_a ? ga.data() : gb.data();
          use_a = !use_a;
          mlp_kernels::gemm<S, Epilogue::kReluGrad>(kTileRows, cur, ld_cur, params + m_offsets[l], ni, no, ni, next,
                                                    ni, in, ni);
          cur = next;
          ld_cur = ni;
        } else if (d_x) {
          float* out = n_valid == kTileRows ? d_x + p0 * n_in : dxs.data();
          mlp_kernels::gemm<S, Epilogue::kNone>(kTileRows, cur, ld_cur, params + m_offsets[0], n_in, no, n_in, out,
                                                n_in);
          if (out != d_x + p0 * n_in) std::memcpy(d_x + p0 * n_in, out, sizeof(float) * size_t(n_valid) * n_in);
        }
      }
    }
  });
  for (size_t j = 0; j < m_n_params; ++j) {
    float s = 0.0f;
    for (int t = 0; t < n_threads; ++t) s += partial[size_t(t) * m_n_params + j];
    d_params[j] += s;
  }
}

// bf16 products (core/nn/mlp_bf16.h): the same tiles and thread split as the fp32 path; the kernels
// take whole tiles, the output activation and its derivative stay fp32 here. Weights are
// rounded to bf16 pairs on every call, from the fp32 master weights the optimiser updates
// (tens of thousands of values, negligible next to the products).
template <class S>
std::unique_ptr<ModuleContext> Mlp::forward_bf16(const float* x, int64_t n, const float* params, float* y,
                                                 bool need_context) const {
  const int L = n_layers();
  const int n_in = m_dims[0], n_out = m_dims[L];
  const int ldh = mlp_bf16::even(m_cfg.n_neurons);
  const int64_t n_tiles = (n + kTileRows - 1) / kTileRows;
  const mlp_bf16::Shape shape{L, m_dims.data(), m_offsets.data()};
  mlp_bf16::PackedWeights w;
  mlp_bf16::pack_forward(shape, params, w);
  std::unique_ptr<MlpContext> ctx;
  if (need_context) {
    ctx = std::make_unique<MlpContext>();
    ctx->n = n;
    ctx->n_pad = n_tiles * kTileRows;
    ctx->bf16 = true;
    for (int l = 0; l + 1 < L; ++l) ctx->hidden.push_back(alloc_floats(size_t(ctx->n_pad / 2) * ldh));
    ctx->z = alloc_floats(size_t(ctx->n_pad) * n_out);
  }
  ThreadPool::global().parallel_for(n_tiles, [&](int64_t t0, int64_t t1, int) {
    mlp_bf16::TileScratch scratch(shape);
    std::vector<float> xin(size_t(kTileRows) * n_in), zs(size_t(kTileRows) * n_out);
    std::vector<uint32_t*> hid(size_t(std::max(L - 1, 1)));
    for (int64_t t = t0; t < t1; ++t) {
      const int64_t p0 = t * kTileRows;
      const int n_valid = int(std::min<int64_t>(kTileRows, n - p0));
      const float* in = input_tile(x, p0, n_valid, n_in, xin.data());
      if (ctx)
        for (int l = 0; l + 1 < L; ++l) hid[l] = reinterpret_cast<uint32_t*>(ctx->hidden[l].get()) + p0 / 2 * ldh;
      float* z = ctx ? ctx->z.get() + p0 * n_out : zs.data();
      mlp_bf16::forward_tile(shape, w, in, ctx ? hid.data() : nullptr, z, scratch);
      apply_output_activation<S>(m_cfg.output_activation, int64_t(n_valid) * n_out, z, y + p0 * n_out);
    }
  });
  return ctx;
}

template <class S>
void Mlp::backward_bf16(const ModuleContext* context, const float* x, int64_t n, const float* params,
                        const float* d_y, float* d_params, float* d_x) const {
  const auto* ctx = dynamic_cast<const MlpContext*>(context);
  if (!ctx || ctx->n != n || !ctx->bf16)
    throw Error("mlp backward: expected the context of a forward pass over the same batch");
  const int L = n_layers();
  const int n_in = m_dims[0], n_out = m_dims[L];
  const int ldh = mlp_bf16::even(m_cfg.n_neurons);
  const int64_t n_tiles = (n + kTileRows - 1) / kTileRows;
  const mlp_bf16::Shape shape{L, m_dims.data(), m_offsets.data()};
  mlp_bf16::PackedWeights w;
  mlp_bf16::pack_backward(shape, params, w);
  ThreadPool& pool = ThreadPool::global();
  const int n_threads = pool.size();
  // Per-thread weight-gradient partials [n_threads, n_params], reduced in thread order below.
  std::vector<float> partial(size_t(n_threads) * m_n_params, 0.0f);
  pool.parallel_for(n_tiles, [&](int64_t t0, int64_t t1, int tid) {
    float* dw = partial.data() + size_t(tid) * m_n_params;
    mlp_bf16::TileScratch scratch(shape);
    std::vector<float> xin(size_t(kTileRows) * n_in), dz_out(size_t(kTileRows) * n_out), dxs(size_t(kTileRows) * n_in);
    std::vector<const uint32_t*> hid(size_t(std::max(L - 1, 1)));
    for (int64_t t = t0; t < t1; ++t) {
      const int64_t p0 = t * kTileRows;
      const int n_valid = int(std::min<int64_t>(kTileRows, n - p0));
      output_activation_backward<S>(m_cfg.output_activation, int64_t(n_valid) * n_out, ctx->z.get() + p0 * n_out,
                                    d_y + p0 * n_out, dz_out.data());
      // Padded rows carry zero gradient so they add nothing to dW.
      std::fill(dz_out.begin() + size_t(n_valid) * n_out, dz_out.end(), 0.0f);
      const float* in = input_tile(x, p0, n_valid, n_in, xin.data());
      for (int l = 0; l + 1 < L; ++l)
        hid[l] = reinterpret_cast<const uint32_t*>(ctx->hidden[l].get()) + p0 / 2 * ldh;
      float* dx = d_x ? (n_valid == kTileRows ? d_x + p0 * n_in : dxs.data()) : nullptr;
      mlp_bf16::backward_tile(shape, w, dz_out.data(), in, hid.data(), dw, dx, scratch);
      if (dx && dx != d_x + p0 * n_in) std::memcpy(d_x + p0 * n_in, dx, sizeof(float) * size_t(n_valid) * n_in);
    }
  });
  for (size_t j = 0; j < m_n_params; ++j) {
    float s = 0.0f;
    for (int t = 0; t < n_threads; ++t) s += partial[size_t(t) * m_n_params + j];
    d_params[j] += s;
  }
}

std::unique_ptr<ModuleContext> Mlp::forward(const float* x, int64_t n, const float* params, float* y,
                                            bool need_context) const {
  const bool bf16 = m_precision == Precision::kBf16;
  switch (m_path) {
#if defined(__AVX512F__)
    case SimdPath::kAvx512:
      return bf16 ? forward_bf16<mlp_simd::SimdAvx512>(x, n, params, y, need_context)
                  : forward_impl<mlp_simd::SimdAvx512>(x, n, params, y, need_context);
#endif
#if defined(__AVX2__) && defined(__FMA__)
    case SimdPath::kAvx2:
      return bf16 ? forward_bf16<mlp_simd::SimdAvx2>(x, n, params, y, need_context)
                  : forward_impl<mlp_simd::SimdAvx2>(x, n, params, y, need_context);
#endif
    default:
      return bf16 ? forward_bf16<mlp_simd::SimdScalar>(x, n, params, y, need_context)
                  : forward_impl<mlp_simd::SimdScalar>(x, n, params, y, need_context);
  }
}

void Mlp::backward(const ModuleContext* ctx, const float* x, int64_t n, const float* params, const float* d_y,
                   float* d_params, float* d_x) const {
  const bool bf16 = m_precision == Precision::kBf16;
  switch (m_path) {
#if defined(__AVX512F__)
    case SimdPath::kAvx512:
      return bf16 ? backward_bf16<mlp_simd::SimdAvx512>(ctx, x, n, params, d_y, d_params, d_x)
                  : backward_impl<mlp_simd::SimdAvx512>(ctx, x, n, params, d_y, d_params, d_x);
#endif
#if defined(__AVX2__) && defined(__FMA__)
    case SimdPath::kAvx2:
      return bf16 ? backward_bf16<mlp_simd::SimdAvx2>(ctx, x, n, params, d_y, d_params, d_x)
                  : backward_impl<mlp_simd::SimdAvx2>(ctx, x, n, params, d_y, d_params, d_x);
#endif
    default:
      return bf16 ? backward_bf16<mlp_simd::SimdScalar>(ctx, x, n, params, d_y, d_params, d_x)
                  : backward_impl<mlp_simd::SimdScalar>(ctx, x, n, params, d_y, d_params, d_x);
  }
}

std::unique_ptr<Module> make_mlp(const nlohmann::json& config) {
  if (config.value("type", std::string()) != "mlp") return nullptr;
  return std::make_unique<Mlp>(config);
}

std::vector<nlohmann::json> mlp_registered_configs() {
  auto c = [](int ni, int no, int w, int d, const char* act) {
    return nlohmann::json{{"type", "mlp"},          {"n_input_dims", ni},    {"n_output_dims", no},
                          {"n_neurons", w},         {"n_hidden_layers", d}, {"output_activation", act}};
  };
  return {
      c(32, 16, 64, 1, "none"),     // instant-ngp density net (the field applies trunc_exp to output 0)
      c(32, 3, 64, 2, "sigmoid"),   // instant-ngp colour net
      c(27, 3, 128, 3, "sigmoid"),  // image fit: PE L=6 (2 + 24) + constant 1 -> 3 x 128 -> RGB
      c(3, 3, 16, 0, "none"),       // depth 0: one linear map
      c(5, 1, 16, 1, "exp"),        // density-only net with trunc_exp
      c(16, 4, 32, 2, "exp"),
      c(7, 2, 128, 1, "sigmoid"),
      c(32, 16, 256, 1, "none"),    // widest registered width, one hidden layer
      c(4, 5, 16, 3, "sigmoid"),    // deepest at the narrowest width
      c(33, 17, 64, 3, "none"),     // widths that are not multiples of any SIMD width
  };
}

}  // namespace pleno
