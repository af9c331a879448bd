#include "core/data/import_capture.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <regex>
#include <set>

#include "core/camera/pose_json.h"
#include "core/data/process_runner.h"
#include "core/image/image_io.h"
#include "core/image/video_writer.h"
#include "core/util/crc32.h"
#include "core/util/error.h"
#include "core/util/file_util.h"
#include "core/util/json.h"
#include "core/util/log.h"

namespace fs = std::filesystem;

namespace pleno {
namespace {

const char* const kStageNames[] = {"frames", "features", "matching", "mapping", "refinement", "export"};
constexpr int kStages = 6;
enum Stage { kFrames = 0, kFeatures, kMatching, kMapping, kRefinement, kExport };

using Clock = std::chrono::steady_clock;

struct StageRunner {
  const ImportOptions& o;
  int stage = 0;
  Clock::time_point t0;
  void report(double fraction, const std::string& detail, bool finished = false, bool resumed = false) {
    if (!o.progress) return;
    ImportProgress p;
    p.stage = stage + 1;
    p.stage_count = kStages;
    p.name = kStageNames[stage];
    p.fraction = fraction;
    p.detail = detail;
    p.elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
    if (fraction > 0.02 && fraction < 1) p.eta = p.elapsed * (1 - fraction) / fraction;
    if (finished) p.eta = 0;
    p.finished = finished;
    p.resumed = resumed;
    o.progress(p);
  }
};

// The model folder with the most registered images among DIR/0, DIR/1, ... ("" when none).
std::string largest_model(const fs::path& dir, size_t* images) {
  std::string best;
  *images = 0;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return best;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (!e.is_directory()) continue;
    try {
      const ColmapSparseModel m = read_colmap_model(e.path().string());
      if (m.images.size() > *images) {
        *images = m.images.size();
        best = e.path().string();
      }
    } catch (const Error&) {
    }
  }
  return best;
}

std::string join_names(const std::vector<std::string>& names, size_t max_shown = 12) {
  std::string s;
  for (size_t i = 0; i < names.size() && i < max_shown; ++i) s += (i ? ", " : "") + names[i];
  if (names.size() > max_shown) s += strprintf(", ... (%zu more)", names.size() - max_shown);
  return s;
}

void check_registration(const std::string& model_dir, size_t registered, const std::vector<std::string>& all,
                        const std::vector<std::string>& dropped, ImportMatcher used) {
  if (registered >= 3 && 2 * registered >= all.size()) return;
  std::string hint = "more overlap between neighbouring photos (every part of the scene in 3+ photos), less motion blur";
  if (used != ImportMatcher::kExhaustive) hint = "--matcher exhaustive, " + hint;
  hint += ", more features (--sift-max-size 1600 --sift-max-features 4096), or more images (--frames for a video)";
  throw_error(model_dir, "",
              strprintf("COLMAP registered only %zu of %zu images (needs at least 3 and at least half); not registered: "
                        "%s. Try: %s",
                        registered, all.size(), join_names(dropped).c_str(), hint.c_str()));
}

}  // namespace

int mapper_snapshot_interval(size_t images) { return std::max(2, int(images / 15)); }

bool MapperSnapshots::poll(const std::vector<std::string>& all_images, ImportedScene* out) {
  std::error_code ec;
  if (!fs::is_directory(m_dir, ec)) return false;
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(m_dir, ec)) {
    if (!e.is_directory(ec)) continue;
    const std::string n = e.path().filename().string();
    // Names are zero-padded and grow with time: compare by length, then text.
    auto newer = [](const std::string& a, const std::string& b) {
      return a.size() != b.size() ? a.size() > b.size() : a > b;
    };
    if (m_newest.empty() || newer(n, m_newest)) names.push_back(n);
  }
  std::sort(names.begin(), names.end(), [](const std::string& a, const std::string& b) {
    return a.size() != b.size() ? a.size() > b.size() : a > b;
  });
  for (const std::string& n : names) {
    const std::string dir = (fs::path(m_dir) / n).string();
    try {
      const ColmapSparseModel m = read_colmap_model(dir);
      const std::vector<ColmapPoint> pts = read_colmap_points(dir);
      *out = build_imported_scene(m, pts, all_images, "images", dir);
      m_newest = n;
      ++m_read;
      return true;
    } catch (const std::exception&) {
      // Still being written (or empty): a later poll tries again.
    }
  }
  return false;
}

