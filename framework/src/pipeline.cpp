#include "bayesid/pipeline.hpp"

#include <fmt/format.h>

#include <cmath>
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
void publish_estimate(Workspace& ws, nlohmann::json& out) {
  const Model& model = ws.model();
  const Eigen::VectorXd& theta = *ws.theta;
  out["theta"] = vector_json(theta);
  if (ws.covariance) out["theta_std"] = vector_json(ws.covariance->diagonal().cwiseMax(0.0).cwiseSqrt());
  out["g"] = columns_json(model.impulse_response(theta, ws.data(), model.impulse_length()), ws.data());
  publish_hyperparameters(ws, out);
  if (ws.truth) {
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

// Score the estimate on held-out rows [from, N) of `record` (predicting and simulating
// over the whole record, so that the held-out rows have their true past).
nlohmann::json validate(const Model& model, const Eigen::VectorXd& theta, const Dataset& record, Eigen::Index from,
                        Eigen::Index output) {
  const Eigen::Index rows = record.samples() - from;
  const Eigen::VectorXd y = record.y.col(output).tail(rows);
  const Eigen::VectorXd pred = model.predict(theta, record, output).tail(rows);
  const Eigen::VectorXd sim = model.simulate(theta, record, output).tail(rows);
  return {{"rows", rows},
          {"source", record.source},
          {"cod", cod(y, pred)},  // eq. (5.40), one-step-ahead
          {"prediction_fit", nrmse_fit(y, pred)},
          {"simulation_fit", nrmse_fit(y, sim)}};
}

void subtract_means(Dataset& d, const Eigen::RowVectorXd& u_mean, const Eigen::RowVectorXd& y_mean) {
  d.u.rowwise() -= u_mean;
  d.y.rowwise() -= y_mean;
}

}  // namespace

Pipeline Pipeline::build(std::string_view spec_text, Registry& registry) {
  auto spec = std::make_shared<const std::string>(spec_text);
  const ast::Pipeline parsed = ast::parse_pipeline(*spec);
  Pipeline pipeline;
  std::set<std::string> provided;
  for (const auto& call : parsed.elements) {
    Element element;
    element.config = registry.bind(call, {Kind::model, Kind::stage}, spec);
    const Schema& schema = *element.config->schema;
    for (const auto& need : schema.needs)
      if (!provided.count(need))
        throw SpecError(fmt::format("'{}' needs {} before it{}", schema.name,
                                    need == "model" ? "a model" : need, need_hint(registry, need)),
                        *spec, call.position, call.name.size());
    if (schema.kind == Kind::model) {
      element.model = registry.create<Model>(*element.config);
      provided.insert("model");
    } else {
      element.stage = registry.create<Stage>(*element.config);
    }
    for (const auto& p : schema.provides) provided.insert(p);
    pipeline.elements_.push_back(std::move(element));
  }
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

nlohmann::json Pipeline::run(const Dataset& input, const RunOptions& options) const {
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
  nlohmann::json result;
  result["bayesid"] = {{"version", version()}};
  result["spec"] = canonical();
  result["seed"] = options.seed;
  result["data"] = {{"source", input.source},
                    {"samples", input.samples()},
                    {"inputs", input.input_names},
                    {"outputs", input.output_names}};
  // The record the chain sees (the estimation rows), and the records scored afterwards.
  Dataset full = input;
  std::optional<Dataset> separate = options.validation;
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
  nlohmann::json outputs = nlohmann::json::array();
  for (Eigen::Index k = 0; k < data.outputs(); ++k) {
    const auto channel_start = std::chrono::steady_clock::now();
    Workspace ws(data, k, options.seed);
    if (k == 0 && options.truth.size() > 0) ws.truth = options.truth;
    for (const auto& e : elements_) {
      const auto stage_start = std::chrono::steady_clock::now();
      if (e.model)
        ws.set_model(e.model);
      else
        e.stage->run(ws);
      ws.add_time("stage." + e.config->name(), seconds_since(stage_start));
    }
    nlohmann::json channel = ws.result;
    if (ws.has_model() && ws.theta) {
      publish_estimate(ws, channel);
      if (from > 0) channel["validation"] = validate(ws.model(), *ws.theta, full, from, k);
      else if (separate) channel["validation"] = validate(ws.model(), *ws.theta, *separate, 0, k);
    } else if (ws.has_model()) {
      publish_hyperparameters(ws, channel);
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

}  // namespace bayesid
