// bayesid robot: the bundled robots and the RBD library (bayesid/rbd/chain.hpp) from the
// command line — list, describe (the URDF, or a JSON chain summary), torques (τ = Y π, or
// the F/T sensor wrench, for every row of a state file).
#include <fmt/format.h>

#include <bayesid/dataset.hpp>
#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <bayesid/rbd/chain.hpp>
#include <charconv>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli.hpp"

namespace bayesid::cli {

namespace {

double parse_number(const std::string& text, const std::string& what) {
  double v = 0.0;
  const char* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, v);
  if (r.ec != std::errc{} || r.ptr != end || !std::isfinite(v))
    throw UsageError(fmt::format("{}: '{}' is not a finite number", what, escape_control(text)));
  return v;
}

rbd::ChainOptions chain_options(const po::variables_map& vm) {
  rbd::ChainOptions o;
  if (vm.count("base")) o.base = vm["base"].as<std::string>();
  if (vm.count("tip")) o.tip = vm["tip"].as<std::string>();
  if (vm.count("fix"))
    for (const auto& item : split_names(vm["fix"].as<std::string>())) {
      const auto eq = item.find('=');
      if (eq == std::string::npos || eq == 0)
        throw UsageError(fmt::format("--fix: '{}' is not JOINT=POSITION", escape_control(item)));
      o.fixed[item.substr(0, eq)] = parse_number(item.substr(eq + 1), "--fix " + item.substr(0, eq));
    }
  return o;
}

// The robot named by the positional NAME or by --urdf FILE (exactly one of them).
rbd::Chain load_chain(const po::variables_map& vm) {
  const bool named = vm.count("name") > 0, file = vm.count("urdf") > 0;
  if (named == file) throw UsageError("name a bundled robot or give --urdf FILE (one of them; see 'bayesid robot list')");
  const std::filesystem::path path = file ? std::filesystem::path(vm["urdf"].as<std::string>())
                                          : rbd::robot_file(vm["name"].as<std::string>());
  try {
    return rbd::Chain::from_file(path, chain_options(vm));
  } catch (const rbd::ChainOptionError& e) {
    // --base, --tip or --fix that the URDF does not have: the option's mistake (exit 2), as
    // --sensor's, not the file's.
    throw UsageError(fmt::format("--base/--tip/--fix: {} ({})", e.message(), e.file()));
  }
}

Eigen::Vector3d gravity_option(const po::variables_map& vm) {
  if (!vm.count("gravity")) return {0.0, 0.0, -rbd::kStandardGravity};
  const auto items = split_names(vm["gravity"].as<std::string>());
  if (items.size() != 3) throw UsageError("--gravity takes three components gx,gy,gz (m/s², in the base frame)");
  return {parse_number(items[0], "--gravity"), parse_number(items[1], "--gravity"), parse_number(items[2], "--gravity")};
}

bool starts_with_number(const std::string& text) {
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t end = text.find('\n', pos);
    std::string line = text.substr(pos, end == std::string::npos ? std::string::npos : end - pos);
    pos = end == std::string::npos ? text.size() : end + 1;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const auto stop = line.find_first_of(", \t\r", first);
    const std::string cell = line.substr(first, stop == std::string::npos ? std::string::npos : stop - first);
    double v = 0.0;
    const auto r = std::from_chars(cell.data(), cell.data() + cell.size(), v);
    return r.ec == std::errc{} && r.ptr == cell.data() + cell.size();
  }
  return false;
}

// --sensor names a link of the chain: one that is not there is the option's mistake (exit 2, as
// an unknown robot or arm(sensor=…)), not the data's.
Eigen::Index sensor_option(const rbd::Chain& chain, const po::variables_map& vm) {
  if (!vm.count("sensor")) return -1;
  try {
    return chain.link_index(vm["sensor"].as<std::string>());
  } catch (const DataError& e) {
    throw UsageError(fmt::format("--sensor: {}", e.message()));
  }
}

