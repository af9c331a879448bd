// pleno fit-image IMAGE: the 2D image-fitting exercise (coordinate MLP, pixel (x, y) -> RGB),
// driven by core/image_fit. Writes the reconstruction, a target|reconstruction|error strip,
// metrics.csv and a PSNR-vs-time plot; --compare runs none, pe and hash back to back.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>

#include "app/commands.h"
#include "core/image/metrics.h"
#include "core/util/error.h"
#include "core/study/image_fit.h"
#include "core/image/image_io.h"
#include "core/util/log.h"
#include "core/image/plot.h"
#include "core/util/thread_pool.h"

namespace pleno::app {

namespace {

struct FitImageArgs {
  std::string image, out_dir = "fit_image_out", encoding = "pe", loss = "l2";
  std::string precision;  // empty: the per-encoding default
  int pe = 6, hidden = 0, layers = -1, width = -1, threads = 0;
  int64_t iters = 10000, batch = -1, log_every = 0;
  double seconds = 0, lr = 0, huber_delta = 0.1;
  uint64_t seed = 0;
  bool json = false, compare = false, quiet = false;
};

struct RunResult {
  std::string encoding;
  int64_t iterations = 0;
  double seconds = 0, psnr = 0;
  std::vector<double> t, p;  // PSNR curve against training seconds
  int width = 0, height = 0;
};

// EXR targets are linear; shown through a 1/2.2 gamma in the PNGs (PSNR stays on linear values).
ImageU8 display(const ImageF& img, bool linear) {
  if (!linear) return to_u8(img);
  ImageF g = img;
  for (float& v : g.data) v = std::pow(std::clamp(v, 0.0f, 1.0f), 1.0f / 2.2f);
  return to_u8(g);
}

// target | reconstruction | error (|difference| x 4, per channel), side by side.
ImageU8 comparison_strip(const ImageF& target, const ImageF& recon, bool linear) {
  const ImageU8 a = display(target, linear), b = display(recon, linear);
  ImageF err(target.width, target.height, 3);
  for (size_t i = 0; i < err.data.size(); ++i) err.data[i] = std::min(1.0f, 4.0f * std::abs(target.data[i] - recon.data[i]));
  const ImageU8 e = to_u8(err);
  const int gap = 4, w = target.width;
  ImageU8 out(3 * w + 2 * gap, target.height, 3, 255);
  for (int y = 0; y < target.height; ++y)
    for (int k = 0; k < 3; ++k) {
      const ImageU8& src = k == 0 ? a : k == 1 ? b : e;
      std::copy_n(src.pixel(0, y), size_t(w) * 3, out.pixel(k * (w + gap), y));
    }
  return out;
}

RunResult run_one(const FitImageArgs& a, FitEncoding enc, const ImageF& target, bool linear, const std::string& dir) {
  ImageFitConfig cfg;
  cfg.encoding = enc;
  cfg.pe_octaves = a.pe;
  cfg.hidden = a.hidden;
  cfg.layers = a.layers;
  cfg.lr = float(a.lr);
  cfg.batch = a.batch;
  cfg.seed = a.seed;
  if (!a.precision.empty()) cfg.precision = precision_from_string(a.precision, "precision");
  if (a.loss == "huber") {
    cfg.loss.type = LossType::kHuber;
    cfg.loss.huber_delta = float(a.huber_delta);
  }
  ImageFitter fit(target, cfg);
  const ImageFitConfig& c = fit.config();
  const bool full = c.batch == 0;
  if (!a.quiet)
    std::printf("fit-image: %s, %dx%d px, MLP %d x %d (%zu params, %s), lr %g, %s, up to %lld iterations%s\n",
                fit_encoding_name(enc), target.width, target.height, c.layers, c.hidden, fit.n_params(),
                precision_name(fit.mlp_precision()), c.lr,
                full ? "full batch" : strprintf("batch %lld", (long long)c.batch).c_str(), (long long)a.iters,
                a.seconds > 0 ? strprintf(", at most %.1f s", a.seconds).c_str() : "");
  std::filesystem::create_directories(dir);
  std::ofstream csv(dir + "/metrics.csv");
  if (!csv) throw Error(error_text(dir + "/metrics.csv", "", "cannot write"));
  csv << "iteration,seconds,loss,psnr\n";
  const int64_t log_every = a.log_every > 0 ? a.log_every : std::max<int64_t>(1, full ? a.iters / 200 : 25);
  const int64_t print_every = std::max<int64_t>(log_every, a.iters / 10);
  RunResult r;
  r.encoding = fit_encoding_name(enc);
  r.width = target.width;
  r.height = target.height;
  auto record = [&](const ImageFitStepResult& s, bool print) {
    // Full batch: the step's own loss is the whole image's (before its update). Mini-batch:
    // evaluate the whole image (not counted as training time).
    const double psnr = full && c.loss.type == LossType::kL2 ? s.batch_psnr : fit.evaluate_psnr();
    csv << s.iteration << ',' << s.seconds << ',' << s.loss << ',' << psnr_for_report(psnr) << '\n';
    r.t.push_back(s.seconds);
    r.p.push_back(psnr_for_report(psnr));
    if (print && !a.quiet)
      std::printf("iter %7lld  loss %.6f  psnr %6.2f dB  %7.2f s\n", (long long)s.iteration, s.loss,
                  psnr_for_report(psnr), s.seconds);
    std::fflush(stdout);
  };
  ImageFitStepResult s;
  int64_t skipped = 0;
  while (fit.iteration() < a.iters && (a.seconds <= 0 || fit.train_seconds() < a.seconds)) {
    s = fit.step();
    skipped += s.skipped;
    if (s.iteration % log_every == 0 || s.iteration == 1) record(s, s.iteration % print_every == 0 || s.iteration == 1);
  }
  if (skipped > 0) log_warn(strprintf("fit-image: %lld steps skipped for non-finite gradients", (long long)skipped));
  const ImageF recon = fit.render();
  r.iterations = fit.iteration();
  r.seconds = fit.train_seconds();
  r.psnr = psnr_from_mse(mse(recon.data.data(), target.data.data(), int64_t(recon.data.size())));
  r.t.push_back(r.seconds);
  r.p.push_back(psnr_for_report(r.psnr));
  csv << r.iterations << ',' << r.seconds << ',' << s.loss << ',' << psnr_for_report(r.psnr) << '\n';
  write_png(dir + "/reconstruction.png", display(recon, linear));
  write_png(dir + "/comparison.png", comparison_strip(target, recon, linear));
  PlotOptions po;
  po.title = std::string("fit-image ") + r.encoding;
  po.x_label = "training seconds";
  po.y_label = "PSNR (dB)";
  PlotSeries ps;
  ps.name = r.encoding;
  ps.x = r.t;
  ps.y = r.p;
  write_png(dir + "/psnr.png", plot_lines({ps}, po));
  if (!a.quiet)
    std::printf("%s: %lld iterations in %.2f s, PSNR %.2f dB (whole image); wrote %s/{reconstruction,comparison,psnr}.png, metrics.csv\n",
                r.encoding.c_str(), (long long)r.iterations, r.seconds, psnr_for_report(r.psnr), dir.c_str());
  return r;
}

nlohmann::json result_json(const RunResult& r) {
  return {{"encoding", r.encoding}, {"iterations", r.iterations}, {"seconds", r.seconds},
          {"psnr", psnr_for_report(r.psnr)}, {"width", r.width}, {"height", r.height}};
}

}  // namespace

Action add_fit_image_command(CLI::App& root) {
  CLI::App* sub = root.add_subcommand(
      "fit-image",
      "The 2D image-fitting exercise: fit IMAGE with a coordinate MLP, pixel (x, y) -> RGB. Defaults: none/pe on the "
      "image resized to 128 px wide, MLP 3 hidden layers x 128 with bf16 products (where the CPU has avx512_bf16), "
      "lr 1e-3, full batch; hash on the full image, 16 levels x 2 features, 2^20 rows, MLP 2 x 64 in fp32, lr 1e-2, "
      "batches of 2^16 random pixels. EXR input is linear: "
      "divided by its maximum when that exceeds 1, PSNR reported on that [0, 1] scale, PNGs shown with gamma 1/2.2.");
  auto a = std::make_shared<FitImageArgs>();
  sub->add_option("IMAGE", a->image, "PNG, JPEG or EXR image")->required();
  sub->add_option("--encoding", a->encoding, "none | pe | hash")
      ->check(CLI::IsMember({"none", "pe", "hash"}))
      ->capture_default_str();
  sub->add_option("--pe", a->pe, "Positional-encoding octaves L")->check(CLI::Range(1, 20))->capture_default_str();
  sub->add_option("--hidden", a->hidden, "MLP width (default: 128 for none/pe, 64 for hash)")->check(CLI::Range(1, 1024));
  sub->add_option("--layers", a->layers, "MLP hidden layers (default: 3 for none/pe, 2 for hash)")->check(CLI::Range(0, 16));
  sub->add_option("--iters", a->iters, "Training iterations")->check(CLI::Range(int64_t(1), int64_t(1) << 40))->capture_default_str();
  sub->add_option("--seconds", a->seconds, "Training time budget in seconds (0 = none); stops at --iters or this")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--lr", a->lr, "Adam learning rate (default: 1e-3 none/pe, 1e-2 hash)")->check(CLI::PositiveNumber);
  sub->add_option("--batch", a->batch, "Pixels per step, 0 = full batch (default: full for none/pe, 2^16 for hash)")
      ->check(CLI::Range(int64_t(0), int64_t(1) << 30));
  sub->add_option("--width", a->width, "Resize to this width first, 0 = keep (default: 128 for none/pe, keep for hash)")
      ->check(CLI::Range(0, 1 << 15));
  sub->add_option("--out", a->out_dir, "Output folder")->capture_default_str();
  sub->add_option("--seed", a->seed, "Seed of the initialisation and the batch sampling")->capture_default_str();
  sub->add_option("--precision", a->precision,
                  "MLP matrix products: fp32, or bf16 (bf16 dot products with fp32 accumulation; needs avx512_bf16, "
                  "else runs fp32). Default: bf16 for none/pe, fp32 for hash")
      ->check(CLI::IsMember({"fp32", "bf16"}));
  sub->add_option("--loss", a->loss, "l2 | huber")->check(CLI::IsMember({"l2", "huber"}))->capture_default_str();
  sub->add_option("--huber-delta", a->huber_delta, "Huber delta")->check(CLI::PositiveNumber)->capture_default_str();
  sub->add_option("--log-every", a->log_every, "Iterations between metrics.csv rows (default: iters/200, 25 for mini-batch)")
      ->check(CLI::Range(int64_t(1), int64_t(1) << 40));
  sub->add_option("--threads", a->threads, "Worker threads (0 = all cores)")->check(CLI::Range(0, 256));
  sub->add_flag("--json", a->json, "Print one JSON object as the last stdout line (iterations, seconds, psnr)");
  sub->add_flag("--compare", a->compare, "Run none, pe and hash back to back and plot all three PSNR curves");
  sub->add_flag("--quiet", a->quiet, "No progress lines");
  return [a] {
    if (a->threads > 0) ThreadPool::set_global_threads(a->threads);
    const ImageF raw = read_image(a->image);
    const bool linear = sniff_image_format(a->image) == ImageFormat::kExr;
    float scale = 1;
    const ImageF full = rgb_target_for_fit(raw, &scale);
    if (scale != 1.0f && !a->quiet)
      std::printf("fit-image: %s has values up to %g: fitting value / %g (PSNR on that [0, 1] scale)\n",
                  a->image.c_str(), scale, scale);
    auto target_for = [&](FitEncoding e) {
      int w = a->width;
      if (w < 0) w = (e == FitEncoding::kHashGrid && !a->compare) ? 0 : 128;
      if (w == 0 || w == full.width) return full;
      const int h = std::max(1, int(std::lround(double(full.height) * w / full.width)));
      ImageF r = resize(full, w, h);
      for (float& v : r.data) v = std::clamp(v, 0.0f, 1.0f);  // resampling filters may overshoot
      return r;
    };
    if (!a->compare) {
      const FitEncoding e = fit_encoding_from_string(a->encoding);
      const RunResult r = run_one(*a, e, target_for(e), linear, a->out_dir);
      if (a->json) std::printf("%s\n", result_json(r).dump().c_str());
      return 0;
    }
    std::vector<RunResult> runs;
    for (FitEncoding e : {FitEncoding::kNone, FitEncoding::kFrequency, FitEncoding::kHashGrid})
      runs.push_back(run_one(*a, e, target_for(e), linear, a->out_dir + "/" + fit_encoding_name(e)));
    PlotOptions po;
    po.title = "fit-image: PSNR against time";
    po.x_label = "training seconds";
    po.y_label = "PSNR (dB)";
    std::vector<PlotSeries> series;
    nlohmann::json j = {{"runs", nlohmann::json::array()}};
    for (const auto& r : runs) {
      PlotSeries s;
      s.name = r.encoding == "pe" ? strprintf("pe L=%d", a->pe) : r.encoding;
      s.x = r.t;
      s.y = r.p;
      series.push_back(s);
      j["runs"].push_back(result_json(r));
    }
    write_png(a->out_dir + "/compare_psnr.png", plot_lines(series, po));
    if (!a->quiet) std::printf("wrote %s/compare_psnr.png\n", a->out_dir.c_str());
    if (a->json) std::printf("%s\n", j.dump().c_str());
    return 0;
  };
}

}  // namespace pleno::app
