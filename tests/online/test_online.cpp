// Chapter 4 (online identification): the streaming statistics against their batch
// definitions, the evidence and its γ-gradient under forgetting against the naive N×N
// formulas (4.45) and (4.52), and the online stage (spec errors, every update rule, the
// relations the thesis claims on small fixed-seed problems).
#include <doctest/doctest.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <bayesid/core.hpp>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>

#include "../stages/common.hpp"
#include "support.hpp"

using namespace stages_test;

namespace {

// Φ and Y of a two-signal lagged regression (ARX-like: lags 4 and 6), rows first..N−1.
struct Two {
  std::vector<bayesid::LaggedSignal> signals;
  VectorXd y;
};
Two two_signals(Index N, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Two t;
  VectorXd a(N), b(N);
  t.y.resize(N);
  for (Index i = 0; i < N; ++i) a(i) = normal(rng), b(i) = normal(rng), t.y(i) = normal(rng);
  t.signals = {{a, 4}, {b, 6}};
  return t;
}

// Rows [first, end) with weights w·γ^{end−1−t}, the plain way.
bayesid::Stats weighted(const Two& t, Index first, Index end, double gamma) {
  const bayesid::Regression reg = bayesid::lagged_regression(t.signals, t.y, 0);
  bayesid::Stats s(reg.phi.cols());
  for (Index i = first; i < end; ++i) {
    const double w = std::pow(gamma, static_cast<double>(end - 1 - i));
    s.add(reg.phi.row(i), reg.y.segment(i, 1), w);
  }
  return s;
}

void check_close(const bayesid::Stats& a, const bayesid::Stats& b, double tol = 1e-10) {
  const double scale = std::max(1.0, b.R.norm());
  CHECK((a.R - b.R).norm() <= tol * scale);
  CHECK((a.r - b.r).norm() <= tol * scale);
  CHECK(std::abs(a.yy - b.yy) <= tol * std::max(1.0, std::abs(b.yy)));
  CHECK(a.n == b.n);
  CHECK(std::abs(a.logdet_w - b.logdet_w) <= 1e-9 * std::max(1.0, std::abs(b.logdet_w)));
}

template <class T>
std::shared_ptr<T> make(const std::string& spec, bayesid::Kind kind) {
  auto& registry = bayesid::Registry::instance();
  return registry.create<T>(*registry.bind_text(spec, kind));
}

bayesid::Prior tc_prior(Index n) {
  bayesid::Prior p;
  p.add_block(make<bayesid::Kernel>("tc", bayesid::Kind::kernel), n);
  return p;
}

}  // namespace

TEST_CASE("lagged_statistics_append: chunks with forgetting equal the weighted batch statistics") {
  const Two t = two_signals(157, 3);
  for (const double gamma : {1.0, 0.97, 0.6}) {
    bayesid::Stats s(10);
    Index k = 0;
    for (const Index m : {1, 9, 13, 40, 2, 92}) {
      s.scale(std::pow(gamma, static_cast<double>(m)));
      bayesid::lagged_statistics_append(t.signals, t.y, k, k + m, s, gamma);
      k += m;
    }
    REQUIRE(k == 157);
    check_close(s, weighted(t, 0, 157, gamma));
  }
}

TEST_CASE("lagged_statistics_append: a window's downdate equals the statistics of the window") {
  const Two t = two_signals(300, 5);
  bayesid::Stats s(10);
  bayesid::lagged_statistics_append(t.signals, t.y, 0, 300, s);
  bayesid::lagged_statistics_append(t.signals, t.y, 0, 120, s, 1.0, -1.0);
  check_close(s, bayesid::lagged_statistics(t.signals, t.y, 120), 1e-9);
}

TEST_CASE("FIR append_statistics from a buffer that starts mid-stream equals the full record's") {
  const auto fir = make<bayesid::Model>("fir(n=12)", bayesid::Kind::model);
  const bayesid::Dataset d = fir_record(damped(12), 400, 0.1, 9);
  CHECK(fir->history(d) == 12);
  bayesid::Stats full = fir->statistics(d, 0);
  // The same from the first 250 samples, then a buffer holding samples 238..399 only.
  bayesid::Stats s(12);
  fir->append_statistics(d.slice(0, 250), 0, 0, 0, 250, 1.0, 1.0, s);
  fir->append_statistics(d.slice(238, 162), 238, 0, 250, 400, 1.0, 1.0, s);
  check_close(s, full, 1e-9);
  // The default (materialising) implementation agrees with the shift structure.
  bayesid::Stats t(12);
  const bayesid::Regression rows = bayesid::stream_rows(*fir, d.slice(238, 162), 238, 0, 250, 400);
  CHECK(rows.y.size() == 150);
  t.add(rows.phi, rows.y);
  bayesid::Stats u(12);
  fir->append_statistics(d.slice(238, 162), 238, 0, 250, 400, 1.0, 1.0, u);
  check_close(u, t, 1e-9);
}

