// Serial chains from URDF (urdfdom) and their Newton–Euler regressors; the equations are at
// the top of bayesid/rbd/chain.hpp.
#include "bayesid/rbd/chain.hpp"

#include <console_bridge/console.h>
#include <dlfcn.h>
#include <fmt/format.h>
#include <urdf_parser/urdf_parser.h>

#include <Eigen/QR>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <mutex>
#include <random>
#include <set>
#include <string_view>
#include <utility>

namespace bayesid::rbd {

namespace {

using Matrix610 = Eigen::Matrix<double, 6, 10>;

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return s;
}

// I v = L(v) [Ixx, Ixy, Ixz, Iyy, Iyz, Izz]ᵀ
Eigen::Matrix<double, 3, 6> inertia_map(const Eigen::Vector3d& v) {
  Eigen::Matrix<double, 3, 6> l;
  l << v.x(), v.y(), v.z(), 0.0, 0.0, 0.0,  //
      0.0, v.x(), 0.0, v.y(), v.z(), 0.0,   //
      0.0, 0.0, v.x(), 0.0, v.y(), v.z();
  return l;
}

// [f; n] = A π_l for a link with angular velocity w, angular acceleration dw and linear
// acceleration a of its origin (all in its frame).
void link_matrix(const Eigen::Vector3d& w, const Eigen::Vector3d& dw, const Eigen::Vector3d& a, Matrix610& m) {
  m.setZero();
  const Eigen::Matrix3d wx = skew(w);
  m.block<3, 1>(0, 0) = a;
  m.block<3, 3>(0, 1) = skew(dw) + wx * wx;
  m.block<3, 3>(3, 1) = -skew(a);
  m.block<3, 6>(3, 4) = inertia_map(dw) + wx * inertia_map(w);
}

// Move a block of wrenches from a link frame to its parent's: f' = R f, n' = R n + p × f'.
void to_parent(const Eigen::Matrix3d& r, const Eigen::Vector3d& p, Matrix610& b) {
  const Eigen::Matrix<double, 3, 10> f = r * b.topRows<3>();
  b.bottomRows<3>() = r * b.bottomRows<3>() + skew(p) * f;
  b.topRows<3>() = f;
}

// Per-thread kinematics scratch (sized on first use per chain length: no allocation after).
struct Kinematics {
  std::vector<Eigen::Matrix3d> r;
  std::vector<Eigen::Vector3d> p, w, dw, a;
  void resize(std::size_t n) {
    if (r.size() == n) return;
    r.resize(n);
    p.resize(n);
    w.resize(n);
    dw.resize(n);
    a.resize(n);
  }
};

Kinematics& scratch(std::size_t n) {
  thread_local Kinematics k;
  k.resize(n);
  return k;
}

void joint_transform(const Link& link, double q, Eigen::Matrix3d& r, Eigen::Vector3d& p) {
  r = link.rotation;
  p = link.offset;
  if (link.type == JointType::revolute)
    r = link.rotation * Eigen::AngleAxisd(q, link.axis).toRotationMatrix();
  else if (link.type == JointType::prismatic)
    p = link.offset + link.rotation * (link.axis * q);
}

// Captures urdfdom's error text (console_bridge) instead of letting it print to stderr.
class CaptureErrors final : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR && first.empty()) first = text;
  }
  std::string first;
};

