#include "bayesid/pipeline.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <functional>
#include <map>
#include <set>

#include "bayesid/error.hpp"
#include "bayesid/metrics.hpp"
#include "bayesid/registry.hpp"
#include "bayesid/spec.hpp"
#include "text.hpp"

#ifndef BAYESID_VERSION
#define BAYESID_VERSION "0.0.0"
#endif

namespace bayesid {

const char* version() noexcept { return BAYESID_VERSION; }

namespace {

std::string need_hint(const Registry& registry, const std::string& capability) {
  std::vector<std::string> providers;
  for (const auto* e : registry.entries())
    if (std::find(e->schema.provides.begin(), e->schema.provides.end(), capability) != e->schema.provides.end())
      providers.push_back(e->schema.name);
  if (capability == "model") return " (start the pipeline with a model, e.g. 'fir(n=50) | ...')";
  if (providers.empty()) return {};
  return fmt::format(" (put {} before it)", text::quoted_list(providers, " or "));
}

// Results must never carry NaN or Inf silently (nlohmann would print null).
void check_finite(const nlohmann::json& j, const std::string& where) {
  if (j.is_number_float()) {
    if (!std::isfinite(j.get<double>())) throw NumericalError(fmt::format("non-finite value in result field '{}'", where));
  } else if (j.is_object()) {
    for (const auto& [k, v] : j.items()) check_finite(v, where.empty() ? k : where + "." + k);
  } else if (j.is_array()) {
    for (std::size_t i = 0; i < j.size(); ++i) check_finite(j[i], fmt::format("{}[{}]", where, i));
  }
}

nlohmann::json vector_json(const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

// Per-input columns: an array for one input, an object keyed by input name for several.
nlohmann::json columns_json(const Eigen::MatrixXd& m, const Dataset& data) {
  if (m.cols() == 1) return vector_json(m.col(0));
  nlohmann::json out = nlohmann::json::object();
  for (Eigen::Index i = 0; i < m.cols(); ++i) out[data.input_names[static_cast<std::size_t>(i)]] = vector_json(m.col(i));
  return out;
}

// The hyperparameters (name → value) and σ², whenever a stage set them — also for a
// pipeline that ends after tuning (`fir | ml`), which has no estimate yet.
void publish_hyperparameters(Workspace& ws, nlohmann::json& out) {
  if (ws.sigma2) out["sigma2"] = *ws.sigma2;
  if (ws.eta) {
    const auto hypers = ws.prior().hyperparameters();
    nlohmann::json h = nlohmann::json::object(), names = nlohmann::json::array();
    for (std::size_t i = 0; i < hypers.size() && static_cast<Eigen::Index>(i) < ws.eta->size(); ++i) {
      h[hypers[i].name] = (*ws.eta)(static_cast<Eigen::Index>(i));
      names.push_back(hypers[i].name);
    }
    out["hyperparameters"] = std::move(h);
    out["hyperparameter_order"] = std::move(names);  // η order (JSON objects are unordered)
  }
}

// What every estimate reports, whichever stage produced it (one place, not one per stage).
void publish_estimate(Workspace& ws, nlohmann::json& out, const std::optional<Eigen::VectorXd>& theta_std) {
  const Model& model = ws.model();
  const Eigen::VectorXd& theta = *ws.theta;
  out["theta"] = vector_json(theta);
  if (theta_std) out["theta_std"] = vector_json(*theta_std);
  // A model without an impulse response (impulse_length() == 0: the static maps of ch. 6)
  // publishes none, and Pipeline::run refuses a truth for it.
  if (model.impulse_length() > 0)
    out["g"] = columns_json(model.impulse_response(theta, ws.data(), model.impulse_length()), ws.data());
  publish_hyperparameters(ws, out);
  if (ws.truth && model.impulse_length() > 0) {
    // Impulse-response fit, thesis eq. (3.27): 100 (1 − ‖g − ĝ‖ / ‖g‖), per input.
    const Eigen::MatrixXd& g = *ws.truth;
    if (g.cols() != ws.data().inputs())
      throw DataError(fmt::format("the true impulse response has {} column(s) but the data have {} input(s)", g.cols(),
                                  ws.data().inputs()));
    const Eigen::MatrixXd ghat = model.impulse_response(theta, ws.data(), g.rows());
    Eigen::VectorXd fit(g.cols());
    for (Eigen::Index i = 0; i < g.cols(); ++i) fit(i) = impulse_fit(g.col(i), ghat.col(i));
    out["fit"] = fit.size() == 1 ? nlohmann::json(fit(0)) : vector_json(fit);
  }
  model.report(theta, ws.data(), out);
}

// x_normalised × factor in the user's units (factor = ∏ parts), refused — not rounded to 0
// or ∞ — when the product leaves the range of a double (1e-602 for the noise variance of
// data at 1e-300, say): no JSON number can carry it.
double to_user_units(double x, std::initializer_list<double> parts, const std::string& what) {
  double y = x, log10_y = std::log10(std::abs(x));
  for (const double p : parts) {
    y *= p;
    log10_y += std::log10(p);
  }
  // Only a number the conversion pushes out of range is refused: the stages see signals
  // of RMS about 1, so a value below 1e-250 there (a coefficient an estimator drove to 0,
  // e.g. EM with λ → 0) is 0 for every purpose and converts as it is, to 0 if need be.
  if ((std::abs(x) > 1e-250 && (y == 0.0 || !std::isnormal(y))) || !std::isfinite(y))
    throw NumericalError(fmt::format("{} would be about 1e{:.0f} in the units of the data, beyond the range of a "
                                     "double: rescale the input or the output",
                                     what, log10_y));
  return y;
}

// Score the estimate on held-out rows [from, N) of `record` (predicting and simulating
// over the whole record, so that the held-out rows have their true past). `estimate` is
// the channel in the user's units: a model whose regressors depend on η predicts with
// its rows at η̂ and the prior mean, Φ(η̂)θ̂ + Ψβ(η̂) (Model::regression_at: such a model
// has no output feedback, so that is its simulation too).
nlohmann::json validate(const Model& model, const Eigen::VectorXd& theta, const Dataset& record, Eigen::Index from,
                        Eigen::Index output, Workspace& estimate) {
  const Eigen::Index rows = record.samples() - from;
  Eigen::VectorXd y = record.y.col(output).tail(rows);
  Eigen::VectorXd pred, sim;
  if (model.regressors_depend_on_hyperparameters() && estimate.eta) {
    const Regression reg = model.regression_at(record, output, *estimate.eta);
    // The rows' outputs, as the model sees them (y_k/s_k with Model::output_scales): the
    // scores are ratios, the same in either unit.
    y = reg.y.tail(rows);
    pred = (reg.phi * theta).tail(rows);
    const Prior& prior = estimate.prior();
    if (reg.psi.cols() > 0 && prior.mean_dim() == reg.psi.cols()) {
      Eigen::VectorXd beta;
      prior.mean(*estimate.eta, beta, nullptr);
      pred += (reg.psi * beta).tail(rows);
    }
    sim = pred;
  } else {
    pred = model.predict(theta, record, output).tail(rows);
    sim = model.simulate(theta, record, output).tail(rows);
  }
  try {
    return {{"rows", rows},
            {"source", record.source},
            {"cod", cod(y, pred)},  // eq. (5.40), one-step-ahead
            {"prediction_fit", nrmse_fit(y, pred)},
            {"simulation_fit", nrmse_fit(y, sim)}};
  } catch (const DataError& e) {
    // Name the record and the rows the scores are computed on.
    throw DataError(fmt::format("{} (over the {} validation row{} {}of output '{}')", e.message(), rows,
                                rows == 1 ? "" : "s",
                                from > 0 ? fmt::format("{}..{} ", from + 1, record.samples()) : std::string(),
                                record.output_names[static_cast<std::size_t>(output)]),
                    record.source);
  }
}

// The truth of output k (RunOptions::truth): length × nu is output 1's, length × nu·ny has
// one block of nu columns per output. Checked by Pipeline::run.
std::optional<Eigen::MatrixXd> truth_of(const Eigen::MatrixXd& truth, const Dataset& data, Eigen::Index k) {
  const Eigen::Index nu = data.inputs(), ny = data.outputs();
  if (truth.size() == 0) return std::nullopt;
  if (ny > 1 && truth.cols() == nu * ny) return Eigen::MatrixXd(truth.middleCols(k * nu, nu));
  if (k == 0 && truth.cols() == nu) return truth;
  return std::nullopt;
}

// A non-finite truth (an API caller's array; the CSV readers refuse one) is the data's fault,
// said as such, not "identically zero" or a non-finite fit.
void check_truth_values(const RunOptions& options, const std::string& source) {
  const auto finite = [&](const Eigen::MatrixXd& g, const std::string& which) {
    for (Eigen::Index j = 0; j < g.cols(); ++j)
      for (Eigen::Index i = 0; i < g.rows(); ++i)
        if (!std::isfinite(g(i, j)))
          throw DataError(fmt::format("the true impulse response{} has a non-finite value ({}) at lag {}, column {}",
                                      which, g(i, j), i + 1, j + 1),
                          source);
  };
  finite(options.truth, "");
  for (const auto& t : options.truths) finite(t.g, fmt::format(" from sample {}", t.from));
}

void check_truth(const Model& model, const RunOptions& options, const Dataset& data) {
  if (options.truth.size() == 0 && options.truths.empty()) return;
  if (model.impulse_length() == 0)
    throw DataError("a true impulse response was given, but this model has no impulse response (a static map)",
                    data.source);
  check_truth_values(options, data.source);
  const Eigen::Index nu = data.inputs(), ny = data.outputs(), cols = options.truth.cols();
  if (options.truth.size() > 0 && cols != nu && cols != nu * ny)
    throw DataError(fmt::format("the true impulse response has {} column(s): give {} (the first output's){}", cols, nu,
                                ny > 1 ? fmt::format(" or {} ({} per output, output by output)", nu * ny, nu) : ""),
                    data.source);
}

std::uint64_t channel_seed(std::uint64_t seed, Eigen::Index channel) {
  if (channel == 0) return seed;
  std::uint64_t z = seed + 0x9e3779b97f4a7c15ULL * static_cast<std::uint64_t>(channel);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

void subtract_means(Dataset& d, const Eigen::RowVectorXd& u_mean, const Eigen::RowVectorXd& y_mean) {
  d.u.rowwise() -= u_mean;
  d.y.rowwise() -= y_mean;
}

// RMS of a column without overflow or underflow (the blue norm scales as it sums).
double rms(const Eigen::Ref<const Eigen::VectorXd>& x) {
  if (x.size() == 0) return 0.0;
  return x.blueNorm() / std::sqrt(static_cast<double>(x.size()));
}

// The normalisation of output channel k: each input and the output to unit RMS when the
// model converts θ for such scales, else one common scale (the output's), else none. A
// signal that is identically zero keeps the scale 1. Each block of the prior must get a
// single θ factor, or its scale hyperparameters could not be converted.
Workspace::Scaling choose_scaling(const Model& model, const Dataset& data, Eigen::Index k) {
  // The power of two nearest the RMS: dividing by it is exact in floating point, so the
  // record seen by the stages is the user's to the last bit (only the exponents move),
  // records that differ by a power of two normalise identically, and a value in the
  // user's units (fixed's λ and σ²) converts back and forth without rounding.
  const auto usable = [](double s) {
    if (!std::isfinite(s) || !(s > 0)) return 1.0;
    int e = 0;
    const double m = std::frexp(s, &e);  // s = m·2^e, m in [0.5, 1)
    return std::ldexp(1.0, m < std::sqrt(0.5) ? e - 1 : e);
  };
  Workspace::Scaling sc;
  sc.output = usable(rms(data.y.col(k)));
  sc.inputs.resize(data.inputs());
  for (Eigen::Index i = 0; i < data.inputs(); ++i) sc.inputs(i) = usable(rms(data.u.col(i)));
  const Prior prior = model.prior(data);
  const auto consistent = [&](const Eigen::VectorXd& f) {
    if (f.size() != model.dim(data) || !f.allFinite() || (f.array() <= 0).any()) return false;
    for (const auto& b : prior.blocks())
      for (Eigen::Index i = 0; i < b.size; ++i)
        if (std::abs(f(b.offset + i) - f(b.offset)) > 1e-12 * f(b.offset)) return false;
    // Blocks that share hyperparameters (one group) need the same factor too.
    for (const auto& b : prior.blocks())
      for (const auto& c : prior.blocks())
        if (b.group == c.group && b.size > 0 && c.size > 0 &&
            std::abs(f(b.offset) - f(c.offset)) > 1e-12 * f(b.offset))
          return false;
    return true;
  };
  Eigen::VectorXd f;
  const bool converts = model.theta_scale(data, sc.inputs, sc.output, f);
  if (converts && f.size() > 0 && (!f.allFinite() || (f.array() == 0).any())) {
    // θ in the user's units would need a factor like 1e320: no double can hold the estimate.
    Eigen::Index i = 0;
    for (; i < data.inputs(); ++i)
      if (!std::isnormal(sc.output / sc.inputs(i))) break;
    throw NumericalError(fmt::format("the estimate would be about 1e{:.0f} times the normalised one in the units of "
                                     "the data (output scale / input scale), beyond the range of a double: rescale "
                                     "the input or the output",
                                     std::log10(sc.output) - std::log10(sc.inputs(std::min(i, data.inputs() - 1)))));
  }
  if (converts && consistent(f)) {
    sc.theta = f;
    return sc;
  }
  sc.inputs.setConstant(sc.output);
  if (model.theta_scale(data, sc.inputs, sc.output, f) && consistent(f)) {
    sc.theta = f;
    return sc;
  }
  return {};
}

// The record in the stages' units: each input column and output column k divided by its
// scale (powers of two: exact).
void normalise(Dataset& d, const Workspace::Scaling& scaling, Eigen::Index k) {
  if (scaling.theta.size() == 0) return;
  for (Eigen::Index i = 0; i < d.inputs(); ++i) d.u.col(i) /= scaling.inputs(i);
  d.y.col(k) /= scaling.output;
}

// An impulse response in the stages' units: column i of g has the units of y / u_i, so it
// is divided by output/inputs(i).
Eigen::MatrixXd truth_in_stage_units(Eigen::MatrixXd g, const Workspace::Scaling& scaling) {
  if (scaling.theta.size() > 0 && g.cols() == scaling.inputs.size())
    for (Eigen::Index i = 0; i < g.cols(); ++i) g.col(i) *= scaling.inputs(i) / scaling.output;
  return g;
}

// The rows −2 log p(Y) was computed on: a stage's `evidence_rows` where it says (online:
// a window's rows), else `fallback` (the record's statistics).
double evidence_rows(const nlohmann::json& channel, double fallback) {
  const auto it = channel.find("evidence_rows");
  return it != channel.end() && it->is_number() ? it->get<double>() : fallback;
}

// The stages' estimate in the user's units (docs/algorithms.md, "Scale invariance"): θ and
// its covariance by the model's factors, η by each hyperparameter's, σ² by the output
// scale², and −2 log p(Y) of `rows` rows by 2 n log b (Y = b·Y' has density
// p'(Y')/b^n). Without a scaling everything is copied. Used by the batch channels and by
// streams.
void to_user_estimate(Workspace& ws, const Workspace::Scaling& scaling, Workspace& out, nlohmann::json& channel,
                      std::optional<Eigen::VectorXd>& theta_std, std::optional<double> rows) {
  if (scaling.theta.size() == 0) {
    out.theta = ws.theta;
    out.covariance = ws.covariance;
    if (ws.covariance) theta_std = ws.covariance->diagonal().cwiseMax(0.0).cwiseSqrt();
    out.eta = ws.eta;
    out.sigma2 = ws.sigma2;
    return;
  }
  const Eigen::VectorXd& f = scaling.theta;
  if (ws.theta) {
    Eigen::VectorXd theta(ws.theta->size());
    for (Eigen::Index i = 0; i < theta.size(); ++i)
      theta(i) = to_user_units((*ws.theta)(i), {f(i)}, fmt::format("theta[{}]", i));
    out.theta = theta;
  }
  if (ws.covariance) {
    // Standard deviations scale by f (not f², which could leave the range of a double).
    Eigen::VectorXd sd = ws.covariance->diagonal().cwiseMax(0.0).cwiseSqrt();
    for (Eigen::Index i = 0; i < sd.size(); ++i) sd(i) = to_user_units(sd(i), {f(i)}, fmt::format("theta_std[{}]", i));
    theta_std = sd;
    out.covariance = f.asDiagonal() * *ws.covariance * f.asDiagonal();
  }
  if (ws.eta) {
    const auto hypers = ws.prior().hyperparameters();
    Eigen::VectorXd eta = *ws.eta;
    for (Eigen::Index j = 0; j < eta.size(); ++j)
      eta(j) = to_user_units(eta(j), {ws.hyper_theta_factor(j), ws.hyper_theta_factor(j)},
                             fmt::format("the hyperparameter '{}'", hypers[static_cast<std::size_t>(j)].name));
    out.eta = eta;
  }
  if (ws.sigma2) out.sigma2 = to_user_units(*ws.sigma2, {scaling.output, scaling.output}, "sigma2");
  if (rows && channel.contains("evidence") && channel["evidence"].is_number())
    channel["evidence"] = channel["evidence"].get<double>() + 2.0 * *rows * std::log(scaling.output);
  ws.diagnostics["scaling"] = {
      {"inputs", std::vector<double>(scaling.inputs.data(), scaling.inputs.data() + scaling.inputs.size())},
      {"output", scaling.output}};
}

// A record too short for the model, said in terms of what the user chose (--split).
void check_estimation_rows(const Model& model, const Dataset& data, Eigen::Index from, Eigen::Index record,
                           bool detrended) {
  const char* after = detrended ? " (after --detrend: it is constant)" : "";
  if (from > 0 && data.samples() < model.min_samples(data))
    throw DataError(fmt::format("the model needs at least {} estimation rows; --split leaves {} of the record's {} "
                                "rows (choose a larger fraction)",
                                model.min_samples(data), data.samples(), record),
                    data.source);
  for (Eigen::Index i = 0; i < data.inputs(); ++i)
    if (data.u.col(i).cwiseAbs().maxCoeff() == 0.0)
      throw DataError(fmt::format("input '{}' is zero in every estimation row{}: the data carry no information about "
                                  "the system",
                                  data.input_names[static_cast<std::size_t>(i)], after),
                      data.source);
  for (Eigen::Index i = 0; i < data.outputs(); ++i)
    if (data.y.col(i).cwiseAbs().maxCoeff() == 0.0)
      throw DataError(fmt::format("output '{}' is zero in every estimation row{}: there is nothing to identify",
                                  data.output_names[static_cast<std::size_t>(i)], after),
                      data.source);
}

// Output k of a shared-output workspace (θ stacks θ_1..θ_m, one covariance) as a channel
// published like a batch channel: run_shared and shared-output streams.
nlohmann::json shared_output_channel(const std::shared_ptr<const Model>& model, const Workspace& ws, Workspace& out,
                                     Eigen::Index k, const RunOptions& options) {
  const Dataset& data = out.data();
  const Eigen::Index m = data.outputs(), c = model->dim(data);
  // A model that stacks its outputs has one θ for all of them (API 9); one that shares
  // them stacks θ_1..θ_m.
  const bool one_theta = model->stacks_outputs(data);
  if (ws.theta && ws.theta->size() != (one_theta ? c : c * m))
    throw std::logic_error(fmt::format("bayesid::Pipeline: a stage left θ of size {} for {} outputs of dimension {} "
                                       "({})",
                                       ws.theta->size(), m, c,
                                       one_theta ? "a model that stacks its outputs has one θ for all of them"
                                                 : "a model that shares its outputs stacks θ_1..θ_m"));
  out.set_model(model);
  out.eta = ws.eta;
  out.sigma2 = ws.sigma2;
  if (const auto truth = truth_of(options.truth, data, k)) out.truth = *truth;
  nlohmann::json channel = ws.result;
  channel.erase("evidence");  // the joint evidence of all outputs: at the top level
  if (ws.theta) {
    out.theta = one_theta ? *ws.theta : Eigen::VectorXd(ws.theta->segment(k * c, c));
    std::optional<Eigen::VectorXd> theta_std;
    if (ws.covariance && ws.covariance->cols() == c && ws.covariance->rows() == c) {
      out.covariance = *ws.covariance;
    } else if (ws.covariance && !one_theta && ws.covariance->cols() == c && ws.covariance->rows() == c * m) {
      out.covariance = Eigen::MatrixXd(ws.covariance->middleRows(k * c, c));  // output k's own (API 11)
    } else if (ws.covariance) {
      throw std::logic_error(fmt::format("bayesid::Pipeline: a stage left a {} × {} covariance for {} outputs of "
                                         "dimension {} (c × c, or m·c × c per output)",
                                         ws.covariance->rows(), ws.covariance->cols(), m, c));
    }
    if (out.covariance) theta_std = out.covariance->diagonal().cwiseMax(0.0).cwiseSqrt();
    publish_estimate(out, channel, theta_std);
  } else {
    publish_hyperparameters(out, channel);
  }
  channel["output"] = data.output_names[static_cast<std::size_t>(k)];
  return channel;
}

// Every output of a shared-output workspace into `result` (run_shared and shared-output
// streams): one channel per output (`extra` adds to it, e.g. validation), the joint
// evidence, timing and diagnostics at the top level.
void publish_shared(const std::shared_ptr<const Model>& model, Workspace& ws, const Dataset& data,
                    const RunOptions& options, std::chrono::steady_clock::time_point start, nlohmann::json& result,
                    const std::function<void(Eigen::Index, Workspace&, nlohmann::json&)>& extra = {}) {
  nlohmann::json outputs = nlohmann::json::array();
  for (Eigen::Index k = 0; k < data.outputs(); ++k) {
    Workspace out(data, k, options.seed);
    nlohmann::json channel = shared_output_channel(model, ws, out, k, options);
    if (extra) extra(k, out, channel);
    check_finite(channel, "");
    outputs.push_back(std::move(channel));
  }
  ws.add_time("total", seconds_since(start));
  result["shared_outputs"] = true;
  if (model->stacks_outputs(data)) result["stacked_outputs"] = true;  // one θ for every output
  if (ws.result.contains("evidence")) result["evidence"] = ws.result["evidence"];
  result["outputs"] = std::move(outputs);
  result["timing"] = ws.timing;
  result["diagnostics"] = ws.diagnostics;
}

// The chain over one workspace: the model sets itself, each stage runs, each timed.
void run_chain(const std::vector<Pipeline::Element>& elements, Workspace& ws) {
  for (const auto& e : elements) {
    const auto stage_start = std::chrono::steady_clock::now();
    if (e.model)
      ws.set_model(e.model);
    else
      e.stage->run(ws);
    ws.add_time("stage." + e.config->name(), seconds_since(stage_start));
  }
}

}  // namespace

Dataset Pipeline::shape(const std::vector<std::string>& inputs, const std::vector<std::string>& outputs) {
  Dataset d;
  d.source = "<shape>";
  d.input_names = inputs;
  d.output_names = outputs;
  d.u.resize(0, static_cast<Eigen::Index>(inputs.size()));
  d.y.resize(0, static_cast<Eigen::Index>(outputs.size()));
  return d;
}

Pipeline Pipeline::build(std::string_view spec_text, Registry& registry) {
  return build(spec_text, registry, shape());
}

Pipeline Pipeline::build(std::string_view spec_text, const std::shared_ptr<Registry>& registry) {
  return build(spec_text, registry, shape());
}

Pipeline Pipeline::build(std::string_view spec_text, const std::shared_ptr<Registry>& registry,
                         const Dataset& shape) {
  if (!registry) throw UsageError("Pipeline::build: the registry is null (make_registry gives one)");
  Pipeline pipeline = build(spec_text, *registry, shape);
  pipeline.registry_ = registry;
  return pipeline;
}

Pipeline Pipeline::build(std::string_view spec_text, Registry& registry, const Dataset& shape) {
  auto spec = std::make_shared<const std::string>(spec_text);
  const ast::Pipeline parsed = ast::parse_pipeline(*spec);
  Pipeline pipeline;
  // capability → the element that provided it (for the structure rules' messages)
  std::map<std::string, std::string> provided;
  const ast::Call* model_call = nullptr;
  for (const auto& call : parsed.elements) {
    Element element;
    element.config = registry.bind(call, {Kind::model, Kind::stage}, spec);
    const Schema& schema = *element.config->schema;
    const auto fail = [&](const std::string& message) {
      throw SpecError(message, *spec, call.position, call.name.size());
    };
    const auto needs = [&](const std::string& c) {
      return std::find(schema.needs.begin(), schema.needs.end(), c) != schema.needs.end();
    };
    if (schema.kind == Kind::model && model_call)
      fail(fmt::format("a pipeline has one model: '{}' would be a second one after '{}' (run one pipeline per "
                       "model to compare them)",
                       schema.name, model_call->name));
    for (const auto& need : schema.needs)
      if (!provided.count(need))
        fail(fmt::format("'{}' needs {} before it{}", schema.name, need == "model" ? "a model" : need,
                         need_hint(registry, need)));
    if (schema.kind != Kind::model && !model_call)
      fail(fmt::format("a pipeline starts with its model, e.g. 'fir(n=50) | {}'", schema.name));
    // Nothing replaces what an earlier stage provided unless it refines it (needs it).
    for (const auto& p : schema.provides)
      if (provided.count(p) && !needs(p))
        fail(fmt::format("'{}' would replace the {} of '{}' before it: a pipeline {} (drop one of them)", schema.name,
                         p, provided[p],
                         p == "estimate" ? "ends with one estimate; nothing may follow it but stages that use it"
                                         : fmt::format("has one source of {}", p)));
    if (std::find(schema.provides.begin(), schema.provides.end(), "estimate") != schema.provides.end() &&
        provided.count("hyperparameters") && !needs("hyperparameters"))
      fail(fmt::format("'{}' does not use the hyperparameters set by '{}' before it, so its estimate would be "
                       "reported with hyperparameters it ignored (drop '{}', or estimate with a stage that uses "
                       "them, e.g. 'eb')",
                       schema.name, provided["hyperparameters"], provided["hyperparameters"]));
    // An output-error model (oe) is nonlinear in θ and has no prior: the linear-regression
    // stages (ml, fixed, eb, ls, ...) cannot estimate it; only stages that need the
    // capability "output_error" (pem) may provide its estimate or hyperparameters.
    if (model_call && provided.count("output_error") && !needs("output_error") &&
        std::any_of(schema.provides.begin(), schema.provides.end(),
                    [](const std::string& p) { return p == "estimate" || p == "hyperparameters"; })) {
      std::vector<std::string> fitting;
      for (const auto* e : registry.entries())
        if (std::find(e->schema.needs.begin(), e->schema.needs.end(), "output_error") != e->schema.needs.end())
          fitting.push_back(e->schema.name);
      fail(fmt::format("'{}' works on linear-regression models (Y = Φθ + E with a prior); '{}' is an output-error "
                       "model, nonlinear in θ{}",
                       schema.name, model_call->name,
                       fitting.empty() ? std::string()
                                       : fmt::format(": estimate it with {}", text::quoted_list(fitting, " or "))));
    }
    if (schema.kind == Kind::model) {
      element.model = registry.create<Model>(*element.config);
      provided["model"] = schema.name;
      model_call = &call;
    } else {
      element.stage = registry.create<Stage>(*element.config);
    }
    for (const auto& p : schema.provides) provided[p] = schema.name;
    pipeline.elements_.push_back(std::move(element));
  }
  if (pipeline.elements_.size() == 1 && model_call)
    throw SpecError(fmt::format("a model alone estimates nothing: follow it with stages, e.g. '{} | ls' or "
                                "'{} | ml | eb'",
                                pipeline.elements_[0].config->canonical(), model_call->name),
                    *spec, model_call->position, model_call->name.size());
  // The stages' own checks that need no data (fixed: names and ranges of the hyperparameters).
  for (const auto& e : pipeline.elements_)
    if (e.stage) e.stage->check(*pipeline.elements_.front().model, shape);
  return pipeline;
}

std::string Pipeline::canonical() const {
  std::vector<std::string> parts;
  for (const auto& e : elements_) parts.push_back(e.config->canonical());
  return text::join(parts, " | ");
}

std::string Pipeline::explain() const {
  std::string out = canonical() + "\n";
  std::size_t index = 0;
  for (const auto& e : elements_) {
    const Config& c = *e.config;
    out += fmt::format("{}. {} {} — {}\n", ++index, to_string(c.kind()), c.name(), c.schema->summary);
    for (const auto& [name, value] : c.params)
      out += fmt::format("     {} = {}{}\n", name, value.canonical(), value.where.from_default ? "  (default)" : "");
    for (const auto& [name, value] : c.extras) out += fmt::format("     {} = {}\n", name, value.canonical());
  }
  return out;
}

Result Pipeline::run(const Dataset& record, const RunOptions& options) const {
  return Result::from_json(run_document(record, options));
}

nlohmann::json Pipeline::run_document(const Dataset& record, const RunOptions& options) const {
  if (elements_.empty() || !elements_.front().model)
    throw std::logic_error("bayesid::Pipeline::run: an empty pipeline (build one with Pipeline::build)");
  // A record built in memory gets the readers' checks too: shapes, names, finite cells.
  Dataset input = record;
  input.name_columns();
  input.validate();
  if (input.samples() == 0) throw DataError("the record has no samples", input.source);
  const auto start = std::chrono::steady_clock::now();
  const Eigen::Index from = options.validate_from;
  if (from < 0 || from >= input.samples())
    throw DataError(fmt::format("the validation split at row {} leaves no rows to {} (the record has {})", from,
                                from < 0 ? "estimate from" : "validate", input.samples()),
                    input.source);
  if (options.validation && (options.validation->inputs() != input.inputs() ||
                             options.validation->outputs() != input.outputs()))
    throw DataError("the validation record has other inputs/outputs than the estimation record",
                    options.validation->source);
  std::optional<Dataset> separate = options.validation;
  if (separate) {
    separate->name_columns();
    separate->validate();
  }
  nlohmann::json result;
  result["bayesid"] = {{"version", version()}};
  result["spec"] = canonical();
  result["seed"] = options.seed;
  result["data"] = {{"source", input.source},
                    {"samples", input.samples()},
                    {"inputs", input.input_names},
                    {"outputs", input.output_names}};
  // The record the chain sees (the estimation rows), and the records scored afterwards.
  Dataset& full = input;
  if (options.detrend) {
    const Eigen::Index rows = from > 0 ? from : full.samples();
    const Eigen::RowVectorXd u_mean = full.u.topRows(rows).colwise().mean();
    const Eigen::RowVectorXd y_mean = full.y.topRows(rows).colwise().mean();
    subtract_means(full, u_mean, y_mean);
    if (separate) subtract_means(*separate, u_mean, y_mean);
    result["data"]["detrend"] = {{"u_mean", std::vector<double>(u_mean.data(), u_mean.data() + u_mean.size())},
                                 {"y_mean", std::vector<double>(y_mean.data(), y_mean.data() + y_mean.size())}};
  }
  const Dataset data = from > 0 ? full.slice(0, from) : full;
  if (from > 0) result["data"]["estimation_rows"] = from;
  const std::shared_ptr<const Model>& model = elements_.front().model;
  check_estimation_rows(*model, data, from, full.samples(), options.detrend);
  check_truth(*model, options, data);
  if (data.outputs() > 1 && (model->shares_outputs(data) || model->stacks_outputs(data)))
    return run_shared(data, full, from, separate, options, std::move(result), start);
  nlohmann::json outputs = nlohmann::json::array();
  for (Eigen::Index k = 0; k < data.outputs(); ++k) {
    const auto channel_start = std::chrono::steady_clock::now();
    // The stages see the record in normalised units (docs/algorithms.md, "Scale invariance").
    const Workspace::Scaling scaling = choose_scaling(*model, data, k);
    Dataset normalised = data;
    const bool scaled = scaling.theta.size() > 0;
    normalise(normalised, scaling, k);
    // Each output channel draws its own random numbers: channel 0 keeps the run's seed
    // (single-output results are unchanged), channel k > 0 gets a splitmix64 step of
    // seed + k, so that no two channels share a stream.
    Workspace ws(normalised, k, channel_seed(options.seed, k));
    ws.scaling = scaling;
    // The truths in the stages' units (pem(select=oracle), confidence's coverage and the
    // online stage's fits compare against them): column i of g has the units of y / u_i,
    // so it is divided by output/inputs(i).
    const std::optional<Eigen::MatrixXd> truth = truth_of(options.truth, data, k);
    if (truth) ws.truth = truth_in_stage_units(*truth, scaling);
    // A time-varying truth (read_timed_truth: one input, one output's) is output 1's.
    if (k == 0)
      for (const auto& t : options.truths) ws.truths.push_back({t.from, truth_in_stage_units(t.g, scaling)});
    run_chain(elements_, ws);
    // Back to the user's units: θ, its covariance, η, σ², the evidence.
    Workspace out(data, k, channel_seed(options.seed, k));
    out.set_model(model);
    if (truth) out.truth = *truth;
    if (k == 0 && !options.truths.empty()) {
      out.truths = options.truths;
      if (const Eigen::MatrixXd* g = out.truth_at(data.samples())) out.truth = *g;
    }
    nlohmann::json channel = ws.result;
    std::optional<Eigen::VectorXd> theta_std;
    // (the statistics' row count only when there is an evidence to convert: a stage such
    // as pem never builds them)
    const bool has_evidence = scaled && channel.contains("evidence") && channel["evidence"].is_number();
    to_user_estimate(ws, scaling, out, channel, theta_std,
                     has_evidence ? std::optional<double>(evidence_rows(channel, ws.stats().n)) : std::nullopt);
    if (out.theta) {
      publish_estimate(out, channel, theta_std);
      if (from > 0) channel["validation"] = validate(*model, *out.theta, full, from, k, out);
      else if (separate) channel["validation"] = validate(*model, *out.theta, *separate, 0, k, out);
    } else {
      publish_hyperparameters(out, channel);
    }
    ws.add_time("total", seconds_since(channel_start));
    channel["timing"] = ws.timing;
    channel["diagnostics"] = ws.diagnostics;
    check_finite(channel, "");
    if (data.outputs() > 1) channel["output"] = data.output_names[static_cast<std::size_t>(k)];
    outputs.push_back(std::move(channel));
  }
  if (outputs.size() == 1) {
    for (auto& [key, value] : outputs[0].items()) result[key] = value;
  } else {
    result["outputs"] = std::move(outputs);
    result["timing"] = {{"total", seconds_since(start)}};
  }
  return result;
}

// Every output at once (Model::shares_outputs, thesis eq. 6.25–6.29): one workspace over
// the statistics of all outputs, so ml tunes the joint evidence from one c×c factor per
// evaluation and eb gives θ̂_1..θ̂_m from it; then each output is published like a channel.
// The same for a model that stacks its outputs (API 9; one θ, the stacked rows' statistics):
// each output's channel has that θ and its own predictions.
// The record is not scale-normalised (one scale per output would give each output another
// prior, which is no longer one shared prior).
nlohmann::json Pipeline::run_shared(const Dataset& data, const Dataset& full, Eigen::Index from,
                                    const std::optional<Dataset>& separate, const RunOptions& options,
                                    nlohmann::json result, std::chrono::steady_clock::time_point start) const {
  const std::shared_ptr<const Model>& model = elements_.front().model;
  Workspace ws(data, Model::all_outputs, options.seed);
  run_chain(elements_, ws);
  publish_shared(model, ws, data, options, start, result, [&](Eigen::Index k, Workspace& out, nlohmann::json& channel) {
    if (!out.theta) return;
    if (from > 0) channel["validation"] = validate(*model, *out.theta, full, from, k, out);
    else if (separate) channel["validation"] = validate(*model, *out.theta, *separate, 0, k, out);
  });
  check_finite(result, "");
  return result;
}

// ------------------------------------------------------------------ streams

namespace {

// One channel of a stream: every output at once (a model that shares_outputs: one
// workspace, `output` = Model::all_outputs) or output k alone (its own units, seed and
// workspace over that output's column, as the batch channels).
struct StreamChannel {
  Eigen::Index output = 0;
  Dataset head;  // the rows the workspace is over: none, or the first `warmup` (normalised)
  std::unique_ptr<Workspace> ws;
  std::unique_ptr<StageStream> stream;
  Workspace::Scaling scaling;
};

}  // namespace

struct PipelineStream::State {
  Dataset shape;
  RunOptions options;
  std::shared_ptr<const Model> model;
  // The batch stages between the model and the streaming stage (`rff | ml(samples=1000) |
  // rls`): run once on the first `warmup` samples, before the streaming stage starts.
  std::vector<Pipeline::Element> before;
  std::shared_ptr<const Stage> last;
  std::string spec;
  std::string stage_name;
  bool shared = false;
  std::vector<StreamChannel> channels;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  bool finished = false;
  // The stream's units (docs/algorithms.md, "Scale invariance") are chosen from its first
  // `warmup` samples (the model's minimum, or what the batch stages before the streaming
  // one see), which are held back until then; every row the stage sees after is divided
  // by them.
  Eigen::Index warmup = 1;
  bool started = false;
  Dataset pending;

  [[nodiscard]] Dataset channel_rows(const Dataset& rows, const StreamChannel& ch) const {
    if (shared || shape.outputs() == 1) return rows;
    return rows.output(ch.output);
  }
  [[nodiscard]] Eigen::Index workspace_output() const { return shared ? Model::all_outputs : 0; }
  [[nodiscard]] std::uint64_t seed(const StreamChannel& ch) const {
    return shared ? options.seed : channel_seed(options.seed, ch.output);
  }
  void throw_not_streaming() const {
    throw SpecError(fmt::format("stage '{}' does not stream (use a streaming stage such as 'online' or 'rls')",
                                stage_name),
                    spec, spec.find(stage_name), stage_name.size());
  }
  // A workspace and, without batch stages, the stream: at construction, so that a stage's
  // own refusals come before any data.
  void open(StreamChannel& ch) {
    ch.ws = std::make_unique<Workspace>(ch.head, workspace_output(), seed(ch));
    ch.ws->set_model(model);
    if (before.empty()) {
      ch.stream = last->stream(*ch.ws);
      if (!ch.stream) throw_not_streaming();
    }
  }
  // The true impulse response of channel ch: the whole truth for a single output (its
  // columns are checked where it is used), else output k's columns (truth_of).
  [[nodiscard]] std::optional<Eigen::MatrixXd> truth(const StreamChannel& ch) const {
    if (options.truth.size() == 0 || shared) return std::nullopt;
    if (shape.outputs() == 1) return options.truth;
    return truth_of(options.truth, shape, ch.output);
  }
  // Channel ch's units in its workspace, and its truths in them.
  void set_units(StreamChannel& ch) const {
    Workspace& ws = *ch.ws;
    ws.scaling = ch.scaling;
    if (const auto g = truth(ch)) ws.truth = truth_in_stage_units(*g, ch.scaling);
    ws.truths.clear();
    if (ch.output == 0 && !shared)  // a time-varying truth (one input, one output's) is output 1's
      for (const auto& t : options.truths) ws.truths.push_back({t.from, truth_in_stage_units(t.g, ch.scaling)});
  }
  std::vector<nlohmann::json> push_channel(StreamChannel& ch, const Dataset& rows) {
    Dataset own = channel_rows(rows, ch);
    normalise(own, ch.scaling, 0);
    std::vector<nlohmann::json> updates = ch.stream->push(*ch.ws, own);
    for (auto& u : updates) {
      check_finite(u, "update");
      if (channels.size() > 1) u["output"] = shape.output_names[static_cast<std::size_t>(ch.output)];
    }
    return updates;
  }
  std::vector<nlohmann::json> push_all(const Dataset& rows) {
    std::vector<nlohmann::json> updates;
    for (auto& ch : channels)
      for (auto& u : push_channel(ch, rows)) updates.push_back(std::move(u));
    return updates;
  }
  // The held-back rows: the units from them, the batch stages on them, then to the stage.
  std::vector<nlohmann::json> release() {
    const Dataset first = pending.slice(0, std::min(warmup, pending.samples()));
    for (auto& ch : channels) {
      Dataset own = channel_rows(first, ch);
      if (!shared) ch.scaling = choose_scaling(*model, own, 0);
      if (!before.empty()) {
        normalise(own, ch.scaling, 0);
        ch.head = std::move(own);
        open(ch);
      }
      set_units(ch);
      if (!before.empty()) {
        Workspace& ws = *ch.ws;
        for (const auto& e : before) {
          const auto stage_start = std::chrono::steady_clock::now();
          e.stage->run(ws);
          ws.add_time("stage." + e.config->name(), seconds_since(stage_start));
        }
        // Their evidence is of the first `warmup` samples, not of the stream (as
        // ml(samples=K) in a batch run; diagnostics keep what they report).
        ws.result.erase("evidence");
        ch.stream = last->stream(ws);
        if (!ch.stream) throw_not_streaming();
      }
    }
    started = true;
    Dataset rows = std::move(pending);
    pending = shape;
    return push_all(rows);
  }
  // Channel ch's result in the user's units (as Pipeline::run's channels).
  nlohmann::json publish(StreamChannel& ch, Eigen::Index samples) {
    Workspace& ws = *ch.ws;
    nlohmann::json channel = ws.result;
    const Dataset own = shared || shape.outputs() == 1 ? shape : shape.output(ch.output);
    Workspace out(own, workspace_output(), seed(ch));
    out.set_model(model);
    if (const auto g = truth(ch)) out.truth = *g;
    if (ch.output == 0 && !options.truths.empty()) {
      out.truths = options.truths;
      if (const Eigen::MatrixXd* g = out.truth_at(samples)) out.truth = *g;
    }
    // Back to the user's units (the stage gave its updates in them; the evidence converts
    // with the rows of the stage's final statistics, `evidence_rows`).
    std::optional<Eigen::VectorXd> sd;
    to_user_estimate(ws, ch.scaling, out, channel, sd, evidence_rows(channel, static_cast<double>(samples)));
    if (out.theta) publish_estimate(out, channel, sd);
    else publish_hyperparameters(out, channel);
    return channel;
  }
};

PipelineStream::PipelineStream(const Pipeline& pipeline, const Dataset& shape_in, const RunOptions& options) {
  const auto& el = pipeline.elements();
  const std::string canonical = pipeline.canonical();
  if (el.size() < 2 || !el.front().model || !el.back().stage)
    throw SpecError("a stream needs a model and a streaming stage, e.g. 'fir(n=80) | online(every=10)' or "
                    "'rff(d=200) | ml(samples=1000) | rls'",
                    canonical, 0, canonical.size());
  state_ = std::make_unique<State>();
  State& st = *state_;
  st.shape = shape_in.slice(0, 0);
  check_truth_values(options, shape_in.source);
  st.options = options;
  st.model = el.front().model;
  st.spec = canonical;
  st.last = el.back().stage;
  st.stage_name = el.back().config->name();
  st.before.assign(el.begin() + 1, el.end() - 1);
  const Dataset& shape = st.shape;
  st.shared = shape.outputs() > 1 && (st.model->shares_outputs(shape) || st.model->stacks_outputs(shape));
  st.warmup = std::max<Eigen::Index>(st.model->min_samples(shape), 1);
  // A batch stage before the streaming one sees the first K samples only, and says K: its
  // `samples` parameter (ml, vs); one that would see the whole record cannot run on a stream.
  for (const auto& e : st.before) {
    const std::string& name = e.config->name();
    if (!e.config->has("samples")) continue;
    const std::int64_t k = e.config->integer("samples");
    if (k <= 0)
      throw SpecError(fmt::format("in a stream '{}' runs once, on the first samples, before '{}' starts: say how many, "
                                  "e.g. {}(samples=1000)",
                                  name, st.stage_name, name),
                      canonical, canonical.find(name), name.size());
    st.warmup = std::max<Eigen::Index>(st.warmup, static_cast<Eigen::Index>(k));
  }
  if (st.shared) {
    st.channels.resize(1);
    st.channels[0].output = 0;
  } else {
    st.channels.resize(static_cast<std::size_t>(std::max<Eigen::Index>(shape.outputs(), 1)));
    for (std::size_t k = 0; k < st.channels.size(); ++k) st.channels[k].output = static_cast<Eigen::Index>(k);
  }
  st.pending = shape;
  for (auto& ch : st.channels) ch.head = st.channel_rows(shape, ch);
  if (st.before.empty())
    for (auto& ch : st.channels) st.open(ch);
}

PipelineStream::~PipelineStream() = default;

std::vector<nlohmann::json> PipelineStream::push(const Dataset& rows) {
  State& st = *state_;
  if (st.finished) throw UsageError("the stream is finished: push() after finish() (open a new stream)");
  if (rows.inputs() != st.shape.inputs() || rows.outputs() != st.shape.outputs())
    throw DataError("rows with other columns than the stream's", rows.source);
  if (!rows.u.allFinite() || !rows.y.allFinite())
    for (Eigen::Index t = 0; t < rows.samples(); ++t)
      if (!rows.u.row(t).allFinite() || !rows.y.row(t).allFinite())
        throw DataError(fmt::format("sample {} of the stream is not finite (NaN or Inf)", samples_ + t + 1), rows.source);
  samples_ += rows.samples();
  if (st.started) return st.push_all(rows);
  const Eigen::Index old = st.pending.samples();
  st.pending.u.conservativeResize(old + rows.samples(), Eigen::NoChange);
  st.pending.y.conservativeResize(old + rows.samples(), Eigen::NoChange);
  st.pending.u.bottomRows(rows.samples()) = rows.u;
  st.pending.y.bottomRows(rows.samples()) = rows.y;
  if (st.pending.samples() < st.warmup) return {};
  return st.release();
}

Result PipelineStream::finish() {
  State& st = *state_;
  if (st.finished) throw UsageError("the stream is finished already: finish() once (its result was returned then)");
  st.finished = true;
  std::vector<nlohmann::json> last;
  if (!st.started) {
    // Batch stages need their samples; a stage alone takes its units from what there is.
    if (!st.before.empty())
      throw DataError(fmt::format("the stream ended after {} sample{}; the stages before '{}' run on the first {}",
                                  samples_, samples_ == 1 ? "" : "s", st.stage_name, st.warmup),
                      st.shape.source);
    last = st.release();
  }
  for (auto& ch : st.channels)
    for (auto& u : ch.stream->finish(*ch.ws)) {
      if (st.channels.size() > 1) u["output"] = st.shape.output_names[static_cast<std::size_t>(ch.output)];
      last.push_back(std::move(u));
    }
  nlohmann::json result;
  result["bayesid"] = {{"version", version()}};
  result["spec"] = st.spec;
  result["seed"] = st.options.seed;
  result["data"] = {{"source", st.shape.source},
                    {"samples", samples_},
                    {"inputs", st.shape.input_names},
                    {"outputs", st.shape.output_names},
                    {"stream", true}};
  if (!last.empty()) result["final_updates"] = last;  // also in each channel's "updates"
  if (st.shared) {
    publish_shared(st.model, *st.channels[0].ws, st.shape, st.options, st.start, result);
  } else {
    nlohmann::json outputs = nlohmann::json::array();
    for (auto& ch : st.channels) {
      nlohmann::json channel = st.publish(ch, samples_);
      ch.ws->add_time("total", seconds_since(st.start));
      channel["timing"] = ch.ws->timing;
      channel["diagnostics"] = ch.ws->diagnostics;
      if (st.channels.size() > 1) channel["output"] = st.shape.output_names[static_cast<std::size_t>(ch.output)];
      check_finite(channel, "");
      outputs.push_back(std::move(channel));
    }
    if (outputs.size() == 1) {
      for (auto& [key, value] : outputs[0].items()) result[key] = value;
    } else {
      result["outputs"] = std::move(outputs);
      result["timing"] = {{"total", seconds_since(st.start)}};
    }
  }
  check_finite(result, "");
  return Result::from_json(std::move(result));
}

}  // namespace bayesid
