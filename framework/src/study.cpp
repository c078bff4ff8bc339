// Studies: the study language (sources, estimators, metrics, seeds), the canonical
// study.json, and what a worker needs to run one run (StudyKit). The runner that
// schedules runs and writes the folder is in study_run.cpp (threads) and
// study_mpi.cpp (ranks); the summary and plots are in study_summary.cpp.
#include "bayesid/study.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "bayesid/error.hpp"
#include "bayesid/host.hpp"  // split_rows
#include "bayesid/pipeline.hpp"
#include "bayesid/registry.hpp"
#include "bayesid/spec.hpp"
#include "text.hpp"

namespace bayesid {

namespace fs = std::filesystem;
using nlohmann::json;

// ------------------------------------------------------------------ language

std::pair<std::string, std::string> split_label(std::string_view text) {
  const auto eq = text.find('=');
  if (eq == std::string_view::npos || eq == 0) return {"", std::string(text)};
  const std::string_view name = text::trim(text.substr(0, eq));
  const bool plain = !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
  });
  if (!plain) return {"", std::string(text)};
  return {std::string(name), std::string(text::trim(text.substr(eq + 1)))};
}

json study_to_json(const Study& study) {
  json data = json::array();
  for (const auto& s : study.data) {
    json d = {{"label", s.label}};
    if (!s.folder.empty()) d["folder"] = s.folder;
    else d["spec"] = s.spec;
    data.push_back(std::move(d));
  }
  json estimators = json::array();
  for (const auto& e : study.estimators) estimators.push_back({{"name", e.name}, {"spec", e.spec}});
  json out = {{"bayesid_study", 1},     {"seed", study.seed},   {"data", data},
              {"estimators", estimators}, {"metrics", study.metrics}, {"split", study.split},
              {"detrend", study.detrend}};
  if (!study.shard.empty()) out["shard"] = study.shard;
  return out;
}

namespace {

[[noreturn]] void bad_field(const std::string& source, const std::string& field, const std::string& what) {
  throw UsageError(fmt::format("{}: field '{}' {}", source, field, what));
}

std::string string_field(const json& j, const char* key, const std::string& source, const std::string& where) {
  if (!j.contains(key)) bad_field(source, where + "." + key, "is missing");
  if (!j[key].is_string()) bad_field(source, where + "." + key, "must be a string");
  return j[key].get<std::string>();
}

}  // namespace

