// A host program: one pipeline from a spec string, one record from a CSV file and one
// in memory, the result as JSON, every library error caught as bayesid::Error.
//
//   bayesid_host SPEC FILE.csv     prints the fit of FILE's columns u, y
//   bayesid_host SPEC -            the same for a record built in memory (y = 0.5 u(t−1) + …)
#include <bayesid/dataset.hpp>
#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>

#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

namespace {

// A record built in memory: u(t) = sin(0.3 t) + cos(1.7 t), y(t) = 0.5 u(t−1) + 0.25 u(t−2).
bayesid::Dataset in_memory(Eigen::Index n) {
  bayesid::Dataset d;
  d.source = "in-memory";
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(n, 1);
  d.y.resize(n, 1);
  for (Eigen::Index t = 0; t < n; ++t) d.u(t, 0) = std::sin(0.3 * static_cast<double>(t)) + std::cos(1.7 * static_cast<double>(t));
  for (Eigen::Index t = 0; t < n; ++t)
    d.y(t, 0) = (t >= 1 ? 0.5 * d.u(t - 1, 0) : 0.0) + (t >= 2 ? 0.25 * d.u(t - 2, 0) : 0.0);
  return d;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: bayesid_host SPEC FILE.csv|-\n";
    return 2;
  }
  try {
    // The process registry: the plugins installed beside the library, and those on
    // BAYESID_PLUGIN_PATH. A pipeline is immutable: build it once, run it many times
    // (from several threads too: each run has its own workspace).
    bayesid::Registry& registry = bayesid::Registry::instance();
    const bayesid::Pipeline pipeline = bayesid::Pipeline::build(argv[1], registry);
    const std::string file = argv[2];
    const bayesid::Dataset data =
        file == "-" ? in_memory(400) : bayesid::select(bayesid::read_table(file), {"u"}, {"y"});
    bayesid::RunOptions options;
    options.seed = 0;
    const nlohmann::json result = pipeline.run(data, options);
    std::cout << result.dump() << "\n";
    return 0;
  } catch (const bayesid::SpecError& e) {  // with the position in the spec
    std::cerr << "spec error: " << e.what() << "\n";
    return 2;
  } catch (const bayesid::Error& e) {  // data, plugin, numerical, output errors
    std::cerr << "error: " << e.what() << "\n";
    return 3;
  }
}
