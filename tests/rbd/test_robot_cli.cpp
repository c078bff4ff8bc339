// `bayesid robot`: list, describe, torques end to end through the real CLI, and its bad-input
// table (each row: exit code, one stderr line naming the problem, the folder unchanged).
#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <tuple>

#include "support.hpp"

namespace fs = std::filesystem;
using bayesid::test::CliResult;
using bayesid::test::read_file;
using bayesid::test::run_cli;
using bayesid::test::temp_dir;
using bayesid::test::write_file;

namespace {

// n-joint states, one a row: q, q̇, q̈ (with a header when `header`).
std::string states(int n, int rows, bool header = true, std::uint64_t seed = 4) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  std::string out;
  if (header) {
    std::vector<std::string> names;
    for (const char* p : {"q", "dq", "ddq"})
      for (int i = 1; i <= n; ++i) names.push_back(fmt::format("{}{}", p, i));
    out += fmt::format("{}\n", fmt::join(names, ","));
  }
  for (int r = 0; r < rows; ++r) {
    std::vector<std::string> cells;
    for (int i = 0; i < 3 * n; ++i) cells.push_back(fmt::format("{:.17g}", u(rng)));
    out += fmt::format("{}\n", fmt::join(cells, ","));
  }
  return out;
}

std::vector<std::vector<double>> csv_rows(const std::string& text, std::string* header) {
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);
  *header = line;
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<double> row;
    std::stringstream cells(line);
    std::string cell;
    while (std::getline(cells, cell, ',')) row.push_back(std::stod(cell));
    rows.push_back(row);
  }
  return rows;
}

std::map<std::string, std::string> snapshot(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) out[e.path().string()] = e.is_regular_file() ? read_file(e.path()) : "";
  return out;
}

struct Case {
  std::string name;
  std::vector<std::string> args;
  std::map<std::string, std::string> files;
  int code;
  std::string message;
  std::string robot_path = {};  ///< BAYESID_ROBOT_PATH for the run
};

const std::string kBrokenUrdf = "<robot name='x'><link name='a'/><joint name='j' type='revolute'>";
const std::string kTwoLinks =
    "<robot name='two'><link name='a'/><link name='b'/>"
    "<joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/>"
    "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>";

// One revolute joint a → b; `joint` and `inertial` are spliced into the joint and link b.
std::string one_joint(const std::string& joint, const std::string& inertial) {
  return "<robot name='one'><link name='a'/><link name='b'>" + inertial +
         "</link><joint name='j' type='revolute'><parent link='a'/><child link='b'/>" + joint +
         "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>";
}
// Link a is the child of r (j0) and of c (j3): urdfdom keeps the later parent, so a → b → c → a
// is a cycle below the root (found by fuzz_urdf: every walk over it ran forever).
const std::string kCycle = [] {
  std::string s = "<robot name='c'><link name='r'/><link name='a'/><link name='b'/><link name='c'/>";
  for (const auto& [j, parent, child] : {std::tuple{"j0", "r", "a"}, {"j1", "a", "b"}, {"j2", "b", "c"}, {"j3", "c", "a"}})
    s += fmt::format("<joint name='{}' type='revolute'><parent link='{}'/><child link='{}'/><axis xyz='0 0 1'/>"
                     "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint>",
                     j, parent, child);
  return s + "</robot>";
}();
// A '%' where urdfdom echoes an unparsable value through console_bridge's printf-style log:
// "%2$877ed" aborted the process in glibc (found by fuzz_urdf); "%n" would write memory.
const std::string kFormatOrigin = one_joint("<origin xyz='-%2$877ed 0 0'/><axis xyz='0 0 1'/>", "");
const std::string kFormatMass = one_joint(
    "<axis xyz='0 0 1'/>", "<inertial><mass value='%n%n%n'/><inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial>");
const std::string kFormatReference = one_joint("<origin rpy='&#x25;s 0 0'/><axis xyz='0 0 1'/>", "");
// '%' is fine in a mesh's filename (never parsed as a number; "%20" is common there).
const std::string kMeshPercent = one_joint(
    "<axis xyz='0 0 1'/>",
    "<visual><geometry><mesh filename = 'package://r/meshes/upper%20arm.stl'/></geometry></visual>"
    "<inertial><mass value='2'/><inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial>");
