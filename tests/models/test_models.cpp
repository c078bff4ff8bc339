// The `fir` and `arx` model plugins, loaded through the registry: their statistics
// against the plain product ΦᵀΦ, the regressor layout, predictions, simulations and
// impulse responses against independent computations (state-space matrix powers,
// convolution, simulation of a unit impulse), the forward-model pole radius against
// polynomials with known roots, the prior's hyperparameter names, and the errors.
#include <Eigen/Dense>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <complex>
#include <random>
#include <string>
#include <unsupported/Eigen/Polynomials>
#include <vector>

#include "support.hpp"

namespace {

using bayesid::Dataset;
using bayesid::Kind;
using bayesid::Model;
using bayesid::Registry;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

std::shared_ptr<Model> make(const std::string& spec) {
  auto& registry = Registry::instance();
  return registry.create<Model>(*registry.bind_text(spec, Kind::model));
}

/// A record of white Gaussian inputs and outputs (no system: for the algebra only).
Dataset random_record(Index N, Index nu, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "random";
  d.u.resize(N, nu);
  d.y.resize(N, 1);
  for (Index i = 0; i < nu; ++i) {
    std::string name = "u";
    if (nu > 1) name += std::to_string(i + 1);
    d.input_names.push_back(name);
    for (Index t = 0; t < N; ++t) d.u(t, i) = normal(rng);
  }
  d.output_names = {"y"};
  for (Index t = 0; t < N; ++t) d.y(t, 0) = 1.0 + normal(rng);  // a mean, so that boundary terms matter
  return d;
}

VectorXd random_vector(Index n, std::uint64_t seed, double scale = 1.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  VectorXd v(n);
  for (Index i = 0; i < n; ++i) v(i) = scale * normal(rng);
  return v;
}

double relative(const MatrixXd& a, const MatrixXd& b) {
  REQUIRE(a.rows() == b.rows());
  REQUIRE(a.cols() == b.cols());
  return (a - b).norm() / std::max(1e-300, b.norm());
}

std::vector<std::string> names(const bayesid::Prior& prior) {
  std::vector<std::string> out;
  for (const auto& h : prior.hyperparameters()) out.push_back(h.name);
  return out;
}

/// Signal value s(τ) with zero before the record.
double at(const MatrixXd& s, Index t, Index col) { return t >= 0 ? s(t, col) : 0.0; }

// The forward model of an ARX predictor, computed independently of the plugin: with
// A(q) = 1 − Σ w^y(k) q^−k, x(k) = M x(k−1) for the companion matrix M (first row w^y)
// gives h(k) = e₁ᵀ Mᵏ e₁ (the impulse response of 1/A), and g = w^u * h (that of B/A).
VectorXd h_by_matrix_powers(const VectorXd& wy, Index length) {
  const Index na = wy.size();
  VectorXd h(length + 1);
  h(0) = 1;
  if (na == 0) {
    h.tail(length).setZero();
    return h;
  }
  MatrixXd M = MatrixXd::Zero(na, na);
  M.row(0) = wy.transpose();
  if (na > 1) M.bottomLeftCorner(na - 1, na - 1).setIdentity();
  MatrixXd P = MatrixXd::Identity(na, na);
  for (Index k = 1; k <= length; ++k) {
    P = M * P;
    h(k) = P(0, 0);
  }
  return h;
}

VectorXd g_by_convolution(const VectorXd& wu, const VectorXd& h, Index length) {
  VectorXd g = VectorXd::Zero(length);
  for (Index k = 1; k <= length; ++k)
    for (Index j = 1; j <= wu.size() && j <= k; ++j) g(k - 1) += wu(j - 1) * h(k - j);
  return g;
}

/// Coefficients w^y with A(z) = z^na − Σ w^y(k) z^(na−k) = Π (z − p_i) (complex roots in conjugate pairs).
VectorXd wy_from_roots(const std::vector<std::complex<double>>& roots) {
  std::vector<std::complex<double>> a{1.0};  // a(0) z^na + a(1) z^(na−1) + ...
  for (const auto& p : roots) {
    std::vector<std::complex<double>> next(a.size() + 1, 0.0);
    for (std::size_t i = 0; i < a.size(); ++i) {
      next[i] += a[i];
      next[i + 1] -= p * a[i];
    }
    a = next;
  }
  VectorXd wy(static_cast<Index>(roots.size()));
  for (Index k = 1; k <= wy.size(); ++k) {
    REQUIRE(std::abs(a[static_cast<std::size_t>(k)].imag()) < 1e-12);
    wy(k - 1) = -a[static_cast<std::size_t>(k)].real();
  }
  return wy;
}

/// A stable ARX system (roots of A inside 0.8) simulated with white input and noise.
Dataset arx_record(const VectorXd& wy, const VectorXd& wu, Index N, double noise, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "arx";
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(N, 1);
  d.y.resize(N, 1);
  for (Index t = 0; t < N; ++t) d.u(t, 0) = normal(rng);
  for (Index t = 0; t < N; ++t) {
    double y = noise * normal(rng);
    for (Index k = 1; k <= wy.size(); ++k) y += wy(k - 1) * at(d.y, t - k, 0);
    for (Index k = 1; k <= wu.size(); ++k) y += wu(k - 1) * at(d.u, t - k, 0);
    d.y(t, 0) = y;
  }
  return d;
}

}  // namespace