TEST_CASE("stream_rows: short blocks of a long buffer are the full regression's rows (from history, and what regression needs)") {
  // rls over a record pushed at once asks for 64-sample blocks of the whole record: the rows come
  // from a slice that starts history(buffer) samples before the block, and holds at least the
  // min_samples that regression() accepts (ARX: na + nb + 1, more than history + block).
  const bayesid::Dataset d = fir_record(damped(12), 600, 0.1, 23);
  for (const std::string spec : {"fir(n=12)", "fir(n=12, ic=drop)", "arx(na=40, nb=40)", "arx(na=3, nb=5, ic=drop)"}) {
    CAPTURE(spec);
    const auto model = make<bayesid::Model>(spec, bayesid::Kind::model);
    const bayesid::Regression full = model->regression(d, 0);
    const Index dropped = d.samples() - full.y.size();
    for (const auto& [first, end] : {std::pair<Index, Index>{100, 110}, {300, 364}, {590, 600}, {81, 82}}) {
      CAPTURE(first);
      const bayesid::Regression rows = bayesid::stream_rows(*model, d, 0, 0, first, end);
      REQUIRE(rows.y.size() == end - first);
      CHECK((rows.phi - full.phi.middleRows(first - dropped, end - first)).norm() == 0.0);
      CHECK((rows.y - full.y.segment(first - dropped, end - first)).norm() == 0.0);
    }
  }
}

TEST_CASE("ARX append_statistics (shift structure) equals the full record's and the materialising default") {
  const bayesid::Dataset d = fir_record(damped(12), 400, 0.1, 21);
  struct Case {
    const char* spec;
    Index history;
  };
  for (const Case& k : {Case{"arx(na=3, nb=5)", 5}, Case{"arx(na=6, nb=2, ic=drop)", 6}, Case{"arx(na=0, nb=4)", 4}}) {
    CAPTURE(k.spec);
    const auto arx = make<bayesid::Model>(k.spec, bayesid::Kind::model);
    const Index c = arx->dim(d);
    CHECK(arx->history(d) == k.history);
    const bayesid::Stats full = arx->statistics(d, 0);
    // The first 250 samples, then a buffer that holds only samples 240..399.
    for (const double gamma : {1.0, 0.98}) {
      CAPTURE(gamma);
      bayesid::Stats s(c), t(c);
      arx->append_statistics(d.slice(0, 250), 0, 0, 0, 250, 1.0, 1.0, s);
      arx->bayesid::Model::append_statistics(d.slice(0, 250), 0, 0, 0, 250, 1.0, 1.0, t);
      s.scale(std::pow(gamma, 150.0));
      t.scale(std::pow(gamma, 150.0));
      arx->append_statistics(d.slice(240, 160), 240, 0, 250, 400, gamma, 1.0, s);
      arx->bayesid::Model::append_statistics(d.slice(240, 160), 240, 0, 250, 400, gamma, 1.0, t);
      check_close(s, t, 1e-9);
      if (gamma == 1.0) check_close(s, full, 1e-9);
    }
  }
}

