// The host API (bayesid/bayesid.hpp, docs/embedding.md): the typed Result against the
// document it reads, Dataset::from, host-owned registries that report instead of throw.
#include <doctest/doctest.h>

#include <bayesid/bayesid.hpp>
#include <cstdlib>
#include <fstream>
#include <thread>

#include "common.hpp"
#include "support.hpp"

using namespace stages_test;
namespace fs = std::filesystem;

namespace {

MatrixXd json_columns(const nlohmann::json& g, const std::vector<std::string>& inputs) {
  if (g.is_array()) return MatrixXd(vec(g));
  MatrixXd out(static_cast<Index>(g.at(inputs[0]).size()), static_cast<Index>(inputs.size()));
  for (std::size_t i = 0; i < inputs.size(); ++i) out.col(static_cast<Index>(i)) = vec(g.at(inputs[i]));
  return out;
}

// Every typed field equals the document's (bit for bit), for one output channel.
void check_channel(const bayesid::OutputResult& o, const nlohmann::json& c, const std::vector<std::string>& inputs) {
  CHECK(o.inputs == inputs);
  CHECK(o.g == json_columns(c.at("g"), inputs));
  CHECK(o.theta == vec(c.at("theta")));
  const auto order = c.at("hyperparameter_order").get<std::vector<std::string>>();
  REQUIRE(o.hyperparameters.size() == order.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    CHECK(o.hyperparameters[i].name == order[i]);
    CHECK(o.hyperparameters[i].value == c.at("hyperparameters").at(order[i]).get<double>());
    CHECK(o.hyperparameter(order[i]) == o.hyperparameters[i].value);
  }
  CHECK(o.sigma2 == c.at("sigma2").get<double>());
}

}  // namespace

TEST_CASE("the typed Result holds the document's figures: one output, several inputs, several outputs") {
  const bayesid::Dataset d = fir_record(damped(15, 0.7), 300, 0.2, 11);
  bayesid::RunOptions options;
  options.truth = MatrixXd(damped(15, 0.7));
  options.validate_from = 240;
  const bayesid::Result r = build("fir(n=15, kernel=tc) | ml | eb").run(d, options);
  const nlohmann::json& j = r.to_json();
  CHECK(r.spec == j.at("spec").get<std::string>());
  CHECK(r.version == bayesid::version());
  CHECK(r.samples == 300);
  CHECK(r.input_names == std::vector<std::string>{"u"});
  REQUIRE(r.outputs.size() == 1);
  const bayesid::OutputResult& o = r.output();
  check_channel(o, j, {"u"});
  CHECK(o.name == "y");
  CHECK(o.g.rows() == 15);
  CHECK(o.hyperparameters[0].name == "lambda");  // prior order, not alphabetical
  CHECK(o.evidence == j.at("evidence").get<double>());
  CHECK(r.evidence == o.evidence);
  REQUIRE(o.fit.size() == 1);
  CHECK(o.fit(0) == j.at("fit").get<double>());
  REQUIRE(o.validation);
  CHECK(o.validation->rows == 60);
  CHECK(o.validation->simulation_fit == j.at("validation").at("simulation_fit").get<double>());
  CHECK(r.seconds == j.at("timing").at("total").get<double>());
  CHECK(r.seconds > 0);
  CHECK_THROWS_AS((void)o.hyperparameter("gamma"), bayesid::UsageError);
  CHECK(nlohmann::json::parse(r.diagnostics()).contains("ml"));
  // The text round trip.
  const bayesid::Result back = bayesid::Result::parse(r.dump());
  CHECK(back.to_json() == j);
  CHECK(back.output().g == o.g);

  // Two inputs, two outputs (per-output channels), named as the record names them.
  MatrixXd u(200, 2), y(200, 2);
  std::mt19937_64 rng(4);
  std::normal_distribution<double> normal;
  for (Index t = 0; t < 200; ++t) {
    u(t, 0) = normal(rng);
    u(t, 1) = normal(rng);
  }
  for (Index t = 0; t < 200; ++t) {
    y(t, 0) = (t ? 0.5 * u(t - 1, 0) + 0.2 * u(t - 1, 1) : 0.0) + 0.05 * normal(rng);
    y(t, 1) = (t ? u(t - 1, 1) - 0.3 * u(t - 1, 0) : 0.0) + 0.05 * normal(rng);
  }
  const bayesid::Dataset mimo = bayesid::Dataset::from(u, y, {"a", "b"}, {"p", "q"}, "mimo");
  const bayesid::Pipeline p =
      bayesid::Pipeline::build("fir(n=5, kernel=tc) | ml | eb", bayesid::Registry::instance(), mimo.slice(0, 0));
  const bayesid::Result m = p.run(mimo);
  REQUIRE(m.outputs.size() == 2);
  for (std::size_t k = 0; k < 2; ++k) check_channel(m.outputs[k], m.to_json().at("outputs")[k], {"a", "b"});
  CHECK(m.output("q").name == "q");
  CHECK(m.output("q").g(0, 0) == doctest::Approx(-0.3).epsilon(0.2));  // lag 1
  CHECK(m.output("q").hyperparameters[0].name == "u1.lambda");  // kernels are named by input position
  CHECK_THROWS_AS((void)m.output(), bayesid::UsageError);
  CHECK_THROWS_AS((void)m.output("y"), bayesid::UsageError);
  CHECK(bayesid::Result::parse(m.dump()).to_json() == m.to_json());

  // A stream's result is a Result too.
  bayesid::PipelineStream s(build("fir(n=15, kernel=tc) | online(every=50, init=100)"), d.slice(0, 0));
  (void)s.push(d);
  const bayesid::Result sr = s.finish();
  CHECK(sr.output().g.rows() == 15);
  CHECK(sr.to_json().at("data").at("stream").get<bool>());
}