// ------------------------------------------------------------------ statistics and layout

TEST_CASE("fir and arx statistics (shift structure) equal Stats::from_regression, SISO and MISO, ic=zero and ic=drop") {
  for (const Index nu : {1, 2}) {
    const Dataset data = random_record(157, nu, 3 + static_cast<std::uint64_t>(nu));
    for (const std::string& ic : std::vector<std::string>{"zero", "drop"})
      for (const std::string& spec : std::vector<std::string>{"fir(n=12, ic=" + ic + ")", "arx(na=5, nb=9, ic=" + ic + ")",
                                     "arx(na=9, nb=4, ic=" + ic + ")", "arx(na=0, nb=6, ic=" + ic + ")"}) {
        CAPTURE(spec);
        CAPTURE(nu);
        const auto model = make(spec);
        const bayesid::Regression reg = model->regression(data, 0);
        REQUIRE(reg.phi.cols() == model->dim(data));
        const bayesid::Stats fast = model->statistics(data, 0);
        const bayesid::Stats slow = bayesid::Stats::from_regression(reg);
        CHECK(fast.n == slow.n);
        CHECK(fast.n == static_cast<double>(reg.phi.rows()));
        CHECK(relative(fast.R, slow.R) < 1e-12);
        CHECK(relative(fast.r, slow.r) < 1e-12);
        CHECK(fast.yy == doctest::Approx(slow.yy).epsilon(1e-12));
      }
  }
}

TEST_CASE("arx regressor layout: phi(t) = (y(t-1..t-na), u1(t-1..t-nb), u2(t-1..t-nb)), zero before the record or dropped rows") {
  const Index na = 3, nb = 4, N = 40;
  const Dataset data = random_record(N, 2, 17);
  for (const bool drop : {false, true}) {
    const auto model = make(std::string("arx(na=3, nb=4, ic=") + (drop ? "drop" : "zero") + ")");
    const bayesid::Regression reg = model->regression(data, 0);
    const Index first = drop ? std::max(na, nb) : 0;
    REQUIRE(reg.phi.rows() == N - first);
    REQUIRE(reg.phi.cols() == na + 2 * nb);
    for (Index row = 0; row < reg.phi.rows(); ++row) {
      const Index t = first + row;
      CHECK(reg.y(row) == data.y(t, 0));
      for (Index k = 1; k <= na; ++k) CHECK(reg.phi(row, k - 1) == at(data.y, t - k, 0));
      for (Index i = 0; i < 2; ++i)
        for (Index k = 1; k <= nb; ++k) CHECK(reg.phi(row, na + i * nb + k - 1) == at(data.u, t - k, i));
    }
  }
  // FIR: the same layout without the output block (eq. 4.4).
  const auto fir = make("fir(n=5, ic=drop)");
  const bayesid::Regression reg = fir->regression(data, 0);
  REQUIRE(reg.phi.rows() == N - 5);
  for (Index row = 0; row < reg.phi.rows(); ++row)
    for (Index i = 0; i < 2; ++i)
      for (Index k = 1; k <= 5; ++k) CHECK(reg.phi(row, i * 5 + k - 1) == data.u(row + 5 - k, i));
}

// ------------------------------------------------------------------ predictions and simulations

