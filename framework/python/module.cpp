// bayesid's Python module (_bayesid): a thin layer over the host API (bayesid/bayesid.hpp).
// Every component is reached through spec strings, so a new plugin needs no binding code.
// bayesid/__init__.py wraps it (argument checks, docstrings, the online iterator).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <fmt/format.h>

#include <bayesid/bayesid.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/study.hpp>
#include <cmath>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace py = pybind11;
using nlohmann::json;

namespace {

using Matrix = Eigen::MatrixXd;
using MatrixRef = Eigen::Ref<const Matrix>;

// --- the registry: one per process, loaded on first use, problems kept for plugin_report()

struct ModuleRegistry {
  std::once_flag once;
  std::shared_ptr<bayesid::Registry> registry;
  bayesid::PluginReport report;
};

ModuleRegistry& module_registry() {
  static ModuleRegistry r;
  std::call_once(r.once, [] { r.registry = bayesid::make_registry(&r.report); });
  return r;
}

const std::shared_ptr<bayesid::Registry>& registry() { return module_registry().registry; }

// --- JSON → Python: objects → dict, arrays of numbers (with one non-integer) → float64
// arrays, other arrays → lists.

py::object to_python(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return py::none();
    case json::value_t::boolean: return py::bool_(j.get<bool>());
    case json::value_t::number_integer: return py::int_(j.get<std::int64_t>());
    case json::value_t::number_unsigned: return py::int_(j.get<std::uint64_t>());
    case json::value_t::number_float: return py::float_(j.get<double>());
    case json::value_t::string: return py::str(j.get<std::string>());
    case json::value_t::object: {
      py::dict d;
      for (const auto& [key, value] : j.items()) d[py::str(key)] = to_python(value);
      return std::move(d);
    }
    case json::value_t::array: {
      bool numbers = !j.empty(), any_float = false;
      for (const auto& v : j) {
        numbers = numbers && v.is_number();
        any_float = any_float || v.is_number_float();
      }
      if (numbers && any_float) {
        py::array_t<double> a(static_cast<py::ssize_t>(j.size()));
        auto m = a.mutable_unchecked<1>();
        for (std::size_t i = 0; i < j.size(); ++i) m(static_cast<py::ssize_t>(i)) = j[i].get<double>();
        return std::move(a);
      }
      py::list l;
      for (const auto& v : j) l.append(to_python(v));
      return std::move(l);
    }
    default: return py::none();
  }
}

// A column of an Eigen matrix owned by `owner`, as a 1-D array that shares its memory.
py::array column_view(const Matrix& m, Eigen::Index c, const py::object& owner) {
  return py::array_t<double>({static_cast<py::ssize_t>(m.rows())}, {static_cast<py::ssize_t>(sizeof(double))},
                             m.data() + c * m.rows(), owner);
}

py::array vector_view(const Eigen::VectorXd& v, const py::object& owner) {
  return py::array_t<double>({static_cast<py::ssize_t>(v.size())}, {static_cast<py::ssize_t>(sizeof(double))},
                             v.data(), owner);
}

// The result as a dict with the CLI's keys; g, theta and theta_std are views of the typed
// Result's Eigen storage (no copies), which a capsule keeps alive.
py::dict result_dict(bayesid::Result result) {
  auto* held = new bayesid::Result(std::move(result));
  const py::object owner = py::capsule(held, [](void* p) { delete static_cast<bayesid::Result*>(p); });
  py::dict top = to_python(held->to_json());
  const auto attach = [&](py::dict channel, const bayesid::OutputResult& o) {
    if (o.g.size() > 0) {
      if (o.g.cols() == 1) {
        channel["g"] = column_view(o.g, 0, owner);
      } else {
        py::dict g;
        for (Eigen::Index i = 0; i < o.g.cols(); ++i)
          g[py::str(o.inputs[static_cast<std::size_t>(i)])] = column_view(o.g, i, owner);
        channel["g"] = g;
      }
    }
    if (o.theta.size() > 0) channel["theta"] = vector_view(o.theta, owner);
    if (o.theta_std.size() > 0) channel["theta_std"] = vector_view(o.theta_std, owner);
  };
  if (top.contains("outputs")) {
    py::list outputs = top["outputs"];
    for (std::size_t k = 0; k < held->outputs.size(); ++k) attach(outputs[k], held->outputs[k]);
  } else {
    attach(top, held->output());
  }
  return top;
}

std::vector<std::string> names_or_empty(const std::optional<std::vector<std::string>>& names) {
  return names ? *names : std::vector<std::string>{};
}