bool parse_import_matcher(const std::string& s, ImportMatcher* m) {
  if (s == "auto") *m = ImportMatcher::kAuto;
  else if (s == "exhaustive") *m = ImportMatcher::kExhaustive;
  else if (s == "sequential") *m = ImportMatcher::kSequential;
  else return false;
  return true;
}

const char* import_matcher_name(ImportMatcher m) {
  switch (m) {
    case ImportMatcher::kAuto: return "auto";
    case ImportMatcher::kExhaustive: return "exhaustive";
    case ImportMatcher::kSequential: return "sequential";
  }
  return "?";
}

std::string find_colmap(const std::string& override_path) {
  std::string want = override_path;
  if (want.empty())
    if (const char* env = std::getenv("PLENO_COLMAP"); env && *env) want = env;
  const std::string found = find_program(want.empty() ? "colmap" : want);
  if (found.empty())
    throw_error(want.empty() ? "colmap" : want, "",
                "COLMAP not found" + std::string(want.empty() ? " on PATH" : "") +
                    ": pleno import needs COLMAP 3.8 or newer to compute the camera poses; install it with "
                    "`sudo apt-get install colmap` (Debian/Ubuntu; third_party/install_deps.sh does it) or set "
                    "PLENO_COLMAP to the program");
  return found;
}

std::vector<std::pair<std::string, Pose>> read_transforms_poses(const std::string& path) {
  const JsonFile f = read_json(path);
  const JsonField root(f.doc, f.path);
  const JsonField frames = root.member("frames", "expected the frames array");
  const size_t n = frames.array("an array of frames").size();
  std::vector<std::pair<std::string, Pose>> out;
  for (size_t i = 0; i < n; ++i) {
    const JsonField fr = frames.element(i);
    const std::string name = fr.member("file_path", "expected the image path").string();
    const Pose p = parse_pose_matrix(fr.member("transform_matrix", "expected a 4x4 camera-to-world matrix"));
    out.emplace_back(fs::path(name).stem().string(), p);
  }
  return out;
}

TransformsComparison compare_transforms(const std::string& imported, const std::string& reference) {
  const auto a = read_transforms_poses(imported);
  const auto b = read_transforms_poses(reference);
  const std::map<std::string, Pose> ref(b.begin(), b.end());
  TransformsComparison out;
  out.imported = a.size();
  out.reference = b.size();
  std::vector<Pose> pa, pb;
  for (const auto& [name, pose] : a) {
    const auto it = ref.find(name);
    if (it == ref.end()) continue;
    pa.push_back(pose);
    pb.push_back(it->second);
    out.names.push_back(name);
  }
  if (pa.size() < 3)
    throw_error(reference, "frames",
                strprintf("only %zu of the %zu imported images appear in the reference (matched by file name without "
                          "folder and extension); need at least 3",
                          pa.size(), a.size()));
  out.poses = compare_poses(pa, pb);
  return out;
}

