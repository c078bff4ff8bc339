#include "bayesid/core.hpp"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

#include "bayesid/dense.hpp"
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

// R ← R + w ΦᵀΦ, both triangles. Eigen's rank update for a few rows (a stream's sample:
// O(c²) either way, no call overhead), syrk for a block.
void rank_update(Eigen::MatrixXd& R, const Eigen::Ref<const Eigen::MatrixXd>& phi, double weight) {
  if (phi.rows() < 8) R.selfadjointView<Eigen::Lower>().rankUpdate(phi.transpose(), weight);
  else dense::gram_lower(phi, R, weight, 1.0);
  dense::symmetrize_lower(R);
}

void single_output_only(const Stats& s, const char* what) {
  if (s.outputs() > 1 || s.mean_dim() > 0)
    throw std::logic_error(fmt::format("bayesid::Stats::{}: statistics with several outputs or a mean are built "
                                       "whole (Stats::shared, Model::statistics)",
                                       what));
}
}  // namespace

Eigen::Ref<const Eigen::VectorXd> Stats::r_of(Eigen::Index k) const {
  if (k < 0 || k >= outputs()) throw std::out_of_range(fmt::format("bayesid::Stats: no output {}", k));
  if (k == 0) return r;
  return r_more.col(k - 1);
}

double Stats::yy_of(Eigen::Index k) const {
  if (k < 0 || k >= outputs()) throw std::out_of_range(fmt::format("bayesid::Stats: no output {}", k));
  return k == 0 ? yy : yy_more(k - 1);
}

Stats Stats::output(Eigen::Index k) const {
  Stats s;
  s.R = R;
  s.r = r_of(k);
  s.yy = yy_of(k);
  s.n = n;
  s.logdet_w = logdet_w;
  if (const Eigen::Index p = mean_dim(); p > 0) {
    s.mean_cross = mean_cross.middleCols(k * p, p);
    s.mean_gram = mean_gram.middleCols(k * p, p);
    s.mean_rhs = mean_rhs.col(k);
  }
  return s;
}

Stats Stats::shared(const Eigen::MatrixXd& phi, const Eigen::MatrixXd& Y, const std::vector<Eigen::MatrixXd>& psi) {
  const Eigen::Index N = phi.rows(), c = phi.cols(), m = Y.cols();
  if (Y.rows() != N || m < 1)
    throw std::invalid_argument(fmt::format("bayesid::Stats::shared: {} regressor rows but Y is {}x{}", N, Y.rows(), m));
  if (!psi.empty() && static_cast<Eigen::Index>(psi.size()) != m)
    throw std::invalid_argument(fmt::format("bayesid::Stats::shared: {} mean regressors for {} outputs", psi.size(), m));
  Stats s(c);
  dense::gram_lower(phi, s.R);  // ΦᵀΦ (syrk: half the flops of the product)
  dense::symmetrize_lower(s.R);
  Eigen::MatrixXd rY(c, m);
  dense::cross_product(phi, Y, rY);
  s.r = rY.col(0);
  s.yy = Y.col(0).squaredNorm();
  if (m > 1) {
    s.r_more = rY.rightCols(m - 1);
    s.yy_more = Y.rightCols(m - 1).colwise().squaredNorm().transpose();
  }
  s.n = static_cast<double>(N);
  if (!psi.empty()) {
    const Eigen::Index p = psi[0].cols();
    s.mean_cross.resize(c, p * m);
    s.mean_gram.resize(p, p * m);
    s.mean_rhs.resize(p, m);
    for (Eigen::Index k = 0; k < m; ++k) {
      const Eigen::MatrixXd& P = psi[static_cast<std::size_t>(k)];
      if (P.rows() != N || P.cols() != p)
        throw std::invalid_argument(fmt::format("bayesid::Stats::shared: mean regressors of output {} are {}x{}, "
                                                "expected {}x{}",
                                                k, P.rows(), P.cols(), N, p));
      dense::cross_product(phi, P, s.mean_cross.middleCols(k * p, p));
      s.mean_gram.middleCols(k * p, p).noalias() = P.transpose() * P;
      s.mean_rhs.col(k).noalias() = P.transpose() * Y.col(k);
    }
  }
  return s;
}

