// The output-error model (thesis eq. 3.1 with H = 1; the PEM setting of eq. 2.21–2.24;
// MATLAB's `oe`):
//
//     y(t) = B(q)/F(q) u(t) + e(t),   ŷ(t|θ) = B(q)/F(q) u(t),   θ = [b₁..b_nb; f₁..f_nf].
//
// The predictor is nonlinear in θ, so this model is estimated by the `pem` stage, not by
// the linear-regression stages (ml, eb, ls, fixed): the schema provides the capability
// "output_error" and the pipeline builder refuses `oe | ml` and its kind before any data
// are read. The Model interface is answered honestly for what it can mean here:
//   regression()  the ARX (equation-error) regression F(q)y = B(q)u + e, rows from
//                 max(nf, nk+nb−1): the linear problem behind pem's initial estimate;
//   prior()       empty (an OE model carries no kernel prior);
//   predict() = simulate()  B/F u with zero initial conditions (H = 1: the one-step
//                 predictor is the simulation);
//   impulse_response()  g(k) = I(θ) of eq. 3.19 by filtering a unit impulse;
//   theta_scale() b scales as y/u, f is dimensionless (docs/algorithms.md).
// A family `oe(orders=[lo, hi])` is nb = nf = k for k = lo..hi, all held in one θ of
// the largest order (interfaces.hpp, OutputErrorModel): order k uses b(1..k), f(1..k).
#include <fmt/format.h>

#include <bayesid/plugin.hpp>

#include "rational.hpp"

namespace {

using bayesid::Dataset;
using bayesid::OutputErrorOrder;
using Eigen::Index;
using Eigen::VectorXd;

class OeModel final : public bayesid::Model, public bayesid::OutputErrorModel {
 public:
  OeModel(std::vector<OutputErrorOrder> orders, Index length) : orders_(std::move(orders)), length_(length) {
    for (const auto& o : orders_) {
      layout_.nb = std::max(layout_.nb, o.nb);
      layout_.nf = std::max(layout_.nf, o.nf);
      layout_.nk = o.nk;
    }
  }

  std::vector<OutputErrorOrder> orders() const override { return orders_; }
  OutputErrorOrder layout() const override { return layout_; }

  Index dim(const Dataset& data) const override {
    check_inputs(data);
    return layout_.nb + layout_.nf;
  }

  // The ARX regression of the largest order needs more rows than parameters.
  Index min_samples(const Dataset& data) const override { return first_row() + dim(data) + 1; }

  bayesid::Regression regression(const Dataset& data, Index output) const override {
    check_rows(data);
    const Index start = first_row(), rows = data.samples() - start, nb = layout_.nb, nf = layout_.nf;
    bayesid::Regression reg;
    reg.phi.resize(rows, nb + nf);
    reg.y = data.y.col(output).tail(rows);
    for (Index r = 0; r < rows; ++r) {
      const Index t = start + r;
      for (Index j = 0; j < nb; ++j) reg.phi(r, j) = data.u(t - layout_.nk - j, 0);
      for (Index i = 0; i < nf; ++i) reg.phi(r, nb + i) = -data.y(t - i - 1, output);
    }
    return reg;
  }

  bayesid::Prior prior(const Dataset&) const override { return {}; }

  VectorXd predict(const VectorXd& theta, const Dataset& data, Index output) const override {
    return simulate(theta, data, output);
  }

  VectorXd simulate(const VectorXd& theta, const Dataset& data, Index) const override {
    check_theta(theta, data);
    VectorXd y(data.samples());
    bayesid::oe::filter(theta.head(layout_.nb), theta.tail(layout_.nf), layout_.nk, data.u.col(0), y);
    return y;
  }

  Eigen::MatrixXd impulse_response(const VectorXd& theta, const Dataset& data, Index length) const override {
    check_theta(theta, data);
    return bayesid::oe::impulse(theta.head(layout_.nb), theta.tail(layout_.nf), layout_.nk, length);
  }

  Index impulse_length() const override { return length_; }

  // b and f of the order in use: trailing coefficients that are zero in both are the
  // padding of a smaller order of the family (down to the smallest order).
  void report(const VectorXd& theta, const Dataset&, nlohmann::json& out) const override {
    Index nb = layout_.nb, nf = layout_.nf;
    const Index lo_b = orders_.front().nb, lo_f = orders_.front().nf;
    while (orders_.size() > 1 && nb > lo_b && nf > lo_f && theta(nb - 1) == 0.0 && theta(layout_.nb + nf - 1) == 0.0) {
      --nb;
      --nf;
    }
    const VectorXd b = theta.head(nb), f = theta.segment(layout_.nb, nf);
    out["b"] = std::vector<double>(b.data(), b.data() + b.size());
    out["f"] = std::vector<double>(f.data(), f.data() + f.size());
    out["nk"] = layout_.nk;
    out["stable"] = bayesid::oe::stable(f);
  }

