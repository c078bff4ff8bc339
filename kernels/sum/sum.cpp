// The sum of kernels K(η) = Σ_m K_m(η_m): the prior of a sum of independent Gaussian
// impulse responses. η concatenates the components' hyperparameters, named
// k<m>.<name> (k1.lambda, k1.beta, k2.c, ...).
#include <fmt/format.h>

#include <bayesid/plugin.hpp>

namespace {

using bayesid::Hyper;
using bayesid::Kernel;
using Eigen::Index;

class SumKernel final : public Kernel {
 public:
  explicit SumKernel(std::vector<std::shared_ptr<const Kernel>> parts) : parts_(std::move(parts)) {
    Index offset = 0;
    for (std::size_t m = 0; m < parts_.size(); ++m) {
      auto hypers = parts_[m]->hyperparameters();
      offsets_.push_back(offset);
      counts_.push_back(static_cast<Index>(hypers.size()));
      offset += static_cast<Index>(hypers.size());
      for (auto& h : hypers) {
        h.name = fmt::format("k{}.{}", m + 1, h.name);
        h.doc = fmt::format("component {}: {}", m + 1, h.doc);
        hypers_.push_back(std::move(h));
      }
    }
  }

  std::vector<Hyper> hyperparameters() const override { return hypers_; }

  void matrix(Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    parts_[0]->matrix(n, slice(eta, 0), K);
    Eigen::MatrixXd part;
    for (std::size_t m = 1; m < parts_.size(); ++m) {
      parts_[m]->matrix(n, slice(eta, m), part);
      K += part;
    }
  }

  void gradient(Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    // ∂K/∂η_{m,j} = ∂K_m/∂η_{m,j}: the components' gradients, concatenated.
    // Each part writes into storage lent from dK (swapped in and out), so that repeated
    // calls reuse dK's matrices instead of allocating (and page-faulting) fresh ones.
    dK.resize(hypers_.size());
    std::vector<Eigen::MatrixXd> part;
    for (std::size_t m = 0; m < parts_.size(); ++m) {
      const auto first = static_cast<std::size_t>(offsets_[m]), count = static_cast<std::size_t>(counts_[m]);
      part.resize(count);
      for (std::size_t j = 0; j < count; ++j) part[j].swap(dK[first + j]);
      parts_[m]->gradient(n, slice(eta, m), part);
      for (std::size_t j = 0; j < count; ++j) dK[first + j].swap(part[j]);
    }
  }

  bool tridiagonal_inverse(Index n, const Eigen::VectorXd& eta, bayesid::TridiagonalInverse& out) const override {
    // A sum of two or more kernels has no banded inverse in general; a sum of one is that kernel.
    return parts_.size() == 1 && parts_[0]->tridiagonal_inverse(n, eta, out);
  }

 private:
  Eigen::VectorXd slice(const Eigen::VectorXd& eta, std::size_t m) const {
    return eta.segment(offsets_[m], counts_[m]);
  }

  std::vector<std::shared_ptr<const Kernel>> parts_;
  std::vector<Index> offsets_, counts_;
  std::vector<Hyper> hypers_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::kernel, "sum", "sum of kernels K = Σ_m K_m (hyperparameters k1.*, k2.*, ...)");
  schema.describe(
      "The prior of a sum of independent impulse responses, e.g. sum(kernels=[tc, diag]) for a TC prior "
      "with a ridge nugget. The hyperparameters are those of the components in order, each prefixed with "
      "k<index>. (k1.lambda, k1.beta, k2.lambda). A sum of two or more kernels takes the generic dense "
      "evidence path.");
  schema.add(param::component_list("kernels", Kind::kernel, "the kernels to add (at least one)")
                 .in(Range::at_least(1)));
  registry.add<Kernel>(schema, [](const Config& c) -> std::unique_ptr<Kernel> {
    std::vector<std::shared_ptr<const Kernel>> parts;
    for (const auto& v : c.list("kernels")) parts.push_back(c.registry->create<Kernel>(v.as_component()));
    return std::make_unique<SumKernel>(std::move(parts));
  });
}

}  // namespace

BAYESID_PLUGIN("sum", "0.1.0", register_components)