TEST_CASE("a document that is not a result is a DataError naming the source") {
  CHECK_THROWS_AS((void)bayesid::Result::parse("not json", "x.json"), bayesid::DataError);
  CHECK_THROWS_AS((void)bayesid::Result::parse("{\"spec\": 1}", "x.json"), bayesid::DataError);
  try {
    (void)bayesid::Result::parse("{\"data\": {}}", "x.json");
    FAIL("no error");
  } catch (const bayesid::DataError& e) {
    CHECK(e.file() == "x.json");
  }
}

TEST_CASE("Dataset::from checks like the readers: shapes, names, finite cells") {
  const std::vector<double> u = {1, 2, 3, 4}, y = {0, 1, 2, 3}, short_y = {1, 2};
  const bayesid::Dataset d = bayesid::Dataset::from(u, y);
  CHECK(d.input_names == std::vector<std::string>{"u"});
  CHECK(d.y(3, 0) == 3.0);
  CHECK(d.source == "memory");
  CHECK_THROWS_AS((void)bayesid::Dataset::from(u, short_y), bayesid::DataError);
  std::vector<double> nan = u;
  nan[2] = std::nan("");
  try {
    (void)bayesid::Dataset::from(nan, y, "mine");
    FAIL("no error");
  } catch (const bayesid::DataError& e) {
    CHECK(e.row() == 3);
    CHECK(e.file() == "mine");
  }
  const MatrixXd two = MatrixXd::Ones(4, 2);
  CHECK(bayesid::Dataset::from(two, two).input_names == std::vector<std::string>{"u1", "u2"});
  CHECK_THROWS_AS((void)bayesid::Dataset::from(two, two, {"only-one"}), bayesid::DataError);
  CHECK_THROWS_AS((void)bayesid::Dataset::from(two, MatrixXd(4, 0)), bayesid::DataError);
  // Strided storage (a row-major block) is copied into the record.
  Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor> rows(4, 2);
  rows << 1, 0, 2, 1, 3, 2, 4, 3;
  const bayesid::Dataset r = bayesid::Dataset::from(rows.col(0), rows.col(1));
  CHECK(r.u.col(0) == d.u.col(0));
  CHECK(r.y.col(0) == d.y.col(0));
}

