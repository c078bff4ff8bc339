// Study summaries (summary.json, summary.txt), boxplots drawn by gnuplot, and merging
// shard folders.
#include <fcntl.h>
#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "bayesid/error.hpp"
#include "bayesid/pipeline.hpp"
#include "bayesid/registry.hpp"
#include "study_internal.hpp"
#include "text.hpp"

namespace bayesid {

namespace fs = std::filesystem;
using nlohmann::json;

SampleStats sample_stats(std::vector<double> v) {
  SampleStats s;
  s.n = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  // Linear interpolation between order statistics at h = (n − 1) p (R type 7, NumPy default).
  const auto quantile = [&](double p) {
    const double h = static_cast<double>(v.size() - 1) * p;
    const auto lo = static_cast<std::size_t>(std::floor(h));
    const std::size_t hi = std::min(lo + 1, v.size() - 1);
    return v[lo] + (h - static_cast<double>(lo)) * (v[hi] - v[lo]);
  };
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / static_cast<double>(v.size());
  double ss = 0;
  for (double x : v) ss += (x - s.mean) * (x - s.mean);
  s.std = v.size() > 1 ? std::sqrt(ss / static_cast<double>(v.size() - 1)) : 0.0;
  s.median = quantile(0.5);
  s.q1 = quantile(0.25);
  s.q3 = quantile(0.75);
  s.min = v.front();
  s.max = v.back();
  return s;
}

namespace {

// Metric names in the order the study gives them, else in name order.
std::vector<std::string> metric_order(const StudyPlan& plan, const std::vector<json>& runs) {
  if (!plan.study().metrics.empty()) return plan.study().metrics;
  std::set<std::string> names;
  for (const auto& r : runs)
    if (r.contains("metrics"))
      for (const auto& [k, v] : r["metrics"].items()) names.insert(k);
  std::vector<std::string> out(names.begin(), names.end());
  // fit first: it is what the thesis' tables are about.
  const auto fit = std::find(out.begin(), out.end(), "fit");
  if (fit != out.end()) std::rotate(out.begin(), fit, fit + 1);
  return out;
}

// Values of every metric per (source, estimator), from the runs of this plan.
using Values = std::map<std::pair<std::size_t, std::size_t>, std::map<std::string, std::vector<double>>>;

}  // namespace

json summarize(const StudyPlan& plan, const std::vector<json>& runs) {
  const Study& study = plan.study();
  const std::size_t S = study.data.size(), E = study.estimators.size();
  std::vector<std::size_t> count(S * E, 0), failed(S * E, 0);
  std::vector<std::map<std::string, std::vector<double>>> values(S * E);
  std::map<std::string, std::size_t> errors;  // status → count
  for (const auto& r : runs) {
    const auto key = plan.parse_id(r.at("id").get<std::string>());
    const std::size_t g = key.source * E + key.estimator;
    ++count[g];
    if (r["status"] != "ok") {
      ++failed[g];
      ++errors[r["status"].get<std::string>()];
      continue;
    }
    for (const auto& [name, v] : r["metrics"].items()) values[g][name].push_back(v.get<double>());
  }
  const std::vector<std::string> metrics = metric_order(plan, runs);
  json groups = json::array();
  std::size_t total_failed = 0;
  for (std::size_t s = 0; s < S; ++s)
    for (std::size_t e = 0; e < E; ++e) {
      const std::size_t g = s * E + e;
      json m = json::object();
      for (const auto& name : metrics) {
        const auto it = values[g].find(name);
        if (it == values[g].end()) continue;
        const SampleStats st = sample_stats(it->second);
        m[name] = {{"n", st.n},         {"mean", st.mean}, {"std", st.std}, {"median", st.median},
                   {"q1", st.q1},       {"q3", st.q3},     {"min", st.min}, {"max", st.max}};
      }
      total_failed += failed[g];
      groups.push_back({{"data", study.data[s].label},
                        {"estimator", study.estimators[e].name},
                        {"runs", count[g]},
                        {"failed", failed[g]},
                        {"metrics", std::move(m)}});
    }
  std::size_t shard_total = 0;
  for (std::size_t i = 0; i < plan.total_runs(); ++i)
    if (plan.in_shard(i)) ++shard_total;
  return {{"total", shard_total}, {"done", runs.size()}, {"failed", total_failed}, {"errors", errors},
          {"metrics", metrics},   {"groups", groups}};
}

std::string summary_table(const json& summary) {
  // Rows: data labels in order; columns: estimators in order.
  std::vector<std::string> rows, cols;
  for (const auto& g : summary["groups"]) {
    const auto d = g["data"].get<std::string>(), e = g["estimator"].get<std::string>();
    if (std::find(rows.begin(), rows.end(), d) == rows.end()) rows.push_back(d);
    if (std::find(cols.begin(), cols.end(), e) == cols.end()) cols.push_back(e);
  }
  const auto cell_of = [&](const std::string& d, const std::string& e) -> const json& {
    for (const auto& g : summary["groups"])
      if (g["data"] == d && g["estimator"] == e) return g;
    throw std::logic_error("summary_table: missing group");
  };
  std::string out = fmt::format("{} of {} runs done, {} failed\n", summary["done"].get<std::size_t>(),
                                summary["total"].get<std::size_t>(), summary["failed"].get<std::size_t>());
  const auto table = [&](const std::string& title, const std::function<std::string(const json&)>& cell) {
    std::vector<std::vector<std::string>> grid;
    grid.push_back({""});
    for (const auto& c : cols) grid[0].push_back(c);
    for (const auto& r : rows) {
      std::vector<std::string> line{r};
      for (const auto& c : cols) line.push_back(cell(cell_of(r, c)));
      grid.push_back(std::move(line));
    }
    std::vector<std::size_t> width(cols.size() + 1, 0);
    for (const auto& line : grid)
      for (std::size_t i = 0; i < line.size(); ++i) width[i] = std::max(width[i], line[i].size());
    out += "\n" + title + "\n";
    for (const auto& line : grid) {
      std::string l = fmt::format("  {:<{}}", line[0], width[0]);
      for (std::size_t i = 1; i < line.size(); ++i) l += fmt::format("   {:>{}}", line[i], width[i]);
      out += l + "\n";
    }
  };
  for (const auto& m : summary["metrics"]) {
    const std::string name = m.get<std::string>();
    table(fmt::format("{} — mean ± std (median)", name), [&](const json& g) -> std::string {
      if (!g["metrics"].contains(name)) return "-";
      const json& s = g["metrics"][name];
      return fmt::format("{:.4g} ± {:.3g} ({:.4g})", s["mean"].get<double>(), s["std"].get<double>(),
                         s["median"].get<double>());
    });
  }
  if (summary["failed"].get<std::size_t>() > 0)
    table("failed runs", [](const json& g) { return fmt::format("{} of {}", g["failed"].get<std::size_t>(), g["runs"].get<std::size_t>()); });
  return out;
}

// ------------------------------------------------------------------ gnuplot

std::string run_gnuplot(const std::string& script) {
  char script_name[] = "/tmp/bayesid-gnuplot-XXXXXX";
  const int fd = ::mkstemp(script_name);
  if (fd < 0) throw DataError("cannot create a temporary file for the gnuplot script");
  const std::string err_name = std::string(script_name) + ".err";
  const auto cleanup = [&] {
    ::unlink(script_name);
    ::unlink(err_name.c_str());
  };
  if (::write(fd, script.data(), script.size()) != static_cast<ssize_t>(script.size())) {
    ::close(fd);
    cleanup();
    throw DataError("cannot write the gnuplot script");
  }
  ::close(fd);
  // The names are ours (no quotes in them): popen's shell is safe here.
  const std::string command = fmt::format("gnuplot '{}' 2>'{}'", script_name, err_name);
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) {
    cleanup();
    throw DataError("cannot run gnuplot");
  }
  std::string image;
  char buf[65536];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) image.append(buf, n);
  const int status = ::pclose(pipe);
  std::string err;
  if (FILE* e = std::fopen(err_name.c_str(), "r")) {
    while ((n = std::fread(buf, 1, sizeof buf, e)) > 0) err.append(buf, n);
    std::fclose(e);
  }
  cleanup();
  if (status != 0 || image.empty()) {
    if (WIFEXITED(status) && WEXITSTATUS(status) == 127)
      throw DataError("gnuplot is not installed (Debian: gnuplot-nox); use --plot none to skip the plots");
    std::string first;
    for (const auto& line : text::split(err, '\n'))
      if (!text::trim(line).empty()) first = std::string(text::trim(line));
    throw DataError(fmt::format("gnuplot failed{}", first.empty() ? "" : ": " + first));
  }
  return image;
}