// urdfdom logs a value it cannot parse through console_bridge's printf-style log with the
// value inside the format string (CONSOLE_BRIDGE_logError(e.what()) in its pose, geometry
// and inertial parsers), so a '%' there is read as a conversion: "%2$877ed" in an xyz
// aborted the process (glibc: "invalid %N$ use"; found by fuzz_urdf), and "%n" would write
// memory. No number contains '%': a '%' inside a tag — or a character reference to it,
// &#37; / &#x25; — is refused before urdfdom sees the text, except in a mesh's `filename`
// (never parsed as a number; "%20" is common there). Comments and CDATA are skipped.
void refuse_format_text(const std::string& text, const std::string& source) {
  const std::size_t n = text.size();
  std::size_t line = 1;
  const auto fail = [&](const std::string& where) {
    throw DataError(fmt::format("line {}: '%' {} (urdfdom would read it as a printf format; no URDF number "
                                "contains '%')",
                                line, where),
                    source);
  };
  // Skips to the end of `close` from i, counting lines; returns the index after it.
  const auto skip = [&](std::size_t i, std::string_view close) {
    const std::size_t e = text.find(close, i);
    const std::size_t end = e == std::string::npos ? n : e + close.size();
    line += static_cast<std::size_t>(std::count(text.begin() + static_cast<std::ptrdiff_t>(i),
                                                text.begin() + static_cast<std::ptrdiff_t>(end), '\n'));
    return end;
  };
  // The value of a numeric character reference starting at i ("&#37;", "&#x25;"), or -1.
  const auto reference = [&](std::size_t i) -> long {
    if (i + 2 >= n || text[i] != '&' || text[i + 1] != '#') return -1;
    std::size_t k = i + 2;
    const bool hex = k < n && (text[k] == 'x' || text[k] == 'X');
    if (hex) ++k;
    long v = 0;
    std::size_t digits = 0;
    for (; k < n && digits < 12; ++k, ++digits) {
      const char c = text[k];
      int d = -1;
      if (c >= '0' && c <= '9') d = c - '0';
      else if (hex && c >= 'a' && c <= 'f') d = c - 'a' + 10;
      else if (hex && c >= 'A' && c <= 'F') d = c - 'A' + 10;
      if (d < 0) break;
      v = v * (hex ? 16 : 10) + d;
    }
    return digits > 0 ? v : -1;
  };
  std::size_t i = 0;
  while (i < n) {
    const char ch = text[i];
    if (ch == '\n') ++line;
    if (ch != '<') {
      ++i;
      continue;
    }
    if (text.compare(i, 4, "<!--") == 0) {
      i = skip(i + 4, "-->");
      continue;
    }
    if (text.compare(i, 9, "<![CDATA[") == 0) {
      i = skip(i + 9, "]]>");
      continue;
    }
    // A tag: attribute names and values up to the closing '>' outside quotes.
    std::string token, last, attribute;  // the name being read, the last one read, the value's
    std::size_t j = i + 1;
    for (; j < n && text[j] != '>'; ++j) {
      const char c = text[j];
      if (c == '\n') ++line;
      if (c == '%') fail("inside a tag");
      if (c == '"' || c == '\'') {
        std::size_t k = j + 1;
        for (; k < n && text[k] != c; ++k) {
          if (text[k] == '\n') ++line;
          if (attribute == "filename") continue;
          if (text[k] == '%' || reference(k) == 37) fail(fmt::format("in the value of attribute '{}'", attribute));
        }
        j = k;
        token.clear();
        last.clear();
        attribute.clear();
        continue;
      }
      if (std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == ':' || c == '-' || c == '.') {
        token.push_back(c);
        continue;
      }
      if (!token.empty()) last = std::exchange(token, {});
      if (c == '=') attribute = last;
    }
    i = j + 1;
  }
}

std::string strip(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ' || s.back() == '.')) s.pop_back();
  return s;
}

Eigen::Matrix3d to_rotation(const urdf::Rotation& q) {
  double x = 0, y = 0, z = 0, w = 1;
  q.getQuaternion(x, y, z, w);
  return Eigen::Quaterniond(w, x, y, z).normalized().toRotationMatrix();
}

Eigen::Vector3d to_vector(const urdf::Vector3& v) { return {v.x, v.y, v.z}; }

// urdfdom accepts a link that is the child of two joints (the later joint wins its parent,
// the earlier parent keeps it as a child), so its tree can hold a cycle: every walk over
// the tree here stops at a link seen twice.
DataError cycle(const std::string& link, const std::string& source) {
  return DataError(fmt::format("the URDF's links form a cycle through link '{}' (is it the child of two joints?)", link),
                   source);
}

std::string join(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

}  // namespace