TEST_CASE("predict equals the regression times theta (fir and arx), over the whole record") {
  const Dataset data = random_record(60, 2, 23);
  for (const std::string& spec : std::vector<std::string>{"fir(n=7)", "fir(n=7, ic=drop)", "arx(na=3, nb=5)", "arx(na=3, nb=5, ic=drop)"}) {
    CAPTURE(spec);
    const auto model = make(spec);
    const VectorXd theta = random_vector(model->dim(data), 5, 0.3);
    const VectorXd yhat = model->predict(theta, data, 0);
    REQUIRE(yhat.size() == data.samples());
    // The regression's rows are the last rows of the record (all of them for ic=zero).
    const bayesid::Regression reg = model->regression(data, 0);
    const VectorXd from_phi = reg.phi * theta;
    CHECK(relative(yhat.tail(reg.phi.rows()), from_phi) < 1e-12);
    // Every row against the predictor formula (2.11) written out, zero before the record.
    const bool arx = spec.rfind("arx", 0) == 0;
    const Index na = arx ? 3 : 0, nb = arx ? 5 : 7;
    for (Index t = 0; t < data.samples(); ++t) {
      double y = 0;
      for (Index k = 1; k <= na; ++k) y += theta(k - 1) * at(data.y, t - k, 0);
      for (Index i = 0; i < 2; ++i)
        for (Index k = 1; k <= nb; ++k) y += theta(na + i * nb + k - 1) * at(data.u, t - k, i);
      CHECK(yhat(t) == doctest::Approx(y).epsilon(1e-12));
    }
  }
}

TEST_CASE("fir simulate and impulse_response: the convolution with theta") {
  const Dataset data = random_record(50, 2, 29);
  const auto model = make("fir(n=6)");
  const VectorXd theta = random_vector(12, 31);
  const VectorXd ys = model->simulate(theta, data, 0);
  for (Index t = 0; t < data.samples(); ++t) {
    double y = 0;
    for (Index i = 0; i < 2; ++i)
      for (Index k = 1; k <= 6; ++k) y += theta(i * 6 + k - 1) * at(data.u, t - k, i);
    CHECK(ys(t) == doctest::Approx(y).epsilon(1e-12));
  }
  CHECK(model->impulse_length() == 6);
  const MatrixXd g = model->impulse_response(theta, data, 9);
  REQUIRE(g.rows() == 9);
  REQUIRE(g.cols() == 2);
  for (Index i = 0; i < 2; ++i) {
    CHECK(g.col(i).head(6) == theta.segment(i * 6, 6));
    CHECK(g.col(i).tail(3).isZero());
  }
}

TEST_CASE("arx simulate, impulse_response and h agree with the forward model computed independently") {
  // A(z) with roots 0.8, −0.5, 0.6 e^{±0.9i} (stable), B of length 4.
  const std::vector<std::complex<double>> roots{0.8, -0.5, std::polar(0.6, 0.9), std::polar(0.6, -0.9)};
  const VectorXd wy = wy_from_roots(roots);
  const VectorXd wu = (VectorXd(4) << 1.0, -0.5, 0.25, 0.3).finished();
  const Index na = 4, nb = 4, N = 300, horizon = 80;
  const auto model = make("arx(na=4, nb=4, horizon=80)");
  CHECK(model->impulse_length() == horizon);
  const Dataset data = arx_record(wy, wu, N, 0.0, 37);
  VectorXd theta(na + nb);
  theta << wy, wu;

  const VectorXd h = h_by_matrix_powers(wy, N);
  const VectorXd g_ref = g_by_convolution(wu, h, N);

  // impulse_response against B/A from matrix powers, and against the simulation of a unit impulse.
  const MatrixXd g = model->impulse_response(theta, data, 120);
  REQUIRE(g.rows() == 120);
  REQUIRE(g.cols() == 1);
  CHECK(relative(g.col(0), g_ref.head(120)) < 1e-12);
  Dataset impulse = data;
  impulse.u.setZero();
  impulse.u(0, 0) = 1.0;
  const VectorXd response = model->simulate(theta, impulse, 0);
  CHECK(response(0) == 0.0);  // strictly proper
  CHECK(relative(response.segment(1, 120), g.col(0)) < 1e-12);

  // simulate against the convolution y_s(t) = Σ_{k=1..t} g(k) u(t−k) (zero initial state).
  const VectorXd ys = model->simulate(theta, data, 0);
  VectorXd conv = VectorXd::Zero(N);
  for (Index t = 0; t < N; ++t)
    for (Index k = 1; k <= t; ++k) conv(t) += g_ref(k - 1) * data.u(t - k, 0);
  CHECK(relative(ys, conv) < 1e-11);
  // The data are noise-free, so the simulation reproduces the output (the model is the system).
  CHECK(relative(ys, data.y.col(0)) < 1e-11);

  // report(): w^y, w^u, h = 1/(1 − W^y) at lags 1..horizon, the pole radius.
  nlohmann::json out;
  model->report(theta, data, out);
  CHECK(out["wy"].get<std::vector<double>>() == std::vector<double>(wy.data(), wy.data() + na));
  CHECK(out["wu"].get<std::vector<double>>() == std::vector<double>(wu.data(), wu.data() + nb));
  const auto h_out = out["h"].get<std::vector<double>>();
  REQUIRE(h_out.size() == static_cast<std::size_t>(horizon));
  for (Index k = 1; k <= horizon; ++k) CHECK(h_out[static_cast<std::size_t>(k - 1)] == doctest::Approx(h(k)).epsilon(1e-11).scale(1e-12));
  CHECK(out["forward_pole_radius"].get<double>() == doctest::Approx(0.8).epsilon(1e-10));
  CHECK(out["forward_stable"] == true);
}

