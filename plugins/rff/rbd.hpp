// The rigid-body-dynamics regressor of the semiparametric models (thesis eq. 6.6, 6.22–6.24,
// 6.30–6.42): ψ(x(s))ᵀ of each output, in base parameters, from a record's columns.
//
// Which regressor: the record's output names say it. Outputs tau1..taun are joint torques
// (rows of Y(q, q̇, q̈), τ = Yπ); outputs among fx, fy, fz, mx, my, mz are the wrench of a 6-axis
// F/T sensor (rows of the sensor regressor at `sensor`, as the `arm` dataset simulates it).
// The state comes from the inputs named q1..qn, dq1..dqn, ddq1..ddqn (n = the chain's moving
// joints), wherever they are among the inputs. Anything else is a DataError naming what is
// missing, raised by check() before any work.
//
// Parameters: π enters only through its identifiable combinations, the base parameters
// π_b = π₁ + βπ₂ of the regressor in use (rbd::base_parameters: joints, or the sensor), so
// Ψ = Y's independent columns has full column rank on exciting data and π_b is what LS, the
// prior and the hyperparameters of SP talk about. Both sets are computed once, at
// construction.
#pragma once

#include <fmt/format.h>

#include <Eigen/Core>
#include <array>
#include <bayesid/dataset.hpp>
#include <bayesid/error.hpp>
#include <bayesid/rbd/chain.hpp>
#include <optional>
#include <string>
#include <vector>

namespace bayesid::rff {

class RbdRegressor {
 public:
  /// robot: a bundled robot, or `urdf` (a file) when not empty; sensor: a link name, 'none',
  /// or '' for the robot's default (iCub: r_upper_arm, the `arm` dataset's default;
  /// other robots: none).
  RbdRegressor(const std::string& robot, const std::string& urdf, const std::string& sensor)
      : chain_(urdf.empty() ? rbd::Chain::from_file(rbd::robot_file(robot)) : rbd::Chain::from_file(urdf)),
        joints_(rbd::base_parameters(chain_)) {
    std::string link = sensor;
    if (link.empty()) link = robot == "icub-right-arm" && urdf.empty() ? "r_upper_arm" : "none";
    if (link != "none") {
      sensor_ = chain_.link_index(link);
      sensor_base_ = rbd::base_parameters(chain_, *sensor_);
      sensor_name_ = link;
    }
  }

  [[nodiscard]] const rbd::Chain& chain() const noexcept { return chain_; }

  /// Where a record's state and outputs are. Throws DataError (one line) when the record
  /// does not have them.
  struct Layout {
    std::array<std::vector<Eigen::Index>, 3> state;  ///< columns of q, q̇, q̈ (n each)
    std::vector<Eigen::Index> rows;                  ///< regressor row of each output
    bool wrench = false;                             ///< sensor regressor (else joint torques)
  };
  [[nodiscard]] Layout layout(const Dataset& data, const std::string& who) const {
    Layout out;
    const Eigen::Index n = chain_.dof();
    const auto find = [&](const std::vector<std::string>& names, const std::string& name) -> Eigen::Index {
      for (std::size_t i = 0; i < names.size(); ++i)
        if (names[i] == name) return static_cast<Eigen::Index>(i);
      return -1;
    };
    const char* prefix[3] = {"q", "dq", "ddq"};
    for (int k = 0; k < 3; ++k)
      for (Eigen::Index j = 1; j <= n; ++j) {
        const std::string name = fmt::format("{}{}", prefix[k], j);
        const Eigen::Index col = find(data.input_names, name);
        if (col < 0)
          throw DataError(fmt::format("{} needs the inputs q1..q{}, dq1..dq{}, ddq1..ddq{} of robot '{}'; the record has "
                                      "no input '{}'",
                                      who, n, n, n, chain_.name(), name),
                          data.source);
        out.state[static_cast<std::size_t>(k)].push_back(col);
      }
    static const std::array<const char*, 6> wrench = {"fx", "fy", "fz", "mx", "my", "mz"};
    bool torques = false;
    for (const std::string& name : data.output_names) {
      Eigen::Index row = -1;
      for (std::size_t r = 0; r < wrench.size(); ++r)
        if (name == wrench[r]) row = static_cast<Eigen::Index>(r);
      if (row >= 0) {
        out.wrench = true;
      } else {
        for (Eigen::Index j = 1; j <= n; ++j)
          if (name == fmt::format("tau{}", j)) row = j - 1;
        if (row >= 0) torques = true;
      }
      if (row < 0)
        throw DataError(fmt::format("{} needs outputs tau1..tau{} (joint torques) or among fx, fy, fz, mx, my, mz (F/T "
                                    "sensor wrench); output '{}' is neither",
                                    who, n, name),
                        data.source);
      out.rows.push_back(row);
    }
    if (out.wrench && torques)
      throw DataError(fmt::format("{}: the outputs mix joint torques and sensor wrench components", who), data.source);
    if (out.wrench && !sensor_)
      throw DataError(fmt::format("{}: the outputs are an F/T sensor's wrench but no sensor link is set (sensor='none' "
                                  "or robot '{}' has no default: give sensor='LINK')",
                                  who, chain_.name()),
                      data.source);
    return out;
  }

