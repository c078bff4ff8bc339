// The arm simulator behind the `arm` dataset generator (thesis §6.5): an end effector tracking
// circles by inverse kinematics, the F/T sensor (or joint torques) from the RBD model with the
// true parameters plus what a rigid-body model misses, and q̇, q̈ estimated from noisy q.
//
// Every choice and its magnitude (docs/robots.md repeats them):
//  - Trajectory: circles of radius `radius` (0.10 m) in the base XY or XZ plane, `period`
//    1.25 s each (25 samples at 20 Hz). The centre lies, from the first moving joint (the
//    shoulder), at 0.85 × the seed configuration's reach of the tracked point along
//    (0, 0.25, 1)/‖·‖ (xy) or (−0.5, −1, −0.5)/‖·‖ (xz) for the iCub — the directions where
//    its 4-DOF arm follows the circle inside its joint limits best (a search over directions
//    and reaches) — and at the seed's reach along +x for other robots. Seeds: iCub
//    (−0.3, 0.5, 0.3, 1.2) rad, the Panda's "ready" pose, 0.5 rad in every joint otherwise;
//    q₀ puts the tracked point (iCub: the palm, the hand's centre of mass; others: the tip
//    frame's origin) at the centre. The iCub's root_link has z up: XY circles are horizontal,
//    XZ circles vertical (gravity acts along them).
//  - Inverse kinematics: damped least squares on that point's position, q̇ = J⁺(ṗ_d + K e) +
//    (1 − J⁺J)(−K₀(q − q₀)), J⁺ = Jᵀ(JJᵀ + λ²1), λ = 0.01 m, K = 20 s⁻¹, K₀ = 1 s⁻¹, on an
//    internal grid of 10 steps per sample (explicit Euler, stopped at the URDF's joint
//    limits); two circles of warm-up before the first sample. True q̇ is the IK velocity, true
//    q̈ its central difference on that grid. `Record::tracking_rms` says how well the circle
//    was followed (iCub xy 0.3 mm, xz 3 cm: the shoulder's limits cut it; Panda, UR10 0.3 mm).
//  - Output (sensor): the wrench at the sensor from the RBD regressor with the URDF's
//    parameters, plus (a) viscous and Coulomb friction of the joints beyond the sensor,
//    τ_f = F_v q̇ + F_c tanh(q̇ / 0.05 rad/s), F_v = 0.05 N·m·s/rad, F_c = 0.03 N·m, felt by
//    the sensor as a moment about the joint's axis (the tendons that drive those joints cross
//    it); (b) a sensor offset, constant per record (uniform ±1 N, ±0.05 N·m per axis) with a
//    random-walk drift (σ 0.005 N, 0.0003 N·m per sample: about 0.5 N and 0.03 N·m over 10000
//    samples); (c) cable and skin forces, elastic in the joints: C (q − q₀) with C's entries
//    uniform ±0.3 N/rad (forces) and ±0.02 N·m/rad (moments), drawn per record; (d) white
//    noise σ 0.1 N and 0.005 N·m. Output (no sensor): the joint torques plus friction of
//    every joint and white noise σ 0.02 N·m.
//  - Inputs: q measured with white noise σ_q = 5e-4 rad (about the quantisation of iCub's
//    12-bit absolute encoders, 0.088°/√12); q̇ and q̈ estimated from it by a causal
//    Savitzky–Golay filter: a least-squares polynomial of degree 2 over the last `window`
//    samples (default 5, 0.25 s at 20 Hz), differentiated at the newest sample (what an online
//    estimator such as iCub's adaptWinPolyEstimator can do; the causal window lags). The first
//    samples use the samples available (q̇ = q̈ = 0 at the first, q̈ = 0 at the second).
#pragma once

#include <Eigen/Core>
#include <bayesid/rbd/chain.hpp>
#include <cstdint>
#include <string>
#include <vector>

namespace bayesid::arm {

enum class Plane { xy, xz };

struct Options {
  std::string robot = "icub-right-arm";
  std::string sensor;  ///< a link; empty: the robot's default (iCub: r_upper_arm; others: none = torques)
  Plane plane = Plane::xy;
  Eigen::Index samples = 10000;
  double rate = 20.0;
  double radius = 0.10;
  double period = 1.25;
  int window = 5;
  std::uint64_t seed = 1;
  Eigen::VectorXd nominal;  ///< IK seed; empty: the robot's default (see the top of this header)
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();  ///< shoulder → centre; zero: the default
  double reach = 0.0;  ///< shoulder–centre distance relative to the seed configuration's; 0: the default
};

struct Record {
  std::vector<std::string> input_names, output_names;
  Eigen::MatrixXd u;  ///< q, q̇, q̈ (measured, estimated), then q, q̇, q̈ true
  Eigen::MatrixXd y;  ///< the 6 wrench components (or n torques)
  double tracking_rms = 0.0;  ///< RMS distance of the hand from the circle over the samples, m
};

/// The sensor link of `options` (the default resolved), "" for torques.
[[nodiscard]] std::string sensor_link(const Options& options);
/// Record `index` of the generator: reproducible from (options.seed, index).
[[nodiscard]] Record simulate(const rbd::Chain& chain, const Options& options, std::size_t index);
}  // namespace bayesid::arm