Eigen::Matrix<double, 10, 1> standard_parameters(const Inertia& body) {
  const double m = body.mass;
  const Eigen::Vector3d& c = body.com;
  const Eigen::Matrix3d io = body.inertia + m * (c.squaredNorm() * Eigen::Matrix3d::Identity() - c * c.transpose());
  Eigen::Matrix<double, 10, 1> pi;
  pi << m, m * c.x(), m * c.y(), m * c.z(), io(0, 0), io(0, 1), io(0, 2), io(1, 1), io(1, 2), io(2, 2);
  return pi;
}

Inertia body_of(const Eigen::Ref<const Eigen::Matrix<double, 10, 1>>& pi) {
  Inertia b;
  b.mass = pi(0);
  b.com = b.mass != 0.0 ? Eigen::Vector3d(pi.segment<3>(1) / b.mass) : Eigen::Vector3d::Zero();
  Eigen::Matrix3d io;
  io << pi(4), pi(5), pi(6), pi(5), pi(7), pi(8), pi(6), pi(8), pi(9);
  const Eigen::Vector3d& c = b.com;
  b.inertia = io - b.mass * (c.squaredNorm() * Eigen::Matrix3d::Identity() - c * c.transpose());
  return b;
}

bool physically_consistent(const Eigen::Ref<const Eigen::Matrix<double, 10, 1>>& pi, double tolerance) {
  if (!(pi(0) > 0.0)) return false;
  const Inertia b = body_of(pi);
  const Eigen::Vector3d e = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(b.inertia, Eigen::EigenvaluesOnly).eigenvalues();
  const double scale = std::max(1.0, e.cwiseAbs().maxCoeff()) * tolerance;
  return e(0) > -scale && e(0) + e(1) >= e(2) - scale;
}

// ---------------------------------------------------------------- parsing

Chain Chain::from_file(const std::filesystem::path& file, const ChainOptions& options) {
  return from_urdf(read_input_file(file, std::uintmax_t{64} << 20), file.string(), options);
}

ChainOptionError::~ChainOptionError() = default;  // the key function: one typeinfo, in this library