Study study_from_json(const json& j, const std::string& source) {
  if (!j.is_object()) throw UsageError(fmt::format("{}: a study is a JSON object", source));
  static const std::set<std::string> known = {"bayesid_study", "seed",  "data",    "estimators", "metrics",
                                              "split",         "shard", "detrend", "runs"};
  for (const auto& [k, v] : j.items())
    if (!known.count(k)) bad_field(source, k, "is not a study field (fields: data, estimators, metrics, seed, split, detrend, shard)");
  Study s;
  if (j.contains("seed")) {
    if (!j["seed"].is_number_unsigned()) bad_field(source, "seed", "must be a non-negative integer");
    s.seed = j["seed"].get<std::uint64_t>();
  }
  if (!j.contains("data") || !j["data"].is_array()) bad_field(source, "data", "must be a list of sources");
  for (std::size_t i = 0; i < j["data"].size(); ++i) {
    const json& d = j["data"][i];
    const std::string where = fmt::format("data[{}]", i);
    StudySource src;
    if (d.is_string()) {
      std::tie(src.label, src.spec) = split_label(d.get<std::string>());
    } else if (d.is_object()) {
      if (d.contains("label")) src.label = string_field(d, "label", source, where);
      if (d.contains("folder") == d.contains("spec")) bad_field(source, where, "needs exactly one of 'spec' and 'folder'");
      if (d.contains("folder")) src.folder = string_field(d, "folder", source, where);
      else src.spec = string_field(d, "spec", source, where);
    } else {
      bad_field(source, where, "must be a spec string or an object {label, spec | folder}");
    }
    s.data.push_back(std::move(src));
  }
  if (!j.contains("estimators") || !j["estimators"].is_array())
    bad_field(source, "estimators", "must be a list of estimators");
  for (std::size_t i = 0; i < j["estimators"].size(); ++i) {
    const json& e = j["estimators"][i];
    const std::string where = fmt::format("estimators[{}]", i);
    StudyEstimator est;
    if (e.is_string()) std::tie(est.name, est.spec) = split_label(e.get<std::string>());
    else if (e.is_object()) {
      if (e.contains("name")) est.name = string_field(e, "name", source, where);
      est.spec = string_field(e, "spec", source, where);
    } else {
      bad_field(source, where, "must be \"NAME=SPEC\" or an object {name, spec}");
    }
    s.estimators.push_back(std::move(est));
  }
  if (j.contains("metrics")) {
    if (!j["metrics"].is_array()) bad_field(source, "metrics", "must be a list of metric names");
    for (const auto& m : j["metrics"]) {
      if (!m.is_string()) bad_field(source, "metrics", "must be a list of metric names");
      s.metrics.push_back(m.get<std::string>());
    }
  }
  if (j.contains("split")) {
    if (!j["split"].is_number()) bad_field(source, "split", "must be a number");
    s.split = j["split"].get<double>();
  }
  if (j.contains("detrend")) {
    if (!j["detrend"].is_boolean()) bad_field(source, "detrend", "must be true or false");
    s.detrend = j["detrend"].get<bool>();
  }
  if (j.contains("shard")) s.shard = string_field(j, "shard", source, "study");
  return s;
}

std::uint64_t study_run_seed(std::uint64_t study_seed, std::string_view label, std::size_t record,
                             std::string_view estimator) {
  // FNV-1a over "label\0record\0estimator", then one splitmix64 step over seed ⊕ hash.
  std::uint64_t h = 1469598103934665603ULL;
  const auto eat = [&](std::string_view s) {
    for (unsigned char c : s) {
      h ^= c;
      h *= 1099511628211ULL;
    }
  };
  eat(label);
  eat(std::string_view("\0", 1));
  eat(std::to_string(record));
  eat(std::string_view("\0", 1));
  eat(estimator);
  std::uint64_t z = study_seed ^ h;
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// ------------------------------------------------------------------ plan

namespace {

bool valid_label(const std::string& s) {
  return !s.empty() && s.find_first_of("/\n\r\t\"'") == std::string::npos && s == text::trim(s);
}

// The record files of a folder: NNN.csv beside optional NNN.truth.csv, in name order.
std::vector<fs::path> record_files(const fs::path& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec))
    throw DataError("not a folder of records (NNN.csv as 'bayesid simulate' writes them)", folder.string());
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_regular_file() || name.size() < 5 || name.front() == '.') continue;
    if (name.ends_with(".csv") && !name.ends_with(".truth.csv")) files.push_back(entry.path());
  }
  if (ec) throw DataError(fmt::format("cannot list the folder: {}", ec.message()), folder.string());
  if (files.empty()) throw DataError("the folder holds no records (NNN.csv)", folder.string());
  std::sort(files.begin(), files.end());
  return files;
}

fs::path truth_file_of(const fs::path& record) {
  const std::string name = record.filename().string();
  return record.parent_path() / (name.substr(0, name.size() - 4) + ".truth.csv");
}

StudyRecord read_folder_record(const fs::path& file) {
  StudyRecord r;
  r.data = select(read_table(file));
  r.source = file.string();
  const fs::path truth = truth_file_of(file);
  std::error_code ec;
  if (fs::exists(truth, ec)) {
    RecordTruth t = read_record_truth(truth, r.data.samples());
    r.truth = std::move(t.truth);
    r.truths = std::move(t.truths);
  }
  return r;
}

