// The `ceres` and `ipopt` optimizer plugins, loaded through the registry, on problems
// with known minimisers (closed forms), and the box transform behind `ceres`.
#include <Eigen/Cholesky>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <random>
#include <stdexcept>

#include "../../optimizers/ceres/box_transform.hpp"
#include "support.hpp"

namespace {

using bayesid::Objective;
using bayesid::OptimizeResult;
using bayesid::Optimizer;
using Eigen::VectorXd;

constexpr double inf = std::numeric_limits<double>::infinity();
constexpr double qnan = std::numeric_limits<double>::quiet_NaN();
const std::string both[] = {"ceres", "ipopt"};

std::shared_ptr<Optimizer> make(const std::string& spec) {
  auto& registry = bayesid::Registry::instance();
  const auto config = registry.bind_text(spec, bayesid::Kind::optimizer);
  return registry.create<Optimizer>(*config);
}

VectorXd vec(std::initializer_list<double> v) {
  VectorXd x(static_cast<Eigen::Index>(v.size()));
  Eigen::Index i = 0;
  for (double e : v) x(i++) = e;
  return x;
}

Objective box(Eigen::Index dim, std::function<double(const VectorXd&, VectorXd*)> f, VectorXd lower, VectorXd upper) {
  Objective o;
  o.dim = dim;
  o.evaluate = std::move(f);
  o.lower = std::move(lower);
  o.upper = std::move(upper);
  return o;
}

/// Set BAYESID_TEST_VERBOSE=1 to print the iteration and evaluation counts.
void report(const std::string& problem, const std::string& optimizer, const OptimizeResult& r) {
  if (std::getenv("BAYESID_TEST_VERBOSE") == nullptr) return;
  MESSAGE(problem << " / " << optimizer << ": iterations " << r.iterations << ", evaluations " << r.evaluations
                  << ", value " << r.value << ", converged " << r.converged << " (" << r.message << ")");
}

/// A result is self-consistent: a point in the box, its value f(x), counts > 0.
void check_result(const Objective& o, const OptimizeResult& r) {
  REQUIRE(r.x.size() == o.dim);
  CHECK(r.x.allFinite());
  CHECK(((r.x - o.lower).array() >= 0).all());
  CHECK(((o.upper - r.x).array() >= 0).all());
  CHECK(r.value == doctest::Approx(o.evaluate(r.x, nullptr)).epsilon(1e-12));
  CHECK(r.iterations > 0);
  CHECK(r.evaluations > 0);
  CHECK(!r.message.empty());
}

// ---- problems with closed-form minimisers -----------------------------------------

/// Rosenbrock (1 − x)² + 100 (y − x²)², minimum 0 at (1, 1).
double rosenbrock(const VectorXd& x, VectorXd* g) {
  const double a = 1 - x(0), b = x(1) - x(0) * x(0);
  if (g) {
    g->resize(2);
    (*g)(0) = -2 * a - 400 * x(0) * b;
    (*g)(1) = 200 * b;
  }
  return a * a + 100 * b * b;
}

/// Like −2 log p(Y|η) over (λ ∈ [0, ∞), β ∈ [0, 1]): f = λ − 2 log λ + 5 λ (β − 0.7)².
/// For each λ the best β is 0.7, then λ − 2 log λ is least at λ = 2: the minimum is
/// f(2, 0.7) = 2 − 2 log 2. f = +inf at λ = 0 (the singular end, as the evidence).
double marginal_like(const VectorXd& x, VectorXd* g) {
  const double l = x(0), b = x(1), d = b - 0.7;
  if (g) {
    g->resize(2);
    (*g)(0) = 1 - 2 / l + 5 * d * d;
    (*g)(1) = 10 * l * d;
  }
  return l - 2 * std::log(l) + 5 * l * d * d;
}
const double marginal_like_min = 2 - 2 * std::log(2.0);

/// An ill-conditioned 8-D quadratic Σ w_i (x_i − c_i)² + Σ 0.1 (x_i − c_i)(x_{i+1} − c_{i+1})
/// with mixed bounds; c lies inside the box, so the minimum is f(c) = 0.
const VectorXd c8 = vec({0.5, 2.0, -1.0, 0.25, 10.0, -3.0, 0.9, 1e-2});
double quadratic8(const VectorXd& x, VectorXd* g) {
  static const VectorXd w = vec({1, 10, 100, 1000, 0.1, 3, 30, 1e4});
  const VectorXd d = x - c8;
  double f = 0;
  if (g) *g = VectorXd::Zero(8);
  for (int i = 0; i < 8; ++i) {
    f += w(i) * d(i) * d(i);
    if (g) (*g)(i) += 2 * w(i) * d(i);
    if (i < 7) {
      f += 0.1 * d(i) * d(i + 1);
      if (g) {
        (*g)(i) += 0.1 * d(i + 1);
        (*g)(i + 1) += 0.1 * d(i);
      }
    }
  }
  return f;
}
Objective quadratic8_problem() {
  return box(8, quadratic8, vec({0, -inf, -5, 0, 0, -inf, 0, 0}), vec({1, inf, 5, 1, inf, 0, 1, inf}));
}

}  // namespace

