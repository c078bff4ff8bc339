// The arm simulator; its model and every magnitude are described in simulate.hpp.
#include "simulate.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <bayesid/rbd/differentiator.hpp>
#include <bayesid/error.hpp>
#include <cmath>
#include <random>

namespace bayesid::arm {

namespace {

constexpr int kSubsteps = 10;
constexpr double kDamping = 0.01, kGain = 20.0, kNullGain = 1.0;
constexpr double kViscous = 0.05, kCoulomb = 0.03, kCoulombWidth = 0.05;
constexpr double kOffsetForce = 1.0, kOffsetMoment = 0.05, kDriftForce = 0.005, kDriftMoment = 0.0003;
constexpr double kCableForce = 0.3, kCableMoment = 0.02, kNoiseForce = 0.1, kNoiseMoment = 0.005;
constexpr double kNoiseTorque = 0.02, kNoiseQ = 5e-4;

Eigen::VectorXd nominal(const Options& o, Eigen::Index n) {
  if (o.nominal.size() == n) return o.nominal;
  if (o.robot == "icub-right-arm" && n == 4) return (Eigen::VectorXd(4) << -0.3, 0.5, 0.3, 1.2).finished();
  // the Panda's "ready" pose of franka_ros
  if (o.robot == "franka-panda" && n == 7) return (Eigen::VectorXd(7) << 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785).finished();
  return Eigen::VectorXd::Constant(n, 0.5);
}

// The tracked point in the tip frame: iCub's palm (the hand's centre of mass in icub-models),
// the tip frame's origin for other robots.
Eigen::Vector3d end_effector(const Options& o) {
  if (o.robot == "icub-right-arm") return {-0.0646681637170268, 0.005600200000000041, 0.022681294091780244};
  return Eigen::Vector3d::Zero();
}

// Where the circles are, from the first moving joint (the shoulder): the default direction.
Eigen::Vector3d default_direction(const Options& o) {
  if (o.robot == "icub-right-arm")
    return o.plane == Plane::xy ? Eigen::Vector3d(0.0, 0.25, 1.0).normalized() : Eigen::Vector3d(-0.5, -1.0, -0.5).normalized();
  return Eigen::Vector3d(1.0, 0.0, 0.0);
}

double default_reach(const Options& o) { return o.robot == "icub-right-arm" ? 0.85 : 1.0; }

}  // namespace

std::string sensor_link(const Options& o) {
  if (!o.sensor.empty()) return o.sensor == "none" ? "" : o.sensor;
  return o.robot == "icub-right-arm" ? "r_upper_arm" : "";
}

Record simulate(const rbd::Chain& chain, const Options& o, std::size_t index) {
  const Eigen::Index n = chain.dof(), samples = o.samples;
  const std::string sensor = sensor_link(o);
  const Eigen::Index s = sensor.empty() ? -1 : chain.link_index(sensor);
  std::seed_seq seq{static_cast<std::uint32_t>(o.seed), static_cast<std::uint32_t>(o.seed >> 32),
                    static_cast<std::uint32_t>(index), static_cast<std::uint32_t>(index >> 32), 0x61726dU};
  std::mt19937_64 rng(seq);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> unit(-1.0, 1.0);

  // --- the trajectory by inverse kinematics on the internal grid
  const double dt = 1.0 / (o.rate * kSubsteps), omega = 2.0 * M_PI / o.period;
  const Eigen::Vector3d point = end_effector(o);
  const auto dls = [&](const Eigen::Matrix3Xd& j) {
    const Eigen::Matrix3d jj = j * j.transpose() + kDamping * kDamping * Eigen::Matrix3d::Identity();
    return Eigen::MatrixXd(j.transpose() * jj.ldlt().solve(Eigen::Matrix3d::Identity()));
  };
  // The circle's centre: at the seed configuration's reach from the first moving joint,
  // straight below it (xy: horizontal circles) or straight out sideways (xz: vertical
  // circles), so that every point of the circle is about equally far from the shoulder.
  const Eigen::VectorXd seed_q = nominal(o, n);
  Eigen::Index first = 0;
  while (chain.links()[static_cast<std::size_t>(first)].dof < 0) ++first;
  const Eigen::Vector3d shoulder = chain.poses(seed_q)[static_cast<std::size_t>(first)].translation();
  const double reach = (chain.poses(seed_q).back() * point - shoulder).norm();
  const Eigen::Vector3d towards = o.direction.norm() > 0.0 ? Eigen::Vector3d(o.direction.normalized()) : default_direction(o);
  const Eigen::Vector3d centre = shoulder + (o.reach > 0.0 ? o.reach : default_reach(o)) * reach * towards;
  Eigen::VectorXd lower(n), upper(n);
  for (const auto& l : chain.links())
    if (l.dof >= 0) {
      lower(l.dof) = l.lower;
      upper(l.dof) = l.upper;
    }
  // One explicit Euler step that stops at the joint limits (the velocity with it).
  const auto step = [&](Eigen::VectorXd& q, Eigen::VectorXd& dq) {
    const Eigen::VectorXd next = (q + dt * dq).cwiseMax(lower).cwiseMin(upper);
    dq = (next - q) / dt;
    q = next;
  };
  // q₀: the configuration that puts the hand at the centre (static damped least squares).
  Eigen::VectorXd q0 = seed_q;
  for (int it = 0; it < 500; ++it) {
    q0 += dls(chain.position_jacobian(q0, point)) * (centre - chain.poses(q0).back() * point);
    q0 = q0.cwiseMax(lower).cwiseMin(upper);
  }
  const auto target = [&](double t, Eigen::Vector3d& p, Eigen::Vector3d& v) {
    const double c = std::cos(omega * t), si = std::sin(omega * t);
    const Eigen::Vector3d radial = o.plane == Plane::xy ? Eigen::Vector3d(c, si, 0.0) : Eigen::Vector3d(c, 0.0, si);
    const Eigen::Vector3d tangent = o.plane == Plane::xy ? Eigen::Vector3d(-si, c, 0.0) : Eigen::Vector3d(-si, 0.0, c);
    p = centre + o.radius * radial;
    v = o.radius * omega * tangent;
  };
  const auto velocity = [&](const Eigen::VectorXd& q, double t) {
    Eigen::Vector3d p, v;
    target(t, p, v);
    const Eigen::Matrix3Xd j = chain.position_jacobian(q, point);
    const Eigen::Vector3d e = p - chain.poses(q).back() * point;
    const Eigen::MatrixXd pinv = dls(j);
    const Eigen::MatrixXd null = Eigen::MatrixXd::Identity(n, n) - pinv * j;
    return Eigen::VectorXd(pinv * (v + kGain * e) - null * (kNullGain * (q - q0)));
  };
  const Eigen::Index warmup = static_cast<Eigen::Index>(std::ceil(2.0 * o.period / dt));
  const Eigen::Index steps = samples * kSubsteps;
  Eigen::VectorXd q = q0;
  double t = -static_cast<double>(warmup) * dt;
  Eigen::VectorXd dq(n);
  Eigen::MatrixXd qs(n, steps + 1), dqs(n, steps + 2);
  for (Eigen::Index k = 0; k < warmup; ++k, t += dt) {
    dq = velocity(q, t);
    step(q, dq);
  }
  // q and q̇ on the grid from sample 0 (q̇ one step before too, for q̈'s central difference)
  dqs.col(0) = dq;
  double tracking = 0.0;
  for (Eigen::Index k = 0; k <= steps; ++k, t += dt) {
    qs.col(k) = q;
    if (k % kSubsteps == 0 && k < steps) {
      Eigen::Vector3d p, v;
      target(t, p, v);
      tracking += (p - chain.poses(q).back() * point).squaredNorm();
    }
    dq = velocity(q, t);
    step(q, dq);
    dqs.col(k + 1) = dq;
  }

  // --- the record
  Eigen::MatrixXd qt(samples, n), dqt(samples, n), ddqt(samples, n);
  for (Eigen::Index i = 0; i < samples; ++i) {
    const Eigen::Index k = i * kSubsteps;
    qt.row(i) = qs.col(k).transpose();
    dqt.row(i) = dqs.col(k + 1).transpose();
    ddqt.row(i) = ((dqs.col(k + 2) - dqs.col(k)) / (2.0 * dt)).transpose();
  }
  const Eigen::Index ny = s < 0 ? n : 6;
  Eigen::MatrixXd y(samples, ny);
  Eigen::MatrixXd regressor(ny, chain.parameters());
  const Eigen::VectorXd pi = chain.standard();
  Eigen::MatrixXd cable(ny, n);
  Eigen::VectorXd offset(ny), drift = Eigen::VectorXd::Zero(ny);
  for (Eigen::Index r = 0; r < ny; ++r) {
    const bool force = s >= 0 && r < 3;
    for (Eigen::Index c = 0; c < n; ++c) cable(r, c) = (force ? kCableForce : kCableMoment) * unit(rng);
    offset(r) = (force ? kOffsetForce : kOffsetMoment) * unit(rng);
  }
  for (Eigen::Index i = 0; i < samples; ++i) {
    const Eigen::VectorXd qi = qt.row(i).transpose(), dqi = dqt.row(i).transpose(), ddqi = ddqt.row(i).transpose();
    Eigen::VectorXd friction(n);
    for (Eigen::Index j = 0; j < n; ++j)
      friction(j) = kViscous * dqi(j) + kCoulomb * std::tanh(dqi(j) / kCoulombWidth);
    Eigen::VectorXd out(ny);
    if (s < 0) {
      chain.regressor(qi, dqi, ddqi, regressor);
      out = regressor * pi + friction;
      for (Eigen::Index r = 0; r < ny; ++r) out(r) += kNoiseTorque * normal(rng);
    } else {
      chain.sensor_regressor(s, qi, dqi, ddqi, regressor);
      out = regressor * pi;
      const auto poses = chain.poses(qi);
      const Eigen::Matrix3d rs = poses[static_cast<std::size_t>(s)].linear();
      for (std::size_t l = static_cast<std::size_t>(s) + 1; l < chain.links().size(); ++l) {
        const auto& link = chain.links()[l];
        if (link.dof < 0) continue;
        out.tail<3>() += friction(link.dof) * (rs.transpose() * poses[l].linear() * link.axis);
      }
      out += cable * (qi - q0);
      for (Eigen::Index r = 0; r < 6; ++r) {
        drift(r) += (r < 3 ? kDriftForce : kDriftMoment) * normal(rng);
        out(r) += offset(r) + drift(r) + (r < 3 ? kNoiseForce : kNoiseMoment) * normal(rng);
      }
    }
    y.row(i) = out.transpose();
  }

  // --- measured q and its estimated derivatives
  Eigen::MatrixXd qm = qt;
  for (Eigen::Index i = 0; i < samples; ++i)
    for (Eigen::Index j = 0; j < n; ++j) qm(i, j) += kNoiseQ * normal(rng);
  const rbd::Derivatives estimated = rbd::causal_derivatives(qm, o.window, 1.0 / o.rate);
  const Eigen::MatrixXd& dqe = estimated.first;
  const Eigen::MatrixXd& ddqe = estimated.second;

  Record rec;
  rec.tracking_rms = std::sqrt(tracking / static_cast<double>(samples));
  rec.u.resize(samples, 6 * n);
  rec.u << qm, dqe, ddqe, qt, dqt, ddqt;
  for (const char* suffix : {"", "_true"})
    for (const char* p : {"q", "dq", "ddq"})
      for (Eigen::Index j = 1; j <= n; ++j) rec.input_names.push_back(fmt::format("{}{}{}", p, j, suffix));
  if (s < 0)
    for (Eigen::Index j = 1; j <= n; ++j) rec.output_names.push_back(fmt::format("tau{}", j));
  else
    rec.output_names = {"fx", "fy", "fz", "mx", "my", "mz"};
  rec.y = std::move(y);
  if (!rec.u.allFinite() || !rec.y.allFinite())
    throw NumericalError("the arm simulation produced a non-finite value (an unreachable circle?)", "arm");
  return rec;
}

}  // namespace bayesid::arm
