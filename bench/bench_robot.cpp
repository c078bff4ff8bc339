// Chapter 6 speed (issue 12): one square-root RLS update of d = 200 random features shared
// by 6 outputs (c = 400: one factor for all outputs; target ≤ 100 µs), and NP-ML — the
// evidence of `rff(d=200)` tuned by `ml` on 1000 samples of the iCub-like `arm` (target
// ≤ 1 s) — with its parts: the statistics at τ with ∂Stats/∂τ, and one evidence+gradient
// evaluation; then the semiparametric models (P, SP, SP2, SPK) of §6.3.2, and a stream's
// push of one row (bayesid online: NP and NP-FVA under rls). Prints JSON (medians).
#include <fmt/format.h>

#include <bayesid/dense.hpp>
#include <bayesid/core.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <algorithm>
#include <chrono>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <tuple>
#include <vector>

#include "../plugins/rls/sqrt_rls.hpp"

#include "bench_support.hpp"

using namespace bayesid;
using bench::median_seconds;
using bench::sink;
using Clock = std::chrono::steady_clock;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

int main() {
  Registry& registry = Registry::instance();
  nlohmann::json out = {{"benchmark", "robot"}};
  out["dense_backend"] = bayesid::dense::backend();  // the BLAS behind the c×c kernels

  // 1. One RLS update, c = 400, m = 6 (features of unit scale, as d^{-1/2}[cos, sin] are).
  {
    const Index c = 400, m = 6;
    std::mt19937_64 rng(3);
    std::normal_distribution<double> normal;
    const Index pool = 512;
    MatrixXd phis(c, pool), ys(m, pool);
    for (Index j = 0; j < pool; ++j) {
      for (Index i = 0; i < c; ++i) phis(i, j) = normal(rng) / std::sqrt(200.0);
      for (Index i = 0; i < m; ++i) ys(i, j) = normal(rng);
    }
    bayesid::rls::SqrtRls rls(MatrixXd::Identity(c, c) * 10.0, m, 1.0);
    VectorXd e(m);
    Index k = 0;
    const double t = median_seconds(
        [&] {
          rls.update(phis.col(k % pool), ys.col(k % pool), e);
          ++k;
          sink = sink + e(0);
        },
        1.0);
    // The same with the horizon index ε_t of (6.61), T = 25 (one circle of §6.5).
    bayesid::rls::SqrtRls rls2(MatrixXd::Identity(c, c) * 10.0, m, 1.0);
    bayesid::rls::HorizonIndex horizon(c, m, 25);
    VectorXd eps(m);
    Index k2 = 0;
    const double t_h = median_seconds(
        [&] {
          const auto phi = phis.col(k2 % pool);
          const auto y = ys.col(k2 % pool);
          if (horizon.observe(phi, y, eps)) sink = sink + eps(0);
          rls2.update(phi, y, e);
          horizon.store(rls2.theta());
          ++k2;
        },
        1.0);
    out["rls_update"] = {{"c", c},          {"outputs", m},           {"median_s", t}, {"updates", k},
                         {"target_s", 100e-6}, {"with_horizon_25_median_s", t_h}};
    std::cerr << "rls update c=400 m=6: " << t * 1e6 << " µs (" << k << " updates); with ε_t, T = 25: " << t_h * 1e6
              << " µs\n";
  }

  // 2. NP-ML on 1000 samples of arm (q, q̇, q̈ of 4 joints; the 6 F/T outputs).
  {
    auto gen = registry.create<DatasetGenerator>(*registry.bind_text("arm(samples=1000, seed=1)", Kind::dataset));
    Dataset data = gen->generate(0).data;
    data.u = MatrixXd(data.u.leftCols(12));
    data.input_names.resize(12);
    auto model = registry.create<Model>(*registry.bind_text("rff(d=200, seed=1, tau=1)", Kind::model));
    const Prior prior = model->prior(data);
    VectorXd eta = prior.initial();
    eta(0) = 1.0;
    eta(1) = 3.0;
    std::vector<Stats> directions;
    Stats live = model->statistics_at(data, Model::all_outputs, eta, &directions);
    const double t_stats = median_seconds([&] { live = model->statistics_at(data, Model::all_outputs, eta, &directions); }, 0.5);
    const double t_stats_value = median_seconds([&] { live = model->statistics_at(data, Model::all_outputs, eta, nullptr); }, 0.5);
    live = model->statistics_at(data, Model::all_outputs, eta, &directions);
    MarginalLikelihood ml(live, prior);
    Evidence ev;
    const double sigma2 = least_squares(live).sigma2;
    const double t_eval = median_seconds([&] { ml.evaluate(eta, sigma2, directions, ev); sink = sink + ev.value; }, 0.5);
    const double t_value = median_seconds([&] { ml.evaluate(eta, sigma2, false, ev); sink = sink + ev.value; }, 0.5);
    const Pipeline pipeline = Pipeline::build("rff(d=200, seed=1, tau=1) | ml | eb", registry, data.slice(0, 0));
    nlohmann::json last;
    const double t_ml = median_seconds([&] { last = pipeline.run(data).to_json(); }, 3.0, 3, 5);
    const Pipeline one_start = Pipeline::build("rff(d=200, seed=1, tau=1) | ml(starts=1) | eb", registry, data.slice(0, 0));
    nlohmann::json last1;
    const double t_ml1 = median_seconds([&] { last1 = one_start.run(data).to_json(); }, 2.0, 3, 5);
    // The same record with the §6.5 study's NP-ML spec (docs/results/ch6: τ starts at 3, ml's
    // grid around it). On this record the evidence still grows at τ's upper bound (the features'
    // linear limit explains one circle best): ml says so, and the runs crawl up the flattened
    // box transform there, so the evaluation count depends on the start.
    const Pipeline study_spec = Pipeline::build("rff(d=200, tau=3) | ml | eb", registry, data.slice(0, 0));
    nlohmann::json last3;
    const double t_ml3 = median_seconds([&] { last3 = study_spec.run(data).to_json(); }, 2.0, 3, 5);
    // The fit's evaluation count on one record is partly luck: near τ's bound the evidence is
    // computed to about 7 digits (Φ's columns are nearly collinear, R + σ²/ρ² I has condition
    // ~1e12) and the last line searches wander in that noise, so a rounding change elsewhere
    // (the trigonometry's last bit) moved this record from 75 to 103 evaluations. Five arm
    // records (seeds 1–5), one fit each, give the median a user meets.
    nlohmann::json per_record = nlohmann::json::array();
    std::vector<double> record_seconds;
    for (int seed = 1; seed <= 5; ++seed) {
      auto g = registry.create<DatasetGenerator>(
          *registry.bind_text(fmt::format("arm(samples=1000, seed={})", seed), Kind::dataset));
      Dataset rec = g->generate(0).data;
      rec.u = MatrixXd(rec.u.leftCols(12));
      rec.input_names.resize(12);
      nlohmann::json r;
      const double t = median_seconds([&] { r = pipeline.run(rec).to_json(); }, 0.0, 1, 1);
      record_seconds.push_back(t);
      per_record.push_back({{"arm_seed", seed},
                            {"fit_s", t},
                            {"ml_evaluations", r["diagnostics"]["ml"]["evaluations"]},
                            {"tau", r["outputs"][0]["hyperparameters"]["tau"]}});
    }
    std::vector<double> sorted_seconds = record_seconds;
    std::sort(sorted_seconds.begin(), sorted_seconds.end());
    const double t_records = sorted_seconds[sorted_seconds.size() / 2];
    out["np_ml"] = {{"N", data.samples()},
                    {"d", 200},
                    {"c", 400},
                    {"outputs", data.outputs()},
                    {"statistics_with_derivative_median_s", t_stats},
                    {"statistics_median_s", t_stats_value},
                    {"evidence_gradient_median_s", t_eval},
                    {"evidence_value_median_s", t_value},
                    {"fit_median_s", t_ml},
                    {"ml_evaluations", last["diagnostics"]["ml"]["evaluations"]},
                    {"fit_one_start_median_s", t_ml1},
                    {"ml_one_start_evaluations", last1["diagnostics"]["ml"]["evaluations"]},
                    {"ml_warnings", last["diagnostics"]["warnings"]},
                    {"tau", last["outputs"][0]["hyperparameters"]["tau"]},
                    {"study_spec", "rff(d=200, tau=3) | ml | eb"},
                    {"study_spec_fit_median_s", t_ml3},
                    {"study_spec_ml_evaluations", last3["diagnostics"]["ml"]["evaluations"]},
                    {"study_spec_tau", last3["outputs"][0]["hyperparameters"]["tau"]},
                    {"records", per_record},
                    {"fit_median_over_records_s", t_records},
                    {"target_s", 1.0}};
    std::cerr << "NP-ML N=1000 d=200: statistics+∂ " << t_stats * 1e3 << " ms, statistics " << t_stats_value * 1e3
              << " ms, evidence+gradient " << t_eval * 1e3 << " ms, value " << t_value * 1e3 << " ms, whole fit "
              << t_ml << " s (" << last["diagnostics"]["ml"]["evaluations"] << " evaluations); ml(starts=1) " << t_ml1
              << " s (" << last1["diagnostics"]["ml"]["evaluations"] << " evaluations); τ = "
              << last["outputs"][0]["hyperparameters"]["tau"] << " " << last["diagnostics"]["warnings"]
              << "; the study's spec (tau=3) " << t_ml3 << " s (" << last3["diagnostics"]["ml"]["evaluations"]
              << " evaluations, τ = " << last3["outputs"][0]["hyperparameters"]["tau"] << "); five records: median "
              << t_records << " s\n";
  }
  // 3. The semiparametric models (§6.3.2) on 1000 samples of arm: the statistics of SP at τ
  // (random features plus the RBD regressor Ψ_k, rebuilt at every τ) against NP's, at d = 200,
  // and one whole fit `… | ml | eb` (or `… | vs | eb`) of each thesis label at d = 50 (P: one π
  // for all six, the stacked rows; SPK: one π, integrated out; SPK per output: six channels).
  {
    auto gen = registry.create<DatasetGenerator>(*registry.bind_text("arm(samples=1000, seed=1)", Kind::dataset));
    Dataset data = gen->generate(0).data;
    data.u = MatrixXd(data.u.leftCols(12));
    data.input_names.resize(12);
    auto sp = registry.create<Model>(*registry.bind_text("rff(d=200, seed=1, tau=1, rbd=mean)", Kind::model));
    const Prior prior = sp->prior(data);
    const VectorXd eta = prior.initial();
    std::vector<Stats> directions;
    Stats live;
    const double t_stats = median_seconds([&] { live = sp->statistics_at(data, Model::all_outputs, eta, &directions); }, 0.5);
    nlohmann::json fits = nlohmann::json::object();
    for (const auto& [label, spec] : std::vector<std::pair<std::string, std::string>>{
             {"P", "rbd | ml | eb"},
             {"NP-ML", "rff(d=50, tau=3) | ml | eb"},
             {"SP-ML", "rff(d=50, tau=3, rbd=mean) | ml | eb"},
             {"SP2-ML", "rff(d=50, tau=3, rbd=ls) | ml | eb"},
             {"SPK-ML", "rff(d=50, tau=3, rbd=kernel) | ml | eb"},
             {"SPK-ML-per-output", "rff(d=50, tau=3, rbd=kernel, pi=per_output) | ml | eb"},
             {"NP-VS", "rff(d=50, tau=3) | vs | eb"},
             {"SP2-VS", "rff(d=50, tau=3, rbd=ls) | vs | eb"}}) {
      const Pipeline pipeline = Pipeline::build(spec, registry, data.slice(0, 0));
      nlohmann::json last;
      const double t = median_seconds([&] { last = pipeline.run(data).to_json(); }, 1.0, 3, 3);
      // ml's evaluations (of the first output channel for the per-output SPK), or vs's grid
      const nlohmann::json& diag = last.contains("diagnostics") ? last["diagnostics"] : last["outputs"][0]["diagnostics"];
      const nlohmann::json evaluations = diag.contains("ml") ? diag["ml"]["evaluations"] : diag["vs"]["grid_points"];
      fits[label] = {{"spec", spec}, {"fit_median_s", t}, {diag.contains("ml") ? "ml_evaluations" : "vs_grid_points", evaluations}};
      std::cerr << label << " (" << spec << ") N=1000: " << t << " s, " << evaluations << " evaluations\n";
    }
    out["semiparametric"] = {{"N", data.samples()},
                             {"sp_statistics_with_derivative_d200_median_s", t_stats},
                             {"mean_parameters", prior.mean_dim()},
                             {"fits", fits}};
    std::cerr << "SP N=1000 d=200: statistics+∂ " << t_stats * 1e3 << " ms (p = " << prior.mean_dim() << ")\n";
  }
  // 4. Streams (bayesid online): one PipelineStream::push of one row, after the stages before
  // rls have run — the rows at η (Φ of one sample; FVA: its M = 10 samples of past through
  // the filters), the RLS update of the factor shared by the 6 outputs (c = 400) and ε_t
  // (T = 25) — over 3000 samples of arm, η fixed. SPK (one π): the same factor with the
  // m(1 + p) columns y_k, Ψ_k and π's p × p information matrix (its Cholesky every sample).
  {
    auto gen = registry.create<DatasetGenerator>(*registry.bind_text("arm(samples=3000, seed=1)", Kind::dataset));
    const Dataset all = gen->generate(0).data;
    nlohmann::json streams = nlohmann::json::object();
    std::string spk = "rff(d=200, seed=1, tau=3, rbd=kernel) | fixed(rbd.lambda=1, lambda=1, tau=3";
    {
      Dataset state = all;
      state.u = MatrixXd(all.u.leftCols(12));
      state.input_names.resize(12);
      auto model = registry.create<Model>(*registry.bind_text("rff(d=200, seed=1, tau=3, rbd=kernel)", Kind::model));
      for (Index i = 0; i < model->prior(state.slice(0, 100)).mean_dim(); ++i) spk += ", pi" + std::to_string(i + 1) + "=0";
      spk += ", sigma2=0.01) | rls(horizon=25)";
    }
    for (const auto& [label, spec, inputs] :
         std::vector<std::tuple<std::string, std::string, Index>>{
             {"SPK", spk, 12},
             {"NP", "rff(d=200, seed=1, tau=3) | fixed(lambda=1, tau=3, sigma2=0.01) | rls(horizon=25)", 12},
             {"NP-FVA",
              "rff(d=200, seed=1, tau=3, locations=fva, ts=0.05, lags=10) | fixed(lambda=1, tau=3, alpha1=10, "
              "beta1=0.5, alpha2=200, beta2=0.5, sigma2=0.01) | rls(horizon=25)",
              4}}) {
      Dataset data = all;
      data.u = MatrixXd(all.u.leftCols(inputs));
      data.input_names.resize(static_cast<std::size_t>(inputs));
      const Pipeline pipeline = Pipeline::build(spec, registry, data.slice(0, 0));
      PipelineStream stream(pipeline, data.slice(0, 0));
      std::vector<double> t;
      for (Index i = 0; i < data.samples(); ++i) {
        const Dataset row = data.slice(i, 1);
        const auto s = Clock::now();
        sink = sink + static_cast<double>(stream.push(row).size());
        t.push_back(seconds_since(s));
      }
      const nlohmann::json r = stream.finish().to_json();
      std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(t.size() / 2), t.end());
      streams[label] = {{"spec", spec},
                        {"samples", data.samples()},
                        {"push_one_row_median_s", t[t.size() / 2]},
                        {"rls_seconds", r["timing"]["rls"]}};
      std::cerr << "stream " << label << ": one row " << t[t.size() / 2] * 1e6 << " µs\n";
    }
    out["stream"] = streams;
  }
  std::cout << out.dump(2) << "\n";
}