TEST_CASE("arx MISO: simulate and impulse_response per input") {
  const VectorXd wy = wy_from_roots({0.7, std::polar(0.5, 2.0), std::polar(0.5, -2.0)});
  const Index na = 3, nb = 3;
  const auto model = make("arx(na=3, nb=3, horizon=40)");
  const Dataset data = random_record(120, 2, 41);
  VectorXd theta(na + 2 * nb);
  theta << wy, 0.5, 1.0, -0.2, -1.0, 0.3, 0.6;
  const VectorXd h = h_by_matrix_powers(wy, 40);
  const MatrixXd g = model->impulse_response(theta, data, 40);
  REQUIRE(g.cols() == 2);
  for (Index i = 0; i < 2; ++i)
    CHECK(relative(g.col(i), g_by_convolution(theta.segment(na + i * nb, nb), h, 40)) < 1e-12);
  // Superposition: the simulation is the sum of both inputs' convolutions.
  const VectorXd ys = model->simulate(theta, data, 0);
  const VectorXd h_long = h_by_matrix_powers(wy, data.samples());
  VectorXd conv = VectorXd::Zero(data.samples());
  for (Index i = 0; i < 2; ++i) {
    const VectorXd gi = g_by_convolution(theta.segment(na + i * nb, nb), h_long, data.samples());
    for (Index t = 0; t < data.samples(); ++t)
      for (Index k = 1; k <= t; ++k) conv(t) += gi(k - 1) * data.u(t - k, i);
  }
  CHECK(relative(ys, conv) < 1e-11);
  nlohmann::json out;
  model->report(theta, data, out);
  CHECK(out["wu"]["u1"].get<std::vector<double>>() == std::vector<double>{0.5, 1.0, -0.2});
  CHECK(out["wu"]["u2"].get<std::vector<double>>() == std::vector<double>{-1.0, 0.3, 0.6});
}

