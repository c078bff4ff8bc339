// The conformance checks of bayesid/testing.hpp (used by `bayesid check` and by
// plugins' own tests). Each check collects violations keyed by (property,
// hyperparameter) and keeps the worst one seen, so a report has one line per broken
// property rather than one per sampled point.
#include "bayesid/testing.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>

#include "bayesid/core.hpp"
#include "bayesid/error.hpp"
#include "bayesid/mcmc.hpp"

namespace bayesid::testing {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

std::string describe(const Violations& violations) {
  std::string out;
  for (const auto& v : violations)
    out += fmt::format("{}{}{}: {}", out.empty() ? "" : "\n", v.property,
                       v.hyperparameter.empty() ? "" : " [" + v.hyperparameter + "]", v.message);
  return out;
}

namespace {

/// Violations keyed by (property, hyperparameter), keeping the largest `badness`.
class Collector {
 public:
  void add(const std::string& property, const std::string& hyper, double badness, std::string message) {
    auto key = std::make_pair(property, hyper);
    auto it = found_.find(key);
    if (it == found_.end()) {
      order_.push_back(key);
      found_.emplace(key, std::make_pair(badness, std::move(message)));
    } else if (badness > it->second.first) {
      it->second = {badness, std::move(message)};
    }
  }
  [[nodiscard]] Violations result() const {
    Violations out;
    for (const auto& key : order_) out.push_back({key.first, key.second, found_.at(key).second});
    return out;
  }

 private:
  std::map<std::pair<std::string, std::string>, std::pair<double, std::string>> found_;
  std::vector<std::pair<std::string, std::string>> order_;
};

std::string point_text(const std::vector<Hyper>& hypers, const VectorXd& eta) {
  std::string out;
  for (std::size_t j = 0; j < hypers.size(); ++j)
    out += fmt::format("{}{} = {:.6g}", j ? ", " : "", hypers[j].name, eta(static_cast<Index>(j)));
  return out.empty() ? "no hyperparameters" : out;
}

// A coordinate's step and direction inside [lo, hi]: +1 central, or one-sided.
struct Step {
  double h;
  int side;  // 0 central, +1 forward, −1 backward
};
Step choose_step(double x, double lo, double hi, double h) {
  double s = h * std::max(1.0, std::abs(x));
  const double room_lo = x - lo, room_hi = hi - x;
  if (room_lo >= s && room_hi >= s) return {s, 0};
  if (room_lo >= s || room_hi >= s) {
    // Central would leave the box; shrink to the room there is when that is not tiny.
    const double room = std::min(room_lo, room_hi);
    if (room >= 1e-3 * s) return {room, 0};
    return {std::min(s, std::max(room_lo, room_hi) / 2), room_hi >= room_lo ? +1 : -1};
  }
  // A box narrower than the step: the largest symmetric step that fits.
  s = std::min(room_lo, room_hi);
  if (s > 0) return {s, 0};
  return {std::max(room_lo, room_hi) / 2, room_hi >= room_lo ? +1 : -1};
}

template <class F, class T>
T difference(const F& f, const VectorXd& x, Index j, const Step& st) {
  const auto at = [&](double offset) {
    VectorXd p = x;
    p(j) += offset;
    return f(p);
  };
  if (st.side == 0) return T((at(st.h) - at(-st.h)) / (2 * st.h));
  const double s = st.side * st.h;
  return T((-3.0 * at(0.0) + 4.0 * at(s) - at(2 * s)) / (2 * s));
}

bool same(const MatrixXd& a, const MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && (a.array() == b.array()).all();
}

double max_abs(const MatrixXd& m) { return m.size() ? m.cwiseAbs().maxCoeff() : 0.0; }

// Finite sampling bounds of a hyperparameter (infinite ones replaced around `initial`).
std::pair<double, double> sampling_box(const Hyper& h) {
  const double scale = std::max(std::abs(h.initial), 1e-3);
  double lo = h.lower, hi = h.upper;
  if (!std::isfinite(lo)) lo = h.initial - 1e3 * scale;
  if (!std::isfinite(hi)) hi = std::max(h.initial, lo) + 1e3 * scale;
  return {lo, hi};
}

}  // namespace

// --------------------------------------------------------------- finite differences

VectorXd finite_difference(const std::function<double(const VectorXd&)>& f, const VectorXd& x, double h) {
  const double inf = std::numeric_limits<double>::infinity();
  return finite_difference(f, x, VectorXd::Constant(x.size(), -inf), VectorXd::Constant(x.size(), inf), h);
}

VectorXd finite_difference(const std::function<double(const VectorXd&)>& f, const VectorXd& x, const VectorXd& lower,
                           const VectorXd& upper, double h) {
  VectorXd g(x.size());
  for (Index j = 0; j < x.size(); ++j) g(j) = difference<decltype(f), double>(f, x, j, choose_step(x(j), lower(j), upper(j), h));
  return g;
}

MatrixXd finite_difference_matrix(const std::function<MatrixXd(const VectorXd&)>& f, const VectorXd& x, Index j,
                                  const VectorXd& lower, const VectorXd& upper, double h) {
  return difference<decltype(f), MatrixXd>(f, x, j, choose_step(x(j), lower(j), upper(j), h));
}

bool close(double a, double b, double tolerance) {
  if (!std::isfinite(a) || !std::isfinite(b)) return false;
  const double d = std::abs(a - b);
  return d <= tolerance || d <= 1e-5 * std::max(std::abs(a), std::abs(b));
}

double gradient_tolerance(double value, double x) {
  // Central differences of step s = 1e-6·max(1, |x|) carry a rounding error of about
  // ε|f|/s; allow a generous multiple of it.
  const double s = 1e-6 * std::max(1.0, std::abs(x));
  return 1e3 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::abs(value)) / s;
}

// --------------------------------------------------------------- kernel