TEST_CASE("evidence under forgetting: (4.52) and (4.45) against the naive N×N formulas, ∂/∂γ by differences") {
  const Index n = 8, N = 60;
  const bayesid::Dataset d = fir_record(damped(n), N, 0.3, 11);
  const auto fir = make<bayesid::Model>("fir(n=8)", bayesid::Kind::model);
  const bayesid::Regression reg = fir->regression(d, 0);
  const bayesid::Prior prior = tc_prior(n);
  VectorXd eta(2);
  eta << 1.3, 0.7;
  const double sigma2 = 0.2;
  MatrixXd K;
  prior.matrix(eta, K);
  // f(γ) = N log 2π + log det Σ + YᵀΣ⁻¹Y, Σ = ΦKΦᵀ + σ²Γ⁻¹ (4.50–4.53: the −ln det Γ term is in log det Σ).
  const auto naive_452 = [&](double gamma) {
    MatrixXd S = reg.phi * K * reg.phi.transpose();
    for (Index t = 0; t < N; ++t) S(t, t) += sigma2 / std::pow(gamma, static_cast<double>(N - 1 - t));
    Eigen::LLT<MatrixXd> llt(S);
    return static_cast<double>(N) * std::log(2 * M_PI) + 2.0 * llt.matrixLLT().diagonal().array().log().sum() +
           reg.y.dot(llt.solve(reg.y));
  };
  const auto stats_at = [&](double gamma) {
    bayesid::Stats s(n);
    fir->append_statistics(d, 0, 0, 0, N, gamma, 1.0, s);
    return s;
  };
  for (const double gamma : {0.95, 0.99, 1.0}) {
    bayesid::Stats s = stats_at(gamma);
    bayesid::MarginalLikelihood ml(s, prior);
    const bayesid::Evidence ev = ml.evaluate(eta, sigma2, true);
    CHECK(ev.value == doctest::Approx(naive_452(gamma)).epsilon(1e-10));
    // (4.45): the weighted rows Q̄Y = Q̄Φg + E, unit noise weights.
    bayesid::Regression q = reg;
    for (Index t = 0; t < N; ++t) {
      const double w = std::sqrt(std::pow(gamma, static_cast<double>(N - 1 - t)));
      q.phi.row(t) *= w;
      q.y(t) *= w;
    }
    CHECK(ev.value + s.logdet_w == doctest::Approx(bayesid::naive_evidence(q, K, sigma2)).epsilon(1e-10));
    // ∂f/∂γ along ∂S/∂γ = Σ (N−1−t) γ^{N−2−t} (row t), against central differences of (4.52).
    bayesid::Stats ds(n);
    for (Index t = 0; t < N; ++t) {
      const double age = static_cast<double>(N - 1 - t);
      const double w = age == 0 ? 0.0 : age * std::pow(gamma, age - 1);
      ds.R += w * reg.phi.row(t).transpose() * reg.phi.row(t);
      ds.r += w * reg.phi.row(t).transpose() * reg.y(t);
      ds.yy += w * reg.y(t) * reg.y(t);
      ds.logdet_w += age / gamma;
    }
    const double h = 1e-6;
    const double fd = (naive_452(gamma + h) - naive_452(gamma - h)) / (2 * h);
    CHECK(ml.derivative(ds, eta, sigma2) == doctest::Approx(fd).epsilon(1e-6));
    // TC's K⁻¹ is tridiagonal: derivative() runs on the fast path's factors; the generic
    // path's give the same number. fast_path_mean() survives a derivative() at the last
    // evaluation's point, and not one elsewhere.
    {
      const bayesid::Evidence here = ml.evaluate(eta, sigma2, true);
      REQUIRE(here.fast_path);
      const MatrixXd alpha = *ml.fast_path_mean();
      const double fast_d = ml.derivative(ds, eta, sigma2);
      REQUIRE(ml.fast_path_mean() != nullptr);
      CHECK((*ml.fast_path_mean() - alpha).norm() <= 1e-14 * alpha.norm());
      ml.force_generic(true);
      const double generic_d = ml.derivative(ds, eta, sigma2);
      ml.force_generic(false);
      CHECK(std::abs(fast_d - generic_d) <= 1e-9 * std::abs(generic_d));
      (void)ml.evaluate(eta, sigma2, true);
      (void)ml.derivative(ds, VectorXd(eta * 1.1), sigma2);
      CHECK(ml.fast_path_mean() == nullptr);
    }
    // The log-determinant part of the η-gradient (SGP's V) against differences of log det Σ.
    const auto logdet = [&](const VectorXd& e) {
      MatrixXd Ke;
      prior.matrix(e, Ke);
      MatrixXd S = reg.phi * Ke * reg.phi.transpose();
      for (Index t = 0; t < N; ++t) S(t, t) += sigma2 / std::pow(gamma, static_cast<double>(N - 1 - t));
      return 2.0 * Eigen::LLT<MatrixXd>(S).matrixLLT().diagonal().array().log().sum();
    };
    const VectorXd fdl = bayesid::test::finite_difference(logdet, eta);
    CHECK(ev.d_logdet(0) == doctest::Approx(fdl(0)).epsilon(1e-6));
    CHECK(ev.d_logdet(1) == doctest::Approx(fdl(1)).epsilon(1e-6));
    CHECK(ev.d_logdet(0) > 0);  // V_λ > 0 (4.20)
    ml.force_generic(true);
    const bayesid::Evidence gen = ml.evaluate(eta, sigma2, true);
    CHECK((gen.d_logdet - ev.d_logdet).norm() < 1e-8 * ev.d_logdet.norm());
  }
}

// ------------------------------------------------------------------ the stage

namespace {

nlohmann::json online(const std::string& args, const bayesid::Dataset& d, const bayesid::RunOptions& o = {}) {
  return run("fir(n=30, kernel=tc) | online(" + args + ")", d, o);
}

double median_fit(const nlohmann::json& r, Index from_k, Index to_k = 1 << 30) {
  std::vector<double> f;
  for (const auto& u : r["updates"])
    if (u["k"].get<Index>() >= from_k && u["k"].get<Index>() <= to_k) f.push_back(u["fit"].get<double>());
  REQUIRE(!f.empty());
  std::sort(f.begin(), f.end());
  return f[f.size() / 2];
}

}  // namespace

TEST_CASE("online: bad parameters are spec errors") {
  const auto fails = [](const std::string& spec, const std::string& what) {
    try {
      (void)build(spec);
      FAIL("no error for " << spec);
    } catch (const bayesid::SpecError& e) {
      CHECK_MESSAGE(std::string(e.what()).find(what) != std::string::npos, e.what());
    }
  };
  fails("fir(n=30) | online(every=0)", "every");
  fails("fir(n=30) | online(init=20)", "init = 20 is too small");
  fails("fir(n=30) | online(forget=ff, gamma=0)", "gamma");
  fails("fir(n=30) | online(forget=ff, gamma=1.5)", "gamma");
  fails("fir(n=30) | online(forget=window, window=20)", "window = 20 is shorter");
  fails("fir(n=30) | online(update=em1)", "hyper=scale");
  fails("fir(n=30) | online(gamma=0.9)", "forget=ff or forget=estimate");
  fails("fir(n=30) | online(forget=estimate, update=em)", "gradient step");
  CHECK_NOTHROW((void)build("fir(n=30) | online(forget=ff, gamma=1)"));
}