TEST_CASE("a host-owned registry reports the plugins it cannot load and keeps the others") {
  const fs::path tmp = fs::temp_directory_path() / fmt::format("bayesid-host-{}", ::getpid());
  fs::create_directories(tmp / "junk");
  { std::ofstream(tmp / "junk" / "bayesid_junk.so") << "not a shared library"; }
  // A shared library that is no bayesid plugin: skipped, not a problem.
  fs::copy_file(bayesid::test::plugin_build_dir() / ".." / ".." / "libbayesid_rbd.so", tmp / "junk" / "libother.so",
                fs::copy_options::overwrite_existing);
  // The build's plugins twice: every component of the second copy is a duplicate.
  fs::create_directories(tmp / "again");
  fs::copy_file(bayesid::test::plugin_build_dir() / "bayesid_kernel_tc.so", tmp / "again" / "bayesid_kernel_tc.so",
                fs::copy_options::overwrite_existing);
  bayesid::PluginReport report;
  auto registry = bayesid::make_registry({bayesid::test::plugin_build_dir(), tmp / "junk", tmp / "again"}, &report);
  CHECK(report.folders.size() == 3);
  CHECK(report.plugins.size() > 5);
  // The junk file (not a shared library) and the duplicate, each with its reason (without
  // the file's name again).
  REQUIRE(report.problems.size() == 2);
  CHECK(report.problems[0].file.find("bayesid_junk.so") != std::string::npos);
  CHECK(report.problems[0].reason.find("cannot load") == 0);
  CHECK(report.problems[1].file.find("again") != std::string::npos);
  CHECK(report.problems[1].reason.find("kernel 'tc' is already provided") == 0);
  REQUIRE(report.skipped.size() == 1);
  CHECK(report.skipped[0].file.find("libother.so") != std::string::npos);
  CHECK_FALSE(report.ok());

  // The pipeline keeps its registry alive; it fits what the process registry fits.
  const bayesid::Pipeline p = bayesid::Pipeline::build("fir(n=10, kernel=tc) | ml | eb", registry);
  const std::weak_ptr<bayesid::Registry> weak = registry;
  registry.reset();
  CHECK_FALSE(weak.expired());
  const bayesid::Dataset d = fir_record(damped(10), 150, 0.2, 3);
  const bayesid::Result mine = p.run(d);
  CHECK(mine.output().g == build("fir(n=10, kernel=tc) | ml | eb").run(d).output().g);
  CHECK_THROWS_AS((void)bayesid::Pipeline::build("fir(n=10) | ls", std::shared_ptr<bayesid::Registry>()),
                  bayesid::UsageError);

  // The default folders, with a BAYESID_PLUGIN_PATH entry that names nothing: reported.
  ::setenv("BAYESID_PLUGIN_PATH", (tmp / "missing").c_str(), 1);
  bayesid::PluginReport env_report;
  const auto defaults = bayesid::make_registry(&env_report);
  ::setenv("BAYESID_PLUGIN_PATH", "", 1);
  REQUIRE(env_report.problems.size() == 1);
  CHECK(env_report.problems[0].reason.find("does not exist") != std::string::npos);
  CHECK(env_report.plugins.size() == report.plugins.size());
  CHECK_NOTHROW((void)bayesid::Pipeline::build("fir(n=10, kernel=tc) | ml | eb", defaults));
  fs::remove_all(tmp);
}

TEST_CASE("the host header keeps the SDK's interfaces and the JSON library out") {
  CHECK(BAYESID_VERSION_NUMBER == 10000 * BAYESID_VERSION_MAJOR + 100 * BAYESID_VERSION_MINOR + BAYESID_VERSION_PATCH);
  CHECK(std::string(BAYESID_VERSION_STRING) == bayesid::version());
  CHECK(BAYESID_PLUGIN_API_VERSION == bayesid::plugin_api_version);
}

namespace bayesid_lean {
int lean_header_version();
}

TEST_CASE("a translation unit with the host header alone compiles and links") {
  CHECK(bayesid_lean::lean_header_version() == BAYESID_VERSION_NUMBER);
}