Violations check_kernel(const Kernel& kernel, const KernelCheckOptions& options) {
  Collector found;
  const std::vector<Hyper> hypers = kernel.hyperparameters();
  const Index h = static_cast<Index>(hypers.size());

  // Names and boxes.
  try {
    check_hyperparameter_names(hypers, "kernel", true);
  } catch (const PluginError& e) {
    found.add("names", "", 1, e.what());
  }
  bool boxes_ok = true;
  for (const auto& hy : hypers) {
    if (std::isnan(hy.lower) || std::isnan(hy.upper) || !(hy.lower < hy.upper)) {
      found.add("box", hy.name, 1, fmt::format("the box [{}, {}] is empty or not a number", hy.lower, hy.upper));
      boxes_ok = false;
    } else if (!(hy.initial >= hy.lower && hy.initial <= hy.upper) || !std::isfinite(hy.initial)) {
      found.add("box", hy.name, 1, fmt::format("initial value {} is outside [{}, {}]", hy.initial, hy.lower, hy.upper));
      boxes_ok = false;
    }
    if (hy.log && hy.lower < 0)
      found.add("box", hy.name, 1, fmt::format("a log hyperparameter needs lower ≥ 0, has {}", hy.lower));
    if (hy.doc.empty()) found.add("names", hy.name, 1, "no doc line");
    for (double g : hy.grid)
      if (!std::isfinite(g) || (!hy.magnitude && (g < hy.lower || g > hy.upper)))
        found.add("box", hy.name, 1, fmt::format("grid value {} is outside [{}, {}]", g, hy.lower, hy.upper));
  }
  if (!boxes_ok) return found.result();

  VectorXd lower(h), upper(h), initial(h);
  for (Index j = 0; j < h; ++j) {
    lower(j) = hypers[static_cast<std::size_t>(j)].lower;
    upper(j) = hypers[static_cast<std::size_t>(j)].upper;
    initial(j) = hypers[static_cast<std::size_t>(j)].initial;
  }

  // The points: the initial point, each hyperparameter on each finite bound (the others
  // at their initial values), the all-lower and all-upper corners, and random interior points.
  std::vector<std::pair<VectorXd, bool>> points;  // (η, interior)
  points.emplace_back(initial, true);
  for (Index j = 0; j < h; ++j)
    for (double b : {lower(j), upper(j)})
      if (std::isfinite(b)) {
        VectorXd p = initial;
        p(j) = b;
        points.emplace_back(p, false);
      }
  {
    VectorXd lo = initial, hi = initial;
    for (Index j = 0; j < h; ++j) {
      const auto box = sampling_box(hypers[static_cast<std::size_t>(j)]);
      lo(j) = box.first;
      hi(j) = box.second;
    }
    if (h > 1) {
      points.emplace_back(lo, false);
      points.emplace_back(hi, false);
    }
  }
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int k = 0; k < options.points && h > 0; ++k) {
    VectorXd p(h);
    for (Index j = 0; j < h; ++j) {
      const Hyper& hy = hypers[static_cast<std::size_t>(j)];
      auto [lo, hi] = sampling_box(hy);
      // Interior: 2 % of the box away from each bound.
      const double q = 0.02 + 0.96 * unit(rng);
      if (hy.log) {
        const double a = std::max(lo, hy.initial * 1e-3), b = hi;
        if (a > 0 && b > a) {
          p(j) = a * std::pow(b / a, q);
          continue;
        }
      }
      p(j) = lo + q * (hi - lo);
    }
    points.emplace_back(p, true);
  }

  for (const Index n : options.sizes) {
    for (const auto& [eta, interior] : points) {
      const std::string where = fmt::format("n = {}, {}", n, point_text(hypers, eta));
      MatrixXd K;
      std::vector<MatrixXd> dK;
      try {
        kernel.matrix(n, eta, K);
        kernel.gradient(n, eta, dK);
      } catch (const std::exception& e) {
        found.add("throws", "", 1, fmt::format("matrix()/gradient() threw at {}: {}", where, e.what()));
        continue;
      }
      // Sizes.
      if (K.rows() != n || K.cols() != n) {
        found.add("sizes", "", 1, fmt::format("K is {}×{}, expected {}×{} ({})", K.rows(), K.cols(), n, n, where));
        continue;
      }
      if (static_cast<Index>(dK.size()) != h) {
        found.add("sizes", "", 1, fmt::format("gradient() returned {} matrices for {} hyperparameters", dK.size(), h));
        continue;
      }
      bool sizes_ok = true;
      for (Index j = 0; j < h; ++j)
        if (dK[static_cast<std::size_t>(j)].rows() != n || dK[static_cast<std::size_t>(j)].cols() != n) {
          found.add("sizes", hypers[static_cast<std::size_t>(j)].name, 1,
                    fmt::format("∂K is {}×{}, expected {}×{}", dK[static_cast<std::size_t>(j)].rows(),
                                dK[static_cast<std::size_t>(j)].cols(), n, n));
          sizes_ok = false;
        }
      if (!sizes_ok) continue;
      // Finite, symmetric, positive semidefinite.
      if (!K.allFinite()) {
        found.add("finite", "", 1, fmt::format("K has a NaN or Inf entry at {}", where));
        continue;
      }
      const double scale = std::max(max_abs(K), std::numeric_limits<double>::min());
      const double asym = max_abs(K - K.transpose()) / scale;
      if (asym > 1e-12) found.add("symmetry", "", asym, fmt::format("max |K − Kᵀ| / max |K| = {:.3g} at {}", asym, where));
      const MatrixXd S = 0.5 * (K + K.transpose());
      Eigen::SelfAdjointEigenSolver<MatrixXd> eig(S, Eigen::EigenvaluesOnly);
      const double min_eig = eig.eigenvalues().minCoeff();
      const double psd_tol = 1e-10 * static_cast<double>(n) * scale;
      if (min_eig < -psd_tol)
        found.add("psd", "", -min_eig / scale,
                  fmt::format("K has eigenvalue {:.3g} (max |K| = {:.3g}) at {}", min_eig, scale, where));
      for (Index j = 0; j < h; ++j)
        if (!dK[static_cast<std::size_t>(j)].allFinite())
          found.add("finite", hypers[static_cast<std::size_t>(j)].name, 1, fmt::format("∂K has a NaN or Inf entry at {}", where));

      // ∂K/∂η_j against central differences, at interior points.
      if (interior) {
        const auto Kof = [&](const VectorXd& x) {
          MatrixXd M;
          kernel.matrix(n, x, M);
          return M;
        };
        for (Index j = 0; j < h; ++j) {
          const MatrixXd& a = dK[static_cast<std::size_t>(j)];
          if (!a.allFinite()) continue;
          const MatrixXd fd = finite_difference_matrix(Kof, eta, j, lower, upper);
          const double err = max_abs(a - fd);
          const double size = std::max(max_abs(a), max_abs(fd));
          const double tol = 1e-5 * size + gradient_tolerance(scale, eta(j));
          if (!(err <= tol)) {
            Index r = 0, c = 0;
            (a - fd).cwiseAbs().maxCoeff(&r, &c);
            found.add("gradient", hypers[static_cast<std::size_t>(j)].name, size > 0 ? err / size : err,
                      fmt::format("∂K/∂{}({}, {}) = {:.6g} but central finite differences give {:.6g} at {}",
                                  hypers[static_cast<std::size_t>(j)].name, r + 1, c + 1, a(r, c), fd(r, c), where));
          }
        }
      }

      // The tridiagonal inverse, where the kernel offers one.
      TridiagonalInverse T;
      bool has = false;
      try {
        has = kernel.tridiagonal_inverse(n, eta, T);
      } catch (const std::exception& e) {
        found.add("throws", "", 1, fmt::format("tridiagonal_inverse() threw at {}: {}", where, e.what()));
      }
      if (!has) continue;
      if (T.diag.size() != n || T.sub.size() != std::max<Index>(n - 1, 0) || static_cast<Index>(T.ddiag.size()) != h ||
          static_cast<Index>(T.dsub.size()) != h || T.dlogdet.size() != h) {
        found.add("tridiagonal_sizes", "", 1,
                  fmt::format("diag {}, sub {}, ddiag {}, dsub {}, dlogdet {}; expected {}, {}, {}, {}, {} ({})",
                              T.diag.size(), T.sub.size(), T.ddiag.size(), T.dsub.size(), T.dlogdet.size(), n,
                              std::max<Index>(n - 1, 0), h, h, h, where));
        continue;
      }
      bool inner_sizes = true;
      for (Index j = 0; j < h; ++j)
        if (T.ddiag[static_cast<std::size_t>(j)].size() != n || T.dsub[static_cast<std::size_t>(j)].size() != T.sub.size()) {
          found.add("tridiagonal_sizes", hypers[static_cast<std::size_t>(j)].name, 1,
                    fmt::format("ddiag has {} entries and dsub {}; expected {} and {}",
                                T.ddiag[static_cast<std::size_t>(j)].size(), T.dsub[static_cast<std::size_t>(j)].size(),
                                n, T.sub.size()));
          inner_sizes = false;
        }
      if (!inner_sizes) continue;
      const auto dense = [n](const VectorXd& diag, const VectorXd& sub) {
        MatrixXd M = MatrixXd::Zero(n, n);
        M.diagonal() = diag;
        for (Index i = 0; i + 1 < n; ++i) M(i + 1, i) = M(i, i + 1) = sub(i);
        return M;
      };
      const MatrixXd Tm = dense(T.diag, T.sub);
      if (!Tm.allFinite() || !std::isfinite(T.logdet)) {
        found.add("tridiagonal_inverse", "", 1, fmt::format("returned true with a NaN or Inf entry at {}", where));
        continue;
      }
      // T·K = I up to the rounding of the product.
      const MatrixXd TK = Tm * K;
      const double product_scale = max_abs(Tm.cwiseAbs() * K.cwiseAbs());
      const double inv_err = max_abs(TK - MatrixXd::Identity(n, n));
      if (inv_err > 1e-8 * std::max(1.0, product_scale))
        found.add("tridiagonal_inverse", "", inv_err,
                  fmt::format("max |T·K − I| = {:.3g} (T the returned inverse) at {}", inv_err, where));
      // log det K = −log det T.
      Eigen::LLT<MatrixXd> llt(Tm);
      if (llt.info() == Eigen::Success) {
        const double logdet_T = 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
        const double err = std::abs(T.logdet + logdet_T);
        if (err > 1e-8 * std::max(1.0, std::abs(logdet_T)) * static_cast<double>(n))
          found.add("tridiagonal_logdet", "", err,
                    fmt::format("logdet = {:.12g} but −log det T = {:.12g} at {}", T.logdet, -logdet_T, where));
      } else {
        found.add("tridiagonal_inverse", "", 1, fmt::format("the returned inverse is not positive definite at {}", where));
      }
      // ∂T = −T ∂K T and ∂ log det K = tr(T ∂K).
      for (Index j = 0; j < h; ++j) {
        const std::string& name = hypers[static_cast<std::size_t>(j)].name;
        const MatrixXd dT = dense(T.ddiag[static_cast<std::size_t>(j)], T.dsub[static_cast<std::size_t>(j)]);
        const MatrixXd expected = -Tm * dK[static_cast<std::size_t>(j)] * Tm;
        const double bound = max_abs(Tm.cwiseAbs() * dK[static_cast<std::size_t>(j)].cwiseAbs() * Tm.cwiseAbs());
        // The band of −T ∂K T (its entries beyond the band vanish in exact arithmetic).
        const double err = max_abs(dT - expected);
        if (!(err <= 1e-7 * std::max(bound, std::numeric_limits<double>::min())))
          found.add("tridiagonal_derivative", name, bound > 0 ? err / bound : err,
                    fmt::format("ddiag/dsub differ from −T·∂K·T by {:.3g} (scale {:.3g}) at {}", err, bound, where));
        const double tr = (Tm * dK[static_cast<std::size_t>(j)]).trace();
        const double tr_scale = (Tm.cwiseAbs() * dK[static_cast<std::size_t>(j)].cwiseAbs()).trace();
        const double derr = std::abs(T.dlogdet(j) - tr);
        if (!(derr <= 1e-7 * std::max(1.0, tr_scale)))
          found.add("tridiagonal_derivative", name, derr,
                    fmt::format("dlogdet = {:.12g} but tr(T·∂K) = {:.12g} at {}", T.dlogdet(j), tr, where));
      }
    }
  }
  return found.result();
}

