// A host program: a registry it owns, one pipeline from a spec string, one record from a
// CSV file or built in memory, the typed result and its JSON, every library error caught
// as bayesid::Error.
//
//   bayesid_host SPEC FILE.csv     prints the fit of FILE's columns u, y as JSON
//   bayesid_host SPEC -            the same for a record built in memory (y = 0.5 u(t−1) + …)
//
// The typed fields go to stderr (one line each), the JSON — what `bayesid fit` prints —
// to stdout.
#include <bayesid/bayesid.hpp>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: bayesid_host SPEC FILE.csv|-\n";
    return 2;
  }
  try {
    // A registry of our own: the plugins beside libbayesid.so and on BAYESID_PLUGIN_PATH.
    // One that cannot be loaded is reported here, not thrown; the others load.
    bayesid::PluginReport report;
    const std::shared_ptr<bayesid::Registry> registry = bayesid::make_registry(&report);
    for (const auto& p : report.problems) std::cerr << "warning: " << p.file << " not loaded: " << p.reason << "\n";

    // A pipeline is immutable: build it once, run it many times, from several threads too.
    const bayesid::Pipeline pipeline = bayesid::Pipeline::build(argv[1], registry);

    const std::string file = argv[2];
    bayesid::Dataset data;
    if (file == "-") {
      // u(t) = sin(0.3 t) + cos(1.7 t), y(t) = 0.5 u(t−1) + 0.25 u(t−2): checked like a file.
      std::vector<double> u(400), y(400, 0.0);
      for (std::size_t t = 0; t < u.size(); ++t) u[t] = std::sin(0.3 * double(t)) + std::cos(1.7 * double(t));
      for (std::size_t t = 1; t < y.size(); ++t) y[t] = 0.5 * u[t - 1] + (t >= 2 ? 0.25 * u[t - 2] : 0.0);
      data = bayesid::Dataset::from(u, y, "in-memory");
    } else {
      data = bayesid::select(bayesid::read_table(file));  // columns u and y
    }

    bayesid::RunOptions options;  // seed, truth, validation split, detrending
    const bayesid::Result result = pipeline.run(data, options);

    const bayesid::OutputResult& out = result.output();
    std::cerr << "spec " << result.spec << "\n";
    std::cerr << "g " << out.g.rows() << " x " << out.g.cols() << ", g(0) " << (out.g.size() ? out.g(0, 0) : NAN)
              << "\n";
    for (const auto& h : out.hyperparameters) std::cerr << "eta " << h.name << " " << h.value << "\n";
    if (out.sigma2) std::cerr << "sigma2 " << *out.sigma2 << "\n";
    if (out.evidence) std::cerr << "evidence " << *out.evidence << "\n";
    std::cerr << "seconds " << result.seconds << "\n";
    std::cout << result.dump() << "\n";  // the JSON of `bayesid fit`
    return 0;
  } catch (const bayesid::SpecError& e) {  // report(): "spec error: …", the spec, a caret line
    std::cerr << e.report() << "\n";
    return 2;
  } catch (const bayesid::Error& e) {  // data, plugin, numerical, output errors
    std::cerr << "error: " << e.what() << "\n";
    return 3;
  }
}