namespace {

std::string gp_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

// One boxplot per metric: x groups are the data sources, one box per estimator.
std::string boxplot_script(const std::string& metric, const StudyPlan& plan, const Values& values,
                           const std::string& format) {
  const Study& study = plan.study();
  const std::size_t S = study.data.size(), E = study.estimators.size();
  // A readable axis: the whiskers' extent; runs far beyond it (more than one whisker
  // span) are left off the axis and counted in a label, as the thesis does.
  double lo = INFINITY, hi = -INFINITY, wlo = INFINITY, whi = -INFINITY;
  for (const auto& [key, m] : values) {
    const auto it = m.find(metric);
    if (it == m.end() || it->second.empty()) continue;
    const SampleStats st = sample_stats(it->second);
    const double iqr = st.q3 - st.q1;
    double a = st.max, b = st.min;  // whisker ends: the most extreme values within 1.5 IQR
    for (double v : it->second) {
      if (v >= st.q1 - 1.5 * iqr) a = std::min(a, v);
      if (v <= st.q3 + 1.5 * iqr) b = std::max(b, v);
    }
    wlo = std::min({wlo, a, st.q1});  // with few runs an interpolated quartile can lie beyond a whisker
    whi = std::max({whi, b, st.q3});
    lo = std::min(lo, st.min);
    hi = std::max(hi, st.max);
  }
  double span = whi - wlo;
  if (!(span > 0)) span = std::max(1e-12, std::abs(whi) * 0.1 + 1e-12);
  double ylo = lo, yhi = hi;
  std::size_t below = 0, above = 0;
  if (lo < wlo - span) ylo = wlo - 0.5 * span;
  if (hi > whi + span) yhi = whi + 0.5 * span;
  for (const auto& [key, m] : values) {
    const auto it = m.find(metric);
    if (it == m.end()) continue;
    for (double v : it->second) {
      if (v < ylo) ++below;
      if (v > yhi) ++above;
    }
  }
  const double pad = 0.05 * (yhi - ylo > 0 ? yhi - ylo : span);
  ylo -= pad;
  yhi += pad;

  std::string s;
  if (format == "svg") s += "set terminal svg size 960,540 noenhanced font 'sans,11' background rgb 'white'\n";
  else s += "set terminal pngcairo size 960,540 noenhanced font 'sans,10'\n";
  s += fmt::format("set title {}\n", gp_quote(metric + " by data source and estimator"));
  s += fmt::format("set ylabel {}\nset grid ytics\nset key outside right top\n", gp_quote(metric));
  s += "set style fill solid 0.35 border -1\nset style boxplot outliers pointtype 7\nset style data boxplot\n"
       "set pointsize 0.4\n";
  const double width = 0.8 / static_cast<double>(E);
  s += fmt::format("set boxwidth {:.6g}\n", width * 0.85);
  std::string tics;
  for (std::size_t i = 0; i < S; ++i)
    tics += fmt::format("{}{} {}", i ? ", " : "", gp_quote(study.data[i].label), i + 1);
  s += fmt::format("set xtics ({}) scale 0\nset xrange [0.5:{}.5]\n", tics, S);
  s += fmt::format("set yrange [{:.17g}:{:.17g}]\n", ylo, yhi);
  if (below + above > 0) {
    std::string note;
    if (below) note += fmt::format("{} run{} below", below, below == 1 ? "" : "s");
    if (above) note += fmt::format("{}{} run{} above", note.empty() ? "" : ", ", above, above == 1 ? "" : "s");
    s += fmt::format("set bmargin 4\nset label 1 {} at screen 0.01, screen 0.03 left front\n",
                     gp_quote(note + " the axis range (min " + fmt::format("{:.4g}", lo) + ", max " +
                              fmt::format("{:.4g}", hi) + ")"));
  }
  // Data blocks, one per box.
  std::vector<std::string> plots;
  for (std::size_t src = 0; src < S; ++src)
    for (std::size_t e = 0; e < E; ++e) {
      const auto g = values.find({src, e});
      if (g == values.end()) continue;
      const auto it = g->second.find(metric);
      if (it == g->second.end() || it->second.empty()) continue;
      const std::string block = fmt::format("$b{}_{}", src, e);
      s += block + " << EOD\n";
      for (double v : it->second) s += fmt::format("{:.17g}\n", v);
      s += "EOD\n";
      const double x = static_cast<double>(src + 1) + (static_cast<double>(e) - 0.5 * static_cast<double>(E - 1)) * width;
      bool first = true;  // title each estimator once
      for (std::size_t k = 0; k < src; ++k)
        if (values.count({k, e}) && values.at({k, e}).count(metric)) first = false;
      plots.push_back(fmt::format("{} using ({:.6g}):1 lc {} {}", block, x, e + 1,
                                  first ? "title " + gp_quote(study.estimators[e].name) : std::string("notitle")));
    }
  if (plots.empty()) return {};
  s += "plot " + text::join(plots, ", \\\n     ") + "\n";
  return s;
}

void check_image(const std::string& image, const std::string& format, const fs::path& file) {
  const bool ok = format == "svg" ? image.find("<svg") != std::string::npos
                                  : image.size() > 8 && image.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0;
  if (!ok) throw DataError("gnuplot did not produce a " + format + " image", file.string());
}

}  // namespace