TEST_CASE("online: every update rule runs, records finite updates and its chunking") {
  const bayesid::Dataset d = fir_record(damped(30, 0.8), 1205, 0.3, 21);
  bayesid::RunOptions o;
  o.truth = damped(30, 0.8);
  for (const std::string args :
       {"update=sgp", "update=bb", "update=bfgs", "update=em", "update=opt", "update=sgp, hyper=scale",
        "update=em1, hyper=scale", "update=em2, hyper=scale", "forget=ff", "forget=estimate", "forget=window, window=400",
        "update=bfgs, forget=estimate, gamma=0.99"}) {
    CAPTURE(args);
    const nlohmann::json r = online("every=10, init=300, " + args, d, o);
    const auto& ups = r["updates"];
    // init at 300, 90 full chunks to 1200, a partial one of 5 samples.
    REQUIRE(ups.size() == 92);
    CHECK(ups[0]["k"] == 300);
    CHECK(ups[1]["k"] == 310);
    CHECK(ups[91]["k"] == 1205);
    CHECK(ups[91]["partial"] == true);
    CHECK(r["online"]["partial_last_chunk"] == true);
    CHECK(r["online"]["rejected"] == 0);
    double last = 0;
    for (const auto& u : ups) {
      CHECK(u["cumulative_seconds"].get<double>() >= last);
      last = u["cumulative_seconds"].get<double>();
      CHECK(u["sigma2"].get<double>() > 0);
    }
    CHECK(r["fit"].get<double>() > 70);  // SNR ≈ 10 and 1205 samples: a good estimate
    if (args.find("hyper=scale") != std::string::npos)
      CHECK(ups[91]["eta"]["beta"].get<double>() == ups[0]["eta"]["beta"].get<double>());
  }
}

TEST_CASE("online: one SGP step per chunk stays within about one fit point of OPT (Table 4.1, fig. 4.1)") {
  const bayesid::Dataset d = fir_record(damped(30, 0.85), 3000, 0.5, 31);
  bayesid::RunOptions o;
  o.truth = damped(30, 0.85);
  const nlohmann::json sgp = online("every=10, init=300, update=sgp", d, o);
  const nlohmann::json opt = online("every=10, init=300, update=opt", d, o);
  CHECK(std::abs(median_fit(sgp, 1000) - median_fit(opt, 1000)) < 1.0);
  // OPT ends at the batch optimum: its evidence matches ml's on the whole record.
  const nlohmann::json ml = run("fir(n=30, kernel=tc) | ml | eb", d, o);
  CHECK(opt["evidence"].get<double>() == doctest::Approx(ml["evidence"].get<double>()).epsilon(1e-5));
  CHECK(opt["online"]["cumulative_seconds"].get<double>() > sgp["online"]["cumulative_seconds"].get<double>());
}

// A record of bench online's generator (a §4.2.3 system, SNR 5), on which the scaled Barzilai–Borwein α
// froze: a negative second ratio clamped to α_min became the remembered α, the pairs after it
// were too short to show curvature, and SGP crept on at α = 1e-5 — the initial fit stopped
// 8e-4 (relative) short of ml's λ after 205 iterations and OPT ran its 500 iterations on
// updates from k = 350 on.
TEST_CASE("online: the initial fit reaches ml's optimum and OPT converges before its iteration limit") {
  auto& registry = bayesid::Registry::instance();
  const auto bank = registry.create<bayesid::DatasetGenerator>(*registry.bind_text(
      "bank(systems=1, N=1500, method=dt, order=10, min_order=5, snr=5, truth_length=80, seed=7)", bayesid::Kind::dataset));
  const bayesid::GeneratedData record = bank->generate(0);
  const std::string model = "fir(n=80, kernel=tc)";
  const nlohmann::json opt = run(model + " | online(every=10, init=300, update=opt)", record.data);
  const nlohmann::json ml = run(model + " | ml | eb", record.data.slice(0, 300));
  const auto& first = opt["updates"][0];
  REQUIRE(first["k"] == 300);
  for (const char* name : {"lambda", "beta"}) {
    CAPTURE(name);
    const double batch = ml["hyperparameters"][name].get<double>();
    CHECK(std::abs(first["eta"][name].get<double>() - batch) <= 1e-4 * std::abs(batch));
  }
  CHECK(opt["diagnostics"]["online_init"]["iterations"].get<int>() < 500);
  Index longest = 0;
  for (const auto& u : opt["updates"])
    if (u.contains("evaluations")) longest = std::max(longest, u["evaluations"].get<Index>());
  CHECK(longest > 2);
  CHECK(longest < 2 * 500);  // each iteration is two evaluations: none ran to max_iterations = 500
  CHECK(opt["online"]["unconverged"] == 0);
  // Where the limit is reached, the result says so (a warning and the count), not silently.
  const nlohmann::json capped = run(model + " | online(every=10, init=300, update=opt, max_iterations=3)", record.data);
  CHECK(capped["online"]["unconverged"].get<long>() > 0);
  const std::string warnings = capped["diagnostics"].value("warnings", nlohmann::json::array()).dump();
  CHECK(warnings.find("the initial fit stopped at max_iterations = 3") != std::string::npos);
  CHECK(warnings.find("updates stopped at max_iterations = 3") != std::string::npos);
}