int robot_list() {
  for (const auto& name : rbd::bundled_robots()) {
    const auto chain = rbd::Chain::from_file(rbd::robot_file(name));
    std::cout << fmt::format("{:<16} {} DOF, {} → {}\n", name, chain.dof(), chain.base(), chain.tip());
  }
  return 0;
}

int robot_describe(const po::variables_map& vm) {
  for (const char* option : {"state", "out", "gravity"})
    if (vm.count(option))
      throw UsageError(fmt::format("--{} applies to robot torques, not robot describe", option));
  if (!vm.count("json")) {
    if (vm.count("urdf") || !vm.count("name")) throw UsageError("robot describe NAME prints a bundled robot's URDF");
    for (const char* option : {"sensor", "base", "tip", "fix"})
      if (vm.count(option))
        throw UsageError(fmt::format("--{} applies to robot describe --json (the chain summary): robot describe NAME "
                                     "prints the URDF as it is",
                                     option));
    std::cout << read_input_file(rbd::robot_file(vm["name"].as<std::string>()));
    return 0;
  }
  const auto chain = load_chain(vm);
  nlohmann::json links = nlohmann::json::array();
  for (const auto& l : chain.links())
    links.push_back({{"name", l.name}, {"joint", l.joint},
                     {"type", l.type == rbd::JointType::fixed ? "fixed" : l.type == rbd::JointType::revolute ? "revolute" : "prismatic"},
                     {"mass", l.body.mass}});
  const auto b = rbd::base_parameters(chain);
  nlohmann::json out = {{"name", chain.name()},
                        {"base", chain.base()},
                        {"tip", chain.tip()},
                        {"joints", chain.joint_names()},
                        {"links", links},
                        {"standard_parameters", chain.parameters()},
                        {"base_parameters", b.rank}};
  if (vm.count("sensor")) {
    const auto s = sensor_option(chain, vm);
    out["sensor"] = {{"link", vm["sensor"].as<std::string>()}, {"base_parameters", rbd::base_parameters(chain, s).rank}};
  }
  std::cout << out.dump(2) << "\n";
  return 0;
}

int robot_torques(const po::variables_map& vm) {
  if (!vm.count("state")) throw UsageError("robot torques needs --state S.csv (columns q1..qn, dq1..dqn, ddq1..ddqn)");
  if (!vm.count("out")) throw UsageError("robot torques needs --out FILE.csv");
  auto chain = load_chain(vm);
  chain.set_gravity(gravity_option(vm));
  const Eigen::Index sensor = sensor_option(chain, vm);
  const std::string out = vm["out"].as<std::string>();
  check_output_file(out);
  const std::string state_file = vm["state"].as<std::string>();
  const std::string text = read_input_file(state_file);
  const Eigen::Index n = chain.dof();
  ReadOptions options;
  if (starts_with_number(text)) {
    for (const char* prefix : {"q", "dq", "ddq"})
      for (Eigen::Index i = 1; i <= n; ++i) options.columns.push_back(fmt::format("{}{}", prefix, i));
    // a file without a header and the wrong width: say so with the chain's numbers
    try {
      const Table t = parse_table(text, state_file, options);
    } catch (const DataError& e) {
      if (e.message().find("--columns names") == std::string::npos) throw;
      throw DataError(fmt::format("{} (chain '{}' has {} moving joints: a state row is q1..q{}, dq1..dq{}, ddq1..ddq{})",
                                  e.message(), chain.name(), n, n, n, n),
                      e.file(), e.row());
    }
  }
  const Table table = parse_table(text, state_file, options);
  if (table.values.cols() != 3 * n)
    throw DataError(fmt::format("the state file has {} columns; chain '{}' has {} moving joints, so a state row is "
                                "q1..q{}, dq1..dq{}, ddq1..ddq{} ({} columns)",
                                table.values.cols(), chain.name(), n, n, n, n, 3 * n),
                    state_file);
  const Eigen::Index rows = sensor < 0 ? n : 6;
  Eigen::MatrixXd y(rows, chain.parameters());
  const Eigen::VectorXd pi = chain.standard();
  Eigen::MatrixXd result(table.values.rows(), rows);
  for (Eigen::Index r = 0; r < table.values.rows(); ++r) {
    const auto row = table.values.row(r).transpose();
    if (sensor < 0)
      chain.regressor(row.head(n), row.segment(n, n), row.tail(n), y);
    else
      chain.sensor_regressor(sensor, row.head(n), row.segment(n, n), row.tail(n), y);
    result.row(r) = (y * pi).transpose();
    if (!result.row(r).allFinite())
      throw NumericalError(fmt::format("state sample {}: the {} are not finite (the state or the robot's values are "
                                       "too large for double precision)",
                                       r + 1, sensor < 0 ? "joint torques" : "sensor wrenches"),
                           state_file);
  }
  std::vector<std::string> names;
  if (sensor < 0)
    for (Eigen::Index i = 1; i <= n; ++i) names.push_back(fmt::format("tau{}", i));
  else
    names = {"fx", "fy", "fz", "mx", "my", "mz"};
  write_csv(out, names, result);
  std::cerr << fmt::format("wrote {} rows of {} to {}\n", result.rows(), sensor < 0 ? "joint torques" : "sensor wrenches",
                           escape_control(out));
  return 0;
}

