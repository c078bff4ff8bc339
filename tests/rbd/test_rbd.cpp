// bayesid::rbd against KDL (liborocos-kdl): joint torques τ = Y π and the F/T sensor wrench
// agree with KDL's ChainIdSolver_RNE on random states and random physically consistent
// inertial parameters, for every bundled robot. The KDL chains are built here straight from
// urdfdom's model (as kdl_parser does), not from bayesid's Chain.
#include <kdl/chain.hpp>
#include <kdl/chainidsolver_recursive_newton_euler.hpp>
#include <urdf_parser/urdf_parser.h>

#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <bayesid/rbd/chain.hpp>
#include <random>

#include "support.hpp"

namespace rbd = bayesid::rbd;

namespace {

KDL::Frame to_kdl(const urdf::Pose& p) {
  return KDL::Frame(KDL::Rotation::Quaternion(p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w),
                    KDL::Vector(p.position.x, p.position.y, p.position.z));
}

KDL::RigidBodyInertia to_kdl(const rbd::Inertia& b) {
  const auto& i = b.inertia;
  return KDL::RigidBodyInertia(b.mass, KDL::Vector(b.com.x(), b.com.y(), b.com.z()),
                               KDL::RotationalInertia(i(0, 0), i(1, 1), i(2, 2), i(0, 1), i(0, 2), i(1, 2)));
}

// The chain base → tip as KDL segments, one per URDF link, each with `bodies[k]`. With
// sensor ≥ 0, six massless virtual joints (TransX, TransY, TransZ, RotX, RotY, RotZ, at
// identity frames) are inserted after link `sensor`, which then carries its body on the
// last of them: KDL's torques at those joints are the wrench in the sensor frame.
KDL::Chain kdl_chain(const std::string& text, const std::string& base, const std::string& tip,
                     const std::vector<rbd::Inertia>& bodies, int sensor = -1) {
  const auto model = urdf::parseURDF(text);
  REQUIRE(model);
  std::vector<urdf::LinkConstSharedPtr> path;
  for (auto l = model->getLink(tip); l->name != base; l = l->getParent()) path.push_back(l);
  std::reverse(path.begin(), path.end());
  REQUIRE(path.size() == bodies.size());
  KDL::Chain chain;
  for (std::size_t k = 0; k < path.size(); ++k) {
    const auto& j = path[k]->parent_joint;
    const KDL::Frame f = to_kdl(j->parent_to_joint_origin_transform);
    const KDL::Vector axis(j->axis.x, j->axis.y, j->axis.z);
    KDL::Joint joint(j->name, KDL::Joint::None);
    if (j->type == urdf::Joint::REVOLUTE || j->type == urdf::Joint::CONTINUOUS)
      joint = KDL::Joint(j->name, f.p, f.M * axis, KDL::Joint::RotAxis);
    else if (j->type == urdf::Joint::PRISMATIC)
      joint = KDL::Joint(j->name, f.p, f.M * axis, KDL::Joint::TransAxis);
    const bool split = static_cast<int>(k) == sensor;
    chain.addSegment(KDL::Segment(path[k]->name, joint, f, split ? KDL::RigidBodyInertia::Zero() : to_kdl(bodies[k])));
    if (split) {
      const KDL::Joint::JointType six[] = {KDL::Joint::TransX, KDL::Joint::TransY, KDL::Joint::TransZ,
                                           KDL::Joint::RotX,   KDL::Joint::RotY,   KDL::Joint::RotZ};
      for (int v = 0; v < 6; ++v)
        chain.addSegment(KDL::Segment("virtual", KDL::Joint(six[v]), KDL::Frame::Identity(),
                                      v == 5 ? to_kdl(bodies[k]) : KDL::RigidBodyInertia::Zero()));
    }
  }
  return chain;
}

// A random physically consistent body: m in [0.2, 5] kg, c in [−0.2, 0.2]³ m, and an inertia
// about c from random non-negative second moments s (I = diag(s₂+s₃, s₁+s₃, s₁+s₂), so the
// triangle inequalities hold) in a random orientation.
rbd::Inertia random_body(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> mass(0.2, 5.0), pos(-0.2, 0.2), second(0.001, 0.05), unit(-1.0, 1.0);
  rbd::Inertia b;
  b.mass = mass(rng);
  b.com = {pos(rng), pos(rng), pos(rng)};
  const Eigen::Vector3d s{second(rng), second(rng), second(rng)};
  const Eigen::Vector3d principal{s(1) + s(2), s(0) + s(2), s(0) + s(1)};
  const Eigen::Matrix3d r = Eigen::Quaterniond(unit(rng), unit(rng), unit(rng), unit(rng)).normalized().toRotationMatrix();
  b.inertia = b.mass * r * principal.asDiagonal() * r.transpose();
  return b;
}

struct State {
  Eigen::VectorXd q, dq, ddq;
};

State random_state(std::mt19937_64& rng, Eigen::Index n) {
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), rate(-4.0, 4.0);
  State s{Eigen::VectorXd(n), Eigen::VectorXd(n), Eigen::VectorXd(n)};
  for (Eigen::Index i = 0; i < n; ++i) {
    s.q(i) = angle(rng);
    s.dq(i) = rate(rng);
    s.ddq(i) = rate(rng);
  }
  return s;
}