// ---------------------------------------------------------------- box transform

TEST_CASE("box transform: x -> z -> x round trip on every kind of coordinate") {
  using bayesid::box_transform::BoxTransform;
  const BoxTransform t(vec({-inf, 0.0, -inf, 0.0, -1.0, 2.0}), vec({inf, inf, 3.0, 1.0, 1.0, 2.0}));
  CHECK(t[0].side == bayesid::box_transform::Side::free);
  CHECK(t[1].side == bayesid::box_transform::Side::lower);
  CHECK(t[2].side == bayesid::box_transform::Side::upper);
  CHECK(t[3].side == bayesid::box_transform::Side::both);
  CHECK(t[5].side == bayesid::box_transform::Side::fixed);
  // Points near and far from the bounds, each strictly inside.
  for (const double s : {1e-12, 1e-6, 0.3, 0.5, 0.999, 1 - 1e-9}) {
    const VectorXd x = vec({-7.0 + 20 * s, 1e6 * s, 3.0 - 1e3 * s, s, -1.0 + 2 * s, 2.0});
    const VectorXd back = t.to_x(t.to_z(x));
    for (Eigen::Index i = 0; i < x.size(); ++i) CHECK(back(i) == doctest::Approx(x(i)).epsilon(1e-12));
    // Relative precision near the bounds: the distance to the bound survives the trip.
    CHECK(back(3) == doctest::Approx(x(3)).epsilon(1e-12));
    CHECK(1.0 - back(3) == doctest::Approx(1.0 - x(3)).epsilon(1e-6));
  }
  // z -> x -> z, and every z maps into the box (saturating at the bounds only for huge |z|).
  for (const double z : {-800.0, -40.0, -3.0, 0.0, 0.5, 7.0, 40.0}) {
    const VectorXd x = t.to_x(VectorXd::Constant(6, z));
    CHECK(x(1) >= 0.0);
    CHECK(x(2) <= 3.0);
    CHECK(x(3) >= 0.0);
    CHECK(x(3) <= 1.0);
    CHECK(x(5) == 2.0);
    if (std::abs(z) <= 7) {
      const VectorXd zz = t.to_z(x);
      for (Eigen::Index i = 0; i < 5; ++i) CHECK(zz(i) == doctest::Approx(z).epsilon(1e-9).scale(1.0));
    }
  }
}

TEST_CASE("box transform: dx/dz and the chain rule agree with central differences") {
  using bayesid::box_transform::BoxTransform;
  const BoxTransform t(vec({-inf, 1e-3, -inf, 0.0, -1.0}), vec({inf, inf, -2.0, 1.0, 1.0}));
  // f(x) = Σ sin(i x_i) + x_0 x_4, composed with T.
  const auto f = [](const VectorXd& x, VectorXd* g) {
    double v = x(0) * x(4);
    if (g) *g = VectorXd::Zero(5);
    for (Eigen::Index i = 0; i < 5; ++i) {
      v += std::sin(static_cast<double>(i + 1) * x(i));
      if (g) (*g)(i) += static_cast<double>(i + 1) * std::cos(static_cast<double>(i + 1) * x(i));
    }
    if (g) {
      (*g)(0) += x(4);
      (*g)(4) += x(0);
    }
    return v;
  };
  for (const double z0 : {-4.0, -0.7, 0.0, 1.3, 3.0}) {
    const VectorXd z = VectorXd::LinSpaced(5, z0, z0 + 1.0);
    // The diagonal Jacobian, coordinate by coordinate.
    for (Eigen::Index i = 0; i < 5; ++i) {
      const double h = 1e-6;
      const double fd = (t[i].to_x(z(i) + h) - t[i].to_x(z(i) - h)) / (2 * h);
      CHECK(t[i].derivative(z(i)) == doctest::Approx(fd).epsilon(1e-7));
    }
    // The chain rule ∇_z f(T(z)) = ∇f(x) ⊙ T'(z).
    VectorXd gx;
    f(t.to_x(z), &gx);
    const VectorXd gz = gx.cwiseProduct(t.derivative(z));
    const VectorXd fd = bayesid::test::finite_difference([&](const VectorXd& zz) { return f(t.to_x(zz), nullptr); }, z);
    for (Eigen::Index i = 0; i < 5; ++i) CHECK(gz(i) == doctest::Approx(fd(i)).epsilon(1e-6).scale(1e-3));
  }
}