// --------------------------------------------------------------- model

Dataset random_record(Index rows, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = fmt::format("random_record(rows={}, seed={})", rows, seed);
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(rows, 1);
  d.y.resize(rows, 1);
  for (Index t = 0; t < rows; ++t) d.u(t, 0) = normal(rng);
  for (Index t = 0; t < rows; ++t) {
    double y = 0.1 * normal(rng);
    for (Index k = 1; k <= 5 && k <= t; ++k) y += std::pow(0.6, static_cast<double>(k)) * d.u(t - k, 0);
    d.y(t, 0) = y;
  }
  return d;
}

Violations check_model(const Model& model, const Dataset& data) {
  Collector found;
  const auto guard = [&](const char* property, auto&& f) {
    try {
      f();
      return true;
    } catch (const std::exception& e) {
      found.add(property, "", 1, fmt::format("threw: {}", e.what()));
      return false;
    }
  };
  Index dim = 0, min_rows = 0;
  if (!guard("dims", [&] { dim = model.dim(data); })) return found.result();
  if (dim < 1) found.add("dims", "", 1, fmt::format("dim() = {} on a record with {} input(s)", dim, data.inputs()));
  if (!guard("min_samples", [&] { min_rows = model.min_samples(data); })) return found.result();
  if (min_rows < 1 || min_rows > data.samples())
    found.add("min_samples", "", 1,
              fmt::format("min_samples() = {} on a record of {} rows (expected 1 ≤ min_samples ≤ N)", min_rows,
                          data.samples()));
  if (dim < 1) return found.result();

  for (Index out = 0; out < data.outputs(); ++out) {
    Regression reg;
    Stats fast;
    if (!guard("regression", [&] { reg = model.regression(data, out); })) continue;
    if (reg.phi.cols() != dim || reg.phi.rows() != reg.y.size() || reg.y.size() < 1) {
      found.add("regression", "", 1,
                fmt::format("Φ is {}×{} and Y has {} rows (expected N' × dim = N' × {}, N' ≥ 1)", reg.phi.rows(),
                            reg.phi.cols(), reg.y.size(), dim));
      continue;
    }
    if (!reg.phi.allFinite() || !reg.y.allFinite()) found.add("regression", "", 1, "Φ or Y has a NaN or Inf entry");
    if (!guard("statistics", [&] { fast = model.statistics(data, out); })) continue;
    const Stats plain = Stats::from_regression(reg);
    if (fast.R.rows() != dim || fast.R.cols() != dim || fast.r.size() != dim) {
      found.add("statistics", "", 1, fmt::format("R is {}×{}, r has {} entries; expected {}", fast.R.rows(),
                                                 fast.R.cols(), fast.r.size(), dim));
      continue;
    }
    const double rs = std::max(1.0, max_abs(plain.R));
    const double eR = max_abs(fast.R - plain.R) / rs, er = max_abs(fast.r - plain.r) / std::max(1.0, max_abs(plain.r));
    const double eyy = std::abs(fast.yy - plain.yy) / std::max(1.0, plain.yy);
    if (!(eR <= 1e-9)) found.add("statistics", "R", eR, fmt::format("max |R − ΦᵀΦ| / max |ΦᵀΦ| = {:.3g}", eR));
    if (!(er <= 1e-9)) found.add("statistics", "r", er, fmt::format("max |r − ΦᵀY| / max |ΦᵀY| = {:.3g}", er));
    if (!(eyy <= 1e-9)) found.add("statistics", "yy", eyy, fmt::format("yy = {:.12g} but YᵀY = {:.12g}", fast.yy, plain.yy));
    if (fast.n != plain.n) found.add("statistics", "n", 1, fmt::format("n = {} but Y has {} rows", fast.n, plain.n));
    if (std::abs(fast.logdet_w - plain.logdet_w) > 1e-9 * std::max(1.0, std::abs(plain.logdet_w)))
      found.add("statistics", "logdet_w", 1, fmt::format("log det W = {} for unit weights (expected 0)", fast.logdet_w));
  }

  // One θ for every output (API 9): the statistics of every output are the stacked rows'.
  if (data.outputs() > 1)
    guard("stacks_outputs", [&] {
      if (!model.stacks_outputs(data)) return;
      if (model.shares_outputs(data))
        found.add("stacks_outputs", "", 1, "the model says it both shares and stacks its outputs (one or the other)");
      const Stats all = model.statistics(data, Model::all_outputs);
      Stats sum = Stats::from_regression(model.regression(data, 0));
      for (Index k = 1; k < data.outputs(); ++k) {
        const Stats sk = Stats::from_regression(model.regression(data, k));
        sum.R += sk.R;
        sum.r += sk.r;
        sum.yy += sk.yy;
        sum.n += sk.n;
      }
      const double e = all.R.rows() == dim && all.r.size() == dim && all.outputs() == 1
                           ? std::max({max_abs(all.R - sum.R) / std::max(1.0, max_abs(sum.R)),
                                       max_abs(all.r - sum.r) / std::max(1.0, max_abs(sum.r)),
                                       std::abs(all.yy - sum.yy) / std::max(1.0, sum.yy),
                                       std::abs(all.n - sum.n)})
                           : 1.0;
      if (!(e <= 1e-9))
        found.add("stacks_outputs", "", e,
                  fmt::format("statistics(data, all_outputs) is not the one-output statistics of the stacked rows "
                              "Σ_k Φ_kᵀΦ_k, Σ_k Φ_kᵀy_k (max relative {:.3g})",
                              e));
    });

  Prior prior;
  if (guard("prior", [&] { prior = model.prior(data); })) {
    // A model without a prior (an output-error model, estimated by pem) has no blocks at all.
    if (prior.dim() != dim && !prior.blocks().empty())
      found.add("prior", "", 1, fmt::format("the prior has dim {}, the model {}", prior.dim(), dim));
    MatrixXd K;
    if (guard("prior", [&] { prior.matrix(prior.initial(), K); }) && (!K.allFinite() || K.rows() != prior.dim()))
      found.add("prior", "", 1, "K at the initial hyperparameters is not finite or mis-sized");
    // Rows at η (plugin API 7): at the initial η they are regression()'s.
    if (model.regressors_depend_on_hyperparameters())
      guard("regression_at", [&] {
        const Regression a = model.regression(data, 0), b = model.regression_at(data, 0, prior.initial());
        const double e = a.phi.rows() == b.phi.rows() && a.phi.cols() == b.phi.cols() && a.psi.cols() == b.psi.cols()
                             ? std::max(max_abs(a.phi - b.phi), a.psi.size() ? max_abs(a.psi - b.psi) : 0.0) /
                                   std::max(1.0, max_abs(a.phi))
                             : 1.0;
        if (!(e <= 1e-12))
          found.add("regression_at", "", e,
                    fmt::format("regression_at(prior.initial()) differs from regression() (max relative {:.3g})", e));
      });
    // Rows with ∂Φ/∂η_j (plugin API 13), where offered: the statistics of statistics_at, and the
    // evidence's gradient from them that of ∂Stats/∂η_j (at the initial η, σ² = yᵀy/N).
    if (model.regressors_depend_on_hyperparameters())
      guard("rows_at", [&] {
        const Index out = model.shares_outputs(data) ? Model::all_outputs : 0;
        const VectorXd eta = prior.initial();
        Stats by_rows;
        RowDirections rows;
        if (!model.rows_at(data, out, eta, by_rows, rows)) return;
        std::vector<Stats> dirs;
        const Stats by_stats = model.statistics_at(data, out, eta, &dirs);
        const double eR = by_rows.R.rows() == by_stats.R.rows() && by_rows.R.cols() == by_stats.R.cols()
                              ? max_abs(by_rows.R - by_stats.R) / std::max(1.0, max_abs(by_stats.R))
                              : 1.0;
        if (!(eR <= 1e-9)) {
          found.add("rows_at", "R", eR, fmt::format("rows_at's statistics differ from statistics_at's (max relative {:.3g})", eR));
          return;
        }
        const double sigma2 = std::max(by_stats.yy / std::max(1.0, by_stats.n), 1e-12);
        MarginalLikelihood a(by_stats, prior), b(by_rows, prior);
        Evidence ea, eb;
        a.evaluate(eta, sigma2, dirs, ea);
        b.evaluate(eta, sigma2, rows, eb);
        const auto names = prior.hyperparameters();
        for (Index j = 0; j < ea.d_eta.size(); ++j) {
          const double e = std::abs(eb.d_eta(j) - ea.d_eta(j)) / std::max(1.0, std::abs(ea.d_eta(j)));
          if (!(e <= 1e-8))
            found.add("rows_at", names[static_cast<std::size_t>(j)].name, e,
                      fmt::format("the evidence's gradient from rows_at's ∂Φ/∂η is {:.9g}, from statistics_at's "
                                  "∂Stats/∂η {:.9g}",
                                  eb.d_eta(j), ea.d_eta(j)));
        }
      });
  }

  VectorXd theta = VectorXd::Zero(dim);
  for (Index i = 0; i < dim; ++i) theta(i) = 0.5 / static_cast<double>(i + 1);
  const auto vector_ok = [&](const char* what, const VectorXd& v) {
    if (v.size() != data.samples())
      found.add(what, "", 1, fmt::format("returned {} values for a record of {} rows", v.size(), data.samples()));
    else if (!v.allFinite())
      found.add(what, "", 1, "returned a NaN or Inf value");
  };
  guard("predict", [&] { vector_ok("predict", model.predict(theta, data, 0)); });
  guard("simulate", [&] { vector_ok("simulate", model.simulate(theta, data, 0)); });
  guard("impulse_response", [&] {
    const Index len = model.impulse_length();
    if (len == 0) return;  // a model without an impulse response (plugin API 5: a static map)
    if (len < 0) found.add("impulse_response", "", 1, fmt::format("impulse_length() = {}", len));
    const MatrixXd g = model.impulse_response(theta, data, std::max<Index>(len, 1));
    if (g.rows() != std::max<Index>(len, 1) || g.cols() != data.inputs())
      found.add("impulse_response", "", 1,
                fmt::format("is {}×{}, expected {}×{} (length × inputs)", g.rows(), g.cols(), std::max<Index>(len, 1),
                            data.inputs()));
    else if (!g.allFinite())
      found.add("impulse_response", "", 1, "has a NaN or Inf entry");
  });

  // min_samples rows are enough; one fewer is refused with a DataError.
  if (min_rows >= 1 && min_rows <= data.samples()) {
    guard("min_samples", [&] {
      const Regression r = model.regression(data.slice(0, min_rows), 0);
      if (r.y.size() < 1) found.add("min_samples", "", 1, fmt::format("{} rows give an empty regression", min_rows));
    });
    if (min_rows > 1) {
      try {
        (void)model.regression(data.slice(0, min_rows - 1), 0);
        found.add("min_samples", "", 1,
                  fmt::format("a record of min_samples − 1 = {} rows was accepted (expected a DataError)", min_rows - 1));
      } catch (const DataError&) {
      } catch (const std::exception& e) {
        found.add("min_samples", "", 1,
                  fmt::format("a record of {} rows threw something other than a DataError: {}", min_rows - 1, e.what()));
      }
    }
  }
  return found.result();
}