  /// p, the number of base parameters of the regressor the record's outputs use.
  [[nodiscard]] Eigen::Index dim(const Layout& layout) const noexcept { return base(layout).rank; }

  /// Ψ_k (N × p) of every output k of the record (layout.rows order).
  [[nodiscard]] std::vector<Eigen::MatrixXd> psi(const Dataset& data, const Layout& layout) const {
    const Eigen::Index n = chain_.dof(), N = data.samples(), p = dim(layout);
    const rbd::BaseParameters& b = base(layout);
    std::vector<Eigen::MatrixXd> out(layout.rows.size(), Eigen::MatrixXd(N, p));
    Eigen::MatrixXd y(layout.wrench ? 6 : n, chain_.parameters());
    Eigen::VectorXd q(n), dq(n), ddq(n);
    for (Eigen::Index s = 0; s < N; ++s) {
      for (Eigen::Index j = 0; j < n; ++j) {
        q(j) = data.u(s, layout.state[0][static_cast<std::size_t>(j)]);
        dq(j) = data.u(s, layout.state[1][static_cast<std::size_t>(j)]);
        ddq(j) = data.u(s, layout.state[2][static_cast<std::size_t>(j)]);
      }
      if (layout.wrench) chain_.sensor_regressor(*sensor_, q, dq, ddq, y);
      else chain_.regressor(q, dq, ddq, y);
      for (std::size_t k = 0; k < layout.rows.size(); ++k)
        for (Eigen::Index i = 0; i < p; ++i)
          out[k](s, i) = y(layout.rows[k], b.independent[static_cast<std::size_t>(i)]);
    }
    return out;
  }

  /// π̂ by least squares of every output on its Ψ_k, stacked (thesis §6.3.2, SP2: "π̂ obtained
  /// solving in the least squares sense the regression model (6.6)"); minimum norm if rank
  /// deficient on this record.
  [[nodiscard]] static Eigen::VectorXd least_squares(const std::vector<Eigen::MatrixXd>& psi, const Eigen::MatrixXd& Y) {
    const Eigen::Index p = psi.empty() ? 0 : psi.front().cols();
    Eigen::MatrixXd gram = Eigen::MatrixXd::Zero(p, p);
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(p);
    for (std::size_t k = 0; k < psi.size(); ++k) {
      gram.noalias() += psi[k].transpose() * psi[k];
      rhs.noalias() += psi[k].transpose() * Y.col(static_cast<Eigen::Index>(k));
    }
    return gram.completeOrthogonalDecomposition().solve(rhs);
  }

 private:
  [[nodiscard]] const rbd::BaseParameters& base(const Layout& layout) const noexcept {
    return layout.wrench ? *sensor_base_ : joints_;
  }

  rbd::Chain chain_;
  rbd::BaseParameters joints_;
  std::optional<Eigen::Index> sensor_;
  std::optional<rbd::BaseParameters> sensor_base_;
  std::string sensor_name_;
};

}  // namespace bayesid::rff