bayesid::RunOptions run_options(Eigen::Index rows, const std::optional<Matrix>& truth, std::uint64_t seed,
                                bool detrend, const std::optional<double>& split,
                                const std::optional<bayesid::Dataset>& validation, const std::string& source) {
  bayesid::RunOptions options;
  options.seed = seed;
  options.detrend = detrend;
  if (truth) options.truth = *truth;
  if (split) options.validate_from = bayesid::split_rows(*split, rows, source);
  if (validation) options.validation = *validation;
  return options;
}

// --- the pipeline ------------------------------------------------------------------

class PyPipeline {
 public:
  PyPipeline(const std::string& spec, const std::optional<std::vector<std::string>>& inputs,
             const std::optional<std::vector<std::string>>& outputs)
      : inputs_(checked_names(inputs, "u", "inputs")),
        outputs_(checked_names(outputs, "y", "outputs")),
        named_inputs_(inputs.has_value()),
        named_outputs_(outputs.has_value()),
        pipeline_(bayesid::Pipeline::build(spec, registry(), bayesid::Pipeline::shape(inputs_, outputs_))) {}

  [[nodiscard]] std::string canonical() const { return pipeline_.canonical(); }
  [[nodiscard]] std::string explain() const { return pipeline_.explain(); }
  [[nodiscard]] const bayesid::Pipeline& pipeline() const { return pipeline_; }
  [[nodiscard]] const std::vector<std::string>& inputs() const { return inputs_; }
  [[nodiscard]] const std::vector<std::string>& outputs() const { return outputs_; }

  // Names the caller gave must fit the arrays (Dataset::from says so otherwise); the defaults
  // "u" and "y" give way to u1, u2, ... for arrays of several columns.
  [[nodiscard]] bayesid::Dataset record(const MatrixRef& u, const MatrixRef& y, const std::string& source) const {
    const auto names = [](const std::vector<std::string>& n, bool given, Eigen::Index columns) {
      return given || columns == static_cast<Eigen::Index>(n.size()) ? n : std::vector<std::string>{};
    };
    return bayesid::Dataset::from(u, y, names(inputs_, named_inputs_, u.cols()), names(outputs_, named_outputs_, y.cols()),
                                  source);
  }

  py::dict run(const MatrixRef& u, const MatrixRef& y, const std::optional<Matrix>& truth, std::uint64_t seed,
               bool detrend, const std::optional<double>& split, const std::optional<Matrix>& validation_u,
               const std::optional<Matrix>& validation_y, const std::string& source) const {
    bayesid::Dataset data = record(u, y, source);
    std::optional<bayesid::Dataset> validation;
    if (validation_u || validation_y) {
      if (!validation_u || !validation_y)
        throw bayesid::UsageError("give both validation_u and validation_y, or neither");
      validation = record(*validation_u, *validation_y, source + " (validation)");
    }
    const bayesid::RunOptions options = run_options(data.samples(), truth, seed, detrend, split, validation, source);
    std::optional<bayesid::Result> result;
    {
      const py::gil_scoped_release unlocked;  // other Python threads run while this fits
      result = pipeline_.run(data, options);
    }
    return result_dict(std::move(*result));
  }

 private:
  // inputs=/outputs= as given (the default when absent): each name non-empty and without ','
  // (the CLI's --input splits on it, and specs name inputs by it).
  static std::vector<std::string> checked_names(const std::optional<std::vector<std::string>>& given, const char* fallback,
                                                const char* what) {
    if (!given) return {fallback};
    if (given->empty()) throw bayesid::UsageError(fmt::format("{}= is empty: give one name per column", what));
    for (const auto& n : *given)
      if (n.empty() || n.find(',') != std::string::npos)
        throw bayesid::UsageError(fmt::format("{}= has the name '{}': each name must be non-empty, without ','", what,
                                              bayesid::escape_control(n)));
    return *given;
  }

  std::vector<std::string> inputs_, outputs_;
  bool named_inputs_ = false, named_outputs_ = false;
  bayesid::Pipeline pipeline_;
};

// --- streams ------------------------------------------------------------------------

class PyStream {
 public:
  PyStream(const PyPipeline& pipeline, const std::optional<Matrix>& truth, std::uint64_t seed)
      : pipeline_(pipeline.pipeline()), inputs_(pipeline.inputs()), outputs_(pipeline.outputs()) {
    bayesid::RunOptions options;
    options.seed = seed;
    if (truth) options.truth = *truth;
    stream_ = std::make_unique<bayesid::PipelineStream>(pipeline_, bayesid::Pipeline::shape(inputs_, outputs_), options);
  }

  py::list push(const MatrixRef& u, const MatrixRef& y) {
    const bayesid::Dataset rows = bayesid::Dataset::from(u, y, inputs_, outputs_, "stream");
    std::vector<json> updates;
    {
      const py::gil_scoped_release unlocked;
      updates = stream_->push(rows);
    }
    py::list out;
    for (const auto& u_json : updates) out.append(to_python(u_json));
    return out;
  }