TEST_CASE("arx forward_pole_radius is the largest root modulus of A(z) = z^na - sum w^y(k) z^(na-k)") {
  const auto check_roots = [](const std::vector<std::complex<double>>& roots, double radius, bool stable) {
    const VectorXd wy = wy_from_roots(roots);
    const Index na = wy.size();
    const auto model = make("arx(na=" + std::to_string(na) + ", nb=2)");
    const Dataset data = random_record(30, 1, 43);
    VectorXd theta(na + 2);
    theta << wy, 1.0, 0.5;
    nlohmann::json out;
    model->report(theta, data, out);
    CAPTURE(na);
    CHECK(out["forward_pole_radius"].get<double>() == doctest::Approx(radius).epsilon(1e-8));
    CHECK(out["forward_stable"] == stable);
  };
  check_roots({0.5, -0.9, std::polar(0.7, 1.0), std::polar(0.7, -1.0)}, 0.9, true);
  check_roots({0.3, 1.2}, 1.2, false);                                    // one unstable real root
  check_roots({std::polar(1.05, 2.5), std::polar(1.05, -2.5), 0.1}, 1.05, false);  // an unstable pair
  check_roots({-0.2}, 0.2, true);                                         // na = 1: A(z) = z + 0.2

  // Random polynomials: the reported radius is the modulus of a root of A (|A(root)| ≈ 0 at a
  // root found by Eigen's polynomial solver), and no root is larger.
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    const Index na = 2 + static_cast<Index>(seed);
    const VectorXd wy = random_vector(na, 100 + seed, 0.6);
    // Eigen wants the coefficients in increasing powers: A(z) = −w(na) − ... − w(1) z^(na−1) + z^na.
    VectorXd coeffs(na + 1);
    for (Index k = 0; k < na; ++k) coeffs(k) = -wy(na - 1 - k);
    coeffs(na) = 1.0;
    Eigen::PolynomialSolver<double, Eigen::Dynamic> solver(coeffs);
    double largest = 0;
    for (Index i = 0; i < solver.roots().size(); ++i) {
      const std::complex<double> z = solver.roots()(i);
      std::complex<double> A = std::pow(z, static_cast<double>(na));
      for (Index k = 1; k <= na; ++k) A -= wy(k - 1) * std::pow(z, static_cast<double>(na - k));
      CHECK(std::abs(A) < 1e-9 * std::max(1.0, std::pow(std::abs(z), static_cast<double>(na))));
      largest = std::max(largest, std::abs(z));
    }
    const auto model = make("arx(na=" + std::to_string(na) + ", nb=1)");
    const Dataset data = random_record(30, 1, 47);
    VectorXd theta(na + 1);
    theta << wy, 1.0;
    nlohmann::json out;
    model->report(theta, data, out);
    CHECK(out["forward_pole_radius"].get<double>() == doctest::Approx(largest).epsilon(1e-8));
    CHECK(out["forward_stable"] == (largest < 1.0));
  }
  // na = 0: no output block, A(z) = 1 has no roots: G = W^u is an FIR, stable, ρ̄ = 0.
  nlohmann::json out;
  make("arx(na=0, nb=3)")->report(VectorXd::Ones(3), random_record(30, 1, 1), out);
  CHECK(out["forward_pole_radius"].get<double>() == 0.0);
  CHECK(out["dominant_pole"].get<double>() == 0.0);
  CHECK(out["forward_stable"] == true);
  CHECK(out["dominant_pole_gradient"].empty());
}

// ------------------------------------------------------------------ priors

TEST_CASE("prior hyperparameter names: fir SISO and MISO, arx separate, shared, kernel_u and MISO") {
  using V = std::vector<std::string>;
  const Dataset siso = random_record(50, 1, 1), miso = random_record(50, 2, 2);
  CHECK(names(make("fir(n=10)")->prior(siso)) == V{"lambda", "beta"});
  CHECK(names(make("fir(n=10, kernel=dc)")->prior(siso)) == V{"c", "lambda", "rho"});
  CHECK(names(make("fir(n=10)")->prior(miso)) == V{"u1.lambda", "u1.beta", "u2.lambda", "u2.beta"});

  CHECK(names(make("arx(na=3, nb=4)")->prior(siso)) == V{"y.lambda", "y.beta", "u.lambda", "u.beta"});
  CHECK(names(make("arx(na=3, nb=4, kernel_u=dc)")->prior(siso)) == V{"y.lambda", "y.beta", "u.c", "u.lambda", "u.rho"});
  CHECK(names(make("arx(na=3, nb=4, kernel=dc, kernel_u=tc)")->prior(siso)) ==
        V{"y.c", "y.lambda", "y.rho", "u.lambda", "u.beta"});
  CHECK(names(make("arx(na=3, nb=4)")->prior(miso)) ==
        V{"y.lambda", "y.beta", "u1.lambda", "u1.beta", "u2.lambda", "u2.beta"});
  // With na = 0 there is no w^y block, so no y.* hyperparameters that nothing depends on.
  CHECK(names(make("arx(na=0, nb=4)")->prior(siso)) == V{"u.lambda", "u.beta"});
  CHECK(names(make("arx(na=0, nb=4)")->prior(miso)) == V{"u1.lambda", "u1.beta", "u2.lambda", "u2.beta"});

  // prior=shared: one set of hyperparameters for every block (thesis §5.2).
  for (const Dataset* d : {&siso, &miso}) {
    const auto model = make("arx(na=3, nb=4, prior=shared)");
    const bayesid::Prior prior = model->prior(*d);
    CHECK(names(prior) == V{"lambda", "beta"});
    CHECK(prior.dim() == model->dim(*d));
    CHECK(prior.blocks().size() == static_cast<std::size_t>(1 + d->inputs()));
    for (const auto& b : prior.blocks()) CHECK(b.group == 0);
    // K = blockdiag(K_3(η), K_4(η), ...): the same kernel at the same η in every block.
    const VectorXd eta = (VectorXd(2) << 2.0, 0.7).finished();
    MatrixXd K;
    prior.matrix(eta, K);
    const auto kernel = Registry::instance().create<bayesid::Kernel>(*Registry::instance().bind_text("tc", Kind::kernel));
    MatrixXd K3, K4;
    kernel->matrix(3, eta, K3);
    kernel->matrix(4, eta, K4);
    CHECK(relative(K.topLeftCorner(3, 3), K3) < 1e-15);
    CHECK(relative(K.block(3, 3, 4, 4), K4) < 1e-15);
    CHECK(K.block(0, 3, 3, 4).isZero());
  }
  // The prior covers θ exactly: offsets and sizes tile 0..dim.
  const auto model = make("arx(na=3, nb=4, kernel_u=dc)");
  const bayesid::Prior prior = model->prior(miso);
  Index next = 0;
  for (const auto& b : prior.blocks()) {
    CHECK(b.offset == next);
    next += b.size;
  }
  CHECK(next == model->dim(miso));
}