// Default labels of generator sources: what differs between their canonical specs.
void choose_labels(std::vector<StudySource>& sources, const std::vector<std::shared_ptr<const Config>>& configs) {
  std::map<std::string, std::vector<std::string>> params_of;  // component name → its parameter names
  for (std::size_t i = 0; i < sources.size(); ++i) {
    if (!sources[i].label.empty()) continue;
    if (!configs[i]) {
      sources[i].label = fs::path(sources[i].folder).filename().string();
      continue;
    }
    // Parameters whose values differ among sources of the same component.
    std::vector<std::string> parts;
    for (const auto& [name, value] : configs[i]->params) {
      bool differs = false;
      for (std::size_t k = 0; k < sources.size() && !differs; ++k) {
        if (k == i || !configs[k] || configs[k]->name() != configs[i]->name() || !configs[k]->has(name)) continue;
        differs = !(configs[k]->at(name) == value);
      }
      if (differs) parts.push_back(name + "=" + value.canonical());
    }
    bool several_components = false;
    for (const auto& c : configs)
      if (c && c->name() != configs[i]->name()) several_components = true;
    std::string label = text::join(parts, ",");
    if (label.empty() || several_components) label = configs[i]->name() + (label.empty() ? "" : "(" + label + ")");
    std::replace(label.begin(), label.end(), '/', '_');
    std::replace(label.begin(), label.end(), '\'', '_');
    sources[i].label = label;
  }
}

}  // namespace

StudyPlan StudyPlan::prepare(Study study, Registry& registry) {
  StudyPlan plan;
  plan.registry_ = &registry;
  if (study.data.empty()) throw UsageError("a study needs at least one data source (--data)");
  if (study.estimators.empty()) throw UsageError("a study needs at least one estimator (--estimator NAME=SPEC)");
  if (!(study.split >= 0.0 && study.split < 1.0))
    throw UsageError(fmt::format("split must be 0 (none) or a fraction in (0, 1), got {}", study.split));
  if (!study.shard.empty()) {
    unsigned long i = 0, k = 0;
    char tail = 0;
    if (std::sscanf(study.shard.c_str(), "%lu/%lu%c", &i, &k, &tail) != 2 || k < 1 || i < 1 || i > k)
      throw UsageError(fmt::format("--shard must be i/K with 1 <= i <= K, got '{}'", study.shard));
    plan.shard_index_ = i - 1;
    plan.shard_count_ = k;
    study.shard = fmt::format("{}/{}", i, k);
  }
  // Sources: bind generators (canonical specs), list folders, read the first record.
  std::vector<std::shared_ptr<const Config>> configs(study.data.size());
  plan.files_.resize(study.data.size());
  // A folder's absolute, normal name without a trailing separator (its last part labels it).
  const auto folder_name = [](const std::string& text) {
    fs::path p = fs::absolute(text).lexically_normal();
    if (!p.has_filename() && p.has_parent_path()) p = p.parent_path();
    return p.string();
  };
  for (std::size_t i = 0; i < study.data.size(); ++i) {
    StudySource& s = study.data[i];
    if (!s.folder.empty()) {
      s.folder = folder_name(s.folder);
      plan.files_[i] = record_files(s.folder);
      (void)read_folder_record(plan.files_[i].front());  // a bad folder fails now, not at run 1
      plan.records_.push_back(plan.files_[i].size());
      continue;
    }
    // A source that names an existing folder is a folder; anything else is a generator spec.
    std::error_code ec;
    if (s.spec.find('(') == std::string::npos && fs::is_directory(s.spec, ec)) {
      s.folder = folder_name(s.spec);
      s.spec.clear();
      plan.files_[i] = record_files(s.folder);
      (void)read_folder_record(plan.files_[i].front());
      plan.records_.push_back(plan.files_[i].size());
      continue;
    }
    // No spec has a '/' outside a quoted argument: a path, then, and one that is no folder.
    if (s.spec.find('(') == std::string::npos && s.spec.find('/') != std::string::npos)
      throw DataError(fs::exists(s.spec, ec) ? "is not a folder: --data takes a folder of records (one CSV file each) "
                                                "or a generator spec"
                                              : "no such folder (--data takes a folder of records or a generator spec)",
                      s.spec);
    configs[i] = registry.bind_text(s.spec, Kind::dataset);
    s.spec = configs[i]->canonical();
    const auto generator = registry.create<DatasetGenerator>(*configs[i]);
    const std::size_t n = generator->count();
    if (n == 0) throw DataError("the generator has no records", s.spec);
    plan.records_.push_back(n);
  }
  choose_labels(study.data, configs);
  std::set<std::string> labels;
  for (const auto& s : study.data) {
    if (!valid_label(s.label))
      throw UsageError(fmt::format("data label '{}' must be non-empty, without '/', quotes or surrounding blanks", s.label));
    if (!labels.insert(s.label).second)
      throw UsageError(fmt::format("two data sources are labelled '{}': label them (--data NAME=SPEC)", s.label));
  }
  // Estimators: build every pipeline now (spec errors before any run).
  std::set<std::string> names;
  for (auto& e : study.estimators) {
    const Pipeline p = Pipeline::build(e.spec, registry);
    e.spec = p.canonical();
    if (e.name.empty()) e.name = p.elements().back().config->name();
    if (!valid_label(e.name))
      throw UsageError(fmt::format("estimator name '{}' must be non-empty, without '/', quotes or surrounding blanks", e.name));
    if (!names.insert(e.name).second)
      throw UsageError(fmt::format("two estimators are named '{}': name them (--estimator NAME=SPEC)", e.name));
  }
  // Metrics: each must exist (an unknown name gets did-you-mean from the binder).
  std::set<std::string> metric_names;
  for (auto& m : study.metrics) {
    m = registry.bind_text(m, Kind::metric)->canonical();
    if (!metric_names.insert(m).second) throw UsageError(fmt::format("metric '{}' is given twice", m));
  }
  plan.study_ = std::move(study);
  return plan;
}