// --------------------------------------------------------------- optimizer

namespace {
struct TestProblem {
  std::string name;
  Objective objective;
  VectorXd x0;
  VectorXd argmin;
  double tolerance;
};

std::vector<TestProblem> optimizer_problems() {
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<TestProblem> out;
  const auto vec = [](std::initializer_list<double> v) {
    VectorXd x(static_cast<Index>(v.size()));
    Index i = 0;
    for (double a : v) x(i++) = a;
    return x;
  };
  {
    // An ill-conditioned convex quadratic, minimum (1, −2, 0.5) inside [−5, 5]³.
    const VectorXd c = vec({1.0, -2.0, 0.5}), w = vec({1.0, 10.0, 100.0});
    Objective o;
    o.dim = 3;
    o.lower = VectorXd::Constant(3, -5.0);
    o.upper = VectorXd::Constant(3, 5.0);
    o.evaluate = [c, w](const VectorXd& x, VectorXd* g) {
      if (g) *g = 2.0 * w.cwiseProduct(x - c);
      return (w.cwiseProduct((x - c).cwiseAbs2())).sum();
    };
    out.push_back({"quadratic_inside", o, vec({4.0, 4.0, -4.0}), c, 1e-4});
  }
  {
    // The same centre outside the box [2, 5] × [−1, 5] × [−5, 5]: minimiser (2, −1, 0.5) on two bounds.
    const VectorXd c = vec({1.0, -2.0, 0.5}), w = vec({1.0, 10.0, 100.0});
    Objective o;
    o.dim = 3;
    o.lower = vec({2.0, -1.0, -5.0});
    o.upper = VectorXd::Constant(3, 5.0);
    o.evaluate = [c, w](const VectorXd& x, VectorXd* g) {
      if (g) *g = 2.0 * w.cwiseProduct(x - c);
      return (w.cwiseProduct((x - c).cwiseAbs2())).sum();
    };
    out.push_back({"quadratic_on_bound", o, vec({4.0, 4.0, -4.0}), vec({2.0, -1.0, 0.5}), 1e-4});
  }
  {
    // Rosenbrock's valley in [−2, 2]², from (−1.2, 1); minimum (1, 1).
    Objective o;
    o.dim = 2;
    o.lower = VectorXd::Constant(2, -2.0);
    o.upper = VectorXd::Constant(2, 2.0);
    o.evaluate = [](const VectorXd& x, VectorXd* g) {
      const double a = 1 - x(0), b = x(1) - x(0) * x(0);
      if (g) {
        g->resize(2);
        (*g)(0) = -2 * a - 400 * x(0) * b;
        (*g)(1) = 200 * b;
      }
      return a * a + 100 * b * b;
    };
    out.push_back({"rosenbrock", o, vec({-1.2, 1.0}), vec({1.0, 1.0}), 1e-3});
  }
  {
    // Half-bounded, like a variance: f(x) = x − 3 log x on [0, ∞), minimum x = 3 (and
    // y ∈ (−∞, ∞) with (y − 1)²).
    Objective o;
    o.dim = 2;
    o.lower = vec({0.0, -inf});
    o.upper = vec({inf, inf});
    o.evaluate = [](const VectorXd& x, VectorXd* g) {
      if (!(x(0) > 0)) return std::numeric_limits<double>::infinity();
      if (g) {
        g->resize(2);
        (*g)(0) = 1 - 3 / x(0);
        (*g)(1) = 2 * (x(1) - 1);
      }
      return x(0) - 3 * std::log(x(0)) + (x(1) - 1) * (x(1) - 1);
    };
    out.push_back({"half_bounded", o, vec({0.5, -3.0}), vec({3.0, 1.0}), 1e-4});
  }
  return out;
}

std::string vector_text(const VectorXd& v) {
  std::string s = "(";
  for (Index i = 0; i < v.size(); ++i) s += fmt::format("{}{:.6g}", i ? ", " : "", v(i));
  return s + ")";
}
}  // namespace