KDL::JntArray to_kdl(const Eigen::VectorXd& v, unsigned size, int insert_at = -1) {
  KDL::JntArray a(size);
  unsigned k = 0;
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (static_cast<int>(i) == insert_at) k += 6;
    a(k++) = v(i);
  }
  return a;
}

struct Case {
  std::string robot;
  std::string sensor;  // a link for the sensor check
};

const std::vector<Case> kCases = {{"icub-right-arm", "r_upper_arm"}, {"franka-panda", "panda_link4"}, {"ur10", "forearm_link"}};

double relative(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return (a - b).lpNorm<Eigen::Infinity>() / std::max(1e-300, b.lpNorm<Eigen::Infinity>());
}

Eigen::VectorXd from_kdl(const KDL::JntArray& a, Eigen::Index first, Eigen::Index count) {
  Eigen::VectorXd v(count);
  for (Eigen::Index i = 0; i < count; ++i) v(i) = a(static_cast<unsigned>(first + i));
  return v;
}

}  // namespace

TEST_CASE("rbd: every bundled robot is found and names its chain") {
  const auto robots = rbd::bundled_robots();
  REQUIRE(robots.size() == kCases.size());
  for (const auto& c : kCases) CHECK(std::find(robots.begin(), robots.end(), c.robot) != robots.end());
  const auto icub = rbd::Chain::from_file(rbd::robot_file("icub-right-arm"));
  CHECK(icub.base() == "root_link");
  CHECK(icub.tip() == "r_hand");
  CHECK(icub.dof() == 4);
  CHECK(icub.joint_names() == std::vector<std::string>{"r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow"});
  CHECK(rbd::Chain::from_file(rbd::robot_file("franka-panda")).dof() == 7);
  CHECK(rbd::Chain::from_file(rbd::robot_file("ur10")).dof() == 6);
  CHECK_THROWS_AS((void)rbd::robot_file("nao"), bayesid::UsageError);
}