std::size_t StudyPlan::total_runs() const noexcept {
  std::size_t n = 0;
  for (auto r : records_) n += r;
  return n * study_.estimators.size();
}

StudyPlan::RunKey StudyPlan::key(std::size_t index) const {
  const std::size_t E = study_.estimators.size();
  RunKey k;
  k.estimator = index % E;
  std::size_t rec = index / E;
  for (std::size_t s = 0; s < records_.size(); ++s) {
    if (rec < records_[s]) {
      k.source = s;
      k.record = rec;
      return k;
    }
    rec -= records_[s];
  }
  throw std::logic_error("StudyPlan::key: run index out of range");
}

std::size_t StudyPlan::index(const RunKey& k) const {
  std::size_t rec = 0;
  for (std::size_t s = 0; s < k.source; ++s) rec += records_[s];
  return (rec + k.record) * study_.estimators.size() + k.estimator;
}

std::string StudyPlan::id(const RunKey& k) const {
  return fmt::format("{}/{}/{}", study_.data[k.source].label, k.record, study_.estimators[k.estimator].name);
}

StudyPlan::RunKey StudyPlan::parse_id(std::string_view id) const {
  const auto parts = text::split(id, '/');
  if (parts.size() != 3) throw UsageError(fmt::format("a run id is DATA/RECORD/ESTIMATOR, got '{}'", id));
  RunKey k;
  std::vector<std::string> labels, names;
  for (const auto& s : study_.data) labels.push_back(s.label);
  for (const auto& e : study_.estimators) names.push_back(e.name);
  const auto s = std::find(labels.begin(), labels.end(), parts[0]);
  if (s == labels.end())
    throw UsageError(fmt::format("no data source '{}' in this study (sources: {})", parts[0], text::quoted_list(labels)));
  k.source = static_cast<std::size_t>(s - labels.begin());
  const auto e = std::find(names.begin(), names.end(), parts[2]);
  if (e == names.end())
    throw UsageError(fmt::format("no estimator '{}' in this study (estimators: {})", parts[2], text::quoted_list(names)));
  k.estimator = static_cast<std::size_t>(e - names.begin());
  std::size_t pos = 0;
  unsigned long long r = 0;
  try {
    r = std::stoull(parts[1], &pos);
  } catch (const std::exception&) {
    pos = 0;
  }
  if (pos == 0 || pos != parts[1].size() || r >= records_[k.source])
    throw UsageError(fmt::format("record '{}' of '{}': records are 0 to {}", parts[1], parts[0], records_[k.source] - 1));
  k.record = static_cast<std::size_t>(r);
  return k;
}

