// Shared by tests/rff: a model's rows_at (plugin API 13) against its statistics_at directions.
#pragma once

#include <bayesid/core.hpp>
#include <bayesid/interfaces.hpp>
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace bayesid::test {

/// rows_at gives the statistics of statistics_at, and MarginalLikelihood::evaluate with those
/// rows the value and gradient it gives with ∂Stats/∂η_j, on the fast and the generic path.
/// Returns the rows for further checks.
inline RowDirections check_rows_match_stats(const Model& m, const Dataset& data, Eigen::Index output,
                                            const Prior& prior, const Eigen::VectorXd& eta, double sigma2) {
  std::vector<Stats> dirs;
  const Stats by_stats = m.statistics_at(data, output, eta, &dirs);
  Stats by_rows;
  RowDirections rows;
  REQUIRE(m.rows_at(data, output, eta, by_rows, rows));
  CHECK((by_rows.R - by_stats.R).norm() <= 1e-14 * by_stats.R.norm());
  CHECK(by_rows.n == by_stats.n);
  REQUIRE(static_cast<Eigen::Index>(rows.dphi.size()) == eta.size());
  MarginalLikelihood a(by_stats, prior), b(by_rows, prior);
  for (const bool generic : {false, true}) {
    CAPTURE(generic);
    a.force_generic(generic);
    b.force_generic(generic);
    Evidence ea, eb;
    a.evaluate(eta, sigma2, dirs, ea);
    b.evaluate(eta, sigma2, rows, eb);
    CHECK(eb.fast_path == ea.fast_path);
    CHECK(std::abs(eb.value - ea.value) <= 1e-12 * std::abs(ea.value));
    for (Eigen::Index j = 0; j < eta.size(); ++j) {
      CAPTURE(j);
      CHECK(std::abs(eb.d_eta(j) - ea.d_eta(j)) <= 1e-9 * std::max(1.0, std::abs(ea.d_eta(j))));
    }
  }
  return rows;
}

}  // namespace bayesid::test