TEST_CASE("online: after a switch of the system a forgetting factor recovers faster than a window (fig. 4.4)") {
  const VectorXd g1 = damped(30, 0.8), g2 = damped(30, 0.6, -1.5);
  bayesid::Dataset a = fir_record(g1, 2000, 0.3, 41), b = fir_record(g2, 2000, 0.3, 41);
  bayesid::Dataset d = a;
  d.y.bottomRows(1000) = b.y.bottomRows(1000);  // same input; the system changes at sample 1001
  bayesid::RunOptions o;
  o.truths = {{1, g1}, {1001, g2}};
  const nlohmann::json ff = online("every=10, init=300, forget=ff, gamma=0.99", d, o);
  const nlohmann::json w = online("every=10, init=300, forget=window, window=800", d, o);
  const nlohmann::json none = online("every=10, init=300", d, o);
  CHECK(median_fit(ff, 1050, 1400) > median_fit(w, 1050, 1400) + 5);
  CHECK(median_fit(w, 1850, 2000) > median_fit(none, 1850, 2000) + 5);  // the window forgets the first system
  CHECK(median_fit(ff, 1850, 2000) > 80);
  // The final fit is against the truth in force at the end.
  CHECK(ff["fit"].get<double>() == doctest::Approx(ff["updates"].back()["fit"].get<double>()).epsilon(1e-9));
}

TEST_CASE("online: a stream pushed row by row equals one push of the whole record, pipeline streams") {
  const bayesid::Dataset d = fir_record(damped(30), 700, 0.3, 51);
  const auto p = build("fir(n=30, kernel=tc) | online(every=10, init=300, forget=window, window=350)");
  bayesid::RunOptions o;
  o.truths = {{1, damped(30)}};
  bayesid::PipelineStream whole(p, d.slice(0, 0), o), rows(p, d.slice(0, 0), o);
  const auto all = whole.push(d);
  std::vector<nlohmann::json> one;
  for (Index t = 0; t < d.samples(); ++t)
    for (auto& u : rows.push(d.slice(t, 1))) one.push_back(u);
  REQUIRE(all.size() == one.size());
  REQUIRE(all.size() == 41);
  for (std::size_t i = 0; i < all.size(); ++i) {
    CHECK(all[i]["k"] == one[i]["k"]);
    CHECK(all[i]["eta"]["lambda"].get<double>() == one[i]["eta"]["lambda"].get<double>());
    CHECK(all[i]["fit"].get<double>() == one[i]["fit"].get<double>());
  }
  const nlohmann::json r = whole.finish().to_json();
  CHECK(r["updates"].size() == 41);
  CHECK(r.contains("g"));
  CHECK(r["online"]["partial_last_chunk"] == false);
  // A NaN sample is a data error naming it.
  bayesid::PipelineStream bad(p, d.slice(0, 0), o);
  bayesid::Dataset chunk = d.slice(0, 400);
  chunk.y(356, 0) = std::nan("");
  try {
    (void)bad.push(chunk);
    FAIL("no error");
  } catch (const bayesid::DataError& e) {
    CHECK(std::string(e.what()).find("sample 357") != std::string::npos);
  }
  CHECK_THROWS_AS(bayesid::PipelineStream(build("fir(n=30) | ml | eb"), d.slice(0, 0)), bayesid::SpecError);
}