void Stats::add(const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y, double weight) {
  single_output_only(*this, "add");
  check_block(*this, phi, y, weight);
  rank_update(R, phi, weight);
  r.noalias() += weight * phi.transpose() * y;
  yy += weight * y.squaredNorm();
  n += static_cast<double>(y.size());
  logdet_w += static_cast<double>(y.size()) * std::log(weight);
}

void Stats::remove(const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y,
                   double weight) {
  single_output_only(*this, "remove");
  check_block(*this, phi, y, weight);
  rank_update(R, phi, -weight);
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
  r_more *= gamma;
  yy_more *= gamma;
  mean_cross *= gamma;
  mean_gram *= gamma;
  mean_rhs *= gamma;
  logdet_w += n * std::log(gamma);
}

Stats Stats::from_regression(const Regression& regression) {
  if (regression.psi.cols() > 0) return shared(regression.phi, regression.y, {regression.psi});
  Stats s(regression.phi.cols());
  dense::gram_lower(regression.phi, s.R);
  dense::symmetrize_lower(s.R);
  s.r.noalias() = regression.phi.transpose() * regression.y;
  s.yy = regression.y.squaredNorm();
  s.n = static_cast<double>(regression.y.size());
  return s;
}

void Prior::add_block(std::shared_ptr<const Kernel> kernel, Eigen::Index size, std::string prefix) {
  if (!kernel) throw std::invalid_argument("bayesid::Prior::add_block: null kernel");
  if (!extra_.empty())
    throw std::logic_error("bayesid::Prior::add_block: add every block before add_hyperparameters (η lists the "
                           "kernels' hyperparameters first)");
  add_group(kernel, std::move(prefix));
  blocks_.push_back(Block{std::move(kernel), dim_, size, static_cast<int>(groups_.size() - 1)});
  dim_ += size;
}

void Prior::add_mean_prior(std::shared_ptr<const Kernel> kernel, std::string prefix) {
  if (!kernel) throw std::invalid_argument("bayesid::Prior::add_mean_prior: null kernel");
  if (!extra_.empty())
    throw std::logic_error("bayesid::Prior::add_mean_prior: add the mean's prior before add_hyperparameters (η lists "
                           "the kernels' hyperparameters first)");
  if (mean_prior_group_ >= 0) throw std::logic_error("bayesid::Prior::add_mean_prior: the mean has a prior already");
  add_group(std::move(kernel), std::move(prefix));
  mean_prior_group_ = static_cast<int>(groups_.size() - 1);
}

const Prior::Group& Prior::mean_prior_group() const {
  if (mean_prior_group_ < 0) throw std::logic_error("bayesid::Prior: no mean prior (add_mean_prior)");
  return groups_[static_cast<std::size_t>(mean_prior_group_)];
}