TEST_CASE("box transform: starts on or outside a bound are moved strictly inside by the margin") {
  using bayesid::box_transform::BoxTransform;
  const BoxTransform t(vec({0.0, -inf, 0.0, 5.0}), vec({inf, -10.0, 1.0, 5.0}));
  const VectorXd x = t.interior(vec({0.0, 0.0, 1.0, 3.0}), 1e-6);
  CHECK(x(0) == doctest::Approx(1e-6));                 // margin·max(1, |0|)
  CHECK(x(1) == doctest::Approx(-10.0 - 1e-5));          // margin·max(1, |−10|)
  CHECK(x(2) == doctest::Approx(1.0 - 1e-6));            // min(margin·max(1, 1), margin·width)
  CHECK(x(3) == 5.0);                                    // fixed
  CHECK(t.to_z(x).allFinite());
  // A point already inside is left alone.
  CHECK(t.interior(vec({0.5, -11.0, 0.25, 5.0}), 1e-6) == vec({0.5, -11.0, 0.25, 5.0}));
  CHECK_THROWS_AS((void)BoxTransform(vec({1.0}), vec({0.0})), std::invalid_argument);
  CHECK_THROWS_AS((void)BoxTransform(vec({qnan}), vec({0.0})), std::invalid_argument);
}

// ---------------------------------------------------------------- the optimizers

TEST_CASE("both optimizers are registered and build from their defaults") {
  for (const std::string& name : both) {
    CAPTURE(name);
    CHECK(bayesid::Registry::instance().find(bayesid::Kind::optimizer, name) != nullptr);
    CHECK(make(name) != nullptr);
  }
}

TEST_CASE("Rosenbrock (unbounded) converges to (1, 1)") {
  const Objective o = box(2, rosenbrock, VectorXd::Constant(2, -inf), VectorXd::Constant(2, inf));
  for (const std::string& name : both) {
    CAPTURE(name);
    const OptimizeResult r = make(name)->minimize(o, vec({-1.2, 1.0}));
    report("rosenbrock", name, r);
    check_result(o, r);
    CHECK(r.converged);
    CHECK(!r.iteration_limit);
    CHECK(r.x(0) == doctest::Approx(1.0).epsilon(1e-6));
    CHECK(r.x(1) == doctest::Approx(1.0).epsilon(1e-6));
    CHECK(r.value < 1e-12);
  }
}

TEST_CASE("a minimum on a bound: (x - 2)^2 over 0 <= x <= 1 ends at x = 1") {
  const Objective o = box(
      1,
      [](const VectorXd& x, VectorXd* g) {
        if (g) *g = VectorXd::Constant(1, 2 * (x(0) - 2));
        return (x(0) - 2) * (x(0) - 2);
      },
      vec({0.0}), vec({1.0}));
  for (const std::string& name : both) {
    CAPTURE(name);
    for (const double x0 : {0.0, 0.5, 1.0}) {
      CAPTURE(x0);
      const OptimizeResult r = make(name)->minimize(o, vec({x0}));
      report("(x-2)^2 on [0,1] from " + std::to_string(x0), name, r);
      CHECK(r.x.size() == 1);
      CHECK(r.x(0) == doctest::Approx(1.0).epsilon(1e-6));
      CHECK(r.value == doctest::Approx(1.0).epsilon(1e-6));
      CHECK(r.evaluations > 0);
    }
  }
}

