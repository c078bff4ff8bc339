#include "bayesid/core.hpp"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

#include "bayesid/error.hpp"
#include "bayesid/interfaces.hpp"
#include "prior_scratch.hpp"

namespace bayesid {

Stats::Stats(Eigen::Index dim) : R(Eigen::MatrixXd::Zero(dim, dim)), r(Eigen::VectorXd::Zero(dim)) {}

namespace {
void check_block(const Stats& s, const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y,
                 double weight) {
  if (phi.cols() != s.dim() || phi.rows() != y.size())
    throw std::invalid_argument(fmt::format("bayesid::Stats: block is {}x{} with {} outputs, statistics have dim {}",
                                            phi.rows(), phi.cols(), y.size(), s.dim()));
  if (!(weight > 0) || !std::isfinite(weight))
    throw std::invalid_argument("bayesid::Stats: weights must be positive and finite");
}
}  // namespace

void Stats::add(const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y, double weight) {
  check_block(*this, phi, y, weight);
  R.selfadjointView<Eigen::Lower>().rankUpdate(phi.transpose(), weight);
  R.triangularView<Eigen::StrictlyUpper>() = R.transpose();
  r.noalias() += weight * phi.transpose() * y;
  yy += weight * y.squaredNorm();
  n += static_cast<double>(y.size());
  logdet_w += static_cast<double>(y.size()) * std::log(weight);
}

void Stats::remove(const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y,
                   double weight) {
  check_block(*this, phi, y, weight);
  R.selfadjointView<Eigen::Lower>().rankUpdate(phi.transpose(), -weight);
  R.triangularView<Eigen::StrictlyUpper>() = R.transpose();
  r.noalias() -= weight * phi.transpose() * y;
  yy -= weight * y.squaredNorm();
  n -= static_cast<double>(y.size());
  logdet_w -= static_cast<double>(y.size()) * std::log(weight);
}

void Stats::scale(double gamma) {
  if (!(gamma > 0) || !std::isfinite(gamma)) throw std::invalid_argument("bayesid::Stats::scale: gamma must be positive");
  R *= gamma;
  r *= gamma;
  yy *= gamma;
  logdet_w += n * std::log(gamma);
}

Stats Stats::from_regression(const Regression& regression) {
  Stats s(regression.phi.cols());
  s.R.selfadjointView<Eigen::Lower>().rankUpdate(regression.phi.transpose());
  s.R.triangularView<Eigen::StrictlyUpper>() = s.R.transpose();
  s.r.noalias() = regression.phi.transpose() * regression.y;
  s.yy = regression.y.squaredNorm();
  s.n = static_cast<double>(regression.y.size());
  return s;
}

void Prior::add_block(std::shared_ptr<const Kernel> kernel, Eigen::Index size, std::string prefix) {
  if (!kernel) throw std::invalid_argument("bayesid::Prior::add_block: null kernel");
  Group g;
  g.prefix = std::move(prefix);
  g.first = hyper_count_;
  g.kernel = kernel;
  const auto hs = kernel->hyperparameters();
  g.count = static_cast<Eigen::Index>(hs.size());
  // The framework reads a kernel's hyperparameters here first: check their names
  // (composite kernels such as sum legitimately return prefixed ones), then that the
  // prefixed names stay unique across the prior's groups.
  check_hyperparameter_names(hs, "kernel", true);
  for (const auto& other : groups_)
    for (const auto& h : other.kernel->hyperparameters())
      for (const auto& mine : hs)
        if (other.prefix + h.name == g.prefix + mine.name)
          throw PluginError(fmt::format("prior: hyperparameter '{}{}' appears in two blocks", g.prefix, mine.name));
  lower_.conservativeResize(hyper_count_ + g.count);
  upper_.conservativeResize(hyper_count_ + g.count);
  for (Eigen::Index j = 0; j < g.count; ++j) {
    lower_(hyper_count_ + j) = hs[static_cast<std::size_t>(j)].lower;
    upper_(hyper_count_ + j) = hs[static_cast<std::size_t>(j)].upper;
  }
  groups_.push_back(g);
  blocks_.push_back(Block{std::move(kernel), dim_, size, static_cast<int>(groups_.size() - 1)});
  dim_ += size;
  hyper_count_ += g.count;
}

void Prior::add_shared_block(std::size_t block_index, Eigen::Index size) {
  const Block& source = blocks_.at(block_index);
  blocks_.push_back(Block{source.kernel, dim_, size, source.group});
  dim_ += size;
}

std::vector<Hyper> Prior::hyperparameters() const {
  std::vector<Hyper> out;
  for (const auto& g : groups_)
    for (auto h : g.kernel->hyperparameters()) {
      h.name = g.prefix + h.name;
      out.push_back(std::move(h));
    }
  return out;
}

Eigen::VectorXd Prior::initial() const {
  const auto hs = hyperparameters();
  Eigen::VectorXd eta(static_cast<Eigen::Index>(hs.size()));
  for (std::size_t i = 0; i < hs.size(); ++i) eta(static_cast<Eigen::Index>(i)) = hs[i].initial;
  return eta;
}

void Prior::matrix(const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const {
  Scratch scratch;
  matrix(eta, K, scratch);
}

bool Prior::tridiagonal_inverse(const Eigen::VectorXd& eta, TridiagonalInverse& out) const {
  Scratch scratch;
  return tridiagonal_inverse(eta, out, scratch);
}

void Prior::gradient(const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const {
  Scratch scratch;
  gradient(eta, dK, scratch);
}

namespace {
void check_eta(const Eigen::VectorXd& eta, Eigen::Index expected) {
  if (eta.size() != expected)
    throw std::invalid_argument(fmt::format("bayesid::Prior: {} hyperparameters given, {} expected", eta.size(), expected));
}

// Resize a list of vectors/matrices to `count` entries of the given size, keeping the
// storage of entries that have it already (no allocation once the sizes are set).
void shape(std::vector<Eigen::VectorXd>& v, std::size_t count, Eigen::Index n) {
  v.resize(count);
  for (auto& x : v) x.setZero(n);
}

// Whether the prior is one block covering θ (FIR SISO, the common case): the kernel's
// answer is then the prior's, without copies.
bool single_block(const std::vector<Prior::Block>& blocks, Eigen::Index dim) {
  return blocks.size() == 1 && blocks[0].size == dim;
}
}  // namespace


void Prior::matrix(const Eigen::VectorXd& eta, Eigen::MatrixXd& K, Scratch& scratch) const {
  check_eta(eta, hyper_count_);
  if (single_block(blocks_, dim_)) {
    blocks_[0].kernel->matrix(blocks_[0].size, eta, K);
    return;
  }
  K.setZero(dim_, dim_);
  scratch.size_for(blocks_.size());
  for (std::size_t i = 0; i < blocks_.size(); ++i) {
    const Block& b = blocks_[i];
    const Group& g = groups_[static_cast<std::size_t>(b.group)];
    scratch.eta[i] = eta.segment(g.first, g.count);
    b.kernel->matrix(b.size, scratch.eta[i], scratch.block[i]);
    K.block(b.offset, b.offset, b.size, b.size) = scratch.block[i];
  }
}

bool Prior::tridiagonal_inverse(const Eigen::VectorXd& eta, TridiagonalInverse& out, Scratch& scratch) const {
  check_eta(eta, hyper_count_);
  if (single_block(blocks_, dim_)) return blocks_[0].kernel->tridiagonal_inverse(blocks_[0].size, eta, out);
  const Eigen::Index c = dim_, h = hyper_count_, cs = std::max<Eigen::Index>(c - 1, 0);
  out.diag.setZero(c);
  out.sub.setZero(cs);
  out.logdet = 0;
  shape(out.ddiag, static_cast<std::size_t>(h), c);
  shape(out.dsub, static_cast<std::size_t>(h), cs);
  out.dlogdet.setZero(h);
  scratch.size_for(blocks_.size());
  for (std::size_t i = 0; i < blocks_.size(); ++i) {
    const Block& b = blocks_[i];
    const Group& g = groups_[static_cast<std::size_t>(b.group)];
    TridiagonalInverse& local = scratch.local[i];
    scratch.eta[i] = eta.segment(g.first, g.count);
    if (!b.kernel->tridiagonal_inverse(b.size, scratch.eta[i], local)) return false;
    out.diag.segment(b.offset, b.size) = local.diag;
    if (b.size > 1) out.sub.segment(b.offset, b.size - 1) = local.sub;
    out.logdet += local.logdet;
    for (Eigen::Index j = 0; j < g.count; ++j) {
      const auto k = static_cast<std::size_t>(g.first + j), lj = static_cast<std::size_t>(j);
      out.ddiag[k].segment(b.offset, b.size) += local.ddiag[lj];
      if (b.size > 1) out.dsub[k].segment(b.offset, b.size - 1) += local.dsub[lj];
      out.dlogdet(static_cast<Eigen::Index>(k)) += local.dlogdet(j);
    }
  }
  return true;
}

void Prior::gradient(const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK, Scratch& scratch) const {
  check_eta(eta, hyper_count_);
  if (single_block(blocks_, dim_)) {
    blocks_[0].kernel->gradient(blocks_[0].size, eta, dK);
    if (dK.size() != static_cast<std::size_t>(hyper_count_))
      throw std::logic_error(fmt::format("bayesid::Prior: a kernel returned {} derivatives for {} hyperparameters",
                                         dK.size(), hyper_count_));
    return;
  }
  dK.resize(static_cast<std::size_t>(hyper_count_));
  for (auto& m : dK) m.setZero(dim_, dim_);
  scratch.size_for(blocks_.size());
  for (std::size_t i = 0; i < blocks_.size(); ++i) {
    const Block& b = blocks_[i];
    const Group& g = groups_[static_cast<std::size_t>(b.group)];
    scratch.eta[i] = eta.segment(g.first, g.count);
    b.kernel->gradient(b.size, scratch.eta[i], scratch.local_dK[i]);
    for (Eigen::Index j = 0; j < g.count; ++j)
      dK[static_cast<std::size_t>(g.first + j)].block(b.offset, b.offset, b.size, b.size) =
          scratch.local_dK[i][static_cast<std::size_t>(j)];
  }
}

bool Prior::contains(const Eigen::VectorXd& eta) const {
  if (eta.size() != hyper_count_) return false;
  for (Eigen::Index i = 0; i < hyper_count_; ++i)
    if (!(eta(i) >= lower_(i) && eta(i) <= upper_(i))) return false;
  return true;
}

}  // namespace bayesid