ImportResult run_import(const ImportOptions& o) {
  ImportResult res;
  res.stage_names.assign(std::begin(kStageNames), std::end(kStageNames));
  res.stage_seconds.assign(kStages, 0.0);
  res.stage_resumed.assign(kStages, false);
  res.stage_cpu_seconds.assign(kStages, 0.0);
  if (o.out_dir.empty()) throw_error("", "--out", "expected the dataset folder to write");
  if (o.downscale < 1) throw_error("", "--downscale", "expected an integer factor >= 1");
  if (o.frames < 1) throw_error("", "--frames", "expected at least 1");
  if (o.sift_max_image_size < 100 || o.sift_max_features < 100)
    throw_error("", "sift", "expected a SIFT image size and feature count of at least 100");
  if (std::find(std::begin(kImportCameraModels), std::end(kImportCameraModels), o.camera_model) ==
      std::end(kImportCameraModels)) {
    std::string names;
    for (const char* m : kImportCameraModels) names += std::string(names.empty() ? "" : ", ") + m;
    throw_error("", "--camera-model", "\"" + o.camera_model + "\" is not supported; expected one of " + names);
  }
  std::error_code ec;
  if (!fs::exists(o.input, ec)) throw_error(o.input, "", "no such photo folder or video file");
  const bool video = !fs::is_directory(o.input, ec);
  res.from_video = video;
  const std::string colmap = find_colmap(o.colmap);  // before any work: a missing COLMAP fails first
  // The input's contents as far as cheaply known (photo names and sizes; the video's size and
  // modification time) go into the resume key: a changed folder or file starts over. An empty
  // folder fails here, before anything is written.
  std::string listing;
  if (video) {
    listing = strprintf("%llu@%lld", (unsigned long long)fs::file_size(o.input, ec),
                        (long long)fs::last_write_time(o.input, ec).time_since_epoch().count());
  } else {
    for (const std::string& n : list_photos(o.input))
      listing += n + ":" + std::to_string(fs::file_size(fs::path(o.input) / n, ec)) + ";";
  }

  const fs::path out(o.out_dir);
  fs::create_directories(out / "colmap");
  const std::string images_dir = (out / "images").string();
  const std::string log_path = (out / "colmap.log").string();
  const std::string db = (out / "colmap" / "database.db").string();
  const fs::path mapper_dir = out / "colmap" / "mapper";
  const fs::path sparse_dir = out / "colmap" / "sparse" / "0";
  const std::string state_path = (out / "import_state.json").string();
  res.log_path = log_path;
  res.transforms_path = (out / "transforms.json").string();
  res.ply_path = (out / "sparse_points.ply").string();

  // ---- resume state: each stage's key covers its own options and those of every stage before it
  nlohmann::json state = nlohmann::json::object();
  if (fs::is_regular_file(state_path, ec)) {
    try {
      state = nlohmann::json::parse(read_file_text(state_path));
      if (!state.is_object()) state = nlohmann::json::object();
    } catch (const std::exception& e) {
      log_warn(state_path + ": unreadable (" + e.what() + "); starting the import over");
      state = nlohmann::json::object();
    }
  }
  const std::string input_abs = fs::absolute(o.input, ec).lexically_normal().string();
  std::string keys[kStages];
  nlohmann::json key = {{"input", input_abs}, {"video", video}, {"downscale", o.downscale},
                        {"input_crc32", crc32(listing.data(), listing.size())}};
  if (video) key["frames"] = o.frames;
  keys[kFrames] = key.dump();
  key["sift_max_image_size"] = o.sift_max_image_size;
  key["sift_max_features"] = o.sift_max_features;
  // Only when not the default, so imports stopped before the option existed still resume.
  if (o.camera_model != "OPENCV") key["camera_model"] = o.camera_model;
  keys[kFeatures] = key.dump();
  key["matcher"] = import_matcher_name(o.matcher);
  key["overlap"] = o.sequential_overlap;
  keys[kMatching] = key.dump();
  keys[kMapping] = key.dump();
  keys[kRefinement] = key.dump();
  keys[kExport] = key.dump();
  bool still_resuming = true;
  auto done_before = [&](int s) {
    if (!still_resuming) return false;
    const std::string name = kStageNames[s];
    const bool ok = state.contains("stages") && state["stages"].contains(name) &&
                    state["stages"][name].value("key", "") == keys[s];
    if (!ok) still_resuming = false;
    return ok;
  };
  auto save_state = [&](int s, double seconds, const nlohmann::json& extra) {
    nlohmann::json entry = extra;
    entry["key"] = keys[s];
    entry["seconds"] = seconds;
    state["version"] = 1;
    state["stages"][kStageNames[s]] = entry;
    // Later stages depend on this one: forget them.
    for (int t = s + 1; t < kStages; ++t) state["stages"].erase(kStageNames[t]);
    write_file_atomic(state_path, state.dump(2) + "\n");
  };
  auto cancelled = [&] { return o.cancel && o.cancel->load(); };
  auto check_cancel = [&] {
    if (cancelled()) throw_error(o.out_dir, "", "import cancelled");
  };
  const std::vector<std::string> env = {"QT_QPA_PLATFORM=offscreen"};
  auto run_colmap = [&](StageRunner& sr, std::vector<std::string> args,
                        const std::function<void(const std::string&)>& on_line) {
    args.insert(args.begin(), colmap);
    ProcessOptions po;
    po.log_path = log_path;
    po.extra_env = env;
    po.cancel = o.cancel;
    po.on_line = on_line;
    const ProcessResult r = run_process(args, po);
    res.stage_cpu_seconds[size_t(sr.stage)] += r.cpu_seconds;
    if (r.cancelled) throw_error(o.out_dir, "", "import cancelled");
    if (!r.ok()) {
      std::string tail = r.tail;
      if (tail.size() > 700) tail = "..." + tail.substr(tail.size() - 700);
      for (char& c : tail)
        if (c == '\n') c = ' ';
      throw_error(log_path, kStageNames[sr.stage],
                  "colmap " + args[1] + " failed (" + r.how + "); the last output: " + tail);
    }
  };

  // transforms.json of an earlier run is stale once anything re-runs.
  std::vector<std::string> all_images;
  std::map<std::string, double> sharpness;
  ImportMatcher used = o.matcher;

  // ---- 1. frames
  {
    StageRunner sr{o, kFrames, Clock::now()};
    if (done_before(kFrames) && state["stages"]["frames"].contains("images") && fs::is_directory(images_dir, ec)) {
      for (const auto& n : state["stages"]["frames"]["images"]) all_images.push_back(n.get<std::string>());
      res.stage_resumed[kFrames] = true;
      sr.report(1, strprintf("%zu images (done before)", all_images.size()), true, true);
    } else {
      still_resuming = false;
      fs::remove(res.transforms_path, ec);
      fs::remove_all(images_dir, ec);
      FrameProgress fp;
      fp.cancel = o.cancel;
      fp.report = [&](double f, const std::string& d) { sr.report(f, d); };
      const std::vector<ImportedImage> imgs = video ? import_video(o.input, images_dir, o.frames, o.downscale, log_path, fp)
                                                    : import_photos(o.input, images_dir, o.downscale, fp);
      nlohmann::json names = nlohmann::json::array();
      for (const ImportedImage& im : imgs) {
        all_images.push_back(im.name);
        names.push_back(im.name);
      }
      res.stage_seconds[kFrames] = std::chrono::duration<double>(Clock::now() - sr.t0).count();
      save_state(kFrames, res.stage_seconds[kFrames], {{"images", names}});
      sr.report(1, strprintf("%zu images", all_images.size()), true);
    }
  }
  res.input_images = all_images.size();
  if (all_images.size() < 3)
    throw_error(o.input, "", strprintf("%zu image(s); COLMAP needs at least 3 overlapping images", all_images.size()));
  if (used == ImportMatcher::kAuto)
    used = (video || all_images.size() > size_t(kExhaustiveMaxImages)) ? ImportMatcher::kSequential
                                                                        : ImportMatcher::kExhaustive;
  res.matcher_used = used;
  check_cancel();

  // ---- 2. features
  {
    StageRunner sr{o, kFeatures, Clock::now()};
    if (done_before(kFeatures) && fs::is_regular_file(db, ec)) {
      res.stage_resumed[kFeatures] = true;
      sr.report(1, "done before", true, true);
    } else {
      still_resuming = false;
      fs::remove(res.transforms_path, ec);
      fs::remove(db, ec);
      fs::remove(db + "-wal", ec);
      fs::remove(db + "-shm", ec);
      // One shared camera when every image has the same size (COLMAP refuses otherwise).
      std::set<std::pair<int, int>> sizes;
      for (const std::string& n : all_images) {
        const ImageInfo info = probe_image((fs::path(images_dir) / n).string());
        sizes.insert({info.width, info.height});
      }
      const bool single = sizes.size() == 1;
      if (!single) log_warn(strprintf("%zu different image sizes: one camera per image", sizes.size()));
      static const std::regex re(R"(Processed file \[(\d+)/(\d+)\])");
      run_colmap(sr,
                 {"feature_extractor", "--database_path", db, "--image_path", images_dir,
                  "--ImageReader.camera_model", o.camera_model, "--ImageReader.single_camera", single ? "1" : "0",
                  "--SiftExtraction.use_gpu", "0", "--SiftExtraction.num_threads", std::to_string(o.threads),
                  "--SiftExtraction.max_image_size", std::to_string(o.sift_max_image_size),
                  "--SiftExtraction.max_num_features", std::to_string(o.sift_max_features)},
                 [&](const std::string& l) {
                   std::smatch m;
                   if (std::regex_search(l, m, re)) {
                     const double i = std::stod(m[1]), n = std::stod(m[2]);
                     sr.report(i / n, strprintf("%d/%d images", int(i), int(n)));
                   }
                 });
      res.stage_seconds[kFeatures] = std::chrono::duration<double>(Clock::now() - sr.t0).count();
      save_state(kFeatures, res.stage_seconds[kFeatures], {{"single_camera", single}});
      sr.report(1, "", true);
    }
  }
  check_cancel();

  // ---- 3. matching
  {
    StageRunner sr{o, kMatching, Clock::now()};
    if (done_before(kMatching)) {
      res.stage_resumed[kMatching] = true;
      sr.report(1, "done before", true, true);
    } else {
      still_resuming = false;
      fs::remove(res.transforms_path, ec);
      std::vector<std::string> args;
      if (used == ImportMatcher::kExhaustive) {
        // Blocks of 10 images (COLMAP's default is 50) so progress shows for small captures too;
        // every pair is still matched once.
        args = {"exhaustive_matcher", "--database_path", db, "--SiftMatching.use_gpu", "0",
                "--SiftMatching.num_threads", std::to_string(o.threads), "--ExhaustiveMatching.block_size", "10"};
      } else {
        args = {"sequential_matcher", "--database_path", db, "--SiftMatching.use_gpu", "0",
                "--SiftMatching.num_threads", std::to_string(o.threads), "--SequentialMatching.overlap",
                std::to_string(o.sequential_overlap), "--SequentialMatching.quadratic_overlap", "1",
                "--SequentialMatching.loop_detection", "0"};
      }
      static const std::regex block(R"(Matching block \[(\d+)/(\d+), (\d+)/(\d+)\])");
      static const std::regex image(R"(Matching image \[(\d+)/(\d+)\])");
      run_colmap(sr, args, [&](const std::string& l) {
        std::smatch m;
        if (std::regex_search(l, m, block)) {
          const double i = std::stod(m[1]), ni = std::stod(m[2]), j = std::stod(m[3]), nj = std::stod(m[4]);
          sr.report(((i - 1) * nj + (j - 1)) / (ni * nj), strprintf("block %d/%d", int((i - 1) * nj + j), int(ni * nj)));
        } else if (std::regex_search(l, m, image)) {
          const double i = std::stod(m[1]), n = std::stod(m[2]);
          sr.report((i - 1) / n, strprintf("image %d/%d", int(i), int(n)));
        }
      });
      res.stage_seconds[kMatching] = std::chrono::duration<double>(Clock::now() - sr.t0).count();
      save_state(kMatching, res.stage_seconds[kMatching], {{"matcher", import_matcher_name(used)}});
      sr.report(1, import_matcher_name(used), true);
    }
  }
  check_cancel();

  auto scene_of = [&](const std::string& model_dir) {
    const ColmapSparseModel m = read_colmap_model(model_dir);
    return build_imported_scene(m, read_colmap_points(model_dir), all_images, "images", model_dir);
  };

  // ---- 4. mapping
  std::string mapped;
  {
    StageRunner sr{o, kMapping, Clock::now()};
    size_t n_reg = 0;
    if (done_before(kMapping) && !(mapped = largest_model(mapper_dir, &n_reg)).empty()) {
      res.stage_resumed[kMapping] = true;
      sr.report(1, strprintf("%zu images registered (done before)", n_reg), true, true);
    } else {
      still_resuming = false;
      fs::remove(res.transforms_path, ec);
      fs::remove_all(mapper_dir, ec);
      fs::create_directories(mapper_dir);
      // The growing model every few registered images, for on_model (the viewer draws it).
      const fs::path snapshot_dir = out / "colmap" / "snapshots";
      static const std::regex reg(R"(Registering image #(\d+) \((\d+)\))");
      const double total = double(all_images.size());
      // One mapper run into `dir` (emptied first), with `extra` options; progress runs from
      // `from` to `to` of the stage. `reached`: the furthest it got, where a second run starts
      // (the bar never steps back).
      double reached = 0;
      auto map_into = [&](const fs::path& dir, const std::vector<std::string>& extra, double from, double to) {
        fs::remove_all(dir, ec);
        fs::create_directories(dir);
        fs::remove_all(snapshot_dir, ec);
        fs::create_directories(snapshot_dir);
        MapperSnapshots snapshots(snapshot_dir.string());
        Clock::time_point last_poll = Clock::now();
        std::vector<std::string> args = {"mapper", "--database_path", db, "--image_path", images_dir,
                                         "--output_path", dir.string(), "--Mapper.num_threads",
                                         std::to_string(o.threads)};
        args.insert(args.end(), extra.begin(), extra.end());
        if (o.on_model) {
          args.insert(args.end(), {"--Mapper.snapshot_path", snapshot_dir.string(), "--Mapper.snapshot_images_freq",
                                   std::to_string(mapper_snapshot_interval(all_images.size()))});
        }
        run_colmap(sr, args,
                   [&](const std::string& l) {
                     // A snapshot is complete some lines after COLMAP announces it; look at most
                     // every 0.3 s (the mapper prints thousands of lines).
                     if (o.on_model && Clock::now() - last_poll > std::chrono::milliseconds(300)) {
                       last_poll = Clock::now();
                       ImportedScene snap;
                       if (snapshots.poll(all_images, &snap)) o.on_model(snap);
                     }
                     std::smatch m;
                     if (std::regex_search(l, m, reg)) {
                       const double k = std::stod(m[2]);
                       // The last 10% is the final global bundle adjustment after the last registration.
                       reached = std::max(reached, from + (to - from) * std::min(0.9, 0.9 * k / total));
                       sr.report(reached, strprintf("%d/%d images registered", int(k), int(total)));
                     }
                   });
        fs::remove_all(snapshot_dir, ec);  // only the viewer's preview needed them
      };
      map_into(mapper_dir, {}, 0.0, 1.0);
      mapped = largest_model(mapper_dir, &n_reg);
      if (n_reg < all_images.size()) {
        // COLMAP's incremental mapper is not deterministic with several threads, and now and
        // then it stalls partway around a capture that registers whole in other runs (the GUI
        // import test under load: 17 of its 36 photos). One more run with relaxed registration
        // thresholds; the larger model is kept.
        const size_t first = n_reg;
        sr.report(reached, strprintf("%zu/%zu images registered; mapping again with relaxed thresholds", first,
                                     all_images.size()));
        log_warn(strprintf("import: COLMAP registered %zu of %zu images; mapping again with relaxed thresholds", first,
                           all_images.size()));
        const fs::path retry_dir = out / "colmap" / "mapper_retry";
        map_into(retry_dir,
                 {"--Mapper.abs_pose_min_num_inliers", "15", "--Mapper.abs_pose_min_inlier_ratio", "0.15",
                  "--Mapper.max_reg_trials", "6", "--Mapper.init_min_tri_angle", "8"},
                 reached, 1.0);
        size_t n_retry = 0;
        largest_model(retry_dir, &n_retry);
        if (n_retry > first) {
          fs::remove_all(mapper_dir, ec);
          fs::rename(retry_dir, mapper_dir);
          mapped = largest_model(mapper_dir, &n_reg);
        } else {
          fs::remove_all(retry_dir, ec);
        }
        log_info(strprintf("import: the second mapping registered %zu of %zu images (the first %zu); kept %zu", n_retry,
                           all_images.size(), first, n_reg));
      }
      if (mapped.empty())
        throw_error(log_path, "mapping",
                    strprintf("COLMAP reconstructed nothing from the %zu images (no initial image pair with enough "
                              "matches). Try: --matcher exhaustive, more overlap between neighbouring photos, less "
                              "motion blur, more texture in the scene",
                              all_images.size()));
      res.stage_seconds[kMapping] = std::chrono::duration<double>(Clock::now() - sr.t0).count();
      const ImportedScene sc = scene_of(mapped);
      check_registration(mapped, sc.registered.size(), all_images, sc.dropped, used);
      if (o.on_model) o.on_model(sc);
      save_state(kMapping, res.stage_seconds[kMapping], {{"model", mapped}, {"registered", sc.registered.size()}});
      sr.report(1, strprintf("%zu/%zu images registered", sc.registered.size(), all_images.size()), true);
    }
  }
  check_cancel();

  // ---- 5. refinement
  {
    StageRunner sr{o, kRefinement, Clock::now()};
    if (done_before(kRefinement) && fs::is_directory(sparse_dir, ec)) {
      res.stage_resumed[kRefinement] = true;
      sr.report(1, "done before", true, true);
    } else {
      still_resuming = false;
      fs::remove(res.transforms_path, ec);
      const fs::path tmp = out / "colmap" / "sparse_refining";
      fs::remove_all(tmp, ec);
      fs::create_directories(tmp);
      static const std::regex it(R"(^\s*(\d+)\s+[-+0-9.e]+\s+[-+0-9.e]+)");
      run_colmap(sr,
                 {"bundle_adjuster", "--input_path", mapped, "--output_path", tmp.string(),
                  "--BundleAdjustment.refine_principal_point", "1"},
                 [&](const std::string& l) {
                   std::smatch m;
                   if (std::regex_search(l, m, it)) sr.report(-1, "iteration " + m[1].str());
                 });
      fs::remove_all(sparse_dir, ec);
      fs::create_directories(sparse_dir.parent_path());
      fs::rename(tmp, sparse_dir);
      res.stage_seconds[kRefinement] = std::chrono::duration<double>(Clock::now() - sr.t0).count();
      save_state(kRefinement, res.stage_seconds[kRefinement], nlohmann::json::object());
      sr.report(1, "", true);
    }
  }
  check_cancel();

  // ---- 6. export
  {
    StageRunner sr{o, kExport, Clock::now()};
    const bool was_done = done_before(kExport) && fs::is_regular_file(res.transforms_path, ec);
    res.scene = scene_of(sparse_dir.string());
    check_registration(sparse_dir.string(), res.scene.registered.size(), all_images, res.scene.dropped, used);
    if (was_done) {
      res.stage_resumed[kExport] = true;
      sr.report(1, "done before", true, true);
    } else {
      write_point_cloud_ply(res.ply_path, res.scene.points, res.scene.colours);
      write_file_atomic(res.transforms_path, res.scene.transforms.dump(2) + "\n");
      res.stage_seconds[kExport] = std::chrono::duration<double>(Clock::now() - sr.t0).count();
      save_state(kExport, res.stage_seconds[kExport], nlohmann::json::object());
      sr.report(1, strprintf("%zu cameras, %zu points", res.scene.registered.size(), res.scene.points.size()), true);
    }
    if (o.on_model) o.on_model(res.scene);
  }
  return res;
}

}  // namespace pleno