TEST_CASE("ceres pins: a minimum beyond a finite box's bound is held there in fewer evaluations, one just inside is "
          "released") {
  // f = (y − 2)² + (y − 2)·t + e^{−κ t} over t ∈ [−7, 7] (a log length scale), y free: f decreases
  // toward t = 7 along a coupled valley, as the evidence of rff's τ beyond its range does.
  const auto beyond = [](double kappa, double centre) {
    return box(
        2,
        [kappa, centre](const VectorXd& x, VectorXd* g) {
          const double t = x(0), y = x(1), e = std::exp(-kappa * (t - centre));
          if (g) *g = vec({0.1 * (y - 2) - kappa * e, 2 * (y - 2) + 0.1 * t});
          return (y - 2) * (y - 2) + 0.1 * (y - 2) * t + e;
        },
        vec({-7.0, -inf}), vec({7.0, inf}));
  };
  const Objective out = beyond(1.0, 0.0);
  const OptimizeResult pinned = make("ceres")->minimize(out, vec({0.0, 0.0}));
  const OptimizeResult crawled = make("ceres(pin=0)")->minimize(out, vec({0.0, 0.0}));
  report("beyond the bound, pin=1e-3", "ceres", pinned);
  report("beyond the bound, pin=0", "ceres", crawled);
  CHECK(pinned.message.find("held at a bound") != std::string::npos);
  CHECK(crawled.message.find("held at a bound") == std::string::npos);
  // Held where a start on the bound is moved, the margin inside: t = 7 − 1e-6·7, so that a
  // warm start from the result stays there.
  CHECK(pinned.x(0) == doctest::Approx(7.0 - 1e-6 * 7.0).epsilon(1e-12));
  const OptimizeResult again = make("ceres")->minimize(out, pinned.x);
  CHECK(again.value <= pinned.value);
  CHECK(pinned.x(1) == doctest::Approx(2.0 - 0.05 * pinned.x(0)).epsilon(1e-6));  // ∂f/∂y = 0 there
  // The margin inside, f is above the crawl's end by about |∂f/∂t|·7e-6.
  CHECK(pinned.value <= crawled.value + 1e-6);
  CHECK(pinned.evaluations < crawled.evaluations);
  // A wall just inside the bound: + e^{200(t − 7.033)} puts the minimum at t* ≈ 6.99, 7e-4 of the
  // width from the bound. Whether an iterate is pinned on the way (inside 1e-3 of the width with f
  // decreasing outward) or not, the sign check at the bound releases it: the same minimum as pin=0.
  const Objective inside = box(
      2,
      [](const VectorXd& x, VectorXd* g) {
        const double t = x(0), y = x(1), e = std::exp(200 * (t - 7.033));
        if (g) *g = vec({0.1 * (y - 2) + 200 * e, 2 * (y - 2) + 0.1 * t});
        return (y - 2) * (y - 2) + 0.1 * (y - 2) * t + e;
      },
      vec({-7.0, -inf}), vec({7.0, inf}));
  for (const double t0 : {0.0, 6.987}) {
    CAPTURE(t0);
    const OptimizeResult r = make("ceres")->minimize(inside, vec({t0, 0.0}));
    const OptimizeResult reference = make("ceres(pin=0)")->minimize(inside, vec({t0, 0.0}));
    report("just inside the bound", "ceres", r);
    CHECK(r.x(0) < 7.0 - 1e-3);
    CHECK(r.x(0) == doctest::Approx(reference.x(0)).epsilon(1e-6));
    CHECK(r.value == doctest::Approx(reference.value).epsilon(1e-9));
    if (r.message.find("held at a bound") != std::string::npos) CHECK(r.message.find("released") != std::string::npos);
  }
  CHECK_THROWS_AS((void)make("ceres(pin=0.5)"), bayesid::SpecError);
}

TEST_CASE("an interior minimum of a box, also from a start on a bound") {
  // (x − 0.3)² + 2 (y + 0.4)² on [0, 1] × [−1, 1]: minimum 0 at (0.3, −0.4).
  const Objective o = box(
      2,
      [](const VectorXd& x, VectorXd* g) {
        if (g) *g = vec({2 * (x(0) - 0.3), 4 * (x(1) + 0.4)});
        return (x(0) - 0.3) * (x(0) - 0.3) + 2 * (x(1) + 0.4) * (x(1) + 0.4);
      },
      vec({0.0, -1.0}), vec({1.0, 1.0}));
  for (const std::string& name : both) {
    CAPTURE(name);
    for (const VectorXd& x0 : {vec({0.9, 0.9}), vec({0.0, 1.0})}) {
      const OptimizeResult r = make(name)->minimize(o, x0);
      report("interior box minimum from (" + std::to_string(x0(0)) + "," + std::to_string(x0(1)) + ")", name, r);
      check_result(o, r);
      CHECK(r.converged);
      CHECK(r.x(0) == doctest::Approx(0.3).epsilon(1e-6));
      CHECK(r.x(1) == doctest::Approx(-0.4).epsilon(1e-6));
      CHECK(r.value < 1e-10);
    }
  }
}