Chain Chain::from_urdf(const std::string& text, const std::string& source, const ChainOptions& options) {
  refuse_format_text(text, source);
  urdf::ModelInterfaceSharedPtr model;
  {
    static std::mutex console_mutex;  // console_bridge's handler is process-wide
    const std::lock_guard<std::mutex> lock(console_mutex);
    CaptureErrors capture;
    console_bridge::useOutputHandler(&capture);
    try {
      model = urdf::parseURDF(text);
    } catch (const std::exception& e) {
      if (capture.first.empty()) capture.first = e.what();
      model.reset();
    }
    console_bridge::restorePreviousOutputHandler();
    // urdfdom logs some errors and goes on: a malformed <inertial> (mass="abc") is dropped
    // with an error and its link read as massless (found by fuzz_urdf). Every error it
    // reports is a rejected description, whether or not it returned a model.
    if (!capture.first.empty()) model.reset();
    if (!model)
      throw DataError(fmt::format("not a URDF robot description: {}",
                                  capture.first.empty() ? "urdfdom could not parse it" : strip(capture.first)),
                      source);
  }
  Chain chain;
  chain.name_ = model->getName();
  const auto root = model->getRoot();
  if (!root) throw DataError("the URDF has no root link", source);
  chain.base_ = options.base.empty() ? root->name : options.base;
  const auto base = model->getLink(chain.base_);
  if (!base) throw ChainOptionError(fmt::format("base link '{}' is not a link of the URDF", chain.base_), source);
  if (options.tip.empty()) {
    std::vector<std::string> leaves;
    std::vector<urdf::LinkConstSharedPtr> stack{base};
    std::set<std::string> seen;
    while (!stack.empty()) {
      auto l = stack.back();
      stack.pop_back();
      if (!seen.insert(l->name).second) throw cycle(l->name, source);
      if (l->child_links.empty()) leaves.push_back(l->name);
      for (const auto& c : l->child_links) stack.push_back(c);
    }
    std::sort(leaves.begin(), leaves.end());
    if (leaves.size() != 1 || leaves.front() == chain.base_)
      throw ChainOptionError(fmt::format("choose a tip link: the tree below '{}' has {} leaves ({})", chain.base_,
                                         leaves.size(), join(leaves)),
                             source);
    chain.tip_ = leaves.front();
  } else {
    chain.tip_ = options.tip;
  }
  auto tip = model->getLink(chain.tip_);
  if (!tip) throw ChainOptionError(fmt::format("tip link '{}' is not a link of the URDF", chain.tip_), source);
  std::vector<urdf::LinkConstSharedPtr> path;
  std::set<std::string> on_path;
  for (auto l = tip; l && l->name != chain.base_; l = l->getParent()) {
    if (!on_path.insert(l->name).second) throw cycle(l->name, source);
    path.push_back(l);
    if (!l->getParent())
      throw ChainOptionError(fmt::format("tip link '{}' is not reachable from base link '{}' (the path up from the "
                                         "tip ends at the root '{}')",
                                         chain.tip_, chain.base_, l->name),
                             source);
  }
  if (path.empty()) throw ChainOptionError(fmt::format("tip and base are the same link '{}'", chain.tip_), source);
  std::reverse(path.begin(), path.end());
  std::map<std::string, double> unused = options.fixed;
  for (const auto& l : path) {
    const auto& j = l->parent_joint;
    Link link;
    link.name = l->name;
    link.joint = j->name;
    const auto& o = j->parent_to_joint_origin_transform;
    link.rotation = to_rotation(o.rotation);
    link.offset = to_vector(o.position);
    if (!link.rotation.allFinite() || !link.offset.allFinite())
      throw DataError(fmt::format("joint '{}' has a non-finite origin (xyz or rpy)", j->name), source);
    switch (j->type) {
      case urdf::Joint::REVOLUTE:
      case urdf::Joint::CONTINUOUS: link.type = JointType::revolute; break;
      case urdf::Joint::PRISMATIC: link.type = JointType::prismatic; break;
      case urdf::Joint::FIXED: link.type = JointType::fixed; break;
      default:
        throw DataError(fmt::format("joint '{}' (to link '{}') is floating or planar: a serial chain has revolute, "
                                    "prismatic and fixed joints only",
                                    j->name, l->name),
                        source);
    }
    if (link.type != JointType::fixed) {
      const Eigen::Vector3d axis = to_vector(j->axis);
      if (!(axis.norm() > 0.0) || !axis.allFinite())
        throw DataError(fmt::format("joint '{}' has a zero or non-finite axis", j->name), source);
      link.axis = axis.normalized();
      if (j->limits && j->type != urdf::Joint::CONTINUOUS && j->limits->lower < j->limits->upper) {
        link.lower = j->limits->lower;
        link.upper = j->limits->upper;
      }
      if (auto f = unused.find(j->name); f != unused.end()) {
        Eigen::Matrix3d r;
        Eigen::Vector3d p;
        joint_transform(link, f->second, r, p);
        link.rotation = r;
        link.offset = p;
        link.type = JointType::fixed;
        unused.erase(f);
      } else {
        link.dof = chain.dof_++;
      }
    } else if (unused.count(j->name)) {
      unused.erase(j->name);  // already fixed
    }
    if (l->inertial) {
      const auto& in = *l->inertial;
      const Eigen::Matrix3d r = to_rotation(in.origin.rotation);
      Eigen::Matrix3d ic;
      ic << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
      link.body.mass = in.mass;
      link.body.com = to_vector(in.origin.position);
      link.body.inertia = r * ic * r.transpose();
      if (!std::isfinite(link.body.mass) || !link.body.com.allFinite() || !link.body.inertia.allFinite())
        throw DataError(fmt::format("link '{}' has a non-finite inertial (mass, origin or inertia)", l->name), source);
    }
    chain.links_.push_back(std::move(link));
  }
  if (!unused.empty())
    throw ChainOptionError(fmt::format("joint '{}' (to fix) is not on the chain from '{}' to '{}'",
                                       unused.begin()->first, chain.base_, chain.tip_),
                           source);
  if (chain.dof_ == 0) {
    const std::string what = fmt::format("the chain from '{}' to '{}' has no moving joint", chain.base_, chain.tip_);
    // The options' doing when they chose the chain or fixed its joints; the file's otherwise.
    if (!options.base.empty() || !options.tip.empty() || !options.fixed.empty()) throw ChainOptionError(what, source);
    throw DataError(what, source);
  }
  return chain;
}