  // y ÷ s_y and u ÷ s_u: B/F u = y gives b' = b·s_u/s_y and f' = f.
  bool theta_scale(const Dataset& data, const VectorXd& input_scale, double output_scale,
                   VectorXd& factor) const override {
    factor.resize(dim(data));
    factor.head(layout_.nb).setConstant(output_scale / input_scale(0));
    factor.tail(layout_.nf).setOnes();
    return true;
  }

 private:
  Index first_row() const { return std::max(layout_.nf, layout_.nk + layout_.nb - 1); }

  static void check_inputs(const Dataset& data) {
    if (data.inputs() != 1)
      throw bayesid::DataError(
          fmt::format("oe models one input; the record has {} (choose one with --input)", data.inputs()),
          data.source);
  }
  void check_rows(const Dataset& data) const {
    if (data.samples() < min_samples(data))
      throw bayesid::DataError(fmt::format("oe(nb={}, nf={}, nk={}) needs at least {} samples; the record has {}",
                                           layout_.nb, layout_.nf, layout_.nk, min_samples(data), data.samples()),
                               data.source);
  }
  void check_theta(const VectorXd& theta, const Dataset& data) const {
    if (theta.size() != dim(data))
      throw std::logic_error(fmt::format("oe: θ has {} entries, the model {}", theta.size(), dim(data)));
  }

  std::vector<OutputErrorOrder> orders_;
  OutputErrorOrder layout_{0, 0, 1};
  Index length_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::model, "oe", "output-error model y = B(q)/F(q) u + e (thesis eq. 3.1; MATLAB oe), for pem");
  schema.describe(
      "B(q) = b1 q^-nk + ... + b_nb q^-(nk+nb-1), F(q) = 1 + f1 q^-1 + ... + f_nf q^-nf, one input; the "
      "predictor B/F u is nonlinear in theta = [b; f], so the model is estimated by the `pem` stage (not by "
      "ml, eb, fixed or ls). Give nb and nf for one model, or orders=[lo, hi] for the family nb = nf = k, "
      "k = lo..hi, from which pem(select=bic|aic|oracle) picks one; theta then has the layout of the largest "
      "order, smaller orders padded with zeros (the same transfer function). Predictions and simulations start "
      "from zero initial conditions; g (the impulse response, eq. 3.19) has n lags.");
  schema.add(param::integer("nb", "numerator order: the number of b coefficients").in(Range::closed(1, 1000)).opt());
  schema.add(param::integer("nf", "denominator order: the number of f coefficients (0: a FIR model)")
                 .in(Range::closed(0, 1000))
                 .opt());
  schema.add(param::integer("nk", "input delay in samples (B starts at q^-nk)").def(1).in(Range::closed(1, 1000)));
  schema.add(param::list("orders", Type::integer, "[lo, hi]: the family nb = nf = k for k = lo..hi (instead of nb, nf)")
                 .in(Range::closed(2, 2))
                 .opt());
  schema.add(param::integer("n", "impulse-response length reported as g (lags 1..n)").def(100).in(Range::closed(1, 100000)));
  schema.provide("model").provide("output_error");
  registry.add<Model>(schema, [](const Config& c) -> std::unique_ptr<Model> {
    const Index nk = c.integer("nk");
    std::vector<OutputErrorOrder> orders;
    if (c.has("orders")) {
      if (c.has("nb") || c.has("nf")) c.fail("orders", "give either nb and nf, or orders=[lo, hi], not both");
      const auto& list = c.list("orders");
      const auto lo = list[0].as_int(), hi = list[1].as_int();
      if (lo < 1) c.fail_at(list[0].where, fmt::format("the smallest order must be at least 1, got {}", lo));
      if (hi > 1000) c.fail_at(list[1].where, fmt::format("the largest order must be at most 1000, got {}", hi));
      if (lo > hi) c.fail("orders", fmt::format("orders=[lo, hi] needs lo <= hi, got [{}, {}]", lo, hi));
      for (auto k = lo; k <= hi; ++k) orders.push_back({k, k, nk});
    } else {
      if (!c.has("nb") || !c.has("nf"))
        c.fail("", "oe needs its orders: nb and nf (e.g. 'oe(nb=2, nf=2)'), or a family orders=[lo, hi]");
      orders.push_back({c.integer("nb"), c.integer("nf"), nk});
    }
    return std::make_unique<OeModel>(std::move(orders), c.integer("n"));
  });
}

}  // namespace

BAYESID_PLUGIN("oe", "0.1.0", register_components)