TEST_CASE("mixed bounds like the marginal likelihood: (lambda >= 0, 0 <= beta <= 1)") {
  const Objective o = box(2, marginal_like, vec({0.0, 0.0}), vec({inf, 1.0}));
  for (const std::string& name : both) {
    CAPTURE(name);
    for (const VectorXd& x0 : {vec({1.0, 0.9}), vec({100.0, 0.1}), vec({1e-4, 0.999})}) {
      const OptimizeResult r = make(name)->minimize(o, x0);
      report("marginal-likelihood-like from (" + std::to_string(x0(0)) + "," + std::to_string(x0(1)) + ")", name, r);
      check_result(o, r);
      CHECK(r.converged);
      CHECK(r.x(0) == doctest::Approx(2.0).epsilon(1e-5));
      CHECK(r.x(1) == doctest::Approx(0.7).epsilon(1e-5));
      CHECK(r.value == doctest::Approx(marginal_like_min).epsilon(1e-10));
    }
  }
}

TEST_CASE("ceres: the function tolerance also stops on negative objective values") {
  // −2 log p(Y|η) is often negative; Ceres' own test |df| < tol·f never holds for f < 0.
  // With the gradient and parameter tests off, only the function tolerance can stop.
  const Objective o = box(
      2, [](const VectorXd& x, VectorXd* g) { return marginal_like(x, g) - 10; }, vec({0.0, 0.0}), vec({inf, 1.0}));
  const OptimizeResult r =
      make("ceres(gradient_tolerance=0, parameter_tolerance=0, function_tolerance=1e-12)")->minimize(o, vec({1.0, 0.9}));
  report("negative marginal-likelihood-like", "ceres", r);
  CHECK(r.converged);
  CHECK(r.message.find("Function tolerance") != std::string::npos);
  CHECK(r.value == doctest::Approx(marginal_like_min - 10).epsilon(1e-10));
}

TEST_CASE("1-D quadratics over x >= lo: interior minimum and minimum on the bound") {
  for (const double centre : {3.0, -1.0}) {
    // (x − centre)² on [1, ∞): minimum at max(centre, 1).
    const Objective o = box(
        1,
        [centre](const VectorXd& x, VectorXd* g) {
          if (g) *g = VectorXd::Constant(1, 2 * (x(0) - centre));
          return (x(0) - centre) * (x(0) - centre);
        },
        vec({1.0}), vec({inf}));
    const double argmin = std::max(centre, 1.0);
    for (const std::string& name : both) {
      CAPTURE(name);
      CAPTURE(centre);
      const OptimizeResult r = make(name)->minimize(o, vec({10.0}));
      report("(x-" + std::to_string(centre) + ")^2 on [1,inf)", name, r);
      check_result(o, r);
      CHECK(r.x(0) == doctest::Approx(argmin).epsilon(1e-6));
      CHECK(r.value == doctest::Approx((argmin - centre) * (argmin - centre)).epsilon(1e-6).scale(1.0));
      if (centre > 1) CHECK(r.converged);
    }
  }
}

TEST_CASE("an 8-D ill-conditioned quadratic with mixed bounds and a fixed coordinate") {
  Objective o = quadratic8_problem();
  for (const std::string& name : both) {
    CAPTURE(name);
    const OptimizeResult r = make(name)->minimize(o, vec({0.9, 0.0, 4.0, 0.5, 1.0, -0.5, 0.1, 1.0}));
    report("8-D quadratic", name, r);
    check_result(o, r);
    CHECK(r.converged);
    for (Eigen::Index i = 0; i < 8; ++i) CHECK(r.x(i) == doctest::Approx(c8(i)).epsilon(1e-5));
    CHECK(r.value < 1e-10);
  }
  // A fixed coordinate (lower = upper) stays put; the rest still reach c.
  o.lower(3) = o.upper(3) = 0.25;
  for (const std::string& name : both) {
    CAPTURE(name);
    const OptimizeResult r = make(name)->minimize(o, vec({0.9, 0.0, 4.0, 0.7, 1.0, -0.5, 0.1, 1.0}));
    report("8-D quadratic, x3 fixed", name, r);
    CHECK(r.x(3) == 0.25);
    for (Eigen::Index i = 0; i < 8; ++i) CHECK(r.x(i) == doctest::Approx(c8(i)).epsilon(1e-5));
  }
}