std::vector<std::string> Chain::joint_names() const {
  std::vector<std::string> names;
  for (const auto& l : links_)
    if (l.dof >= 0) names.push_back(l.joint);
  return names;
}

Eigen::Index Chain::link_index(const std::string& name) const {
  for (std::size_t i = 0; i < links_.size(); ++i)
    if (links_[i].name == name) return static_cast<Eigen::Index>(i);
  std::vector<std::string> names;
  for (const auto& l : links_) names.push_back(l.name);
  throw DataError(fmt::format("link '{}' is not on the chain from '{}' to '{}' (its links: {})", name, base_, tip_,
                              join(names)));
}

Eigen::VectorXd Chain::standard() const {
  Eigen::VectorXd pi(parameters());
  for (std::size_t i = 0; i < links_.size(); ++i)
    pi.segment<10>(kLinkParameters * static_cast<Eigen::Index>(i)) = standard_parameters(links_[i].body);
  return pi;
}

// ---------------------------------------------------------------- dynamics

void Chain::check_state(Eigen::Index q, Eigen::Index dq, Eigen::Index ddq) const {
  if (q != dof_ || dq != dof_ || ddq != dof_)
    throw DataError(fmt::format("a state of chain '{}' has {} positions, velocities and accelerations; got {}, {}, {}",
                                name_, dof_, q, dq, ddq));
}

namespace {

void forward_pass(const std::vector<Link>& links, const Eigen::Vector3d& gravity,
                  const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq,
                  const Eigen::Ref<const Eigen::VectorXd>& ddq, Kinematics& k) {
  Eigen::Vector3d wp = Eigen::Vector3d::Zero(), dwp = Eigen::Vector3d::Zero(), ap = -gravity;
  for (std::size_t l = 0; l < links.size(); ++l) {
    const Link& link = links[l];
    const bool moving = link.dof >= 0;
    const double qi = moving ? q(link.dof) : 0.0;
    const double dqi = moving ? dq(link.dof) : 0.0;
    const double ddqi = moving ? ddq(link.dof) : 0.0;
    joint_transform(link, qi, k.r[l], k.p[l]);
    const Eigen::Matrix3d rt = k.r[l].transpose();
    const Eigen::Vector3d& p = k.p[l];
    const Eigen::Vector3d wpl = rt * wp;
    Eigen::Vector3d w = wpl;
    Eigen::Vector3d dw = rt * dwp;
    Eigen::Vector3d a = rt * (ap + dwp.cross(p) + wp.cross(wp.cross(p)));
    if (link.type == JointType::revolute) {
      w += link.axis * dqi;
      dw += link.axis * ddqi + wpl.cross(link.axis * dqi);
    } else if (link.type == JointType::prismatic) {
      a += link.axis * ddqi + 2.0 * w.cross(link.axis * dqi);
    }
    k.w[l] = w;
    k.dw[l] = dw;
    k.a[l] = a;
    wp = w;
    dwp = dw;
    ap = a;
  }
}

}  // namespace