TEST_CASE("rbd: joint torques agree with KDL's RNE to 1e-10 relative (random states, random consistent inertias)") {
  std::mt19937_64 rng(20261215);
  for (const auto& c : kCases) {
    CAPTURE(c.robot);
    const auto file = rbd::robot_file(c.robot);
    const std::string text = bayesid::read_input_file(file);
    const auto chain = rbd::Chain::from_file(file);
    double worst = 0.0;
    for (int draw = 0; draw < 5; ++draw) {
      std::vector<rbd::Inertia> bodies;
      Eigen::VectorXd pi(chain.parameters());
      for (std::size_t l = 0; l < chain.links().size(); ++l) {
        bodies.push_back(random_body(rng));
        pi.segment<10>(10 * static_cast<Eigen::Index>(l)) = rbd::standard_parameters(bodies.back());
        CHECK(rbd::physically_consistent(pi.segment<10>(10 * static_cast<Eigen::Index>(l))));
      }
      const KDL::Chain kdl = kdl_chain(text, chain.base(), chain.tip(), bodies);
      REQUIRE(kdl.getNrOfJoints() == chain.dof());
      KDL::ChainIdSolver_RNE solver(kdl, KDL::Vector(0.0, 0.0, -rbd::kStandardGravity));
      for (int s = 0; s < 20; ++s) {
        const State x = random_state(rng, chain.dof());
        const Eigen::VectorXd tau = chain.regressor(x.q, x.dq, x.ddq) * pi;
        const unsigned n = kdl.getNrOfJoints();
        KDL::JntArray torques(n);
        KDL::Wrenches none(kdl.getNrOfSegments(), KDL::Wrench::Zero());
        REQUIRE(solver.CartToJnt(to_kdl(x.q, n), to_kdl(x.dq, n), to_kdl(x.ddq, n), none, torques) >= 0);
        const double e = relative(tau, from_kdl(torques, 0, chain.dof()));
        worst = std::max(worst, e);
        CHECK(e <= 1e-10);
      }
    }
    MESSAGE(c.robot << ": worst relative torque difference from KDL over 100 states: " << worst);
  }
}

TEST_CASE("rbd: torques with the URDF's own inertials agree with KDL, and gravity can be turned") {
  std::mt19937_64 rng(7);
  for (const auto& c : kCases) {
    CAPTURE(c.robot);
    const auto file = rbd::robot_file(c.robot);
    auto chain = rbd::Chain::from_file(file);
    std::vector<rbd::Inertia> bodies;
    for (const auto& l : chain.links()) bodies.push_back(l.body);
    const KDL::Chain kdl = kdl_chain(bayesid::read_input_file(file), chain.base(), chain.tip(), bodies);
    const Eigen::Vector3d g(1.5, -2.0, -9.0);
    chain.set_gravity(g);
    KDL::ChainIdSolver_RNE solver(kdl, KDL::Vector(g.x(), g.y(), g.z()));
    for (int s = 0; s < 20; ++s) {
      const State x = random_state(rng, chain.dof());
      const unsigned n = kdl.getNrOfJoints();
      KDL::JntArray torques(n);
      KDL::Wrenches none(kdl.getNrOfSegments(), KDL::Wrench::Zero());
      REQUIRE(solver.CartToJnt(to_kdl(x.q, n), to_kdl(x.dq, n), to_kdl(x.ddq, n), none, torques) >= 0);
      CHECK(relative(chain.regressor(x.q, x.dq, x.ddq) * chain.standard(), from_kdl(torques, 0, chain.dof())) <= 1e-10);
    }
  }
}