json write_summary(const StudyPlan& plan, const fs::path& out, const std::string& plot) {
  const std::vector<json> runs = read_runs(out / "runs.jsonl");
  json summary = summarize(plan, runs);
  write_json_atomically(out / "summary.json", summary);
  write_file_atomically(out / "summary.txt", summary_table(summary));
  if (plot == "none") return summary;
  if (plot != "png" && plot != "svg") throw UsageError(fmt::format("--plot must be png, svg or none, got '{}'", plot));
  Values values;
  for (const auto& r : runs) {
    if (r["status"] != "ok") continue;
    const auto key = plan.parse_id(r["id"].get<std::string>());
    for (const auto& [name, v] : r["metrics"].items()) values[{key.source, key.estimator}][name].push_back(v.get<double>());
  }
  for (const auto& m : summary["metrics"]) {
    const std::string metric = m.get<std::string>();
    const std::string script = boxplot_script(metric, plan, values, plot);
    if (script.empty()) continue;
    const fs::path image_file = out / (metric + "." + plot);
    write_file_atomically(out / (metric + ".gp"),
                          fmt::format("# bayesid study boxplot; redraw with: gnuplot {}.gp > {}.{}\n", metric, metric, plot) +
                              script);
    const std::string image = run_gnuplot(script);
    check_image(image, plot, image_file);
    write_file_atomically(image_file, image);
  }
  return summary;
}