void Chain::regressor(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq,
                      const Eigen::Ref<const Eigen::VectorXd>& ddq, Eigen::Ref<Eigen::MatrixXd> y) const {
  check_state(q.size(), dq.size(), ddq.size());
  if (y.rows() != dof_ || y.cols() != parameters())
    throw std::invalid_argument(fmt::format("regressor: output is {}×{}, needs {}×{}", y.rows(), y.cols(), dof_,
                                            parameters()));
  Kinematics& k = scratch(links_.size());
  forward_pass(links_, gravity_, q, dq, ddq, k);
  y.setZero();
  std::size_t first_moving = 0;
  while (links_[first_moving].dof < 0) ++first_moving;  // a chain has a moving joint
  Matrix610 b;
  for (std::size_t l = first_moving; l < links_.size(); ++l) {
    link_matrix(k.w[l], k.dw[l], k.a[l], b);
    const Eigen::Index col = kLinkParameters * static_cast<Eigen::Index>(l);
    for (std::size_t kk = l + 1; kk-- > 0;) {
      const Link& joint = links_[kk];
      if (joint.type == JointType::revolute)
        y.block<1, 10>(joint.dof, col).noalias() = joint.axis.transpose() * b.bottomRows<3>();
      else if (joint.type == JointType::prismatic)
        y.block<1, 10>(joint.dof, col).noalias() = joint.axis.transpose() * b.topRows<3>();
      // No moving joint before link kk: nothing left to project on.
      if (kk <= first_moving) break;
      to_parent(k.r[kk], k.p[kk], b);
    }
  }
}

Eigen::MatrixXd Chain::regressor(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq,
                                 const Eigen::Ref<const Eigen::VectorXd>& ddq) const {
  Eigen::MatrixXd y(dof_, parameters());
  regressor(q, dq, ddq, y);
  return y;
}

void Chain::sensor_regressor(Eigen::Index sensor, const Eigen::Ref<const Eigen::VectorXd>& q,
                             const Eigen::Ref<const Eigen::VectorXd>& dq, const Eigen::Ref<const Eigen::VectorXd>& ddq,
                             Eigen::Ref<Eigen::MatrixXd> y) const {
  check_state(q.size(), dq.size(), ddq.size());
  if (sensor < 0 || sensor >= static_cast<Eigen::Index>(links_.size()))
    throw std::invalid_argument(fmt::format("sensor_regressor: link index {} out of range", sensor));
  if (y.rows() != 6 || y.cols() != parameters())
    throw std::invalid_argument(fmt::format("sensor_regressor: output is {}×{}, needs 6×{}", y.rows(), y.cols(),
                                            parameters()));
  Kinematics& k = scratch(links_.size());
  forward_pass(links_, gravity_, q, dq, ddq, k);
  y.setZero();
  Matrix610 b;
  const auto s = static_cast<std::size_t>(sensor);
  for (std::size_t l = s; l < links_.size(); ++l) {
    link_matrix(k.w[l], k.dw[l], k.a[l], b);
    for (std::size_t kk = l; kk > s; --kk) to_parent(k.r[kk], k.p[kk], b);
    y.block<6, 10>(0, kLinkParameters * static_cast<Eigen::Index>(l)) = b;
  }
}

Eigen::MatrixXd Chain::sensor_regressor(Eigen::Index sensor, const Eigen::Ref<const Eigen::VectorXd>& q,
                                        const Eigen::Ref<const Eigen::VectorXd>& dq,
                                        const Eigen::Ref<const Eigen::VectorXd>& ddq) const {
  Eigen::MatrixXd y(6, parameters());
  sensor_regressor(sensor, q, dq, ddq, y);
  return y;
}

std::vector<Eigen::Isometry3d> Chain::poses(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  if (q.size() != dof_)
    throw DataError(fmt::format("a configuration of chain '{}' has {} positions; got {}", name_, dof_, q.size()));
  std::vector<Eigen::Isometry3d> out(links_.size());
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  for (std::size_t l = 0; l < links_.size(); ++l) {
    Eigen::Matrix3d r;
    Eigen::Vector3d p;
    joint_transform(links_[l], links_[l].dof >= 0 ? q(links_[l].dof) : 0.0, r, p);
    Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
    step.linear() = r;
    step.translation() = p;
    t = t * step;
    out[l] = t;
  }
  return out;
}

Eigen::Matrix3Xd Chain::position_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Vector3d& point) const {
  const auto t = poses(q);
  const Eigen::Vector3d target = t.back() * point;
  Eigen::Matrix3Xd j = Eigen::Matrix3Xd::Zero(3, dof_);
  for (std::size_t l = 0; l < links_.size(); ++l) {
    const Link& link = links_[l];
    if (link.dof < 0) continue;
    const Eigen::Vector3d axis = t[l].linear() * link.axis;
    if (link.type == JointType::revolute)
      j.col(link.dof) = axis.cross(target - t[l].translation());
    else
      j.col(link.dof) = axis;
  }
  return j;
}