TEST_CASE("rbd: the F/T sensor wrench agrees with KDL on the chain split at the sensor") {
  std::mt19937_64 rng(99);
  for (const auto& c : kCases) {
    CAPTURE(c.robot);
    const auto file = rbd::robot_file(c.robot);
    const auto chain = rbd::Chain::from_file(file);
    const Eigen::Index s = chain.link_index(c.sensor);
    // the number of moving joints up to and including link s: where the virtual joints go
    int before = 0;
    for (Eigen::Index l = 0; l <= s; ++l) before += chain.links()[static_cast<std::size_t>(l)].dof >= 0;
    double worst = 0.0;
    for (int draw = 0; draw < 5; ++draw) {
      std::vector<rbd::Inertia> bodies;
      Eigen::VectorXd pi(chain.parameters());
      for (std::size_t l = 0; l < chain.links().size(); ++l) {
        bodies.push_back(random_body(rng));
        pi.segment<10>(10 * static_cast<Eigen::Index>(l)) = rbd::standard_parameters(bodies.back());
      }
      const KDL::Chain kdl = kdl_chain(bayesid::read_input_file(file), chain.base(), chain.tip(), bodies, static_cast<int>(s));
      REQUIRE(kdl.getNrOfJoints() == chain.dof() + 6);
      KDL::ChainIdSolver_RNE solver(kdl, KDL::Vector(0.0, 0.0, -rbd::kStandardGravity));
      for (int k = 0; k < 20; ++k) {
        const State x = random_state(rng, chain.dof());
        const unsigned n = kdl.getNrOfJoints();
        KDL::JntArray torques(n);
        KDL::Wrenches none(kdl.getNrOfSegments(), KDL::Wrench::Zero());
        REQUIRE(solver.CartToJnt(to_kdl(x.q, n, before), to_kdl(x.dq, n, before), to_kdl(x.ddq, n, before), none,
                                 torques) >= 0);
        const Eigen::VectorXd wrench = chain.sensor_regressor(s, x.q, x.dq, x.ddq) * pi;
        const double e = relative(wrench, from_kdl(torques, before, 6));
        worst = std::max(worst, e);
        CHECK(e <= 1e-10);
        // the joint torques beyond the sensor are unchanged by the split
        Eigen::VectorXd tau = chain.regressor(x.q, x.dq, x.ddq) * pi;
        Eigen::VectorXd kdl_tau(chain.dof());
        for (Eigen::Index i = 0; i < chain.dof(); ++i) kdl_tau(i) = torques(static_cast<unsigned>(i < before ? i : i + 6));
        CHECK(relative(tau, kdl_tau) <= 1e-10);
      }
    }
    MESSAGE(c.robot << ": sensor at " << c.sensor << ", worst relative wrench difference from KDL: " << worst);
  }
}

TEST_CASE("rbd: base parameters reproduce every torque and sensor wrench with full-rank columns") {
  std::mt19937_64 rng(3);
  for (const auto& c : kCases) {
    CAPTURE(c.robot);
    const auto chain = rbd::Chain::from_file(rbd::robot_file(c.robot));
    for (const Eigen::Index sensor : {Eigen::Index{-1}, chain.link_index(c.sensor)}) {
      CAPTURE(sensor);
      const auto b = rbd::base_parameters(chain, sensor);
      CHECK(b.rank > 0);
      CHECK(b.rank < chain.parameters());
      CHECK(static_cast<Eigen::Index>(b.independent.size() + b.dependent.size()) == chain.parameters());
      Eigen::VectorXd pi(chain.parameters());
      for (std::size_t l = 0; l < chain.links().size(); ++l)
        pi.segment<10>(10 * static_cast<Eigen::Index>(l)) = rbd::standard_parameters(random_body(rng));
      const Eigen::VectorXd pib = b.project(pi);
      Eigen::MatrixXd stacked(0, b.rank);
      for (int k = 0; k < 30; ++k) {
        const State x = random_state(rng, chain.dof());
        const Eigen::MatrixXd y = sensor < 0 ? chain.regressor(x.q, x.dq, x.ddq) : chain.sensor_regressor(sensor, x.q, x.dq, x.ddq);
        const Eigen::VectorXd full = y * pi;
        CHECK(relative(b.columns(y) * pib, full) <= 1e-9);
        stacked.conservativeResize(stacked.rows() + y.rows(), Eigen::NoChange);
        stacked.bottomRows(y.rows()) = b.columns(y);
      }
      Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(stacked);
      qr.setThreshold(1e-10);
      CHECK(qr.rank() == b.rank);
      MESSAGE(c.robot << (sensor < 0 ? std::string(" torques") : std::string(" sensor wrench")) << ": " << b.rank << " base parameters of "
                      << chain.parameters() << " standard");
    }
  }
}

TEST_CASE("rbd: the icub arm's sensor sees two rigid bodies: 17 base parameters") {
  // Beyond the sensor: r_upper_arm, then r_elbow_1, r_forearm, r_wrist_1 and r_hand, which
  // the fixed wrist joints weld into one body behind the revolute r_elbow. Two free bodies
  // would show all 20 parameters in a 6-axis wrench; the revolute joint regroups three of
  // the child's into the parent's (Khalil & Dombre's rule for a revolute joint about z:
  // YY, MZ and M of the child join XX, ZZ, MX, MY, ... of the parent), leaving 17.
  const auto chain = rbd::Chain::from_file(rbd::robot_file("icub-right-arm"));
  CHECK(rbd::base_parameters(chain, chain.link_index("r_upper_arm")).rank == 17);
}