void Prior::mean_prior_matrix(const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const {
  const Group& g = mean_prior_group();
  if (eta.size() != hyper_count_)
    throw std::invalid_argument(fmt::format("bayesid::Prior: {} hyperparameters given, {} expected", eta.size(), hyper_count_));
  if (mean_dim_ < 1) throw std::logic_error("bayesid::Prior: a mean prior without a mean (set_mean...)");
  g.kernel->matrix(mean_dim_, eta.segment(g.first, g.count), K);
  if (K.rows() != mean_dim_ || K.cols() != mean_dim_)
    throw std::logic_error("bayesid::Prior: the mean prior's kernel returned a matrix of the wrong size");
}

void Prior::mean_prior_gradient(const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const {
  const Group& g = mean_prior_group();
  if (eta.size() != hyper_count_)
    throw std::invalid_argument(fmt::format("bayesid::Prior: {} hyperparameters given, {} expected", eta.size(), hyper_count_));
  std::vector<Eigen::MatrixXd> local;
  g.kernel->gradient(mean_dim_, eta.segment(g.first, g.count), local);
  if (static_cast<Eigen::Index>(local.size()) != g.count)
    throw std::logic_error("bayesid::Prior: the mean prior's kernel returned the wrong number of derivatives");
  dK.resize(static_cast<std::size_t>(hyper_count_));
  for (auto& m : dK) m.setZero(mean_dim_, mean_dim_);
  for (Eigen::Index j = 0; j < g.count; ++j) dK[static_cast<std::size_t>(g.first + j)] = local[static_cast<std::size_t>(j)];
}

void Prior::add_group(const std::shared_ptr<const Kernel>& kernel, std::string prefix) {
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
  hyper_count_ += g.count;
}

Eigen::Index Prior::add_hyperparameters(const std::vector<Hyper>& hypers, const std::string& prefix) {
  check_hyperparameter_names(hypers, "prior", true);
  const std::vector<Hyper> existing = hyperparameters();
  const Eigen::Index first = hyper_count_;
  for (Hyper h : hypers) {
    h.name = prefix + h.name;
    if (!valid_hyper_name(h.name, true))
      throw PluginError(fmt::format("prior: hyperparameter name '{}' breaks the rule [a-z][a-z0-9_]* (segments joined "
                                    "by '.')",
                                    h.name));
    for (const auto& e : existing)
      if (e.name == h.name) throw PluginError(fmt::format("prior: hyperparameter '{}' appears twice", h.name));
    for (const auto& e : extra_)
      if (e.name == h.name) throw PluginError(fmt::format("prior: hyperparameter '{}' appears twice", h.name));
    lower_.conservativeResize(hyper_count_ + 1);
    upper_.conservativeResize(hyper_count_ + 1);
    lower_(hyper_count_) = h.lower;
    upper_(hyper_count_) = h.upper;
    extra_.push_back(std::move(h));
    ++hyper_count_;
  }
  return first;
}

void Prior::set_mean(Eigen::Index p, MeanFunction mean) {
  if (p < 1 || !mean) throw std::invalid_argument("bayesid::Prior::set_mean: a mean needs p ≥ 1 and a function");
  mean_offset_ = -1;
  mean_dim_ = p;
  mean_ = std::move(mean);
}

void Prior::set_mean_from_hyperparameters(Eigen::Index first, Eigen::Index p) {
  if (first < 0 || p < 1 || first + p > hyper_count_)
    throw std::invalid_argument(fmt::format("bayesid::Prior::set_mean_from_hyperparameters: η[{}..{}) is not among "
                                            "the prior's {} hyperparameters",
                                            first, first + p, hyper_count_));
  set_mean(p, [first, p](const Eigen::VectorXd& eta, Eigen::VectorXd& beta, Eigen::MatrixXd* jacobian) {
    beta = eta.segment(first, p);
    if (jacobian) {
      jacobian->setZero(p, eta.size());
      jacobian->middleCols(first, p).setIdentity();
    }
  });
  mean_offset_ = first;
}

void Prior::set_fixed_mean(Eigen::VectorXd fixed) {
  const Eigen::Index p = fixed.size();
  set_mean(p, [fixed = std::move(fixed)](const Eigen::VectorXd& eta, Eigen::VectorXd& beta, Eigen::MatrixXd* jacobian) {
    beta = fixed;
    if (jacobian) jacobian->setZero(fixed.size(), eta.size());
  });
}

void Prior::mean(const Eigen::VectorXd& eta, Eigen::VectorXd& beta, Eigen::MatrixXd* jacobian) const {
  if (!mean_) throw std::logic_error("bayesid::Prior::mean: this prior has no mean");
  mean_(eta, beta, jacobian);
  if (beta.size() != mean_dim_ || (jacobian && (jacobian->rows() != mean_dim_ || jacobian->cols() != hyper_count_)))
    throw std::logic_error(fmt::format("bayesid::Prior::mean: the mean function returned {} coefficients (expected "
                                       "{}) or a Jacobian of the wrong shape",
                                       beta.size(), mean_dim_));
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
  out.insert(out.end(), extra_.begin(), extra_.end());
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
// (Hyperparameters outside K, add_hyperparameters, make η longer than the kernel's.)
bool single_block(const std::vector<Prior::Block>& blocks, std::size_t groups, Eigen::Index dim, std::size_t extra) {
  return blocks.size() == 1 && groups == 1 && blocks[0].size == dim && extra == 0;
}
}  // namespace


void Prior::matrix(const Eigen::VectorXd& eta, Eigen::MatrixXd& K, Scratch& scratch) const {
  check_eta(eta, hyper_count_);
  if (single_block(blocks_, groups_.size(), dim_, extra_.size())) {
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
  if (single_block(blocks_, groups_.size(), dim_, extra_.size())) return blocks_[0].kernel->tridiagonal_inverse(blocks_[0].size, eta, out);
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
  if (single_block(blocks_, groups_.size(), dim_, extra_.size())) {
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