Violations check_optimizer(const Optimizer& optimizer) {
  Collector found;
  for (const auto& p : optimizer_problems()) {
    OptimizeResult r;
    try {
      r = optimizer.minimize(p.objective, p.x0);
    } catch (const std::exception& e) {
      found.add(p.name, "", 1, fmt::format("minimize() threw: {}", e.what()));
      continue;
    }
    if (r.x.size() != p.objective.dim) {
      found.add(p.name, "", 1, fmt::format("returned x of size {}, expected {}", r.x.size(), p.objective.dim));
      continue;
    }
    bool inside = true;
    for (Index i = 0; i < r.x.size(); ++i)
      inside = inside && r.x(i) >= p.objective.lower(i) && r.x(i) <= p.objective.upper(i);
    if (!inside) found.add(p.name, "", 1, fmt::format("x = {} is outside the box", vector_text(r.x)));
    const double err = (r.x - p.argmin).cwiseAbs().maxCoeff() / std::max(1.0, p.argmin.cwiseAbs().maxCoeff());
    if (!(err <= p.tolerance))
      found.add(p.name, "", err,
                fmt::format("x = {} after {} iterations, the minimiser is {} ({}converged: {})", vector_text(r.x),
                            r.iterations, vector_text(p.argmin), r.converged ? "" : "not ", r.message));
    const double fx = p.objective.evaluate(r.x, nullptr);
    if (!(std::abs(fx - r.value) <= 1e-9 * std::max(1.0, std::abs(fx))))
      found.add(p.name, "", 1, fmt::format("reported value {:.12g} but f(x) = {:.12g}", r.value, fx));
  }
  return found.result();
}