  py::dict finish() {
    std::optional<bayesid::Result> result;
    {
      const py::gil_scoped_release unlocked;
      result = stream_->finish();
    }
    return result_dict(std::move(*result));
  }

  [[nodiscard]] Eigen::Index samples() const { return stream_->samples(); }

 private:
  bayesid::Pipeline pipeline_;
  std::vector<std::string> inputs_, outputs_;
  std::unique_ptr<bayesid::PipelineStream> stream_;
};

// --- generators, the catalog, studies --------------------------------------------------

py::object matrix_or_vector(const Matrix& m) {
  if (m.size() == 0) return py::none();
  if (m.cols() == 1) return py::cast(Eigen::VectorXd(m.col(0)));
  return py::cast(m);
}

py::list simulate(const std::string& spec) {
  bayesid::Registry& reg = *registry();
  const auto config = reg.bind_text(spec, bayesid::Kind::dataset);
  const auto generator = reg.create<bayesid::DatasetGenerator>(*config);
  py::list out;
  for (std::size_t i = 0; i < generator->count(); ++i) {
    std::optional<bayesid::GeneratedData> g;
    {
      const py::gil_scoped_release unlocked;
      g = generator->generate(i);
    }
    py::dict r;
    r["source"] = g->data.source;
    r["input_names"] = g->data.input_names;
    r["output_names"] = g->data.output_names;
    r["u"] = matrix_or_vector(g->data.u);
    r["y"] = matrix_or_vector(g->data.y);
    r["truth"] = matrix_or_vector(g->truth);
    // A time-varying truth (GeneratedData::truths): [{"from": K, "g": ...}, ...], else [].
    py::list regimes;
    for (const bayesid::TimedTruth& t : g->truths) {
      py::dict regime;
      regime["from"] = t.from;
      regime["g"] = matrix_or_vector(t.g);
      regimes.append(regime);
    }
    r["truths"] = regimes;
    out.append(r);
  }
  return out;
}

py::list plugins(const std::optional<std::string>& kind) {
  bayesid::Registry& reg = *registry();
  std::optional<bayesid::Kind> k;
  if (kind) {
    k = bayesid::kind_from_string(*kind);
    if (!k) throw bayesid::UsageError("unknown kind '" + *kind + "' (kinds: kernel, model, optimizer, sampler, stage, dataset, metric)");
  }
  return to_python(bayesid::components_json(reg, reg.entries(k)));
}

py::dict plugin_report() {
  const auto& r = module_registry().report;
  const auto problems = [](const std::vector<bayesid::PluginProblem>& v) {
    py::list l;
    for (const auto& p : v) l.append(py::make_tuple(p.file, p.reason));
    return l;
  };
  py::dict d;
  d["folders"] = r.folders;
  d["plugins"] = r.plugins;
  d["problems"] = problems(r.problems);
  d["skipped"] = problems(r.skipped);
  return d;
}

py::dict study(const std::vector<std::string>& data, const std::vector<std::pair<std::string, std::string>>& estimators,
               const std::string& out, const std::vector<std::string>& metrics, int jobs, std::uint64_t seed,
               double split, bool detrend, const std::string& plot, const std::string& workers) {
  bayesid::Study s;
  for (const auto& d : data) {
    auto [label, rest] = bayesid::split_label(d);
    bayesid::StudySource source;
    source.label = label;
    std::error_code ec;
    if (std::filesystem::is_directory(rest, ec)) source.folder = rest;
    else source.spec = rest;
    s.data.push_back(std::move(source));
  }
  for (const auto& [name, spec] : estimators) s.estimators.push_back({name, spec});
  s.metrics = metrics;
  s.seed = seed;
  s.split = split;
  s.detrend = detrend;
  const bayesid::StudyPlan plan = bayesid::StudyPlan::prepare(std::move(s), *registry());
  bayesid::StudyOptions options;
  options.out = out;
  options.jobs = jobs;
  // Threads by default (a forked worker copies the interpreter); "processes" for
  // components that serialise across threads (Ipopt's MUMPS: docs/embedding.md).
  if (workers != "threads" && workers != "processes")
    throw bayesid::UsageError("workers must be 'threads' or 'processes', got '" + workers + "'");
  options.workers = workers;
  options.plot = plot;
  bayesid::StudyOutcome outcome;
  {
    const py::gil_scoped_release unlocked;
    outcome = bayesid::run_study(plan, options);
  }
  py::dict d;
  d["total"] = outcome.total;
  d["done"] = outcome.done;
  d["failed"] = outcome.failed;
  d["seconds"] = outcome.seconds;
  d["out"] = out;
  const auto summary_file = std::filesystem::path(out) / "summary.json";
  d["summary"] = to_python(json::parse(bayesid::read_input_file(summary_file)));
  return d;
}

}  // namespace

