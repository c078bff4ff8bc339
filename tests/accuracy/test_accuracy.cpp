// The accuracy claims of the thesis that the batch estimators must reproduce, on fixed
// seeds: kernel-based Empirical Bayes (TC, DC) beats FIR least squares on a D4-like data
// bank (Table 3.1), its fit rises with the record length, and it also wins on measured
// data (the DaISy dryer). The relations are asserted with margins taken from the spread
// across the bank's systems (paired differences and their standard error), never with
// numbers copied from a run; the averages are printed for the log.
#include <fmt/format.h>

#include <bayesid/dataset.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "support.hpp"

namespace {

using Eigen::Index;
using Eigen::VectorXd;

// The bank: 20 systems, SNR 1, rgs input in [0, 0.8] of the Nyquist band. Record i
// of the bank is the same system at every N (the system depends on (seed, i) only).
constexpr int systems = 20;
constexpr std::uint64_t bank_seed = 1;

const std::map<std::string, std::string> estimators = {
    {"LS", "fir(n=100) | ls"},
    {"TC", "fir(n=100, kernel=tc) | ml | eb"},
    {"DC", "fir(n=100, kernel=dc) | ml | eb"},
};

/// Impulse-response fits (eq. 3.27) of one estimator over the bank at record length N.
VectorXd bank_fits(const std::string& estimator, Index N) {
  auto& registry = bayesid::Registry::instance();
  const auto bank = registry.create<bayesid::DatasetGenerator>(*registry.bind_text(
      fmt::format("bank(systems={}, N={}, snr=1, band=0.8, seed={})", systems, N, bank_seed), bayesid::Kind::dataset));
  const auto pipeline = bayesid::Pipeline::build(estimators.at(estimator), registry);
  VectorXd fits(systems);
  for (int i = 0; i < systems; ++i) {
    const bayesid::GeneratedData record = bank->generate(static_cast<std::size_t>(i));
    bayesid::RunOptions options;
    options.truth = record.truth;
    fits(i) = pipeline.run(record.data, options).to_json().at("fit").get<double>();
  }
  return fits;
}

struct Paired {
  double mean = 0;   ///< mean of a − b
  double se = 0;     ///< its standard error s/√n
  int wins = 0;      ///< systems where a > b
};

Paired paired(const VectorXd& a, const VectorXd& b) {
  const VectorXd d = a - b;
  Paired p;
  p.mean = d.mean();
  const double var = (d.array() - p.mean).square().sum() / static_cast<double>(d.size() - 1);
  p.se = std::sqrt(var / static_cast<double>(d.size()));
  p.wins = static_cast<int>((d.array() > 0).count());
  return p;
}

std::string describe(const std::string& what, const Paired& p) {
  return fmt::format("{}: mean difference {:.2f} (standard error {:.2f}, t = {:.1f}), better on {} of {} systems", what,
                     p.mean, p.se, p.mean / p.se, p.wins, systems);
}

}  // namespace

// Rising with N: a paired t statistic above 3 (19 degrees of freedom) has one-sided
// probability below 0.004 if the fits did not change: "rises" from the bank's own spread.
constexpr double clearly = 3.0;
// EB against LS: LS fits of a 100-lag FIR from band-limited input are heavy-tailed (a few
// systems reach fits of −10⁴, which dominate the mean and its standard error), so the
// t statistic is meaningless there. The sign test is not: EB better on at least 16 of 20
// systems has one-sided binomial probability 0.006 if the two were equally good.
constexpr int clear_majority = 16;

double median(VectorXd v) {
  std::sort(v.data(), v.data() + v.size());
  const Index n = v.size();
  return n % 2 ? v(n / 2) : 0.5 * (v(n / 2 - 1) + v(n / 2));
}

TEST_CASE("EB with TC and with DC has a clearly higher average impulse-response fit than FIR least squares (Table 3.1)") {
  const VectorXd ls = bank_fits("LS", 500), tc = bank_fits("TC", 500), dc = bank_fits("DC", 500);
  MESSAGE(fmt::format("N = 500, average fit: LS {:.2f}, TC {:.2f}, DC {:.2f} (medians {:.2f}, {:.2f}, {:.2f})",
                      ls.mean(), tc.mean(), dc.mean(), median(ls), median(tc), median(dc)));
  for (const auto& [name, eb] : {std::pair{"TC", &tc}, std::pair{"DC", &dc}}) {
    const Paired p = paired(*eb, ls);
    MESSAGE(describe(std::string(name) + " − LS", p));
    CHECK(p.wins >= clear_majority);
    CHECK(eb->mean() > ls.mean());
    CHECK(median(*eb) > median(ls));
  }
}

TEST_CASE("the average EB fit rises with the record length N = 250, 500, 2500 (same systems)") {
  std::map<std::string, std::map<Index, VectorXd>> fits;
  for (const std::string& name : std::vector<std::string>{"LS", "TC", "DC"})
    for (const Index N : {250, 500, 2500}) fits[name][N] = bank_fits(name, N);
  std::string table = "impulse-response fit over the bank (20 systems, SNR 1, band 0.8, seed 1), mean (median):\n"
                      "          N = 250             N = 500             N = 2500\n";
  for (const std::string& name : std::vector<std::string>{"LS", "TC", "DC"}) {
    table += fmt::format("  {:<6}", name);
    for (const Index N : {250, 500, 2500})
      table += fmt::format(" {:9.2f} ({:6.2f})", fits[name][N].mean(), median(fits[name][N]));
    table += "\n";
  }
  MESSAGE(table);
  for (const std::string& name : std::vector<std::string>{"TC", "DC"}) {
    const Paired short_to_mid = paired(fits[name][500], fits[name][250]);
    const Paired mid_to_long = paired(fits[name][2500], fits[name][500]);
    MESSAGE(describe(name + " N = 500 − N = 250", short_to_mid));
    MESSAGE(describe(name + " N = 2500 − N = 500", mid_to_long));
    CHECK(short_to_mid.mean > clearly * short_to_mid.se);
    CHECK(mid_to_long.mean > clearly * mid_to_long.se);
  }
}

TEST_CASE("dryer (DaISy): EB's simulation fit on the second half beats FIR least squares") {
  const auto file = bayesid::test::shared_data("daisy/dryer.dat");
  if (!file) {
    MESSAGE("skipped: ../shared/data/daisy/dryer.dat is not available");
    return;
  }
  std::map<std::string, double> fit;
  for (const auto& [name, spec] : estimators) {
    const auto r = bayesid::test::run_cli(
        {"fit", "--spec", spec, "--data", file->string(), "--columns", "u,y", "--split", "0.5", "--detrend"});
    INFO(name << ": " << r.err);
    REQUIRE(r.code == 0);
    const auto j = nlohmann::json::parse(r.out);
    REQUIRE(j["validation"]["rows"] == 500);
    fit[name] = j["validation"]["simulation_fit"].get<double>();
  }
  MESSAGE(fmt::format("dryer, simulation fit on the second half: LS {:.2f}, TC {:.2f}, DC {:.2f}", fit["LS"], fit["TC"],
                      fit["DC"]));
  // One record gives no spread to size a margin with: the claim is the ordering itself.
  CHECK(fit["TC"] > fit["LS"]);
  CHECK(fit["DC"] > fit["LS"]);
}
