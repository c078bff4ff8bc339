// The `arm` dataset generator (plugins/arm) through the registry, checked against the RBD
// model and the documented magnitudes (plugins/arm/simulate.hpp); its differentiator
// against polynomials it must differentiate exactly.
#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/rbd/chain.hpp>
#include <bayesid/rbd/differentiator.hpp>
#include <bayesid/registry.hpp>
#include <cmath>

#include "simulate.hpp"
#include "support.hpp"

namespace {

bayesid::GeneratedData generate(const std::string& spec, std::size_t index = 0) {
  auto& registry = bayesid::Registry::instance();
  const auto config = registry.bind_text(spec, bayesid::Kind::dataset);
  return registry.create<bayesid::DatasetGenerator>(*config)->generate(index);
}

Eigen::Index column(const std::vector<std::string>& names, const std::string& name) {
  const auto it = std::find(names.begin(), names.end(), name);
  REQUIRE(it != names.end());
  return it - names.begin();
}

// A robust σ: 1.4826 × the median absolute deviation (blind to the few jumps of Coulomb
// friction where a joint velocity changes sign).
double robust_sigma(Eigen::VectorXd v) {
  const auto median = [](Eigen::VectorXd x) {
    std::sort(x.data(), x.data() + x.size());
    return x(x.size() / 2);
  };
  const double m = median(v);
  return 1.4826 * median((v.array() - m).abs().matrix());
}

double stddev(const Eigen::VectorXd& v) { return std::sqrt((v.array() - v.mean()).square().sum() / static_cast<double>(v.size() - 1)); }

}  // namespace

TEST_CASE("arm: the causal polynomial differentiator is exact on quadratics") {
  const double dt = 0.05;
  for (int window : {3, 5, 9}) {
    const auto w = bayesid::rbd::causal_derivative_weights(window, dt);
    Eigen::VectorXd q(window);
    for (int i = 0; i < window; ++i) {
      const double t = 1.0 + (i - (window - 1)) * dt;  // newest at t = 1
      q(i) = 0.3 - 2.0 * t + 1.5 * t * t;
    }
    CHECK((w.row(0) * q)(0) == doctest::Approx(-2.0 + 3.0).epsilon(1e-10));
    CHECK((w.row(1) * q)(0) == doctest::Approx(3.0).epsilon(1e-10));
  }
}

TEST_CASE("arm: a record has the documented columns, is reproducible and differs between records") {
  const auto a = generate("arm(samples=300)");
  CHECK(a.data.samples() == 300);
  CHECK(a.data.inputs() == 24);
  CHECK(a.data.output_names == std::vector<std::string>{"fx", "fy", "fz", "mx", "my", "mz"});
  CHECK(a.data.input_names.front() == "q1");
  CHECK(a.data.input_names.back() == "ddq4_true");
  CHECK(a.data.ts == doctest::Approx(0.05));
  CHECK(a.data.u.allFinite());
  CHECK(a.data.y.allFinite());
  const auto again = generate("arm(samples=300)");
  CHECK(again.data.u == a.data.u);
  CHECK(again.data.y == a.data.y);
  CHECK(generate("arm(samples=300, records=2)", 1).data.y != a.data.y);
  CHECK(generate("arm(samples=300, seed=2)").data.y != a.data.y);
  const auto torques = generate("arm(samples=50, robot='franka-panda')");
  CHECK(torques.data.output_names.size() == 7);
  CHECK(torques.data.inputs() == 42);
}

