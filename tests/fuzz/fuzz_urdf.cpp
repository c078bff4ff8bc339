// libFuzzer harness for the robot description reader (framework/rbd/chain.cpp,
// Chain::from_urdf over Debian's urdfdom, which is not instrumented: the coverage
// counted is bayesid's own).
//
// Any input either reads as a serial chain or throws a DataError naming the source;
// anything else, a crash or a sanitizer report is a bug. A chain that reads must hold
// what the reader promises: at least one moving joint, dof moving links numbered in
// chain order, unit axes, rotations, every value finite; its regressor at a bounded
// state is finite unless some value of the description is astronomically large, and so
// is the regressor of a sensor at the first link.
#include <bayesid/error.hpp>
#include <bayesid/rbd/chain.hpp>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace {

namespace rbd = bayesid::rbd;

[[noreturn]] void bug(const char* what) {
  std::fprintf(stderr, "fuzz_urdf: invariant broken: %s\n", what);
  std::abort();
}

double largest(const rbd::Chain& chain) {
  double m = 0.0;
  for (const auto& l : chain.links()) {
    m = std::max({m, l.offset.cwiseAbs().maxCoeff(), std::abs(l.body.mass), l.body.com.cwiseAbs().maxCoeff(),
                  l.body.inertia.cwiseAbs().maxCoeff()});
  }
  return m;
}

void check_chain(const rbd::Chain& chain) {
  if (chain.dof() < 1) bug("a chain without a moving joint");
  if (chain.links().empty()) bug("a chain without links");
  Eigen::Index next = 0;
  for (const auto& l : chain.links()) {
    if (!l.offset.allFinite() || !l.rotation.allFinite() || !l.axis.allFinite()) bug("a non-finite joint");
    if (!std::isfinite(l.body.mass) || !l.body.com.allFinite() || !l.body.inertia.allFinite()) bug("a non-finite inertial");
    if (std::abs((l.rotation.transpose() * l.rotation - Eigen::Matrix3d::Identity()).norm()) > 1e-9)
      bug("a joint rotation that is not a rotation");
    if (l.dof >= 0) {
      if (l.dof != next++) bug("moving joints out of chain order");
      if (std::abs(l.axis.norm() - 1.0) > 1e-12) bug("an axis that is not a unit vector");
    }
  }
  if (next != chain.dof()) bug("dof differs from the moving links");
  if (chain.joint_names().size() != static_cast<std::size_t>(chain.dof())) bug("joint names differ from dof");

  const Eigen::Index n = chain.dof();
  const Eigen::VectorXd q = Eigen::VectorXd::LinSpaced(n, -1.0, 1.3);
  const Eigen::VectorXd dq = Eigen::VectorXd::LinSpaced(n, 0.7, -0.4);
  const Eigen::VectorXd ddq = Eigen::VectorXd::LinSpaced(n, -2.0, 1.5);
  const Eigen::MatrixXd y = chain.regressor(q, dq, ddq);
  if (y.rows() != n || y.cols() != chain.parameters()) bug("a regressor of the wrong shape");
  const bool huge = largest(chain) > 1e100;
  if (!y.allFinite() && !huge) bug("a non-finite regressor for a description of moderate values");
  if (!huge && chain.links().size() <= 8) {
    const Eigen::MatrixXd s = chain.sensor_regressor(0, q, dq, ddq);
    if (s.rows() != 6 || s.cols() != chain.parameters() || !s.allFinite()) bug("a bad sensor regressor");
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    check_chain(rbd::Chain::from_urdf(text, "fuzz.urdf"));
  } catch (const bayesid::DataError& e) {
    if (e.file() != "fuzz.urdf") bug("a DataError names another file");
    if (std::string_view(e.what()).empty()) bug("an empty error message");
    // what() quotes the file as it is; the report, what every command prints, is one line.
    if (e.report().find('\n') != std::string::npos) bug("a report of more than one line");
  }
  return 0;
}