PYBIND11_MODULE(_bayesid, m) {
  m.doc() = "bayesid's native module; use the bayesid package.";
  m.attr("__version__") = BAYESID_VERSION_STRING;
  m.attr("plugin_api_version") = BAYESID_PLUGIN_API_VERSION;

  // Exceptions: bayesid.Error and one subclass per bayesid::Error class, with the fields
  // of the C++ exception as attributes.
  static py::exception<bayesid::Error> error(m, "Error");
  static py::exception<bayesid::SpecError> spec_error(m, "SpecError", error.ptr());
  static py::exception<bayesid::DataError> data_error(m, "DataError", error.ptr());
  static py::exception<bayesid::PluginError> plugin_error(m, "PluginError", error.ptr());
  static py::exception<bayesid::NumericalError> numerical_error(m, "NumericalError", error.ptr());
  static py::exception<bayesid::UsageError> usage_error(m, "UsageError", error.ptr());
  static py::exception<bayesid::OutputError> output_error(m, "OutputError", error.ptr());
  py::register_exception_translator([](std::exception_ptr p) {
    const auto raise = [](py::handle type, const std::string& what, const py::dict& fields) {
      py::object e = type(what);
      for (const auto& [key, value] : fields) e.attr(key) = value;
      PyErr_SetObject(type.ptr(), e.ptr());
    };
    try {
      if (p) std::rethrow_exception(p);
    } catch (const bayesid::SpecError& e) {
      raise(spec_error, e.report(),
            py::dict(py::arg("spec") = e.spec(), py::arg("position") = e.position(), py::arg("length") = e.length(),
                     py::arg("message") = e.message(), py::arg("exit_code") = static_cast<int>(e.exit_code())));
    } catch (const bayesid::DataError& e) {
      raise(data_error, e.what(),
            py::dict(py::arg("file") = e.file(), py::arg("row") = e.row(), py::arg("column") = e.column(),
                     py::arg("message") = e.message(), py::arg("exit_code") = static_cast<int>(e.exit_code())));
    } catch (const bayesid::PluginError& e) {
      raise(plugin_error, e.what(), py::dict(py::arg("file") = e.file(), py::arg("exit_code") = static_cast<int>(e.exit_code())));
    } catch (const bayesid::NumericalError& e) {
      raise(numerical_error, e.what(),
            py::dict(py::arg("context") = e.context(), py::arg("exit_code") = static_cast<int>(e.exit_code())));
    } catch (const bayesid::UsageError& e) {
      raise(usage_error, e.what(), py::dict(py::arg("exit_code") = static_cast<int>(e.exit_code())));
    } catch (const bayesid::OutputError& e) {
      raise(output_error, e.what(), py::dict(py::arg("file") = e.file(), py::arg("exit_code") = static_cast<int>(e.exit_code())));
    } catch (const bayesid::Error& e) {
      raise(error, e.what(), py::dict(py::arg("exit_code") = static_cast<int>(e.exit_code())));
    }
  });

  py::class_<PyPipeline>(m, "Pipeline")
      .def(py::init<const std::string&, const std::optional<std::vector<std::string>>&,
                    const std::optional<std::vector<std::string>>&>(),
           py::arg("spec"), py::arg("inputs") = py::none(), py::arg("outputs") = py::none())
      .def_property_readonly("canonical", &PyPipeline::canonical)
      .def_property_readonly("inputs", &PyPipeline::inputs)
      .def_property_readonly("outputs", &PyPipeline::outputs)
      .def("explain", &PyPipeline::explain)
      .def("run", &PyPipeline::run, py::arg("u"), py::arg("y"), py::arg("truth") = py::none(), py::arg("seed") = 0,
           py::arg("detrend") = false, py::arg("split") = py::none(), py::arg("validation_u") = py::none(),
           py::arg("validation_y") = py::none(), py::arg("source") = "memory");

  py::class_<PyStream>(m, "Stream")
      .def(py::init<const PyPipeline&, const std::optional<Matrix>&, std::uint64_t>(), py::arg("pipeline"),
           py::arg("truth") = py::none(), py::arg("seed") = 0)
      .def("push", &PyStream::push, py::arg("u"), py::arg("y"))
      .def("finish", &PyStream::finish)
      .def_property_readonly("samples", &PyStream::samples);

  m.def("simulate", &simulate, py::arg("spec"));
  m.def("plugins", &plugins, py::arg("kind") = py::none());
  m.def("plugin_report", &plugin_report);
  m.def("study", &study, py::arg("data"), py::arg("estimators"), py::arg("out"), py::arg("metrics"), py::arg("jobs"),
        py::arg("seed"), py::arg("split"), py::arg("detrend"), py::arg("plot"), py::arg("workers"));
}