bool StudyPlan::in_shard(std::size_t index) const noexcept { return index % shard_count_ == shard_index_; }

// ------------------------------------------------------------------ kit

struct StudyKit::Impl {
  std::vector<Pipeline> pipelines;
  std::vector<std::shared_ptr<DatasetGenerator>> generators;  // null for folders
  struct NamedMetric {
    std::string name;
    std::shared_ptr<Metric> metric;
    std::string summary;  // the schema's one line: what it scores, so what a run needs for it
  };
  std::vector<NamedMetric> metrics;
  bool every_supported = false;  // the study named no metrics
};

StudyKit::StudyKit(const StudyPlan& plan) : impl_(std::make_unique<Impl>()), plan_(&plan) {
  Registry& registry = plan.registry();
  for (const auto& e : plan.study().estimators) impl_->pipelines.push_back(Pipeline::build(e.spec, registry));
  for (const auto& s : plan.study().data)
    impl_->generators.push_back(
        s.folder.empty() ? registry.create<DatasetGenerator>(*registry.bind_text(s.spec, Kind::dataset)) : nullptr);
  std::vector<std::string> names = plan.study().metrics;
  if (names.empty()) {
    impl_->every_supported = true;
    names = registry.names(Kind::metric);
  }
  for (const auto& m : names) {
    const auto bound = registry.bind_text(m, Kind::metric);
    impl_->metrics.push_back({m, registry.create<Metric>(*bound), bound->schema ? bound->schema->summary : std::string()});
  }
}

StudyKit::~StudyKit() = default;

StudyRecord StudyKit::load(std::size_t source, std::size_t record) const {
  const auto& generator = impl_->generators[source];
  if (!generator) return read_folder_record(plan_->files(source)[record]);
  GeneratedData g = generator->generate(record);
  StudyRecord r;
  r.data = std::move(g.data);
  r.truth = std::move(g.truth);
  r.truths = std::move(g.truths);
  r.source = fmt::format("{} #{}", plan_->study().data[source].spec, record);
  return r;
}

namespace {

// The first line of an error's report (spec errors add a caret block below it).
std::string one_line(const std::string& report) {
  const auto nl = report.find('\n');
  return nl == std::string::npos ? report : report.substr(0, nl);
}

json run_head(const StudyPlan& plan, const StudyPlan::RunKey& key) {
  const Study& s = plan.study();
  const std::string& label = s.data[key.source].label;
  const std::string& name = s.estimators[key.estimator].name;
  return {{"id", plan.id(key)},
          {"data", label},
          {"record", key.record},
          {"estimator", name},
          {"seed", study_run_seed(s.seed, label, key.record, name)}};
}

void fail(json& line, const char* kind, const std::string& message) {
  line["status"] = kind;
  line["error"] = message;
  line["metrics"] = json::object();
}

}  // namespace