// --------------------------------------------------------------- sampler

Violations check_sampler(const Sampler& sampler, std::uint64_t seed) {
  Collector found;
  // N(μ, Σ) with μ = (1, −2), σ = (0.5, 2), correlation 0.6, inside μ ± 12σ.
  Eigen::Vector2d mu(1.0, -2.0), sd(0.5, 2.0);
  Eigen::Matrix2d Sigma;
  Sigma << sd(0) * sd(0), 0.6 * sd(0) * sd(1), 0.6 * sd(0) * sd(1), sd(1) * sd(1);
  const Eigen::Matrix2d P = Sigma.inverse();  // a 2×2 closed form, for the density only
  Target target;
  target.dim = 2;
  target.lower = mu - 12.0 * sd;
  target.upper = mu + 12.0 * sd;
  target.log_density = [mu, P](const VectorXd& x) {
    const Eigen::Vector2d d = x - mu;
    return -0.5 * d.dot(P * d);
  };
  const VectorXd x0 = mu + sd;  // one standard deviation off
  mcmc::SampleOptions options;
  options.draws = 20000;
  options.burn_in = 2000;
  options.chains = 2;
  options.seed = seed;
  mcmc::ChainSet a, b, c;
  try {
    a = mcmc::sample(sampler, target, x0, options);
    b = mcmc::sample(sampler, target, x0, options);
    // Resumable: half the draws, the states through JSON text and back, then the rest.
    mcmc::SampleOptions half = options;
    half.draws = options.draws / 2;
    c = mcmc::sample(sampler, target, x0, half);
    for (auto& chain : c.chains)
      chain.state = SamplerState::from_json(nlohmann::json::parse(chain.state.to_json().dump()));
    mcmc::extend(sampler, target, c, options.draws - half.draws);
  } catch (const std::exception& e) {
    found.add("sample", "", 1, fmt::format("sampling threw: {}", e.what()));
    return found.result();
  }
  const MatrixXd draws = a.pooled();
  if (draws.cols() != 2 || draws.rows() != 2 * options.draws) {
    found.add("draws", "", 1, fmt::format("{} draws of dimension {} (expected {} of dimension 2)", draws.rows(),
                                          draws.cols(), 2 * options.draws));
    return found.result();
  }
  if (!draws.allFinite()) found.add("draws", "", 1, "a draw has a NaN or Inf entry");
  for (Index i = 0; i < draws.rows(); ++i)
    for (Index j = 0; j < 2; ++j)
      if (draws(i, j) < target.lower(j) || draws(i, j) > target.upper(j))
        found.add("box", fmt::format("x{}", j + 1), 1, fmt::format("draw {} = {:.6g} is outside the box", i, draws(i, j)));
  const VectorXd lp = a.pooled_log_density();
  double worst_lp = 0.0;
  for (Index i = 0; i < draws.rows(); ++i)
    worst_lp = std::max(worst_lp, std::abs(lp(i) - target.log_density(draws.row(i).transpose())));
  if (!(worst_lp <= 1e-9))
    found.add("log_density", "", worst_lp,
              fmt::format("the recorded log density differs from the target's at a draw by {:.3g}", worst_lp));
  for (const auto& chain : a.chains)
    if (!(chain.acceptance > 0 && chain.acceptance <= 1))
      found.add("acceptance", "", 1, fmt::format("acceptance rate {} (expected in (0, 1])", chain.acceptance));
  if (!same(draws, b.pooled())) found.add("reproducible", "", 1, "two runs from the same seed gave different chains");
  if (!same(draws, c.pooled()))
    found.add("resumable", "", 1,
              "half a run, its states saved to JSON and resumed for the other half, differs from the whole run");
  // Moments, within five Monte Carlo standard errors for the ESS the chains report; an
  // ESS under 200 of 40000 draws is itself a failure (a stuck chain would otherwise
  // excuse itself with a huge standard error).
  const double N = static_cast<double>(draws.rows());
  const Eigen::Vector2d mean = draws.colwise().mean().transpose();
  const MatrixXd centred = draws.rowwise() - mean.transpose();
  const Eigen::Matrix2d cov = centred.transpose() * centred / (N - 1);
  double ess_min = HUGE_VAL;
  for (Index j = 0; j < 2; ++j) {
    const std::string name = fmt::format("x{}", j + 1);
    const double ess = a.diagnostics["ess"][name].get<double>();
    ess_min = std::min(ess_min, ess);
    if (!(ess >= 200)) found.add("ess", name, 200 / std::max(ess, 1e-9), fmt::format("effective sample size {:.1f} < 200", ess));
    const double e = std::max(ess, 10.0);
    const double se = sd(j) / std::sqrt(e);
    if (!(std::abs(mean(j) - mu(j)) <= 5 * se))
      found.add("mean", name, std::abs(mean(j) - mu(j)) / se,
                fmt::format("chain mean {:.4g}, target mean {:.4g} (tolerance {:.3g})", mean(j), mu(j), 5 * se));
    const double rel = std::abs(cov(j, j) / Sigma(j, j) - 1);
    if (!(rel <= 5 * std::sqrt(2 / e)))
      found.add("variance", name, rel, fmt::format("chain variance {:.4g}, target {:.4g}", cov(j, j), Sigma(j, j)));
  }
  const double corr = cov(0, 1) / std::sqrt(cov(0, 0) * cov(1, 1));
  if (!(std::abs(corr - 0.6) <= 5 * (1 - 0.36) / std::sqrt(std::max(ess_min, 10.0))))
    found.add("correlation", "", std::abs(corr - 0.6), fmt::format("chain correlation {:.3f}, target 0.6", corr));
  if (a.diagnostics.contains("rhat"))
    for (const auto& [name, r] : a.diagnostics["rhat"].items())
      if (!(r.is_number() && r.get<double>() < 1.1))
        found.add("rhat", name, r.is_number() ? r.get<double>() : 1e9, fmt::format("split-R̂ {} ≥ 1.1 over 2 chains", r.dump()));
  // A scale in log coordinates: Gamma(3, 1) on [0, ∞) sampled as log x with the
  // Jacobian added by the library; its mean is 3 and its variance 3.
  Target gamma_target;
  gamma_target.dim = 1;
  gamma_target.lower = VectorXd::Zero(1);
  gamma_target.upper = VectorXd::Constant(1, HUGE_VAL);
  gamma_target.log = {true};
  gamma_target.names = {"scale"};
  gamma_target.log_density = [](const VectorXd& x) { return 2 * std::log(x(0)) - x(0); };
  try {
    mcmc::SampleOptions g = options;
    g.chains = 1;
    const mcmc::ChainSet s = mcmc::sample(sampler, gamma_target, VectorXd::Constant(1, 1.0), g);
    const double m = s.pooled().col(0).mean();
    const double ess = std::max(s.diagnostics["ess"]["scale"].get<double>(), 10.0);
    const double se = std::sqrt(3.0 / ess);
    if (!(std::abs(m - 3) <= 5 * se))
      found.add("log_coordinates", "scale", std::abs(m - 3) / se,
                fmt::format("Gamma(3, 1) sampled in log coordinates: mean {:.4g}, expected 3 (tolerance {:.3g})", m, 5 * se));
  } catch (const std::exception& e) {
    found.add("log_coordinates", "scale", 1, fmt::format("sampling threw: {}", e.what()));
  }
  return found.result();
}