TEST_CASE("ceres and ipopt reach the same optimum value on the same smooth problems") {
  struct Case {
    std::string name;
    Objective objective;
    VectorXd x0;
  };
  const std::vector<Case> cases = {
      {"rosenbrock", box(2, rosenbrock, VectorXd::Constant(2, -inf), VectorXd::Constant(2, inf)), vec({-1.2, 1.0})},
      {"marginal-like", box(2, marginal_like, vec({0.0, 0.0}), vec({inf, 1.0})), vec({1.0, 0.9})},
      {"8-D quadratic", quadratic8_problem(), vec({0.9, 0.0, 4.0, 0.5, 1.0, -0.5, 0.1, 1.0})},
      // Shifted so that the optimum value is far from 0: f = 5 + Rosenbrock on [−2, 2] × [0, 3].
      {"shifted rosenbrock",
       box(
           2, [](const VectorXd& x, VectorXd* g) { return 5 + rosenbrock(x, g); }, vec({-2.0, 0.0}), vec({2.0, 3.0})),
       vec({-1.0, 2.5})},
  };
  const auto ceres = make("ceres"), ipopt = make("ipopt");
  for (const Case& c : cases) {
    CAPTURE(c.name);
    const OptimizeResult rc = ceres->minimize(c.objective, c.x0), ri = ipopt->minimize(c.objective, c.x0);
    report(c.name, "ceres", rc);
    report(c.name, "ipopt", ri);
    CHECK(rc.converged);
    CHECK(ri.converged);
    const double a = rc.value, b = ri.value;
    // Relative to max(1, |f|): the Rosenbrock optimum is 0.
    CHECK(std::abs(a - b) <= 1e-8 * std::max({1.0, std::abs(a), std::abs(b)}));
  }
}