const std::string kNanOrigin = one_joint("<origin xyz='nan 0 0'/><axis xyz='0 0 1'/>", "");
const std::string kInfAxis = one_joint("<axis xyz='inf 0 1'/>", "");
const std::string kNanMass = one_joint(
    "<axis xyz='0 0 1'/>", "<inertial><mass value='nan'/><inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial>");
const std::string kOneArm = one_joint(
    "<axis xyz='0 1 0'/>",
    "<inertial><mass value='2'/><origin xyz='0.3 0 0'/><inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial>");

}  // namespace

TEST_CASE("robot list names every bundled robot with its DOF and chain") {
  const CliResult r = run_cli({"robot", "list"});
  INFO(r.err);
  REQUIRE(r.code == 0);
  CHECK(r.out.find("icub-right-arm   4 DOF, root_link → r_hand") != std::string::npos);
  CHECK(r.out.find("franka-panda     7 DOF, panda_link0 → panda_hand") != std::string::npos);
  CHECK(r.out.find("ur10             6 DOF, base_link → wrist_3_link") != std::string::npos);
}

TEST_CASE("robot describe prints the bundled URDF, and --json the chain summary") {
  const CliResult urdf = run_cli({"robot", "describe", "icub-right-arm"});
  REQUIRE(urdf.code == 0);
  CHECK(urdf.out == read_file(bayesid::test::binary_dir() / "share/bayesid/robots/icub-right-arm.urdf"));
  const CliResult r = run_cli({"robot", "describe", "icub-right-arm", "--json", "--sensor", "r_upper_arm"});
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(r.out);
  CHECK(j["base"] == "root_link");
  CHECK(j["tip"] == "r_hand");
  CHECK(j["joints"] == nlohmann::json({"r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow"}));
  CHECK(j["links"].size() == 11);
  CHECK(j["links"][5]["name"] == "r_shoulder_3");
  CHECK(j["links"][5]["mass"].get<double>() == doctest::Approx(0.35913));
  CHECK(j["standard_parameters"] == 110);
  CHECK(j["base_parameters"].get<int>() > 0);
  CHECK(j["base_parameters"].get<int>() < 110);
  CHECK(j["sensor"]["base_parameters"] == 17);
  // Options the URDF print would ignore, or torques' options: usage errors, not ignored.
  for (const std::vector<std::string>& extra : std::vector<std::vector<std::string>>{
           {"--sensor", "r_upper_arm"}, {"--tip", "r_hand"}, {"--base", "root_link"}, {"--fix", "r_elbow=0"}}) {
    std::vector<std::string> args = {"robot", "describe", "icub-right-arm"};
    args.insert(args.end(), extra.begin(), extra.end());
    const CliResult bad = run_cli(args);
    CAPTURE(bad.err);
    CHECK(bad.code == 2);
    CHECK(bad.err.find(extra.front() + " applies to robot describe --json") != std::string::npos);
    CHECK(bad.out.empty());
  }
  const CliResult gravity = run_cli({"robot", "describe", "icub-right-arm", "--json", "--gravity", "0,0,-9.81"});
  CHECK(gravity.code == 2);
  CHECK(gravity.err.find("--gravity applies to robot torques") != std::string::npos);
}

TEST_CASE("robot describe: a '%' in a mesh filename is read (only numbers are refused a '%')") {
  const fs::path dir = temp_dir("robot_mesh_percent");
  write_file(dir / "r.urdf", kMeshPercent);
  const CliResult r = run_cli({"robot", "describe", "--json", "--urdf", (dir / "r.urdf").string()});
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(r.out);
  CHECK(j["joints"] == nlohmann::json({"j"}));
  CHECK(j["links"].back()["mass"].get<double>() == doctest::Approx(2.0));
}