// --------------------------------------------------------------- stage

namespace {

// What the check gives a stage that needs 'uncertainty' (confidence): N(θ, s²I) about the
// estimate, s = 0.1·RMS(θ), mapped through the model, for every method name.
class CheckUncertainty final : public ImpulseUncertainty {
 public:
  CheckUncertainty(std::shared_ptr<const Model> model, const Dataset& data, VectorXd theta)
      : model_(std::move(model)), data_(data), theta_(std::move(theta)) {}
  std::vector<std::string> methods() const override { return {"eb", "fbs", "asymp", "lik"}; }
  MatrixXd particles(const std::string&, double, Index count, Index length, std::mt19937_64& rng,
                     nlohmann::json& diagnostics) const override {
    const double s = 0.1 * std::max(1e-12, theta_.norm() / std::sqrt(static_cast<double>(std::max<Index>(1, theta_.size()))));
    std::normal_distribution<double> normal;
    MatrixXd out(length * data_.inputs(), count);
    for (Index j = 0; j < count; ++j) {
      VectorXd t = theta_;
      for (Index i = 0; i < t.size(); ++i) t(i) += s * normal(rng);
      out.col(j) = model_->impulse_response(t, data_, length).reshaped();
    }
    diagnostics = {{"check", "N(θ, s²I)"}};
    return out;
  }

 private:
  std::shared_ptr<const Model> model_;
  Dataset data_;
  VectorXd theta_;
};

}  // namespace

Violations check_stage(const Stage& stage, const Schema& schema, std::shared_ptr<const Model> model,
                       const Dataset& data) {
  Collector found;
  Workspace ws(data, 0, 1);
  const auto needs = [&](const char* c) { return std::find(schema.needs.begin(), schema.needs.end(), c) != schema.needs.end(); };
  const auto provides = [&](const char* c) {
    return std::find(schema.provides.begin(), schema.provides.end(), c) != schema.provides.end();
  };
  for (const auto& n : schema.needs)
    if (n != "model" && n != "hyperparameters" && n != "estimate" && n != "uncertainty")
      found.add("needs", n, 1,
                fmt::format("the check cannot provide '{}' (it knows model, hyperparameters, estimate, uncertainty)", n));
  try {
    if (needs("model") || needs("hyperparameters") || needs("estimate") || needs("uncertainty")) ws.set_model(model);
    if (needs("hyperparameters")) {
      ws.eta = ws.prior().initial();
      ws.sigma2 = ls_noise_variance(ws.stats());
    }
    if (needs("estimate") || needs("uncertainty")) ws.theta = least_squares(ws.stats()).theta;
    if (needs("uncertainty")) ws.uncertainty = std::make_shared<CheckUncertainty>(model, ws.data(), *ws.theta);
  } catch (const std::exception& e) {
    found.add("needs", "", 1, fmt::format("preparing the workspace failed: {}", e.what()));
    return found.result();
  }
  try {
    stage.run(ws);
  } catch (const std::exception& e) {
    found.add("run", "", 1, fmt::format("run() threw with everything it needs given: {}", e.what()));
    return found.result();
  }
  if (provides("model") && !ws.has_model()) found.add("provides", "model", 1, "no model was set");
  if (provides("hyperparameters")) {
    if (!ws.eta || !ws.sigma2) {
      found.add("provides", "hyperparameters", 1, "η or σ² was not set");
    } else {
      const Index h = ws.has_model() ? ws.prior().hyper_count() : ws.eta->size();
      if (ws.eta->size() != h || !ws.eta->allFinite())
        found.add("provides", "hyperparameters", 1, fmt::format("η has {} entries (expected {}) or is not finite", ws.eta->size(), h));
      if (!(*ws.sigma2 > 0) || !std::isfinite(*ws.sigma2))
        found.add("provides", "hyperparameters", 1, fmt::format("σ² = {} (expected positive, finite)", *ws.sigma2));
      if (ws.has_model() && ws.eta->size() == h && !ws.prior().contains(*ws.eta))
        found.add("provides", "hyperparameters", 1, "η is outside the prior's box");
    }
  }
  if (provides("estimate")) {
    if (!ws.theta) {
      found.add("provides", "estimate", 1, "θ was not set");
    } else {
      const Index dim = ws.has_model() ? ws.model().dim(data) : ws.theta->size();
      if (ws.theta->size() != dim || !ws.theta->allFinite())
        found.add("provides", "estimate", 1, fmt::format("θ has {} entries (expected {}) or is not finite", ws.theta->size(), dim));
      if (ws.covariance && (ws.covariance->rows() != dim || ws.covariance->cols() != dim || !ws.covariance->allFinite()))
        found.add("provides", "estimate", 1, "the covariance is mis-sized or not finite");
    }
  }
  if (provides("uncertainty")) {
    // An estimate that says it leaves a distribution leaves one that gives finite particles.
    if (!ws.uncertainty || ws.uncertainty->methods().empty() || !ws.has_model()) {
      found.add("provides", "uncertainty", 1, "no ImpulseUncertainty (or one with no methods) was left");
    } else {
      try {
        std::mt19937_64 rng(7);
        nlohmann::json d;
        const Index length = ws.model().impulse_length();
        const MatrixXd p = ws.uncertainty->particles(ws.uncertainty->methods().front(), 0.9, 20, length, rng, d);
        if (p.rows() != length * data.inputs() || p.cols() != 20 || !p.allFinite())
          found.add("provides", "uncertainty", 1,
                    fmt::format("particles() gave a {}×{} set (expected {}×20, finite)", p.rows(), p.cols(),
                                length * data.inputs()));
      } catch (const std::exception& e) {
        found.add("provides", "uncertainty", 1, fmt::format("particles() threw: {}", e.what()));
      }
    }
  }
  // Every number a stage put in the result or diagnostics is finite.
  std::function<void(const nlohmann::json&, const std::string&)> finite = [&](const nlohmann::json& j,
                                                                              const std::string& where) {
    if (j.is_number_float() && !std::isfinite(j.get<double>()))
      found.add("finite", where, 1, "is NaN or Inf");
    else if (j.is_object())
      for (const auto& [k, v] : j.items()) finite(v, where.empty() ? k : where + "." + k);
    else if (j.is_array())
      for (std::size_t i = 0; i < j.size(); ++i) finite(j[i], fmt::format("{}[{}]", where, i));
  };
  finite(ws.result, "result");
  finite(ws.diagnostics, "diagnostics");
  return found.result();
}

