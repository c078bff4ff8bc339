// bayesid::rbd — rigid-body dynamics of serial chains read from URDF: the inverse-dynamics
// regressor Y(q, q̇, q̈) with τ = Y π (Y = ψᵀ of thesis eq. 6.6), the regressor of the wrench
// a 6-axis F/T sensor measures on an intermediate link, and the base parameters.
//
// Parameters. π stacks 10 standard inertial parameters for every link of the chain (every
// link between base and tip, the base excluded, fixed-joint links included, in chain order):
//   π_l = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz]
// with c the centre of mass and I the inertia tensor about the LINK FRAME ORIGIN, both in the
// link frame (I = I_c + m (cᵀc 1 − c cᵀ), the parallel-axis theorem). τ is linear in π.
//
// The recursion (Newton–Euler in link frames, Khalil & Dombre ch. 9; Atkeson, An & Hollerbach
// 1986). Forward, from the base (ω = ω̇ = 0, linear acceleration −g: gravity enters as a base
// acceleration) to the tip, for link l with parent p, joint rotation R (p ← l), offset p_l:
//   ω_l  = Rᵀω_p + a q̇,           ω̇_l = Rᵀω̇_p + a q̈ + (Rᵀω_p) × a q̇         (revolute)
//   a_l  = Rᵀ(a_p + ω̇_p × p_l + ω_p × (ω_p × p_l)) [+ a q̈ + 2 ω_l × a q̇ prismatic]
// Each link's own wrench about its origin is linear in π_l:
//   f = m a + ω̇ × h + ω × (ω × h),   n = I ω̇ + ω × I ω + h × a,     h = m c
// i.e. [f; n] = A_l π_l with the 6×10 matrix A_l(ω, ω̇, a). Backward, a wrench moves to the
// parent frame as f_p = R f, n_p = R n + p_l × R f, and joint j's torque is the projection of
// the sum over the links beyond it on its axis: τ_j = aᵀn_j (revolute), aᵀf_j (prismatic).
// So Y's block (j, l) is s_jᵀ X_{j←l} A_l: O(L²) 6×10 wrench transforms per sample.
//
// The sensor: `--sensor LINK` puts a 6-axis F/T sensor at the origin of LINK's frame; it
// measures [f; n] (forces, then moments about that origin, in that frame) that the proximal
// part exerts on LINK and everything beyond it: the block row of X_{s←l} A_l over l ≥ s.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <bayesid/error.hpp>
#include <filesystem>
#include <limits>
#include <map>
#include <string>
#include <vector>

namespace bayesid::rbd {

/// Standard inertial parameters per link.
inline constexpr Eigen::Index kLinkParameters = 10;
/// Standard gravity, m/s² (the default: along −z of the base frame).
inline constexpr double kStandardGravity = 9.80665;

/// A rigid body's inertia: mass, centre of mass and the inertia tensor about the centre of
/// mass, both in the link frame.
struct Inertia {
  double mass = 0.0;
  Eigen::Vector3d com = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();
};

/// π_l of one body (see the top of this header).
[[nodiscard]] Eigen::Matrix<double, 10, 1> standard_parameters(const Inertia& body);
/// The body of π_l (mass, centre of mass, inertia about it); the inverse of standard_parameters
/// for m > 0.
[[nodiscard]] Inertia body_of(const Eigen::Ref<const Eigen::Matrix<double, 10, 1>>& pi);
/// Whether π_l is physically consistent: m > 0 and the inertia about the centre of mass
/// positive definite with the triangle inequalities (I₁ + I₂ ≥ I₃ for its eigenvalues).
[[nodiscard]] bool physically_consistent(const Eigen::Ref<const Eigen::Matrix<double, 10, 1>>& pi,
                                         double tolerance = 1e-12);

enum class JointType { fixed, revolute, prismatic };

/// One link of the chain and the joint that carries it (from its parent).
struct Link {
  std::string name;
  std::string joint;               ///< the URDF joint from the parent link to this link
  JointType type = JointType::fixed;
  Eigen::Index dof = -1;           ///< index in q of a moving joint; -1 for a fixed one
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  ///< parent ← joint frame (at q = 0)
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();        ///< joint origin in the parent frame
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();         ///< unit axis, in this link's frame
  double lower = -std::numeric_limits<double>::infinity();  ///< joint limits (URDF <limit>; ±∞ if none)
  double upper = std::numeric_limits<double>::infinity();
  Inertia body;                    ///< the URDF's inertial (zero for a link without one)
};

/// The DataError of a URDF that the chain options (base, tip, fixed) do not fit: an unknown or
/// unreachable base or tip link, base = tip, no tip given where the tree has several leaves, a
/// joint to fix that is not on the chain, or no moving joint left by the options. A caller whose
/// options come from a user (the CLI's --base, --tip, --fix) reports it as the option's mistake;
/// any other caller can treat it as the DataError it is.
class ChainOptionError : public DataError {
 public:
  using DataError::DataError;
  ~ChainOptionError() override;
};

/// How to cut a serial chain out of a URDF tree.
struct ChainOptions {
  std::string base;  ///< empty: the URDF's root link
  std::string tip;   ///< empty: the only leaf of the tree (an error when there are several)
  /// Moving joints held fixed at a position (rad or m), by joint name.
  std::map<std::string, double> fixed;
};

/// A serial kinematic chain with its inertial parameters. Immutable after construction;
/// every computation is const and thread-safe.
class Chain {
 public:
  /// Parse URDF text; `source` names it in errors. Throws DataError for text urdfdom cannot
  /// parse, an unknown base or tip link, a tip not reachable from the base, an unknown joint
  /// in `options.fixed`, a floating or planar joint on the chain, or a chain with no moving
  /// joint.
  static Chain from_urdf(const std::string& text, const std::string& source, const ChainOptions& options = {});
  /// The same for a file (read through bayesid::read_input_file).
  static Chain from_file(const std::filesystem::path& file, const ChainOptions& options = {});

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  [[nodiscard]] const std::string& base() const noexcept { return base_; }
  [[nodiscard]] const std::string& tip() const noexcept { return tip_; }
  [[nodiscard]] Eigen::Index dof() const noexcept { return dof_; }
  [[nodiscard]] const std::vector<Link>& links() const noexcept { return links_; }
  /// The moving joints in chain order (q's order).
  [[nodiscard]] std::vector<std::string> joint_names() const;
  /// Position in links() of link `name`; throws DataError naming the chain's links.
  [[nodiscard]] Eigen::Index link_index(const std::string& name) const;
  /// Number of standard parameters, 10 × links().size().
  [[nodiscard]] Eigen::Index parameters() const noexcept { return kLinkParameters * static_cast<Eigen::Index>(links_.size()); }
  /// π from the URDF's inertials.
  [[nodiscard]] Eigen::VectorXd standard() const;

