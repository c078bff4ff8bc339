// bayesid check KIND SPEC: the conformance run of one component — the checks of
// bayesid/testing.hpp (the same functions a plugin's own tests call). Exit 0 when every
// property holds; exit 4 (plugin) and one line per violated property otherwise.
#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/testing.hpp>
#include <cmath>
#include <iostream>

#include "cli.hpp"

namespace bayesid::cli {

namespace {

// What each kind is held to (the property names a violation line starts with).
const char* properties(Kind kind) {
  switch (kind) {
    case Kind::kernel:
      return "names, box, sizes, finite, symmetry, psd, gradient, tridiagonal_inverse, tridiagonal_logdet, "
             "tridiagonal_derivative, tridiagonal_sizes";
    case Kind::model:
      return "dims, min_samples, regression, statistics, prior, regression_at, rows_at, predict, simulate, "
             "impulse_response";
    case Kind::optimizer: return "quadratic_inside, quadratic_on_bound, rosenbrock, half_bounded";
    case Kind::sampler:
      return "draws, box, log_density, acceptance, reproducible, resumable, ess, mean, variance, correlation, rhat, "
             "log_coordinates";
    case Kind::stage: return "needs, run, provides, finite";
    case Kind::dataset: return "count, shape, names, finite, truth, truths, generate, reproducible";
    case Kind::metric: return "supports, finite, deterministic";
  }
  return "";
}

// The record a model (or a stage's model) is checked on: --data, or a random FIR record
// long enough for the model (at least 200 rows, three times its min_samples).
Dataset check_data(const po::variables_map& vm, const Model& model) {
  const std::uint64_t seed = vm["seed"].as<std::uint64_t>();
  if (!vm.count("data")) {
    const Eigen::Index needed = model.min_samples(testing::random_record(1, seed));
    return testing::random_record(std::max<Eigen::Index>(200, 3 * needed), seed);
  }
  ReadOptions read;
  if (vm.count("columns")) read.columns = split_names(vm["columns"].as<std::string>());
  Dataset data = select(read_table(vm["data"].as<std::string>(), read), split_names(vm["input"].as<std::string>()),
                        split_names(vm["output"].as<std::string>()));
  if (model.min_samples(data) > data.samples())
    throw DataError(fmt::format("the record has {} rows; the model needs at least {} to be checked", data.samples(),
                                model.min_samples(data)),
                    data.source);
  return data;
}

// A metric on real runs of --model with `ml | eb`: with and without a truth, with a
// hold-out. `supports` must not throw; a supported score is finite and the same twice.
testing::Violations check_metric(const Metric& metric, Registry& registry, const po::variables_map& vm) {
  testing::Violations out;
  const std::string model_spec = vm["model"].as<std::string>();
  const auto pipeline = Pipeline::build(model_spec + " | ml | eb", registry);
  const auto model = registry.create<Model>(*registry.bind_text(model_spec, Kind::model));
  const Dataset data = check_data(vm, *model);
  const Eigen::MatrixXd truth = Eigen::MatrixXd::Constant(model->impulse_length(), data.inputs(), 0.1);
  const Eigen::MatrixXd none;
  struct Case {
    const char* name;
    const Eigen::MatrixXd* truth;
    Eigen::Index validate_from;
  };
  for (const Case& c : {Case{"with a truth", &truth, 0}, Case{"without a truth", &none, 0},
                        Case{"with a hold-out", &none, 2 * data.samples() / 3}}) {
    RunOptions options;
    options.seed = vm["seed"].as<std::uint64_t>();
    options.truth = *c.truth;
    options.validate_from = c.validate_from;
    const nlohmann::json result = pipeline.run(data, options).to_json();
    const MetricInput input{result, data, *c.truth, c.validate_from};
    bool supported = false;
    try {
      supported = metric.supports(input);
    } catch (const std::exception& e) {
      out.push_back({"supports", "", fmt::format("{}: supports() threw: {}", c.name, e.what())});
      continue;
    }
    if (!supported) continue;
    try {
      const double a = metric.score(input), b = metric.score(input);
      if (!std::isfinite(a)) out.push_back({"finite", "", fmt::format("{}: the score is {}", c.name, a)});
      else if (a != b) out.push_back({"deterministic", "", fmt::format("{}: scored {} then {}", c.name, a, b)});
    } catch (const std::exception& e) {
      out.push_back({"finite", "", fmt::format("{}: a supported run could not be scored: {}", c.name, e.what())});
    }
  }
  return out;
}

int check_main(const po::variables_map& vm) {
  if (!vm.count("kind") || !vm.count("spec"))
    throw UsageError("usage: bayesid check KIND SPEC (e.g. bayesid check kernel tc; see 'bayesid help check')");
  const std::string kind_text = vm["kind"].as<std::string>();
  const auto kind = kind_from_string(kind_text);
  if (!kind)
    throw UsageError(fmt::format("unknown kind '{}' (kernel, model, optimizer, sampler, stage, dataset, metric)", kind_text));
  Registry& registry = Registry::instance();
  const auto config = registry.bind_text(vm["spec"].as<std::string>(), *kind);
  const std::uint64_t seed = vm["seed"].as<std::uint64_t>();

  testing::Violations violations;
  switch (*kind) {
    case Kind::kernel: {
      testing::KernelCheckOptions options;
      options.points = vm["points"].as<int>();
      if (options.points < 0 || options.points > 100000)
        throw UsageError(fmt::format("--points {}: the number of random interior points is 0 to 100000",
                                     options.points));
      options.seed = seed;
      violations = testing::check_kernel(*registry.create<Kernel>(*config), options);
      break;
    }
    case Kind::model: {
      const auto model = registry.create<Model>(*config);
      violations = testing::check_model(*model, check_data(vm, *model));
      break;
    }
    case Kind::optimizer: violations = testing::check_optimizer(*registry.create<Optimizer>(*config)); break;
    case Kind::sampler: violations = testing::check_sampler(*registry.create<Sampler>(*config), seed); break;
    case Kind::stage: {
      const auto model = registry.create<Model>(*registry.bind_text(vm["model"].as<std::string>(), Kind::model));
      violations = testing::check_stage(*registry.create<Stage>(*config), *config->schema, model, check_data(vm, *model));
      break;
    }
    case Kind::dataset: violations = testing::check_dataset(*registry.create<DatasetGenerator>(*config)); break;
    case Kind::metric: violations = check_metric(*registry.create<Metric>(*config), registry, vm); break;
  }
  const std::string what = fmt::format("{} '{}'", to_string(*kind), config->canonical());
  if (violations.empty()) {
    std::string held = properties(*kind);
    if (*kind == Kind::kernel) {
      // Say so when the kernel has no fast path: its tridiagonal_* properties were vacuous.
      const auto kernel = registry.create<Kernel>(*config);
      Eigen::VectorXd eta(static_cast<Eigen::Index>(kernel->hyperparameters().size()));
      for (Eigen::Index j = 0; j < eta.size(); ++j)
        eta(j) = kernel->hyperparameters()[static_cast<std::size_t>(j)].initial;
      TridiagonalInverse t;
      if (!kernel->tridiagonal_inverse(5, eta, t))
        held = "names, box, sizes, finite, symmetry, psd, gradient; no tridiagonal_inverse at the initial point";
    }
    std::cout << fmt::format("{}: every property holds ({})\n", what, held);
    return 0;
  }
  std::cout.flush();
  for (const auto& v : violations)
    std::cerr << fmt::format("check failed: {}: {}{}: {}\n", what, v.property,
                             v.hyperparameter.empty() ? "" : " [" + v.hyperparameter + "]", v.message);
  return static_cast<int>(ExitCode::plugin);
}

}  // namespace

Command check_command() {
  return {"check", "check KIND SPEC [--points N] [--seed S] [--data FILE] [--model SPEC]",
          "run the conformance checks of one component (a plugin author's test): exit 0 when all hold, 4 otherwise",
          [] {
            po::options_description d("check options");
            d.add_options()("kind", po::value<std::string>(), "kernel, model, optimizer, sampler, stage, dataset or metric")(
                "spec", po::value<std::string>(), "the component, e.g. tc or \"sum(kernels=[tc, dc])\"")(
                "points", po::value<int>()->default_value(12), "kernel: random interior points of the box")(
                "seed", po::value<std::uint64_t>()->default_value(1), "seed of the sampled points, data and chains")(
                "data", po::value<std::string>(), "model, stage: a data file (default: a random FIR record, ≥ 200 rows)")(
                "input,u", po::value<std::string>()->default_value("u"), "with --data: input column(s)")(
                "output,y", po::value<std::string>()->default_value("y"), "with --data: output column(s)")(
                "columns", po::value<std::string>(), "with --data: names for a file without a header")(
                "model", po::value<std::string>()->default_value("fir(n=10, kernel=tc)"),
                "stage, metric: the model the stage (or the metric's runs) run with");
            return d;
          },
          [] {
            po::positional_options_description p;
            p.add("kind", 1).add("spec", 1);
            return p;
          },
          check_main};
}

}  // namespace bayesid::cli