// --------------------------------------------------------------- dataset

Violations check_dataset(const DatasetGenerator& generator) {
  Collector found;
  std::size_t count = 0;
  try {
    count = generator.count();
  } catch (const std::exception& e) {
    found.add("count", "", 1, fmt::format("count() threw: {}", e.what()));
    return found.result();
  }
  if (count < 1) {
    found.add("count", "", 1, "count() = 0");
    return found.result();
  }
  if (generator.count() != count) found.add("count", "", 1, "count() changed between calls");
  std::vector<std::size_t> indices = {0};
  if (count > 2) indices.push_back(1);
  if (count > 1) indices.push_back(count - 1);
  std::map<std::size_t, GeneratedData> first;
  for (std::size_t i : indices) {
    const std::string where = fmt::format("record {}", i);
    try {
      GeneratedData g = generator.generate(i);
      const Dataset& d = g.data;
      if (d.u.rows() != d.y.rows() || d.u.rows() < 1 || d.y.cols() < 1)
        found.add("shape", where, 1, fmt::format("u is {}×{} and y {}×{}", d.u.rows(), d.u.cols(), d.y.rows(), d.y.cols()));
      if (static_cast<Index>(d.input_names.size()) != d.u.cols() || static_cast<Index>(d.output_names.size()) != d.y.cols())
        found.add("names", where, 1,
                  fmt::format("{} input names for {} inputs, {} output names for {} outputs", d.input_names.size(),
                              d.u.cols(), d.output_names.size(), d.y.cols()));
      if (!d.u.allFinite() || !d.y.allFinite()) found.add("finite", where, 1, "u or y has a NaN or Inf entry");
      if (g.truth.size() > 0 && (g.truth.cols() != d.u.cols() || !g.truth.allFinite()))
        found.add("truth", where, 1, fmt::format("the truth is {}×{} for {} inputs, or not finite", g.truth.rows(),
                                                 g.truth.cols(), d.u.cols()));
      // A time-varying truth: regimes from sample 1 on in increasing order, each like a
      // truth, and `truth` the one in force at the end.
      for (std::size_t j = 0; j < g.truths.size(); ++j) {
        const TimedTruth& t = g.truths[j];
        const Index from_before = j == 0 ? 0 : g.truths[j - 1].from;
        if ((j == 0 && t.from != 1) || t.from <= from_before || t.g.size() == 0 || t.g.cols() != d.u.cols() ||
            !t.g.allFinite())
          found.add("truths", where, 1,
                    fmt::format("regime {} (from sample {}, {}×{}): the regimes of a time-varying truth start at "
                                "sample 1, in increasing order, each length × {} and finite",
                                j + 1, t.from, t.g.rows(), t.g.cols(), d.u.cols()));
      }
      if (!g.truths.empty()) {
        const TimedTruth* end = nullptr;
        for (const TimedTruth& t : g.truths)
          if (t.from <= d.u.rows()) end = &t;
        if (!end || !same(end->g, g.truth))
          found.add("truths", where, 1, "`truth` is not the regime of `truths` in force at the record's last sample");
      }
      first.emplace(i, std::move(g));
    } catch (const std::exception& e) {
      found.add("generate", where, 1, fmt::format("generate({}) threw: {}", i, e.what()));
    }
  }
  // Again, in reverse order: the same records.
  for (auto it = indices.rbegin(); it != indices.rend(); ++it) {
    if (!first.count(*it)) continue;
    try {
      const GeneratedData g = generator.generate(*it);
      const GeneratedData& f = first.at(*it);
      bool same_truths = g.truths.size() == f.truths.size();
      for (std::size_t j = 0; same_truths && j < g.truths.size(); ++j)
        same_truths = g.truths[j].from == f.truths[j].from && same(g.truths[j].g, f.truths[j].g);
      if (!same(g.data.u, f.data.u) || !same(g.data.y, f.data.y) || !same(g.truth, f.truth) || !same_truths)
        found.add("reproducible", fmt::format("record {}", *it), 1,
                  "generated twice (in another order) it differs: records must depend on the seed and index alone");
    } catch (const std::exception& e) {
      found.add("generate", fmt::format("record {}", *it), 1, fmt::format("the second generate() threw: {}", e.what()));
    }
  }
  return found.result();
}

}  // namespace bayesid::testing