TEST_CASE("rbd: standard parameters round-trip and consistency is checked") {
  std::mt19937_64 rng(5);
  const rbd::Inertia b = random_body(rng);
  const auto pi = rbd::standard_parameters(b);
  const rbd::Inertia back = rbd::body_of(pi);
  CHECK(std::abs(back.mass - b.mass) < 1e-14);
  CHECK((back.com - b.com).norm() < 1e-14);
  CHECK((back.inertia - b.inertia).norm() < 1e-14);
  Eigen::Matrix<double, 10, 1> bad = pi;
  bad(0) = -1.0;
  CHECK_FALSE(rbd::physically_consistent(bad));
  rbd::Inertia rod = b;
  rod.inertia = Eigen::Vector3d(1.0, 0.1, 0.1).asDiagonal();  // 0.1 + 0.1 < 1: no body has it
  CHECK_FALSE(rbd::physically_consistent(rbd::standard_parameters(rod)));
}

TEST_CASE("rbd: positions and the position Jacobian agree with finite differences") {
  const auto chain = rbd::Chain::from_file(rbd::robot_file("franka-panda"));
  std::mt19937_64 rng(11);
  const State x = random_state(rng, chain.dof());
  const Eigen::Vector3d point(0.01, 0.02, 0.1);
  const Eigen::Matrix3Xd j = chain.position_jacobian(x.q, point);
  for (Eigen::Index i = 0; i < chain.dof(); ++i) {
    Eigen::VectorXd qp = x.q, qm = x.q;
    qp(i) += 1e-6;
    qm(i) -= 1e-6;
    const Eigen::Vector3d fd = (chain.poses(qp).back() * point - chain.poses(qm).back() * point) / 2e-6;
    CHECK((fd - j.col(i)).norm() < 1e-8);
  }
  // the Panda's flange at q = 0 (modified DH): x = a4 − a5... = 0.088, z = 0.333 + 0.316 + 0.384 − 0.107
  const Eigen::Vector3d flange = chain.poses(Eigen::VectorXd::Zero(7))[static_cast<std::size_t>(chain.link_index("panda_link8"))].translation();
  CHECK((flange - Eigen::Vector3d(0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107)).norm() < 1e-12);
}

TEST_CASE("rbd: bad URDFs and chains are data errors naming the file and the link") {
  const auto dir = bayesid::test::temp_dir("rbd_bad");
  const auto not_xml = dir / "broken.urdf";
  bayesid::test::write_file(not_xml, "<robot name='x'><link name='a'/>");
  try {
    (void)rbd::Chain::from_file(not_xml);
    FAIL("a truncated URDF was accepted");
  } catch (const bayesid::DataError& e) {
    CHECK(e.file() == not_xml.string());
  }
  const auto file = rbd::robot_file("franka-panda");
  rbd::ChainOptions o;
  o.base = "panda_link5";
  o.tip = "panda_link2";
  try {
    (void)rbd::Chain::from_file(file, o);
    FAIL("an unreachable tip was accepted");
  } catch (const bayesid::DataError& e) {
    CHECK(std::string(e.what()).find("not reachable") != std::string::npos);
    CHECK(std::string(e.what()).find("panda_link2") != std::string::npos);
  }
  o = {};
  o.tip = "panda_wrist";
  CHECK_THROWS_WITH_AS((void)rbd::Chain::from_file(file, o), doctest::Contains("panda_wrist"), bayesid::DataError);
  o = {};
  o.fixed["elbow"] = 0.1;
  CHECK_THROWS_WITH_AS((void)rbd::Chain::from_file(file, o), doctest::Contains("elbow"), bayesid::DataError);
  // a joint held fixed: one DOF fewer, and the torques are those of the full chain at that q
  o = {};
  o.fixed["panda_joint7"] = 0.3;
  const auto six = rbd::Chain::from_file(file, o);
  const auto seven = rbd::Chain::from_file(file);
  CHECK(six.dof() == 6);
  std::mt19937_64 rng(1);
  State x = random_state(rng, 6);
  State y{Eigen::VectorXd(7), Eigen::VectorXd::Zero(7), Eigen::VectorXd::Zero(7)};
  y.q << x.q, 0.3;
  y.dq.head(6) = x.dq;
  y.ddq.head(6) = x.ddq;
  CHECK(relative(six.regressor(x.q, x.dq, x.ddq) * six.standard(),
                 (seven.regressor(y.q, y.dq, y.ddq) * seven.standard()).head(6)) <= 1e-12);
  CHECK_THROWS_AS((void)seven.regressor(x.q, x.dq, x.ddq), bayesid::DataError);
  CHECK_THROWS_WITH_AS((void)seven.link_index("r_hand"), doctest::Contains("panda_link0"), bayesid::DataError);
}