TEST_CASE("streams are scale invariant: their units come from the first samples, as a batch's from the record") {
  // A stream of bayesid online, u in 2⁻⁷ and y in 2²⁰ of the units: the stages see the same
  // bits (powers of two divide exactly), so every update is the same, with η, σ², θ and
  // the evidence converted; before, a stream was never normalised and its fits moved with
  // the units. The units are fixed by the first min_samples rows, so pushing row by row
  // changes nothing.
  const VectorXd g = damped(30);
  const bayesid::Dataset d = fir_record(g, 1200, 0.3, 61);
  const double su = std::ldexp(1.0, -7), sy = std::ldexp(1.0, 20), sg = sy / su;
  bayesid::Dataset big = d;
  big.u *= su;
  big.y *= sy;
  bayesid::RunOptions o, ob;
  o.truths = {{1, g}};
  ob.truths = {{1, g * sg}};
  const auto stream = [](const std::string& spec, const bayesid::Dataset& data, const bayesid::RunOptions& opt,
                         bool by_rows) {
    bayesid::PipelineStream s(build(spec), data.slice(0, 0), opt);
    if (by_rows)
      for (Index t = 0; t < data.samples(); ++t) (void)s.push(data.slice(t, 1));
    else
      (void)s.push(data);
    return s.finish().to_json();
  };
  for (const std::string forget : {"forget=none", "forget=ff, gamma=0.995", "forget=window, window=500"}) {
    CAPTURE(forget);
    const std::string spec = "fir(n=30, kernel=tc) | online(every=10, init=300, " + forget + ")";
    const nlohmann::json a = stream(spec, d, o, false), b = stream(spec, big, ob, true);
    REQUIRE(a["updates"].size() == b["updates"].size());
    for (std::size_t i = 0; i < a["updates"].size(); ++i) {
      const auto &ua = a["updates"][i], &ub = b["updates"][i];
      CHECK(ua["fit"].get<double>() == ub["fit"].get<double>());
      CHECK(ua["eta"]["beta"].get<double>() == ub["eta"]["beta"].get<double>());
      CHECK(ub["eta"]["lambda"].get<double>() == ua["eta"]["lambda"].get<double>() * sg * sg);
      CHECK(ub["sigma2"].get<double>() == ua["sigma2"].get<double>() * sy * sy);
    }
    CHECK(b["g"][5].get<double>() == doctest::Approx(a["g"][5].get<double>() * sg).epsilon(1e-12));
    CHECK(b["sigma2"].get<double>() == doctest::Approx(a["sigma2"].get<double>() * sy * sy).epsilon(1e-12));
    // −2 log p(Y) of the rows in the final statistics (a window's 500) grows by 2 n log b.
    const double rows = a["evidence_rows"].get<double>();
    CHECK(rows == (forget.find("window") != std::string::npos ? 500.0 : 1200.0));
    CHECK(b["evidence"].get<double>() ==
          doctest::Approx(a["evidence"].get<double>() + 2.0 * rows * std::log(sy)).epsilon(1e-12));
    CHECK(b["diagnostics"]["scaling"]["output"].get<double>() / a["diagnostics"]["scaling"]["output"].get<double>() ==
          sy);
  }
  // Without a truth: the same estimate, and no fit anywhere.
  {
    const std::string spec = "fir(n=30, kernel=tc) | online(every=10, init=300)";
    const nlohmann::json a = stream(spec, d, o, false), b = stream(spec, big, {}, false);
    CHECK_FALSE(b.contains("fit"));
    CHECK_FALSE(b["updates"][3].contains("fit"));
    CHECK(b["g"][5].get<double>() == doctest::Approx(a["g"][5].get<double>() * sg).epsilon(1e-12));
  }
  // Units that are not a power of two: not the same bits, but the same estimator (within
  // a point of fit), where the unnormalised stream lost several points at y in 1e-8.
  bayesid::Dataset tiny = d;
  tiny.y *= 1e-8;
  bayesid::RunOptions ot;
  ot.truths = {{1, g * 1e-8}};
  const std::string spec = "fir(n=30, kernel=tc) | online(every=10, init=300)";
  CHECK(std::abs(median_fit(stream(spec, tiny, ot, false), 300) - median_fit(stream(spec, d, o, false), 300)) < 1.0);
  // Recursive PEM streams in the same units: the same orders and fits, σ² converted.
  const nlohmann::json pa = stream("oe(orders=[1, 3]) | rpem(forget=0.998, select=bic)", d, o, false);
  const nlohmann::json pb = stream("oe(orders=[1, 3]) | rpem(forget=0.998, select=bic)", big, ob, false);
  REQUIRE(pa["updates"].size() == pb["updates"].size());
  for (std::size_t i = 0; i < pa["updates"].size(); i += 7) {
    CHECK(pa["updates"][i]["order"] == pb["updates"][i]["order"]);
    CHECK(pa["updates"][i]["fit"].get<double>() == pb["updates"][i]["fit"].get<double>());
    CHECK(pb["updates"][i]["sigma2"].get<double>() == pa["updates"][i]["sigma2"].get<double>() * sy * sy);
  }
}

TEST_CASE("online: a numerically failed step is rejected with a warning, the previous η kept, no NaN in an update") {
  const bayesid::Dataset d = fir_record(damped(30), 600, 0.3, 61);
  const auto p = build("fir(n=30, kernel=tc) | online(every=10, init=300)");
  bayesid::PipelineStream s(p, d.slice(0, 0));
  auto before = s.push(d.slice(0, 400));
  REQUIRE(before.size() == 11);
  // Samples whose squares overflow: the statistics become infinite, no step can be evaluated.
  bayesid::Dataset huge = d.slice(400, 30);
  huge.y *= 1e160;
  const auto after = s.push(huge);
  REQUIRE(after.size() == 3);
  for (const auto& u : after) {
    CHECK(u["rejected"] == true);
    CHECK(u["eta"] == before.back()["eta"]);
    CHECK(std::isfinite(u["sigma2"].get<double>()));
  }
}

