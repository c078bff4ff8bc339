// bayesid — the typed result of a pipeline run (what Pipeline::run and PipelineStream::finish
// return). Its fields are read once from the run's result document, which to_json() gives
// back unchanged: the JSON that `bayesid fit` prints (docs/embedding.md lists the fields).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace bayesid {

/// One hyperparameter of the prior: its name (e.g. "lambda", "u1.beta") and value.
struct Hyperparameter {
  std::string name;
  double value = 0.0;
};

/// The scores of an estimate on held-out data (`--split F` or `--validate FILE`).
struct Validation {
  std::string source;               ///< the record the rows come from
  std::int64_t rows = 0;            ///< rows scored
  double prediction_fit = 0.0;      ///< one-step-ahead NRMSE fit [%]
  double simulation_fit = 0.0;      ///< simulation NRMSE fit [%]
  double cod = 0.0;                 ///< coefficient of determination [%] (thesis eq. 5.40)
};

/// The estimate of one output channel.
struct OutputResult {
  std::string name;                 ///< the output column
  std::vector<std::string> inputs;  ///< the input columns, in the order of g's columns
  /// Impulse responses: n × nu, column i from input i (0 × 0 when the model has none).
  Eigen::MatrixXd g;
  Eigen::VectorXd theta;            ///< the model's parameter estimate (empty: no estimate)
  Eigen::VectorXd theta_std;        ///< its posterior (or asymptotic) standard deviations (may be empty)
  /// The hyperparameters η in the prior's order (empty when no stage tuned or fixed them).
  std::vector<Hyperparameter> hyperparameters;
  std::optional<double> sigma2;     ///< noise variance
  /// log marginal likelihood (absent when no stage computed one, and per output when the
  /// outputs share their prior: then Result::evidence is the joint one)
  std::optional<double> evidence;
  /// Impulse-response fits against the truth (thesis eq. 3.27), one per input; empty
  /// without a truth.
  Eigen::VectorXd fit;
  std::optional<Validation> validation;
  /// Seconds spent per phase ("statistics", "tuning", "stage.ml", "total", …), in the
  /// document's (sorted) order.
  std::vector<std::pair<std::string, double>> timing;
  /// The warnings the stages raised (diagnostics.warnings).
  std::vector<std::string> warnings;

  /// The hyperparameter called `wanted`; throws UsageError naming those there are.
  [[nodiscard]] double hyperparameter(std::string_view wanted) const;
};

/// What a pipeline run produced. Copies share the document (cheap, immutable).
class Result {
 public:
  Result() = default;
  /// The typed view of a result document (Pipeline::run's JSON, or a file `bayesid fit`
  /// wrote); throws DataError when `document` is not shaped like one.
  [[nodiscard]] static Result from_json(nlohmann::json document);
  /// The same, from JSON text (`source` names it in messages).
  [[nodiscard]] static Result parse(std::string_view text, const std::string& source = "result");

  std::string spec;                 ///< the canonical spec that ran
  std::uint64_t seed = 0;
  std::string version;              ///< bayesid's version
  std::string source;               ///< the record's source (file, generator spec, or a host's label)
  std::int64_t samples = 0;         ///< rows of the record
  std::vector<std::string> input_names, output_names;
  /// One entry per output, in the record's order.
  std::vector<OutputResult> outputs;
  /// True when one prior served every output (Model::shares_outputs, or stacks_outputs).
  bool shared_outputs = false;
  /// True when one θ served every output (Model::stacks_outputs, API 9: P's π).
  bool stacked_outputs = false;
  /// The joint evidence of all outputs when they share their prior; with one output the
  /// output's evidence. Absent when no stage computed one.
  std::optional<double> evidence;
  double seconds = 0.0;             ///< the run's wall time (timing.total)

  /// The only output's estimate; throws UsageError when there are several.
  [[nodiscard]] const OutputResult& output() const;
  /// Output `wanted`'s; throws UsageError naming the outputs there are.
  [[nodiscard]] const OutputResult& output(std::string_view wanted) const;

  /// The whole result document: exactly the JSON `bayesid fit` prints for this run
  /// (include <nlohmann/json.hpp> to use it).
  [[nodiscard]] const nlohmann::json& to_json() const;
  /// That document as text (indent < 0: one line).
  [[nodiscard]] std::string dump(int indent = -1) const;
  /// The diagnostics of output `k` as JSON text: what each stage reported beyond the
  /// typed fields (optimizer iterations, sampler ESS, …).
  [[nodiscard]] std::string diagnostics(std::size_t k = 0) const;

 private:
  std::shared_ptr<const nlohmann::json> document_;
};

}  // namespace bayesid