TEST_CASE("rbd: prismatic and continuous joints with skew axes and rotated origins agree with KDL") {
  // A URDF written here: revolute, prismatic, fixed (rotated), continuous, prismatic; odd
  // axes, offsets and rotations everywhere, a sensor on the fixed link.
  const std::string urdf = R"(<robot name="odd">
    <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
    <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
      <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.2 0.5"/><axis xyz="0.2 0.3 0.9"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/>
      <origin xyz="0.0 0.25 -0.1" rpy="-0.7 0.1 0.0"/><axis xyz="1 -0.5 0.2"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    <joint name="f" type="fixed"><parent link="b"/><child link="c"/><origin xyz="0.05 0.02 0.3" rpy="1.1 0.4 -0.3"/></joint>
    <joint name="j3" type="continuous"><parent link="c"/><child link="d"/><origin xyz="-0.1 0.1 0.2" rpy="0 1.2 0"/><axis xyz="0 1 0"/></joint>
    <joint name="j4" type="prismatic"><parent link="d"/><child link="e"/>
      <origin xyz="0.3 0 0" rpy="0 0 0.8"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  </robot>)";
  const auto chain = rbd::Chain::from_urdf(urdf, "odd.urdf");
  REQUIRE(chain.dof() == 4);
  CHECK(chain.links()[1].type == rbd::JointType::prismatic);
  std::mt19937_64 rng(17);
  for (int draw = 0; draw < 5; ++draw) {
    std::vector<rbd::Inertia> bodies;
    Eigen::VectorXd pi(chain.parameters());
    for (std::size_t l = 0; l < chain.links().size(); ++l) {
      bodies.push_back(random_body(rng));
      pi.segment<10>(10 * static_cast<Eigen::Index>(l)) = rbd::standard_parameters(bodies.back());
    }
    for (const int sensor : {-1, 2}) {
      const KDL::Chain kdl = kdl_chain(urdf, "base", "e", bodies, sensor);
      KDL::ChainIdSolver_RNE solver(kdl, KDL::Vector(0.0, 0.0, -rbd::kStandardGravity));
      const int before = 2;  // moving joints up to the sensor link c
      for (int k = 0; k < 20; ++k) {
        const State x = random_state(rng, chain.dof());
        const unsigned n = kdl.getNrOfJoints();
        const int at = sensor < 0 ? -1 : before;
        KDL::JntArray torques(n);
        KDL::Wrenches none(kdl.getNrOfSegments(), KDL::Wrench::Zero());
        REQUIRE(solver.CartToJnt(to_kdl(x.q, n, at), to_kdl(x.dq, n, at), to_kdl(x.ddq, n, at), none, torques) >= 0);
        if (sensor < 0)
          CHECK(relative(chain.regressor(x.q, x.dq, x.ddq) * pi, from_kdl(torques, 0, 4)) <= 1e-10);
        else
          CHECK(relative(chain.sensor_regressor(2, x.q, x.dq, x.ddq) * pi, from_kdl(torques, before, 6)) <= 1e-10);
      }
    }
  }
}