TEST_CASE("a real -2 log marginal likelihood: FIR with the TC kernel over (lambda, beta, sigma^2)") {
  // y = Φ g + e, g(k) = 0.8^k (k = 1..n), e ~ N(0, 0.1²); Σ(η) = Φ K(λ, β) Φᵀ + σ² I and
  // f(η) = log det Σ + yᵀ Σ⁻¹ y (thesis eq. 4.50 up to N log 2π), by dense Cholesky of Σ:
  // ∂f/∂η_j = tr(Σ⁻¹ ∂Σ/∂η_j) − αᵀ (∂Σ/∂η_j) α with α = Σ⁻¹ y.
  auto& registry = bayesid::Registry::instance();
  const auto kernel = registry.create<bayesid::Kernel>(*registry.bind_text("tc", bayesid::Kind::kernel));
  const Eigen::Index n = 10, rows = 80;
  std::mt19937_64 rng(20240611);
  std::normal_distribution<double> normal;
  VectorXd u(rows + n);
  for (auto& v : u) v = normal(rng);
  Eigen::MatrixXd phi(rows, n);
  for (Eigen::Index t = 0; t < rows; ++t)
    for (Eigen::Index k = 0; k < n; ++k) phi(t, k) = u(t + n - 1 - k);
  VectorXd g(n);
  for (Eigen::Index k = 0; k < n; ++k) g(k) = std::pow(0.8, static_cast<double>(k + 1));
  VectorXd y = phi * g;
  for (auto& v : y) v += 0.1 * normal(rng);

  const auto f = [&](const VectorXd& eta, VectorXd* grad) {
    Eigen::MatrixXd K;
    kernel->matrix(n, eta.head(2), K);
    const Eigen::MatrixXd sigma = phi * K * phi.transpose() + eta(2) * Eigen::MatrixXd::Identity(rows, rows);
    const Eigen::LLT<Eigen::MatrixXd> llt(sigma);
    if (llt.info() != Eigen::Success) throw bayesid::NumericalError("Σ is not positive definite", "test");
    const Eigen::MatrixXd L = llt.matrixL();
    const VectorXd alpha = llt.solve(y);
    if (grad) {
      std::vector<Eigen::MatrixXd> dK;
      kernel->gradient(n, eta.head(2), dK);
      const Eigen::MatrixXd inverse = llt.solve(Eigen::MatrixXd::Identity(rows, rows));
      grad->resize(3);
      for (int j = 0; j < 2; ++j) {
        const Eigen::MatrixXd dS = phi * dK[static_cast<std::size_t>(j)] * phi.transpose();
        (*grad)(j) = (inverse.cwiseProduct(dS)).sum() - alpha.dot(dS * alpha);
      }
      (*grad)(2) = inverse.trace() - alpha.squaredNorm();
    }
    return 2 * L.diagonal().array().log().sum() + y.dot(alpha);
  };
  const Objective o = box(3, f, vec({0.0, 0.0, 0.0}), vec({inf, 1.0, inf}));

  // The test's own gradient against central differences.
  const VectorXd probe = vec({0.7, 0.6, 0.05});
  VectorXd analytic;
  f(probe, &analytic);
  const VectorXd fd = bayesid::test::finite_difference([&](const VectorXd& e) { return f(e, nullptr); }, probe);
  for (Eigen::Index i = 0; i < 3; ++i) CHECK(analytic(i) == doctest::Approx(fd(i)).epsilon(1e-6));

  std::vector<OptimizeResult> results;
  for (const std::string& name : both) {
    CAPTURE(name);
    const OptimizeResult r = make(name)->minimize(o, vec({1.0, 0.5, 1.0}));
    report("TC marginal likelihood", name, r);
    check_result(o, r);
    CHECK(r.converged);
    CHECK(r.value < 0);  // −2 log p is negative here: the sign-safe tolerance matters
    // An interior optimum: the gradient vanishes (relative to the scale of f).
    VectorXd gr;
    f(r.x, &gr);
    CHECK((gr.cwiseProduct(r.x)).lpNorm<Eigen::Infinity>() < 1e-5 * std::abs(r.value));
    // No point of a coarse grid, nor the truth (λ, β) = (1, 0.8), σ² = 0.01, is better.
    CHECK(r.value <= f(vec({1.0, 0.8, 0.01}), nullptr));
    for (const double l : {0.1, 1.0, 10.0})
      for (const double b : {0.5, 0.7, 0.8, 0.9, 0.99})
        for (const double s2 : {0.003, 0.01, 0.03}) CHECK(r.value <= f(vec({l, b, s2}), nullptr));
    results.push_back(r);
  }
  CHECK(std::abs(results[0].value - results[1].value) <= 1e-8 * std::abs(results[0].value));
  CHECK((results[0].x - results[1].x).cwiseQuotient(results[1].x).lpNorm<Eigen::Infinity>() < 1e-3);
}

TEST_CASE("NaN and NumericalError on part of the box are failed evaluations, not failures") {
  // (x − 1)² + 10 (y − 2)² on [0, 10]²; f is NaN (or throws) where x < 0.9, right beside
  // the minimum (1, 2), and where y < 1.5, where the first steps from (8, 9) overshoot.
  for (const bool throws : {false, true}) {
    int failures = 0;
    const Objective o = box(
        2,
        [&failures, throws](const VectorXd& x, VectorXd* g) {
          if (x(0) < 0.9 || x(1) < 1.5) {
            ++failures;
            if (throws) throw bayesid::NumericalError("the test's objective is undefined here", "test");
            if (g) *g = VectorXd::Constant(2, qnan);
            return qnan;
          }
          if (g) *g = vec({2 * (x(0) - 1), 20 * (x(1) - 2)});
          return (x(0) - 1) * (x(0) - 1) + 10 * (x(1) - 2) * (x(1) - 2);
        },
        vec({0.0, 0.0}), vec({10.0, 10.0}));
    for (const std::string& name : both) {
      CAPTURE(name);
      CAPTURE(throws);
      failures = 0;
      const OptimizeResult r = make(name)->minimize(o, vec({8.0, 9.0}));
      report(std::string("NaN region") + (throws ? " (throws)" : ""), name, r);
      check_result(o, r);
      CHECK(r.converged);
      CHECK(r.x(0) == doctest::Approx(1.0).epsilon(1e-6));
      CHECK(r.x(1) == doctest::Approx(2.0).epsilon(1e-6));
      CHECK(std::isfinite(r.value));
      CHECK(r.value < 1e-10);
      CHECK(failures > 0);  // the failure path really was taken
    }
  }
}

