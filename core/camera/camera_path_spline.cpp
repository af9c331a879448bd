#include "core/camera/camera_path_spline.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "core/util/error.h"
#include "core/util/log.h"

namespace pleno {
namespace {

constexpr double kPi = 3.14159265358979323846;

// ---- quaternion helpers ----

// Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion, taking the short way.
Eigen::Vector3d quat_log(Eigen::Quaterniond q) {
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double n = v.norm();
  if (n < 1e-12) return 2.0 * v / std::max(q.w(), 1e-300);
  return v * (2.0 * std::atan2(n, q.w()) / n);
}

Eigen::Quaterniond quat_exp(const Eigen::Vector3d& r) {
  const double theta = r.norm();
  if (theta < 1e-12) return Eigen::Quaterniond(1.0, 0.5 * r.x(), 0.5 * r.y(), 0.5 * r.z()).normalized();
  const Eigen::Vector3d v = r * (std::sin(0.5 * theta) / theta);
  return Eigen::Quaterniond(std::cos(0.5 * theta), v.x(), v.y(), v.z());
}

// Shortest-arc slerp (Eigen's slerp flips the sign of `b` when the dot product is negative).
Eigen::Quaterniond slerp(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b, double u) {
  return a.slerp(u, b).normalized();
}

// Nearest rotation to a 3x3 matrix; false when it is far from one (not rigid, or a reflection).
bool nearest_rotation(const Eigen::Matrix3d& m, Eigen::Matrix3d* r) {
  if (!m.allFinite()) return false;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  *r = svd.matrixU() * svd.matrixV().transpose();
  if (r->determinant() < 0) return false;
  return (m - *r).cwiseAbs().maxCoeff() < 1e-3;
}

// ---- spline helpers ----

// Weighted three-point derivative at a key from the slopes before (over h_prev) and after.
template <class T>
T three_point(const T& d_prev, const T& d_next, double h_prev, double h_next) {
  return (h_next * d_prev + h_prev * d_next) / (h_prev + h_next);
}

// The tangent at a key shortened to at most three times the slower of its two chord velocities
// (the Fritsch-Carlson bound): a short segment next to a long one then does not overshoot or
// loop. Both segments share the limited tangent, so the curve stays C1.
Eigen::Vector3d limit_tangent(const Eigen::Vector3d& m, const Eigen::Vector3d& d_prev, const Eigen::Vector3d& d_next) {
  const double cap = 3.0 * std::min(d_prev.norm(), d_next.norm()), len = m.norm();
  return len > cap ? Eigen::Vector3d(m * (cap / len)) : m;
}

// 5-point Gauss-Legendre nodes and weights on [-1, 1].
constexpr double kGaussX[5] = {0.0, -0.5384693101056831, 0.5384693101056831, -0.9061798459386640, 0.9061798459386640};
constexpr double kGaussW[5] = {0.5688888888888889, 0.4786286704993665, 0.4786286704993665, 0.2369268850561891,
                               0.2369268850561891};
constexpr int kArcSubdivisions = 16;  // quadrature intervals per segment

}  // namespace

// ---- keys and paths ----

Pose CameraKey::pose() const {
  Pose p;
  p.leftCols<3>() = rotation.normalized().toRotationMatrix();
  p.col(3) = position;
  return p;
}

CameraKey CameraKey::from_pose(const Pose& c2w, double fov_y_in, double time_in) {
  CameraKey k;
  k.position = c2w.col(3);
  Eigen::Matrix3d r = c2w.leftCols<3>();
  Eigen::Matrix3d rn;
  if (nearest_rotation(r, &rn)) r = rn;
  k.rotation = Eigen::Quaterniond(r).normalized();
  k.fov_y = fov_y_in;
  k.time = time_in;
  return k;
}

double CameraPath::duration() const {
  if (keys.empty()) return 0.0;
  if (loop) return loop_duration;
  return keys.back().time - keys.front().time;
}

Intrinsics CameraSample::intrinsics(int width, int height) const {
  Intrinsics k;
  k.width = width;
  k.height = height;
  k.fy = focal_from_fov(fov_y, height);
  k.fx = k.fy;
  k.cx = 0.5 * width;
  k.cy = 0.5 * height;
  return k;
}

void validate_camera_path(const CameraPath& path, const std::string& name) {
  if (path.keys.empty()) throw_error(name, "keyframes", "expected at least one keyframe");
  for (size_t i = 0; i < path.keys.size(); ++i) {
    const CameraKey& k = path.keys[i];
    const std::string f = "keyframes[" + std::to_string(i) + "]";
    if (!std::isfinite(k.time)) throw_error(name, f + ".time", "expected a finite time");
    if (!k.position.allFinite()) throw_error(name, f + ".position", "expected finite coordinates");
    if (!k.rotation.coeffs().allFinite() || !(k.rotation.norm() > 1e-6))
      throw_error(name, f + ".rotation", "expected a finite, non-zero quaternion");
    if (!(k.fov_y > 0 && k.fov_y < kPi)) throw_error(name, f + ".fov", "expected a field of view in (0, 180) degrees");
    if (i > 0 && !(k.time > path.keys[i - 1].time))
      throw_error(name, f + ".time",
                  strprintf("expected times to increase: %g does not follow %g", k.time, path.keys[i - 1].time));
  }
  if (path.loop && path.keys.size() > 1) {
    const double span = path.keys.back().time - path.keys.front().time;
    if (!(std::isfinite(path.loop_duration) && path.loop_duration > span))
      throw_error(
          name, "duration",
          strprintf("a loop needs a duration longer than its keys' span (%g s), got %g", span, path.loop_duration));
  }
}

PathSpline::PathSpline(const CameraPath& path) {
  validate_camera_path(path);
  const std::vector<CameraKey>& k = path.keys;
  const int n = int(k.size());
  m_loop = path.loop && n > 1;
  m_constant_speed = path.constant_speed;
  m_t0 = k.front().time;
  m_duration = n > 1 ? path.duration() : 0.0;
  m_single = k.front();
  m_single.rotation.normalize();
  if (n == 1) return;

  // Unwrapped key index i (may be -1 or n for a loop) -> key and time.
  auto key = [&](int i) -> const CameraKey& { return k[size_t(((i % n) + n) % n)]; };
  auto time = [&](int i) {
    const int wraps = i < 0 ? -1 : i / n;
    return key(i).time + wraps * m_duration;
  };
  const int n_seg = m_loop ? n : n - 1;
  // Slopes and relative rotations of the segments (index s runs from key s to key s + 1).
  auto seg_h = [&](int s) { return time(s + 1) - time(s); };
  auto seg_d = [&](int s) { return Eigen::Vector3d((key(s + 1).position - key(s).position) / seg_h(s)); };
  auto seg_f = [&](int s) { return (key(s + 1).fov_y - key(s).fov_y) / seg_h(s); };
  auto seg_r = [&](int s) {
    return Eigen::Vector3d(quat_log(key(s).rotation.normalized().conjugate() * key(s + 1).rotation.normalized()) /
                           seg_h(s));
  };
  std::vector<Eigen::Vector3d> m(static_cast<size_t>(n)), w(static_cast<size_t>(n));
  std::vector<double> g(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const bool has_prev = m_loop || i > 0, has_next = m_loop || i < n - 1;
    if (has_prev && has_next) {
      const double hp = seg_h(i - 1), hn = seg_h(i);
      m[size_t(i)] = limit_tangent(three_point(seg_d(i - 1), seg_d(i), hp, hn), seg_d(i - 1), seg_d(i));
      w[size_t(i)] = limit_tangent(three_point(seg_r(i - 1), seg_r(i), hp, hn), seg_r(i - 1), seg_r(i));
      const double fp = seg_f(i - 1), fn = seg_f(i);
      // Scalar: also flat at a local extremum, so the field of view never overshoots its keys.
      g[size_t(i)] = fp * fn <= 0 ? 0.0
                                  : std::clamp(three_point(fp, fn, hp, hn), -3 * std::min(std::abs(fp), std::abs(fn)),
                                               3 * std::min(std::abs(fp), std::abs(fn)));
    } else if (has_next) {
      m[size_t(i)] = seg_d(i);
      g[size_t(i)] = seg_f(i);
      w[size_t(i)] = seg_r(i);
    } else {
      m[size_t(i)] = seg_d(i - 1);
      g[size_t(i)] = seg_f(i - 1);
      w[size_t(i)] = seg_r(i - 1);
    }
  }
  auto wrap = [&](int i) { return size_t(((i % n) + n) % n); };
  for (int s = 0; s < n_seg; ++s) {
    Segment seg;
    seg.t0 = time(s);
    seg.h = seg_h(s);
    seg.p0 = key(s).position;
    seg.p1 = key(s + 1).position;
    seg.m0 = m[wrap(s)];
    seg.m1 = m[wrap(s + 1)];
    seg.f0 = key(s).fov_y;
    seg.f1 = key(s + 1).fov_y;
    seg.g0 = g[wrap(s)];
    seg.g1 = g[wrap(s + 1)];
    seg.q0 = key(s).rotation.normalized();
    seg.q1 = key(s + 1).rotation.normalized();
    if (seg.q0.dot(seg.q1) < 0) seg.q1.coeffs() = -seg.q1.coeffs();
    seg.a = (seg.q0 * quat_exp(w[wrap(s)] * (seg.h / 3.0))).normalized();
    seg.b = (seg.q1 * quat_exp(-w[wrap(s + 1)] * (seg.h / 3.0))).normalized();
    m_segments.push_back(seg);
  }

  // Arc length table.
  m_arc_t.push_back(m_t0);
  m_arc_s.push_back(0.0);
  for (int s = 0; s < n_seg; ++s) {
    const Segment& seg = m_segments[size_t(s)];
    for (int j = 0; j < kArcSubdivisions; ++j) {
      const double ta = seg.t0 + seg.h * j / kArcSubdivisions, tb = seg.t0 + seg.h * (j + 1) / kArcSubdivisions;
      m_arc_s.push_back(m_arc_s.back() + arc_between(seg, ta, tb));
      m_arc_t.push_back(tb);
      m_arc_segment.push_back(s);
    }
  }
  m_length = m_arc_s.back();
}

int PathSpline::segment_of(double t) const {
  // Last segment starting at or before t.
  auto it =
      std::upper_bound(m_segments.begin(), m_segments.end(), t, [](double v, const Segment& s) { return v < s.t0; });
  const int i = int(it - m_segments.begin()) - 1;
  return std::clamp(i, 0, int(m_segments.size()) - 1);
}

Eigen::Vector3d PathSpline::velocity(const Segment& s, double t) const {
  const double u = (t - s.t0) / s.h;
  const double d00 = 6 * u * u - 6 * u, d10 = 3 * u * u - 4 * u + 1, d01 = -d00, d11 = 3 * u * u - 2 * u;
  return (d00 * s.p0 + d01 * s.p1) / s.h + d10 * s.m0 + d11 * s.m1;
}

double PathSpline::arc_between(const Segment& s, double ta, double tb) const {
  const double half = 0.5 * (tb - ta), mid = 0.5 * (ta + tb);
  double sum = 0;
  for (int i = 0; i < 5; ++i) sum += kGaussW[i] * velocity(s, mid + half * kGaussX[i]).norm();
  return sum * half;
}

double PathSpline::remap(double t) const {
  if (!m_constant_speed || m_segments.empty() || !(m_length > 1e-12) || !(m_duration > 0)) return t;
  double tau = t - m_t0;
  if (m_loop) {
    tau = std::fmod(tau, m_duration);
    if (tau < 0) tau += m_duration;
  } else {
    tau = std::clamp(tau, 0.0, m_duration);
  }
  const double target = tau / m_duration * m_length;
  // Quadrature interval holding the target length.
  auto it = std::upper_bound(m_arc_s.begin(), m_arc_s.end(), target);
  int j = std::clamp(int(it - m_arc_s.begin()) - 1, 0, int(m_arc_segment.size()) - 1);
  const Segment& seg = m_segments[size_t(m_arc_segment[size_t(j)])];
  double lo = m_arc_t[size_t(j)], hi = m_arc_t[size_t(j) + 1];
  const double s_lo = m_arc_s[size_t(j)], s_hi = m_arc_s[size_t(j) + 1];
  if (!(s_hi > s_lo)) return lo;
  double x = lo + (hi - lo) * std::clamp((target - s_lo) / (s_hi - s_lo), 0.0, 1.0);
  // Safeguarded Newton on F(x) = s_lo + arc(lo, x) - target, increasing in x.
  for (int iter = 0; iter < 40; ++iter) {
    const double f = s_lo + arc_between(seg, m_arc_t[size_t(j)], x) - target;
    if (std::abs(f) <= 1e-13 * m_length) break;
    if (f > 0)
      hi = x;
    else
      lo = x;
    const double v = velocity(seg, x).norm();
    double next = v > 0 ? x - f / v : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    x = next;
    if (hi - lo < 1e-15 * std::max(1.0, std::abs(hi))) break;
  }
  return x;
}

CameraSample PathSpline::at(double t) const {
  return at_key_time(remap(t));
}

CameraSample PathSpline::at_key_time(double t) const {
  CameraSample out;
  if (m_segments.empty()) {
    out.c2w = m_single.pose();
    out.fov_y = m_single.fov_y;
    return out;
  }
  if (m_loop) {
    double tau = std::fmod(t - m_t0, m_duration);
    if (tau < 0) tau += m_duration;
    t = m_t0 + tau;
  } else {
    t = std::clamp(t, m_t0, m_t0 + m_duration);
  }
  const Segment& s = m_segments[size_t(segment_of(t))];
  const double u = std::clamp((t - s.t0) / s.h, 0.0, 1.0);
  const double u2 = u * u, u3 = u2 * u;
  const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2, h11 = u3 - u2;
  const Eigen::Vector3d p = h00 * s.p0 + h10 * s.h * s.m0 + h01 * s.p1 + h11 * s.h * s.m1;
  const double fov = h00 * s.f0 + h10 * s.h * s.g0 + h01 * s.f1 + h11 * s.h * s.g1;
  // Spherical de Casteljau.
  const Eigen::Quaterniond b01 = slerp(s.q0, s.a, u), b12 = slerp(s.a, s.b, u), b23 = slerp(s.b, s.q1, u);
  const Eigen::Quaterniond c0 = slerp(b01, b12, u), c1 = slerp(b12, b23, u);
  const Eigen::Quaterniond q = slerp(c0, c1, u);
  out.c2w.leftCols<3>() = q.toRotationMatrix();
  out.c2w.col(3) = p;
  out.fov_y = std::clamp(fov, 1e-3, kPi - 1e-3);
  return out;
}

int path_frame_count(const CameraPath& path, double fps) {
  const double d = path.duration();
  if (path.keys.size() < 2 || !(d > 0) || !(fps > 0)) return 1;
  const long n = std::lround(d * fps);
  return int(std::clamp<long>(path.loop ? n : n + 1, 1, 10'000'000));
}

double path_frame_time(const CameraPath& path, int index, int count) {
  const double d = path.duration(), t0 = path.start_time();
  if (count <= 1) return t0;
  return path.loop ? t0 + d * index / count : t0 + d * index / (count - 1);
}
}  // namespace pleno