int robot_main(const po::variables_map& vm) {
  if (!vm.count("action")) throw UsageError("robot needs an action: list, describe NAME, torques NAME (see 'bayesid help robot')");
  const std::string action = vm["action"].as<std::string>();
  if (action == "list") {
    if (vm.count("name"))
      throw UsageError(fmt::format("robot list takes no robot name ('{}'): 'bayesid robot describe {}' describes one",
                                   escape_control(vm["name"].as<std::string>()),
                                   escape_control(vm["name"].as<std::string>())));
    return robot_list();
  }
  if (action == "describe") return robot_describe(vm);
  if (action == "torques") return robot_torques(vm);
  throw UsageError(fmt::format("unknown robot action '{}' (list, describe, torques)", escape_control(action)));
}

}  // namespace

Command robot_command() {
  return {"robot",
          "robot list | robot describe NAME [--json [--sensor LINK]] | robot torques (NAME | --urdf FILE) --state "
          "S.csv --out T.csv [--sensor LINK] [--gravity gx,gy,gz] [--base LINK] [--tip LINK] [--fix JOINT=POS,...]",
          "bundled robots (URDF) and rigid-body dynamics: joint torques or F/T sensor wrenches through τ = Y π",
          [] {
            po::options_description d("robot options");
            d.add_options()("action", po::value<std::string>(), "list, describe or torques")(
                "name", po::value<std::string>(), "a bundled robot (see 'bayesid robot list')")(
                "urdf", po::value<std::string>(), "a URDF file instead of a bundled robot")(
                "base", po::value<std::string>(), "base link of the chain (default: the URDF's root link)")(
                "tip", po::value<std::string>(), "tip link of the chain (default: the only leaf)")(
                "fix", po::value<std::string>(), "moving joints held at a position: JOINT=POS,... (rad or m)")(
                "json", "describe: the chain summary as JSON (base, tip, joints, link masses, base parameters)")(
                "state", po::value<std::string>(), "torques: CSV of states, columns q1..qn, dq1..dqn, ddq1..ddqn")(
                "sensor", po::value<std::string>(),
                "the link whose frame holds a 6-axis F/T sensor: write its wrench fx,fy,fz,mx,my,mz instead")(
                "gravity", po::value<std::string>(), "gravity gx,gy,gz in the base frame (default 0,0,-9.80665)")(
                "out", po::value<std::string>(), "torques: output CSV (written whole or not at all)");
            return d;
          },
          [] {
            po::positional_options_description p;
            p.add("action", 1).add("name", 1);
            return p;
          },
          robot_main};
}

}  // namespace bayesid::cli
