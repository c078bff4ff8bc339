// Records built in memory by a host program go through the same checks as the readers'
// (issue: a Dataset with several columns and no names crashed while the estimate was
// published; mismatched rows were std::invalid_argument; NaN surfaced as a least-squares
// NumericalError instead of a DataError naming the row).
#include <doctest/doctest.h>

#include <bayesid/error.hpp>
#include <limits>

#include "common.hpp"

using namespace stages_test;

namespace {

// Two inputs, two outputs, no names: y1 = g * u1, y2 = g * u2 plus noise.
bayesid::Dataset unnamed_two_by_two(Index N) {
  const VectorXd g = damped(10);
  const bayesid::Dataset a = fir_record(g, N, 0.1, 1), b = fir_record(g, N, 0.1, 2);
  bayesid::Dataset d;
  d.u.resize(N, 2);
  d.y.resize(N, 2);
  d.u << a.u, b.u;
  d.y << a.y, b.y;
  return d;
}

std::string data_error(const bayesid::Pipeline& p, const bayesid::Dataset& d) {
  try {
    (void)p.run(d);
  } catch (const bayesid::DataError& e) {
    return e.what();
  }
  return "no DataError";
}

}  // namespace

TEST_CASE("an unnamed record with two inputs and two outputs is estimated, its columns named u1, u2 and y1, y2") {
  const nlohmann::json r = run("fir(n=10) | ml | eb", unnamed_two_by_two(300));
  CHECK(r.at("data").at("inputs") == nlohmann::json({"u1", "u2"}));
  CHECK(r.at("data").at("outputs") == nlohmann::json({"y1", "y2"}));
  REQUIRE(r.at("outputs").size() == 2);
  CHECK(r.at("outputs").at(0).at("output") == "y1");
  CHECK(r.at("outputs").at(1).at("g").contains("u2"));
}

TEST_CASE("an unnamed single-input record gets the names u and y, as the readers give a headerless file") {
  bayesid::Dataset d = fir_record(damped(10), 200, 0.1, 3);
  d.input_names.clear();
  d.output_names.clear();
  const nlohmann::json r = run("fir(n=10) | ml | eb", d);
  CHECK(r.at("data").at("inputs") == nlohmann::json({"u"}));
  CHECK(r.at("data").at("outputs") == nlohmann::json({"y"}));
}

TEST_CASE("malformed in-memory records are DataErrors that say what is wrong, before any estimation") {
  const bayesid::Pipeline p = build("fir(n=10) | ml | eb");
  const bayesid::Dataset good = fir_record(damped(10), 200, 0.1, 4);

  bayesid::Dataset d = good;
  d.y.conservativeResize(150, Eigen::NoChange);
  CHECK(contains(data_error(p, d), "the inputs have 200 rows and the outputs 150"));

  d = good;
  d.y.resize(200, 0);
  d.output_names.clear();
  CHECK(contains(data_error(p, d), "no output column"));

  d = good;
  d.input_names = {"u", "v"};
  CHECK(contains(data_error(p, d), "2 input names for 1 input column"));

  d = unnamed_two_by_two(200);
  d.input_names = {"u", "u"};
  CHECK(contains(data_error(p, d), "two input columns are both named 'u'"));

  d = good;
  d.u(41, 0) = std::numeric_limits<double>::quiet_NaN();
  const std::string nan = data_error(p, d);
  CHECK(contains(nan, "NaN in column 'u' at sample 42"));

  d = good;
  d.y(7, 0) = std::numeric_limits<double>::infinity();
  CHECK(contains(data_error(p, d), "an infinite value in column 'y' at sample 8"));
}

TEST_CASE("a separate validation record is checked like the estimation record") {
  const bayesid::Pipeline p = build("fir(n=10) | ml | eb");
  const bayesid::Dataset good = fir_record(damped(10), 200, 0.1, 5);
  bayesid::RunOptions options;
  bayesid::Dataset v = fir_record(damped(10), 100, 0.1, 6);
  v.y(3, 0) = std::numeric_limits<double>::quiet_NaN();
  options.validation = v;
  CHECK_THROWS_AS((void)p.run(good, options).to_json(), bayesid::DataError);
}