TEST_CASE("arm: the hand tracks 10 cm circles in the chosen plane") {
  const auto chain = bayesid::rbd::Chain::from_file(bayesid::rbd::robot_file("icub-right-arm"));
  const Eigen::Vector3d palm(-0.0646681637170268, 0.005600200000000041, 0.022681294091780244);
  for (const char* plane : {"xy", "xz"}) {
    CAPTURE(plane);
    const auto g = generate(std::string("arm(samples=250, trajectory=") + plane + ")");
    const Eigen::Index q1 = column(g.data.input_names, "q1_true");
    Eigen::Matrix3Xd p(3, g.data.samples());
    for (Eigen::Index i = 0; i < g.data.samples(); ++i) p.col(i) = chain.poses(g.data.u.row(i).segment(q1, 4).transpose()).back() * palm;
    const Eigen::Vector3d centre = p.rowwise().mean();
    const int normal = plane[1] == 'y' ? 2 : 1;  // the axis out of the plane
    const double spread = p.row(normal).maxCoeff() - p.row(normal).minCoeff();
    const Eigen::VectorXd radius = (p.colwise() - centre).colwise().norm().transpose();
    // xy: the arm reaches every point (0.3 mm RMS); xz: the joint limits cut some of the
    // circle off (about 3 cm RMS from it, docs/robots.md).
    if (normal == 2) {
      CHECK(spread < 0.005);
      CHECK(radius.mean() == doctest::Approx(0.10).epsilon(0.05));
    } else {
      CHECK(spread < 0.05);
      CHECK(radius.mean() > 0.05);
    }
    // 25 samples a circle: the hand comes back after 25 samples
    CHECK((p.col(100) - p.col(125)).norm() < 0.01);
  }
}

TEST_CASE("arm: outputs are the RBD wrench plus offset, drift, cable, friction and noise of the stated sizes") {
  // Slow circles (20 s each): the modelled effects change little from one sample to the
  // next, so the noise shows in the sample-to-sample differences.
  const auto g = generate("arm(samples=2000, period=20)");
  auto chain = bayesid::rbd::Chain::from_file(bayesid::rbd::robot_file("icub-right-arm"));
  const Eigen::Index s = chain.link_index("r_upper_arm");
  const Eigen::Index q1 = column(g.data.input_names, "q1_true");
  const Eigen::VectorXd pi = chain.standard();
  Eigen::MatrixXd residual(g.data.samples(), 6);
  for (Eigen::Index i = 0; i < g.data.samples(); ++i) {
    const Eigen::VectorXd x = g.data.u.row(i).segment(q1, 12).transpose();
    residual.row(i) = g.data.y.row(i) - (chain.sensor_regressor(s, x.head(4), x.segment(4, 4), x.tail(4)) * pi).transpose();
  }
  // white noise dominates the sample-to-sample change: σ√2 with σ = 0.1 N, 0.005 N·m (a robust
  // estimate: the Coulomb friction jumps where a velocity changes sign)
  for (int r = 0; r < 6; ++r) {
    CAPTURE(r);
    const Eigen::VectorXd d = residual.col(r).tail(1999) - residual.col(r).head(1999);
    const double sigma = r < 3 ? 0.1 : 0.005;
    CHECK(robust_sigma(d) > 0.9 * sigma * std::sqrt(2.0));
    CHECK(robust_sigma(d) < 1.3 * sigma * std::sqrt(2.0));
    // offset (≤ 1 N, 0.05 N·m), drift (≈ 0.22 N, 0.013 N·m after 2000 samples), cable and
    // friction (≤ 0.3 N/rad, 0.02 N·m/rad, 0.08 N·m): bounded, and not zero
    CHECK(residual.col(r).cwiseAbs().maxCoeff() < (r < 3 ? 3.0 : 0.3));
  }
  // the measured q: white noise of σ 5e-4 rad around the true q
  const Eigen::VectorXd err = g.data.u.col(0) - g.data.u.col(q1);
  CHECK(stddev(err) == doctest::Approx(5e-4).epsilon(0.1));
  // the estimated q̇ follows the true one (a causal window lags, so loosely)
  const Eigen::Index dq = column(g.data.input_names, "dq1"), dqt = column(g.data.input_names, "dq1_true");
  const Eigen::VectorXd e = (g.data.u.col(dq) - g.data.u.col(dqt)).tail(1900);
  CHECK(stddev(e) < 0.5 * stddev(g.data.u.col(dqt)));
}

TEST_CASE("arm: a sensor link that is not on the chain is refused") {
  CHECK_THROWS_AS((void)generate("arm(samples=20, sensor='hand')"), bayesid::UsageError);  // as an unknown robot
  CHECK_THROWS_AS((void)generate("arm(samples=20, robot='nao')"), bayesid::UsageError);
}