TEST_CASE("robot torques: τ rows through ψᵀπ, a header, gravity and the sensor wrench") {
  const fs::path dir = temp_dir("robot_torques");
  write_file(dir / "s.csv", states(7, 5));
  write_file(dir / "bare.csv", states(7, 5, false));
  const CliResult r = run_cli({"robot", "torques", "franka-panda", "--state", (dir / "s.csv").string(), "--out",
                               (dir / "t.csv").string()});
  INFO(r.err);
  REQUIRE(r.code == 0);
  std::string header;
  const auto tau = csv_rows(read_file(dir / "t.csv"), &header);
  CHECK(header == "tau1,tau2,tau3,tau4,tau5,tau6,tau7");
  REQUIRE(tau.size() == 5);
  CHECK(tau[0].size() == 7);
  // The same states without a header give the same torques.
  REQUIRE(run_cli({"robot", "torques", "franka-panda", "--state", (dir / "bare.csv").string(), "--out",
                   (dir / "t2.csv").string()}).code == 0);
  CHECK(read_file(dir / "t2.csv") == read_file(dir / "t.csv"));
  // At rest only gravity acts: a state of zeros but q, under zero gravity, gives zero torque.
  write_file(dir / "rest.csv", "q1,q2,q3,q4,q5,q6,q7,dq1,dq2,dq3,dq4,dq5,dq6,dq7,ddq1,ddq2,ddq3,ddq4,ddq5,ddq6,ddq7\n"
                               "0.1,0.2,0.3,-1,0.5,1,0.2,0,0,0,0,0,0,0,0,0,0,0,0,0,0\n");
  REQUIRE(run_cli({"robot", "torques", "franka-panda", "--state", (dir / "rest.csv").string(), "--gravity", "0,0,0",
                   "--out", (dir / "zero.csv").string()}).code == 0);
  const auto zero = csv_rows(read_file(dir / "zero.csv"), &header);
  REQUIRE(zero.size() == 1);
  for (double v : zero[0]) CHECK(std::abs(v) < 1e-12);
  // The first joint's axis is the base z axis: gravity along it never loads joint 1.
  REQUIRE(run_cli({"robot", "torques", "franka-panda", "--state", (dir / "rest.csv").string(), "--out",
                   (dir / "g.csv").string()}).code == 0);
  const auto g_rows = csv_rows(read_file(dir / "g.csv"), &header);
  REQUIRE(g_rows.size() == 1);
  const auto& g = g_rows[0];
  CHECK(std::abs(g[0]) < 1e-12);
  CHECK(std::abs(g[1]) > 1.0);
  // The sensor: 6 columns, and at rest the force is the weight of everything beyond it.
  write_file(dir / "arm.csv", "q1,q2,q3,q4,dq1,dq2,dq3,dq4,ddq1,ddq2,ddq3,ddq4\n-0.5,0.4,0.2,1.0,0,0,0,0,0,0,0,0\n");
  REQUIRE(run_cli({"robot", "torques", "icub-right-arm", "--state", (dir / "arm.csv").string(), "--sensor",
                   "r_upper_arm", "--out", (dir / "w.csv").string()}).code == 0);
  const auto w_rows = csv_rows(read_file(dir / "w.csv"), &header);
  REQUIRE(w_rows.size() == 1);
  const auto& w = w_rows[0];
  CHECK(header == "fx,fy,fz,mx,my,mz");
  const double distal = 0.745104 + 0.267903 + 0.6347 + 0.0362615 + 0.248289;
  CHECK(std::hypot(w[0], w[1], w[2]) == doctest::Approx(distal * 9.80665).epsilon(1e-12));
}