  /// Gravity in the base frame (default (0, 0, −9.80665)).
  void set_gravity(const Eigen::Vector3d& gravity) noexcept { gravity_ = gravity; }
  [[nodiscard]] const Eigen::Vector3d& gravity() const noexcept { return gravity_; }

  /// Y (dof × parameters()) with τ = Y π. `y` must have that size; allocates nothing.
  void regressor(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq,
                 const Eigen::Ref<const Eigen::VectorXd>& ddq, Eigen::Ref<Eigen::MatrixXd> y) const;
  [[nodiscard]] Eigen::MatrixXd regressor(const Eigen::Ref<const Eigen::VectorXd>& q,
                                          const Eigen::Ref<const Eigen::VectorXd>& dq,
                                          const Eigen::Ref<const Eigen::VectorXd>& ddq) const;
  /// The 6 × parameters() regressor of the wrench [f; n] an F/T sensor at the origin of
  /// links()[sensor] measures (in that frame; columns of links before it are zero).
  void sensor_regressor(Eigen::Index sensor, const Eigen::Ref<const Eigen::VectorXd>& q,
                        const Eigen::Ref<const Eigen::VectorXd>& dq, const Eigen::Ref<const Eigen::VectorXd>& ddq,
                        Eigen::Ref<Eigen::MatrixXd> y) const;
  [[nodiscard]] Eigen::MatrixXd sensor_regressor(Eigen::Index sensor, const Eigen::Ref<const Eigen::VectorXd>& q,
                                                 const Eigen::Ref<const Eigen::VectorXd>& dq,
                                                 const Eigen::Ref<const Eigen::VectorXd>& ddq) const;

  /// Pose of every link frame in the base frame at q (links() order).
  [[nodiscard]] std::vector<Eigen::Isometry3d> poses(const Eigen::Ref<const Eigen::VectorXd>& q) const;
  /// The 3 × dof Jacobian of the position of `point` (in the tip frame) in the base frame.
  [[nodiscard]] Eigen::Matrix3Xd position_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q,
                                                   const Eigen::Vector3d& point = Eigen::Vector3d::Zero()) const;

 private:
  std::string name_, base_, tip_;
  Eigen::Index dof_ = 0;
  std::vector<Link> links_;
  Eigen::Vector3d gravity_{0.0, 0.0, -kStandardGravity};
  void check_state(Eigen::Index q, Eigen::Index dq, Eigen::Index ddq) const;
};

/// The identifiable combinations of π (base parameters): π_b = π₁ + β π₂, where the
/// columns `independent` of the stacked regressor W span its range and the others are
/// W₂ = W₁ β. Found by a column-pivoted Householder QR of W (Eigen's ColPivHouseholderQR)
/// stacked from `samples` random states (uniform q in [−π, π], q̇, q̈ in [−3, 3]; fixed seed),
/// rank by the threshold ε · max|R_ii| · max(rows, cols) with ε = 1e-10 (relative).
struct BaseParameters {
  Eigen::Index rank = 0;
  std::vector<Eigen::Index> independent;  ///< columns of Y kept (in the QR's pivot order), size rank
  std::vector<Eigen::Index> dependent;    ///< the others
  Eigen::MatrixXd beta;                   ///< rank × dependent.size()
  /// π_b of a standard π.
  [[nodiscard]] Eigen::VectorXd project(const Eigen::Ref<const Eigen::VectorXd>& pi) const;
  /// The columns of a regressor Y that multiply π_b.
  [[nodiscard]] Eigen::MatrixXd columns(const Eigen::Ref<const Eigen::MatrixXd>& y) const;
};

/// Base parameters of the joint-torque regressor (sensor < 0) or of the sensor regressor
/// at links()[sensor].
[[nodiscard]] BaseParameters base_parameters(const Chain& chain, Eigen::Index sensor = -1, int samples = 0,
                                             unsigned seed = 1);

/// The robots bundled with bayesid (file stems of share/bayesid/robots/*.urdf), sorted.
[[nodiscard]] std::vector<std::string> bundled_robots();
/// The folder of bundled robots: $BAYESID_ROBOT_PATH when set, else share/bayesid/robots
/// beside the lib folder that holds libbayesid_rbd.so (build tree and installation alike).
[[nodiscard]] std::filesystem::path robot_folder();
/// The URDF file of a bundled robot; UsageError listing the robots for an unknown name.
[[nodiscard]] std::filesystem::path robot_file(const std::string& name);

}  // namespace bayesid::rbd