TEST_CASE("a non-finite start is a NumericalError") {
  const Objective nan_left = box(
      1,
      [](const VectorXd& x, VectorXd* g) {
        if (x(0) < 0) return qnan;
        if (g) *g = VectorXd::Constant(1, 2 * x(0));
        return x(0) * x(0);
      },
      vec({-inf}), vec({inf}));
  const Objective throwing = box(
      1, [](const VectorXd&, VectorXd*) -> double { throw bayesid::NumericalError("singular here", "test"); },
      vec({-inf}), vec({inf}));
  const Objective inf_gradient = box(
      1,
      [](const VectorXd&, VectorXd* g) {
        if (g) *g = VectorXd::Constant(1, inf);
        return 1.0;
      },
      vec({-inf}), vec({inf}));
  for (const std::string& name : both) {
    CAPTURE(name);
    const auto opt = make(name);
    CHECK_THROWS_AS((void)opt->minimize(nan_left, vec({-1.0})), bayesid::NumericalError);
    CHECK_THROWS_AS((void)opt->minimize(nan_left, vec({qnan})), bayesid::NumericalError);
    CHECK_THROWS_AS((void)opt->minimize(throwing, vec({1.0})), bayesid::NumericalError);
    CHECK_THROWS_AS((void)opt->minimize(inf_gradient, vec({1.0})), bayesid::NumericalError);
    // The same objective from a finite start works.
    CHECK(opt->minimize(nan_left, vec({3.0})).x(0) == doctest::Approx(0.0).scale(1.0).epsilon(1e-6));
  }
}

TEST_CASE("an exception other than NumericalError stops the run and reaches the caller") {
  int calls = 0;
  const Objective o = box(
      2,
      [&calls](const VectorXd& x, VectorXd* g) {
        if (++calls > 3) throw std::runtime_error("a bug in the objective");
        return rosenbrock(x, g);
      },
      VectorXd::Constant(2, -inf), VectorXd::Constant(2, inf));
  for (const std::string& name : both) {
    CAPTURE(name);
    calls = 0;
    CHECK_THROWS_WITH_AS((void)make(name)->minimize(o, vec({-1.2, 1.0})), "a bug in the objective",
                         std::runtime_error);
    CHECK(calls == 4);  // nothing is evaluated after the exception
  }
}

TEST_CASE("an inconsistent objective is an error, not a crash") {
  const Objective bad_bounds = box(1, rosenbrock, vec({1.0}), vec({0.0}));
  const Objective short_start = box(2, rosenbrock, VectorXd::Constant(2, -inf), VectorXd::Constant(2, inf));
  for (const std::string& name : both) {
    CAPTURE(name);
    CHECK_THROWS_AS((void)make(name)->minimize(bad_bounds, vec({0.5})), bayesid::Error);
    CHECK_THROWS_AS((void)make(name)->minimize(short_start, vec({0.5})), bayesid::Error);
  }
}

TEST_CASE("max_iterations is honoured and reported as not converged") {
  const Objective o = box(2, rosenbrock, VectorXd::Constant(2, -inf), VectorXd::Constant(2, inf));
  for (const std::string& name : both) {
    CAPTURE(name);
    const OptimizeResult r = make(name + "(max_iterations=3)")->minimize(o, vec({-1.2, 1.0}));
    CHECK(!r.converged);
    CHECK(r.iteration_limit);  // API 9: said as that (ml then names the setting)
    CHECK(r.iterations <= 3);
    CHECK(r.iterations > 0);
    CHECK(r.value == doctest::Approx(rosenbrock(r.x, nullptr)));
  }
}

TEST_CASE("bad optimizer parameters are spec errors") {
  auto& registry = bayesid::Registry::instance();
  for (const char* spec : {"ceres(gradient_tolerance=-1)", "ceres(function_tolerance=-1e-8)",
                           "ceres(parameter_tolerance=-1)", "ceres(max_iterations=0)", "ceres(memory=0)",
                           "ceres(margin=0)", "ceres(tolerance=1)", "ipopt(tol=-1e-8)", "ipopt(tol=0)",
                           "ipopt(max_iterations=-5)", "ipopt(memory=0)", "ipopt(margin=0.7)",
                           "ipopt(mu_strategy=fast)"}) {
    CAPTURE(spec);
    CHECK_THROWS_AS((void)registry.bind_text(spec, bayesid::Kind::optimizer), bayesid::SpecError);
  }
  // Good values bind.
  CHECK_NOTHROW((void)make("ceres(max_iterations=50, gradient_tolerance=1e-8, memory=5)"));
  CHECK_NOTHROW((void)make("ipopt(tol=1e-6, mu_strategy=monotone)"));
}