TEST_CASE("online: the kept factorisations (reuse=true) give the reference path's updates (reuse=false)") {
  // reuse=false evaluates every f, ∇f and θ through MarginalLikelihood afresh; the fast
  // path keeps α = M⁻¹r of the step's evaluations as θ. Same numbers to rounding.
  const bayesid::Dataset d = fir_record(damped(60, 0.85), 1105, 0.3, 71);
  bayesid::RunOptions o;
  o.truth = damped(60, 0.85);
  const auto rel = [](double a, double b) { return std::abs(a - b) / std::max(1.0, std::abs(b)); };
  for (const std::string model : {"fir(n=30, kernel=tc)", "fir(n=60, kernel=tc)", "fir(n=60, kernel=dc)"})
    for (const std::string args :
         {"update=sgp", "update=bb", "update=bfgs", "update=em", "update=opt, max_iterations=20", "update=sgp, hyper=scale",
          "update=em2, hyper=scale", "forget=ff", "forget=estimate", "forget=window, window=400"}) {
      CAPTURE(model);
      CAPTURE(args);
      const std::string spec = model + " | online(every=10, init=300, " + args;
      const nlohmann::json fast = run(spec + ")", d, o), ref = run(spec + ", reuse=false)", d, o);
      const auto &a = fast["updates"], &b = ref["updates"];
      REQUIRE(a.size() == b.size());
      REQUIRE(a.size() == 82);
      double worst = 0;
      for (std::size_t i = 0; i < a.size(); ++i) {
        REQUIRE(a[i]["k"] == b[i]["k"]);
        for (const auto& [name, value] : b[i]["eta"].items())
          worst = std::max(worst, rel(a[i]["eta"][name].get<double>(), value.get<double>()));
        worst = std::max(worst, rel(a[i]["sigma2"].get<double>(), b[i]["sigma2"].get<double>()));
        worst = std::max(worst, rel(a[i]["fit"].get<double>(), b[i]["fit"].get<double>()));
        if (b[i].contains("gamma")) worst = std::max(worst, rel(a[i]["gamma"].get<double>(), b[i]["gamma"].get<double>()));
      }
      CHECK(worst <= 1e-10);
      CHECK(rel(fast["fit"].get<double>(), ref["fit"].get<double>()) <= 1e-10);
      CHECK(rel(fast["evidence"].get<double>(), ref["evidence"].get<double>()) <= 1e-10);
      CHECK(fast["online"]["rejected"] == ref["online"]["rejected"]);
    }
}

TEST_CASE("online: σ² at every update is the least-squares σ² of the samples seen (Algorithm 2 step 5, bordered Gram)") {
  // The stage takes RSS from the last pivot of the Cholesky factor of [R r; rᵀ yy]; the `ls`
  // stage solves the least squares on the same rows by the core's rank-revealing path.
  const bayesid::Dataset d = fir_record(damped(30, 0.8), 1205, 0.3, 23);
  const nlohmann::json r = online("every=10, init=300, update=sgp", d);
  int compared = 0;
  for (const auto& u : r["updates"]) {
    const Index k = u["k"].get<Index>();
    if (k != 300 && k != 650 && k != 1200) continue;
    CAPTURE(k);
    const nlohmann::json ls = run("fir(n=30, kernel=tc) | ls", d.slice(0, k));
    CHECK(u["sigma2"].get<double>() == doctest::Approx(ls["sigma2"].get<double>()).epsilon(1e-10));
    ++compared;
  }
  CHECK(compared == 3);
}

TEST_CASE("online(update=em, em1, em2): one EM step is the M step of Q on the E step's moments, formed densely (Alg. 7)") {
  // The stage forms only the band of C = P + ĝĝᵀ (TC's K⁻¹ is tridiagonal) and searches β
  // by Brent; here C is the whole c × c matrix from an explicit inverse, λ(β) = tr(K_β⁻¹C)/n
  // (4.31) and β by a grid and a golden section on the profile Q(λ(β), β).
  const Index n = 30;
  const bayesid::Dataset d = fir_record(damped(n, 0.8), 310, 0.3, 29);
  const auto fir = make<bayesid::Model>("fir(n=30, kernel=tc)", bayesid::Kind::model);
  const bayesid::Regression reg = fir->regression(d, 0);
  const MatrixXd R = reg.phi.transpose() * reg.phi;
  const VectorXd r = reg.phi.transpose() * reg.y;
  const bayesid::Prior prior = tc_prior(n);
  const auto& hy = prior.hyperparameters();
  REQUIRE(hy.size() == 2);
  const Index jl = hy[0].magnitude ? 0 : 1, jb = 1 - jl;
  const auto at = [&](double lambda, double beta) {
    VectorXd e(2);
    e(jl) = lambda, e(jb) = beta;
    return e;
  };
  // Q(λ, β) = log det K + tr(K⁻¹C), and its minimiser in λ for a given β.
  const auto q_of = [&](const VectorXd& e, const MatrixXd& C) {
    MatrixXd K;
    prior.matrix(e, K);
    const Eigen::LLT<MatrixXd> llt(K);
    return 2.0 * llt.matrixLLT().diagonal().array().log().sum() + llt.solve(C).trace();
  };
  const auto lambda_of = [&](double beta, const MatrixXd& C) {
    MatrixXd K;
    prior.matrix(at(1.0, beta), K);
    return Eigen::LLT<MatrixXd>(K).solve(C).trace() / static_cast<double>(n);
  };
  for (const std::string args : {"update=em", "update=em2, hyper=scale", "update=em1, hyper=scale"}) {
    CAPTURE(args);
    const nlohmann::json res = online("every=10, init=300, " + args, d);
    const auto& ups = res["updates"];
    REQUIRE(ups.size() == 2);
    const auto eta_of = [&](const nlohmann::json& u) {
      return at(u["eta"][hy[static_cast<std::size_t>(jl)].name].get<double>(), u["eta"][hy[static_cast<std::size_t>(jb)].name].get<double>());
    };
    const VectorXd eta0 = eta_of(ups[0]), eta1 = eta_of(ups[1]);
    const double sigma2 = ups[1]["sigma2"].get<double>();  // step 5 on the 310 samples
    // E step at η⁽⁰⁾: M = R + σ²K⁻¹, ĝ = M⁻¹r, P = σ²M⁻¹.
    MatrixXd K0;
    prior.matrix(eta0, K0);
    const MatrixXd I = MatrixXd::Identity(n, n);
    const MatrixXd K0inv = Eigen::LLT<MatrixXd>(K0).solve(I);
    const MatrixXd Minv = Eigen::LLT<MatrixXd>(R + sigma2 * K0inv).solve(I);
    const VectorXd g = Minv * r;
    MatrixXd C = g * g.transpose();
    if (args.find("em1") == std::string::npos) C += sigma2 * Minv;
    double beta = eta0(jb);
    if (args == "update=em") {
      const double lo = hy[static_cast<std::size_t>(jb)].lower, hi = hy[static_cast<std::size_t>(jb)].upper;
      const auto profile = [&](double b) { return q_of(at(lambda_of(b, C), b), C); };
      double best = lo, fbest = std::numeric_limits<double>::infinity();
      for (int i = 1; i < 2000; ++i) {
        const double b = lo + (hi - lo) * i / 2000.0, f = profile(b);
        if (f < fbest) fbest = f, best = b;
      }
      double a = best - (hi - lo) / 2000.0, z = best + (hi - lo) / 2000.0;
      for (int it = 0; it < 200 && z - a > 1e-12; ++it) {
        const double x1 = z - 0.618033988749895 * (z - a), x2 = a + 0.618033988749895 * (z - a);
        if (profile(x1) <= profile(x2)) z = x2;
        else a = x1;
      }
      beta = (a + z) / 2;
      CHECK(eta1(jb) == doctest::Approx(beta).epsilon(1e-5));
      CHECK(profile(eta1(jb)) <= profile(eta0(jb)));
    } else {
      CHECK(eta1(jb) == eta0(jb));
    }
    CHECK(eta1(jl) == doctest::Approx(lambda_of(eta1(jb), C)).epsilon(1e-9));
    CHECK(eta1(jl) == doctest::Approx(lambda_of(beta, C)).epsilon(1e-4));
  }
}