namespace {

std::string shell_quote(const std::string& text) {
  std::string out = "'";
  for (char c : text) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

// The `bayesid fit` command that reproduces a run on a record file (folder sources).
std::string fit_command(const Study& s, const StudyPlan::RunKey& key, const std::string& file, std::uint64_t seed) {
  std::string cmd = fmt::format("bayesid fit --spec {} --data {}", shell_quote(s.estimators[key.estimator].spec),
                                shell_quote(file));
  const fs::path truth = truth_file_of(file);
  std::error_code ec;
  if (fs::exists(truth, ec)) cmd += " --truth " + shell_quote(truth.string());
  cmd += fmt::format(" --seed {}", seed);
  if (s.split > 0) cmd += fmt::format(" --split {}", s.split);
  if (s.detrend) cmd += " --detrend";
  return cmd;
}

}  // namespace

json StudyKit::run(const StudyPlan::RunKey& key, const StudyRecord& record, json* full) const {
  const auto start = std::chrono::steady_clock::now();
  json line = run_head(*plan_, key);
  line["source"] = record.source;
  const Study& s = plan_->study();
  if (!s.data[key.source].folder.empty())
    line["command"] = fit_command(s, key, record.source, line["seed"].get<std::uint64_t>());
  try {
    RunOptions options;
    options.seed = line["seed"].get<std::uint64_t>();
    options.truth = record.truth;
    options.truths = record.truths;
    options.detrend = s.detrend;
    if (s.split > 0) {
      options.validate_from = split_rows(s.split, record.data.samples(), record.source);
    }
    const json result = impl_->pipelines[key.estimator].run(record.data, options).to_json();
    const MetricInput input{result, record.data, record.truth, options.validate_from};
    json metrics = json::object();
    for (const auto& [name, metric, summary] : impl_->metrics) {
      if (!metric->supports(input)) {
        if (impl_->every_supported) continue;
        throw DataError(fmt::format("metric '{}' does not apply to this run of {} ({}): the record or the "
                                    "estimator lacks what it scores",
                                    name, s.estimators[key.estimator].name, summary),
                        record.source);
      }
      double v = 0;
      try {
        v = metric->score(input);
      } catch (const Error& e) {
        throw DataError(fmt::format("metric '{}': {}", name, one_line(e.what())), record.source);
      }
      if (!std::isfinite(v)) throw NumericalError(fmt::format("metric '{}' is not finite", name));
      metrics[name] = v;
    }
    line["status"] = "ok";
    line["metrics"] = std::move(metrics);
    if (result.contains("hyperparameters")) line["hyperparameters"] = result["hyperparameters"];
    if (result.contains("sigma2")) line["sigma2"] = result["sigma2"];
    if (result.contains("timing") && result["timing"].contains("total")) line["timing"]["fit"] = result["timing"]["total"];
    if (full) *full = result;
  } catch (const Error& e) {
    fail(line, e.kind(), one_line(e.report()));
  } catch (const std::bad_alloc&) {
    fail(line, "numerical", "out of memory");
  } catch (const std::exception& e) {
    fail(line, "internal", one_line(e.what()));
  }
  line["timing"]["run"] = seconds_since(start);
  return line;
}

json StudyKit::run(const StudyPlan::RunKey& key, json* full) const {
  const auto start = std::chrono::steady_clock::now();
  StudyRecord record;
  try {
    record = load(key.source, key.record);
  } catch (const Error& e) {
    json line = run_head(*plan_, key);
    fail(line, e.kind(), one_line(e.report()));
    line["timing"]["run"] = seconds_since(start);
    return line;
  }
  const double load_seconds = seconds_since(start);
  json line = run(key, record, full);
  line["timing"]["load"] = load_seconds;
  line["timing"]["run"] = line["timing"]["run"].get<double>() + load_seconds;
  return line;
}

int StudyOutcome::exit_code() const noexcept {
  if (error_code != 0) return error_code;
  if (done < total) return study_exit_incomplete;
  if (failed > 0) return study_exit_failed_runs;
  return 0;
}

}  // namespace bayesid
