// Measured robot data as dataset components (thesis ch. 6, docs/robots.md):
//   mat(file, inputs, outputs)  variables (or column ranges VAR[a:b]) of a MATLAB .mat file,
//                               e.g. SARCOS X_train/Y_train, UR10 urPicknPlace[1:18]/[19:24]
//   panda(folder, window)       the Franka Panda's positions/velocity/torques/time text files,
//                               with q̈ from the measured q̇ by the causal Savitzky–Golay filter
// Each is one record; `bayesid simulate` writes it as CSV, a study uses it as a data source.
#include <fmt/format.h>

#include <algorithm>
#include <bayesid/error.hpp>
#include <bayesid/plugin.hpp>
#include <bayesid/rbd/differentiator.hpp>

#include "readers.hpp"

namespace {

using namespace bayesid;

std::vector<std::string> names(const std::string& prefix, Eigen::Index count) {
  std::vector<std::string> out;
  for (Eigen::Index i = 1; i <= count; ++i) out.push_back(fmt::format("{}{}", prefix, i));
  return out;
}

class MatData final : public DatasetGenerator {
 public:
  MatData(std::string file, robotdata::Selection in, robotdata::Selection out, double ts, std::string spec)
      : file_(std::move(file)), in_(std::move(in)), out_(std::move(out)), ts_(ts), spec_(std::move(spec)) {}
  std::size_t count() const override { return 1; }
  GeneratedData generate(std::size_t index) const override {
    if (index != 0) throw std::out_of_range("mat: one record");
    GeneratedData g;
    g.data.u = robotdata::read_mat(file_, in_);
    g.data.y = robotdata::read_mat(file_, out_);
    if (g.data.u.rows() != g.data.y.rows())
      throw DataError(fmt::format("inputs '{}' have {} rows, outputs '{}' {}", in_.text, g.data.u.rows(), out_.text,
                                  g.data.y.rows()),
                      file_);
    g.data.source = spec_;
    g.data.input_names = names("x", g.data.u.cols());
    g.data.output_names = names("y", g.data.y.cols());
    g.data.ts = ts_;
    return g;
  }

 private:
  std::string file_;
  robotdata::Selection in_, out_;
  double ts_;
  std::string spec_;
};

class PandaData final : public DatasetGenerator {
 public:
  PandaData(std::filesystem::path folder, int window, std::string spec)
      : folder_(std::move(folder)), window_(window), spec_(std::move(spec)) {}
  std::size_t count() const override { return 1; }
  GeneratedData generate(std::size_t index) const override {
    if (index != 0) throw std::out_of_range("panda: one record");
    const Eigen::MatrixXd q = robotdata::read_panda(folder_ / "positions.txt", 7);
    const Eigen::MatrixXd dq = robotdata::read_panda(folder_ / "velocity.txt", 7);
    const Eigen::MatrixXd tau = robotdata::read_panda(folder_ / "torques.txt", 7);
    const Eigen::MatrixXd t = robotdata::read_panda(folder_ / "time.txt", 1);
    const Eigen::Index n = q.rows();
    if (dq.rows() != n || tau.rows() != n || t.rows() != n)
      throw DataError(fmt::format("the Panda files disagree on the number of samples: positions {}, velocity {}, "
                                  "torques {}, time {}",
                                  n, dq.rows(), tau.rows(), t.rows()),
                      folder_.string());
    if (n < 3) throw DataError("fewer than 3 samples", folder_.string());
    // the sampling period: the median time step (the stamps jitter around 1 ms)
    Eigen::VectorXd steps = t.col(0).tail(n - 1) - t.col(0).head(n - 1);
    std::sort(steps.data(), steps.data() + steps.size());
    const double ts = steps(steps.size() / 2);
    if (!(ts > 0.0)) throw DataError("time stamps do not increase", (folder_ / "time.txt").string());
    const rbd::Derivatives d = rbd::causal_derivatives(dq, window_, ts);
    GeneratedData g;
    g.data.source = spec_;
    g.data.u.resize(n, 21);
    g.data.u << q, dq, d.first;
    g.data.y = tau;
    for (const char* p : {"q", "dq", "ddq"})
      for (const auto& s : names(p, 7)) g.data.input_names.push_back(s);
    g.data.output_names = names("tau", 7);
    g.data.ts = ts;
    return g;
  }

 private:
  std::filesystem::path folder_;
  int window_;
  std::string spec_;
};

void register_components(Registry& registry) {
  Schema mat(Kind::dataset, "mat", "measured data from a MATLAB .mat file (libmatio): input and output variables");
  mat.describe("inputs and outputs name real double matrices (rows are samples), or their columns as VAR[first:last] "
               "(1-based, inclusive): SARCOS inputs=X_train, outputs=Y_train; UR10 inputs='urPicknPlace[1:18]', "
               "outputs='urPicknPlace[19:24]'. Inputs are named x1.., outputs y1..");
  mat.add(param::string("file", "the .mat file"));
  mat.add(param::string("inputs", "input variable, or VAR[first:last]"));
  mat.add(param::string("outputs", "output variable, or VAR[first:last]"));
  mat.add(param::real("ts", "sampling period, s (informational)").def(1.0).in(Range::above(0.0)));
  registry.add<DatasetGenerator>(mat, [](const Config& c) -> std::unique_ptr<DatasetGenerator> {
    return std::make_unique<MatData>(c.string("file"), robotdata::parse_selection(c.string("inputs")),
                                     robotdata::parse_selection(c.string("outputs")), c.real("ts"), c.canonical());
  });
  Schema panda(Kind::dataset, "panda",
               "the Franka Panda's measured text files: q, q̇, q̈ (q̈ by a causal Savitzky-Golay fit of q̇) → τ");
  panda.describe("folder holds positions.txt, velocity.txt, torques.txt (7 lines a sample) and time.txt (one line a "
                 "sample). Inputs q1..q7, dq1..dq7, ddq1..ddq7; outputs tau1..tau7; ts the median time step.");
  panda.add(param::string("folder", "the folder of the four text files"));
  panda.add(param::integer("window", "samples in the causal polynomial fit that gives q̈ from q̇").def(15).in(Range::closed(3, 1001)));
  registry.add<DatasetGenerator>(panda, [](const Config& c) -> std::unique_ptr<DatasetGenerator> {
    return std::make_unique<PandaData>(c.string("folder"), static_cast<int>(c.integer("window")), c.canonical());
  });
}

}  // namespace

BAYESID_PLUGIN("robotdata", "0.1.0", register_components)