TEST_CASE("update_seconds: a stream's cumulative update time, without its initial fit (Tables 4.1, 4.3)") {
  const bayesid::Dataset d = fir_record(damped(30, 0.8), 600, 0.3, 5);
  const auto metric = make<bayesid::Metric>("update_seconds", bayesid::Kind::metric);
  const MatrixXd none;
  const nlohmann::json r = online("every=10, init=300, update=sgp", d);
  const bayesid::MetricInput in{r, d, none};
  REQUIRE(metric->supports(in));
  CHECK(metric->score(in) == r["online"]["cumulative_seconds"].get<double>());
  CHECK(metric->score(in) == r["updates"].back()["cumulative_seconds"].get<double>());
  CHECK(metric->score(in) > 0);
  CHECK(metric->score(in) < r["timing"]["total"].get<double>());
  const nlohmann::json p = run("oe(orders=[1, 3]) | rpem(forget=0.998, select=bic)", d);
  const bayesid::MetricInput pin{p, d, none};
  REQUIRE(metric->supports(pin));
  CHECK(metric->score(pin) == p["rpem"]["cumulative_seconds"].get<double>());
  const nlohmann::json batch = run("fir(n=30, kernel=tc) | ml | eb", d);
  CHECK_FALSE(metric->supports(bayesid::MetricInput{batch, d, none}));
}

TEST_CASE("online(forget=estimate): one SGP step per chunk tracks OPT with γ estimated (γ is out of the BB pair)") {
  // γ's gradient grows like k² with the stream (the − ln det Γ_k term): in one Barzilai–Borwein
  // pair with η it pinned α to α_min, η hardly moved after the initial fit, and the median
  // fit over k ≥ 1000 trailed OPT's by 2.8 points on this record. Now η takes α from its own pair and
  // γ a Newton (or bounded) step.
  const VectorXd g = damped(30, 0.85);
  const bayesid::Dataset d = fir_record(g, 2000, 0.5, 33);
  bayesid::RunOptions o;
  o.truth = g;
  const nlohmann::json sgp = online("every=10, init=300, update=sgp, forget=estimate, gamma=0.995", d, o);
  const nlohmann::json opt = online("every=10, init=300, update=opt, forget=estimate, gamma=0.995", d, o);
  const auto& last = sgp["updates"].back();
  const auto& opt_last = opt["updates"].back();
  CAPTURE(last.dump());
  CAPTURE(opt_last.dump());
  CHECK(std::abs(median_fit(sgp, 1000) - median_fit(opt, 1000)) < 1.0);
  CHECK(std::abs(median_fit(sgp, 2000) - median_fit(opt, 2000)) < 1.0);
  const auto lambda = [](const nlohmann::json& u) { return u["eta"]["lambda"].get<double>(); };
  const auto beta = [](const nlohmann::json& u) { return u["eta"]["beta"].get<double>(); };
  CHECK(std::abs(std::log(lambda(last) / lambda(opt_last))) < 0.2);
  CHECK(std::abs(beta(last) - beta(opt_last)) < 0.02);
  // A time-invariant system: the evidence keeps more data, γ rises from its start, with OPT's.
  CHECK(last["gamma"].get<double>() > 0.995);
  CHECK(std::abs(last["gamma"].get<double>() - opt_last["gamma"].get<double>()) < 2e-3);
}