// ------------------------------------------------------------------ errors

TEST_CASE("a record shorter than the model needs is a DataError naming the minimum") {
  const auto expect = [](const std::string& spec, Index nu, Index minimum) {
    CAPTURE(spec);
    const auto model = make(spec);
    const Dataset ok = random_record(minimum, nu, 5);
    CHECK(model->min_samples(ok) == minimum);
    CHECK_NOTHROW((void)model->statistics(ok, 0));
    const Dataset short_record = random_record(minimum - 1, nu, 5);
    for (int path = 0; path < 2; ++path) {
      try {
        if (path == 0) (void)model->statistics(short_record, 0);
        else (void)model->regression(short_record, 0);
        FAIL("no DataError");
      } catch (const bayesid::DataError& e) {
        const std::string m = e.what();
        CHECK(m.find("needs at least " + std::to_string(minimum) + " samples") != std::string::npos);
        CHECK(m.find("has " + std::to_string(minimum - 1)) != std::string::npos);
      }
    }
  };
  expect("fir(n=10)", 1, 11);              // N > n rows
  expect("fir(n=10, ic=drop)", 1, 21);     // n dropped rows, then n + 1
  expect("fir(n=10)", 2, 21);              // 2n parameters
  expect("arx(na=2, nb=3)", 1, 6);         // na + nb + 1
  expect("arx(na=2, nb=3, ic=drop)", 1, 9);  // max(na, nb) + na + nb + 1
  expect("arx(na=4, nb=3)", 2, 11);        // na + 2 nb + 1
  // Through the pipeline the same error, with the file named.
  Dataset tiny = random_record(5, 1, 5);
  tiny.source = "tiny.csv";
  const auto pipeline = bayesid::Pipeline::build("arx(na=2, nb=3) | ml | eb", Registry::instance());
  try {
    (void)pipeline.run(tiny);
    FAIL("no DataError");
  } catch (const bayesid::DataError& e) {
    CHECK(e.file() == "tiny.csv");
    CHECK(std::string(e.what()).find("needs at least 6 samples") != std::string::npos);
  }
}

TEST_CASE("arx spec errors: kernel_u with prior=shared, prior=shared with na=0") {
  const auto expect = [](const std::string& spec, const std::string& offending, const std::string& part) {
    CAPTURE(spec);
    try {
      (void)bayesid::Pipeline::build(spec, Registry::instance());
      FAIL("no SpecError");
    } catch (const bayesid::SpecError& e) {
      CHECK(e.message().find(part) != std::string::npos);
      CHECK(e.spec() == spec);
      CHECK(e.position() == spec.find(offending));
      CHECK(e.length() == offending.size());
    }
  };
  expect("arx(prior=shared, kernel_u=dc) | ml | eb", "dc", "prior=shared uses one kernel");
  expect("arx(na=0, prior=shared) | ml", "shared", "no w^y block");
  CHECK_NOTHROW((void)bayesid::Pipeline::build("arx(na=0, nb=5) | ml | eb", Registry::instance()));
  CHECK_NOTHROW((void)bayesid::Pipeline::build("arx(prior=shared, kernel=dc) | ml | eb", Registry::instance()));
}