// ------------------------------------------------------------------ merge

StudyOutcome merge_studies(const std::vector<fs::path>& shards, const fs::path& out, const std::string& plot,
                           Registry& registry) {
  if (shards.empty()) throw UsageError("--merge needs the shard folders to join");
  json reference;
  Study study;
  for (const auto& dir : shards) {
    Study s = read_study_folder(dir);
    s.shard.clear();
    const json j = study_to_json(s);
    if (reference.is_null()) {
      reference = j;
      study = s;
    } else if (j != reference) {
      throw UsageError(fmt::format("'{}' holds another study than '{}': only shards of one study can be merged",
                                   dir.string(), shards.front().string()));
    }
  }
  const StudyPlan plan = StudyPlan::prepare(study, registry);
  std::error_code ec;
  if (fs::exists(out / "study.json", ec) || (fs::exists(out, ec) && !fs::is_empty(out, ec)))
    throw UsageError(fmt::format("--out '{}' must be a new or empty folder for the merged study", out.string()));
  fs::create_directories(out, ec);
  if (ec) throw OutputError(fmt::format("cannot create the folder: {}", ec.message()), out.string());
  std::set<std::string> seen;
  std::string lines;
  StudyOutcome outcome;
  outcome.total = plan.total_runs();
  for (const auto& dir : shards)
    for (const auto& run : read_runs(dir / "runs.jsonl")) {
      const std::string id = run["id"].get<std::string>();
      (void)plan.parse_id(id);  // every run must belong to the study
      if (!seen.insert(id).second) continue;
      lines += run.dump() + "\n";
      ++outcome.done;
      if (run["status"] != "ok") ++outcome.failed;
    }
  json file = plan.canonical();
  file["runs"] = plan.total_runs();
  write_json_atomically(out / "study.json", file);
  write_file_atomically(out / "runs.jsonl", lines);
  write_summary(plan, out, plot);
  outcome.interrupted = outcome.done < outcome.total;
  return outcome;
}

}  // namespace bayesid