TEST_CASE("robot: bad input is one line and a distinct exit code, and nothing is written") {
  const std::string good = states(7, 3);
  const std::vector<Case> cases = {
      {"no action", {"robot"}, {}, 2, "needs an action"},
      {"unknown action", {"robot", "fly"}, {}, 2, "unknown robot action 'fly'"},
      {"unknown robot", {"robot", "describe", "nao"}, {}, 2, "unknown robot 'nao'"},
      {"name and --urdf", {"robot", "torques", "ur10", "--urdf", "@r.urdf", "--state", "@s.csv", "--out", "@t.csv"},
       {{"r.urdf", kTwoLinks}, {"s.csv", good}}, 2, "one of them"},
      {"torques without --state", {"robot", "torques", "ur10", "--out", "@t.csv"}, {}, 2, "--state"},
      {"torques without --out", {"robot", "torques", "ur10", "--state", "@s.csv"}, {{"s.csv", good}}, 2, "--out"},
      {"bad --gravity", {"robot", "torques", "franka-panda", "--state", "@s.csv", "--gravity", "0,0", "--out", "@t.csv"},
       {{"s.csv", good}}, 2, "three components"},
      {"bad --fix", {"robot", "torques", "franka-panda", "--state", "@s.csv", "--fix", "panda_joint7", "--out", "@t.csv"},
       {{"s.csv", good}}, 2, "JOINT=POSITION"},
      {"URDF that does not parse", {"robot", "describe", "--json", "--urdf", "@r.urdf"}, {{"r.urdf", kBrokenUrdf}}, 3,
       "r.urdf"},
      {"URDF file missing", {"robot", "describe", "--json", "--urdf", "@none.urdf"}, {}, 3, "none.urdf"},
      {"URDF with a non-finite joint origin", {"robot", "describe", "--json", "--urdf", "@r.urdf"},
       {{"r.urdf", kNanOrigin}}, 3, "Unable to parse component [nan]"},
      {"URDF with a non-finite axis", {"robot", "describe", "--json", "--urdf", "@r.urdf"}, {{"r.urdf", kInfAxis}}, 3,
       "Malformed axis element for joint [j]"},
      {"URDF with a malformed mass (urdfdom dropped the inertial: read as massless before)", {"robot", "describe", "--json", "--urdf", "@r.urdf"}, {{"r.urdf", kNanMass}}, 3,
       "not a URDF robot description"},
      {"URDF with a printf conversion in a number (aborted the process before)",
       {"robot", "describe", "--json", "--urdf", "@r.urdf"}, {{"r.urdf", kFormatOrigin}}, 3,
       "line 1: '%' in the value of attribute 'xyz'"},
      {"URDF with %n in a mass", {"robot", "describe", "--json", "--urdf", "@r.urdf"}, {{"r.urdf", kFormatMass}}, 3,
       "'%' in the value of attribute 'value'"},
      {"URDF with a character reference to '%'", {"robot", "describe", "--json", "--urdf", "@r.urdf"},
       {{"r.urdf", kFormatReference}}, 3, "'%' in the value of attribute 'rpy'"},
      {"URDF whose links form a cycle (hung before)", {"robot", "describe", "--json", "--urdf", "@r.urdf"},
       {{"r.urdf", kCycle}}, 3, "the URDF's links form a cycle through link"},
      {"URDF cycle reached from a given tip (hung before)",
       {"robot", "describe", "--json", "--urdf", "@r.urdf", "--tip", "c"}, {{"r.urdf", kCycle}}, 3,
       "the URDF's links form a cycle through link"},
      {"torques that overflow", {"robot", "torques", "--urdf", "@r.urdf", "--state", "@s.csv", "--out", "@t.csv"},
       {{"r.urdf", kOneArm}, {"s.csv", "q1,dq1,ddq1\n0,0,0\n0.5,1e200,1e200\n"}}, 5,
       "state sample 2: the joint torques are not finite"},
      // --base/--tip/--fix that the URDF does not fit: the option's mistake (exit 2), as --sensor's.
      {"tip not reachable", {"robot", "describe", "franka-panda", "--json", "--base", "panda_link5", "--tip", "panda_link2"},
       {}, 2, "--base/--tip/--fix: tip link 'panda_link2' is not reachable from base link 'panda_link5'"},
      {"unknown tip", {"robot", "describe", "ur10", "--json", "--tip", "tool0"}, {}, 2, "--base/--tip/--fix: tip link 'tool0'"},
      {"fixing a joint not on the chain", {"robot", "describe", "ur10", "--json", "--fix", "elbow=1"}, {}, 2, "'elbow'"},
      {"torques: unknown base", {"robot", "torques", "ur10", "--state", "@s.csv", "--base", "nosuch", "--out", "@t.csv"},
       {{"s.csv", states(6, 2)}}, 2, "--base/--tip/--fix: base link 'nosuch' is not a link of the URDF"},
      {"torques: every joint fixed", {"robot", "torques", "--urdf", "@r.urdf", "--state", "@s.csv", "--fix", "j=0", "--out",
       "@t.csv"}, {{"r.urdf", kOneArm}, {"s.csv", "q1,dq1,ddq1\n0,0,0\n"}}, 2, "has no moving joint"},
      {"sensor link not on the chain", {"robot", "torques", "ur10", "--state", "@s.csv", "--sensor", "r_upper_arm", "--out",
       "@t.csv"}, {{"s.csv", states(6, 2)}}, 2, "--sensor: link 'r_upper_arm' is not on the chain"},
      {"describe: sensor link not on the chain", {"robot", "describe", "ur10", "--json", "--sensor", "nosuch"}, {}, 2,
       "--sensor: link 'nosuch' is not on the chain"},
      {"list with a name", {"robot", "list", "extra"}, {}, 2, "robot list takes no robot name ('extra')"},
      {"state with the wrong column count (header)", {"robot", "torques", "ur10", "--state", "@s.csv", "--out", "@t.csv"},
       {{"s.csv", good}}, 3, "the state file has 21 columns; chain 'ur10' has 6 moving joints"},
      {"state with the wrong column count (no header)",
       {"robot", "torques", "ur10", "--state", "@s.csv", "--out", "@t.csv"}, {{"s.csv", states(7, 3, false)}}, 3,
       "6 moving joints"},
      {"NaN in a state row", {"robot", "torques", "ur10", "--state", "@s.csv", "--out", "@t.csv"},
       {{"s.csv", states(6, 2) + "0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,nan\n"}}, 3, "s.csv:4"},
      {"ragged state row", {"robot", "torques", "ur10", "--state", "@s.csv", "--out", "@t.csv"},
       {{"s.csv", states(6, 2) + "1,2,3\n"}}, 3, "s.csv:4"},
      {"mat file that is not one", {"simulate", "--spec", "mat(file='@x.mat', inputs='X', outputs='Y')", "--out", "@o"},
       {{"x.mat", "not a MATLAB file"}}, 3, "not a MATLAB .mat file"},
      {"mat file missing", {"simulate", "--spec", "mat(file='@none.mat', inputs='X', outputs='Y')", "--out", "@o"}, {},
       3, "no such file"},
      {"arm sensor not on the chain", {"simulate", "--spec", "arm(samples=20, sensor='hand')", "--out", "@o"}, {}, 2,
       "link 'hand' is not on the chain"},
      {"arm with an unknown robot", {"simulate", "--spec", "arm(samples=20, robot='nao')", "--out", "@o"}, {}, 2,
       "unknown robot 'nao'"},
      {"panda folder without its files", {"simulate", "--spec", "panda(folder='@')", "--out", "@o"}, {}, 3,
       "positions.txt"},
      {"robot folder that does not exist", {"robot", "list"}, {}, 3, "BAYESID_ROBOT_PATH", "/nonexistent"},
      {"output is the input", {"robot", "torques", "franka-panda", "--state", "@s.csv", "--out", "@s.csv"},
       {{"s.csv", good}}, 6, "s.csv"},
  };
  for (const auto& c : cases) {
    CAPTURE(c.name);
    const fs::path dir = temp_dir("robot_bad_" + std::to_string(&c - cases.data()));
    for (const auto& [name, text] : c.files) write_file(dir / name, text);
    const auto before = snapshot(dir);
    std::vector<std::string> args;
    for (auto a : c.args) {
      if (!a.empty() && a[0] == '@') a = (dir / a.substr(1)).string();
      for (std::size_t at = a.find("'@"); at != std::string::npos; at = a.find("'@", at))
        a.replace(at + 1, 1, dir.string() + "/");  // a file named inside a spec
      args.push_back(a);
    }
    std::map<std::string, std::string> env;
    if (!c.robot_path.empty()) env["BAYESID_ROBOT_PATH"] = c.robot_path;
    const CliResult r = run_cli(args, env);
    INFO("stderr: " << r.err);
    CHECK(r.code == c.code);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK(r.err.find(c.message) != std::string::npos);
    CHECK(snapshot(dir) == before);
  }
}