// ---------------------------------------------------------------- base parameters

Eigen::VectorXd BaseParameters::project(const Eigen::Ref<const Eigen::VectorXd>& pi) const {
  Eigen::VectorXd b(rank);
  for (Eigen::Index i = 0; i < rank; ++i) b(i) = pi(independent[static_cast<std::size_t>(i)]);
  for (std::size_t d = 0; d < dependent.size(); ++d) b += beta.col(static_cast<Eigen::Index>(d)) * pi(dependent[d]);
  return b;
}

Eigen::MatrixXd BaseParameters::columns(const Eigen::Ref<const Eigen::MatrixXd>& y) const {
  Eigen::MatrixXd out(y.rows(), rank);
  for (Eigen::Index i = 0; i < rank; ++i) out.col(i) = y.col(independent[static_cast<std::size_t>(i)]);
  return out;
}

BaseParameters base_parameters(const Chain& chain, Eigen::Index sensor, int samples, unsigned seed) {
  const Eigen::Index n = chain.dof(), p = chain.parameters();
  const Eigen::Index rows = sensor < 0 ? n : 6;
  if (samples <= 0) samples = static_cast<int>(2 * p / rows + 20);
  Eigen::MatrixXd w(rows * samples, p);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), rate(-3.0, 3.0);
  Eigen::VectorXd q(n), dq(n), ddq(n);
  for (int s = 0; s < samples; ++s) {
    for (Eigen::Index i = 0; i < n; ++i) {
      q(i) = angle(rng);
      dq(i) = rate(rng);
      ddq(i) = rate(rng);
    }
    if (sensor < 0)
      chain.regressor(q, dq, ddq, w.middleRows(rows * s, rows));
    else
      chain.sensor_regressor(sensor, q, dq, ddq, w.middleRows(rows * s, rows));
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(w.rows(), w.cols());
  qr.setThreshold(1e-10);
  qr.compute(w);
  BaseParameters b;
  b.rank = qr.rank();
  const auto& perm = qr.colsPermutation().indices();
  for (Eigen::Index i = 0; i < p; ++i) (i < b.rank ? b.independent : b.dependent).push_back(perm(i));
  const Eigen::MatrixXd r = qr.matrixR().topRows(b.rank);
  b.beta = r.leftCols(b.rank).triangularView<Eigen::Upper>().solve(r.rightCols(p - b.rank));
  return b;
}

// ---------------------------------------------------------------- bundled robots

std::filesystem::path robot_folder() {
  if (const char* env = std::getenv("BAYESID_ROBOT_PATH"); env && *env) {
    std::error_code ec;
    if (!std::filesystem::is_directory(env, ec))
      throw DataError("BAYESID_ROBOT_PATH is not a folder of robot URDF files", env);
    return env;
  }
  Dl_info info{};
  if (dladdr(reinterpret_cast<void*>(&robot_folder), &info) && info.dli_fname) {
    const auto lib = std::filesystem::absolute(info.dli_fname).parent_path();
    for (const auto& up : {lib.parent_path(), lib.parent_path().parent_path()}) {
      const auto candidate = up / "share" / "bayesid" / "robots";
      std::error_code ec;
      if (std::filesystem::is_directory(candidate, ec)) return candidate;
    }
  }
  throw DataError("the bundled robots are not installed (no share/bayesid/robots beside the library; set "
                  "BAYESID_ROBOT_PATH to the folder)");
}

std::vector<std::string> bundled_robots() {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(robot_folder()))
    if (e.path().extension() == ".urdf") names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

std::filesystem::path robot_file(const std::string& name) {
  const auto names = bundled_robots();
  if (std::find(names.begin(), names.end(), name) == names.end())
    throw UsageError(fmt::format("unknown robot '{}' (bundled: {}; or give --urdf FILE)", name, join(names)));
  return robot_folder() / (name + ".urdf");
}

}  // namespace bayesid::rbd
