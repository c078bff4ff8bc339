// The workspace of Prior's matrix / tridiagonal_inverse / gradient for callers that
// evaluate them many times (MarginalLikelihood): the per-block temporaries, kept.
#pragma once

#include <vector>

#include "bayesid/core.hpp"
#include "bayesid/interfaces.hpp"

namespace bayesid {

// One entry per block (blocks differ in size: sharing one would reallocate).
struct Prior::Scratch {
  std::vector<Eigen::VectorXd> eta;                 // the block's hyperparameters (a copy of a segment)
  std::vector<Eigen::MatrixXd> block;               // its K
  std::vector<TridiagonalInverse> local;            // its K⁻¹
  std::vector<std::vector<Eigen::MatrixXd>> local_dK;  // its ∂K

  void size_for(std::size_t blocks) {
    if (eta.size() == blocks) return;
    eta.resize(blocks);
    block.resize(blocks);
    local.resize(blocks);
    local_dK.resize(blocks);
  }
};

}  // namespace bayesid
