// The `arm` dataset generator: thesis §6.5's iCub arm data, simulated. The model and every
// magnitude are described in simulate.hpp (and docs/robots.md).
#include <fmt/format.h>

#include <bayesid/plugin.hpp>

#include "simulate.hpp"

namespace {

class ArmGenerator final : public bayesid::DatasetGenerator {
 public:
  ArmGenerator(bayesid::arm::Options options, std::size_t records, std::string spec)
      : options_(std::move(options)),
        chain_(bayesid::rbd::Chain::from_file(bayesid::rbd::robot_file(options_.robot))),
        records_(records),
        spec_(std::move(spec)) {
    if (const auto s = bayesid::arm::sensor_link(options_); !s.empty()) (void)chain_.link_index(s);
  }
  std::size_t count() const override { return records_; }
  bayesid::GeneratedData generate(std::size_t index) const override {
    if (index >= records_) throw std::out_of_range(fmt::format("arm record {} requested, there are {}", index, records_));
    auto rec = bayesid::arm::simulate(chain_, options_, index);
    bayesid::GeneratedData out;
    out.data.source = fmt::format("{} record {} of {}", spec_, index + 1, records_);
    out.data.input_names = std::move(rec.input_names);
    out.data.output_names = std::move(rec.output_names);
    out.data.u = std::move(rec.u);
    out.data.y = std::move(rec.y);
    out.data.ts = 1.0 / options_.rate;
    return out;
  }

 private:
  bayesid::arm::Options options_;
  bayesid::rbd::Chain chain_;
  std::size_t records_;
  std::string spec_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::dataset, "arm",
                "a robot arm tracking circles (thesis §6.5): F/T sensor wrench (or joint torques) from the RBD model "
                "plus friction, offset drift, cable forces and noise; q measured, q̇ q̈ estimated (true ones kept)");
  schema.describe(
      "Inputs q1..qn (measured), dq1..dqn and ddq1..ddqn (estimated by a causal Savitzky-Golay filter), then "
      "q1_true..ddqn_true; outputs fx,fy,fz,mx,my,mz at the sensor (or tau1..taun). docs/robots.md lists every "
      "modelling choice and magnitude.");
  schema.add(param::string("robot", "a bundled robot (bayesid robot list)").def_spec("'icub-right-arm'"));
  schema.add(param::string("sensor", "the F/T sensor link; '' for the robot's default (iCub: r_upper_arm), 'none' "
                                     "for joint torques")
                 .def_spec("''"));
  schema.add(param::enumeration("trajectory", {"xy", "xz"}, "the plane of the circles (base frame; z is up)").def_spec("xy"));
  schema.add(param::integer("samples", "samples per record").def(10000).in(Range::closed(10, 1e7)));
  schema.add(param::real("rate", "sampling rate, Hz").def(20.0).in(Range::closed(1.0, 1e4)));
  schema.add(param::real("radius", "circle radius, m").def(0.10).in(Range::closed(0.001, 0.5)));
  schema.add(param::real("period", "seconds per circle").def(1.25).in(Range::closed(0.01, 1e3)));
  schema.add(param::integer("window", "samples in the causal polynomial differentiator window").def(5).in(Range::closed(3, 101)));
  schema.add(param::integer("records", "number of records (each its own noise, offset and cable draws)").def(1).in(Range::closed(1, 1e6)));
  schema.add(param::integer("seed", "seed; record i depends on (seed, i) only").def(1).in(Range::closed(0, 9.2e18)));
  registry.add<DatasetGenerator>(schema, [](const Config& c) -> std::unique_ptr<DatasetGenerator> {
    arm::Options o;
    o.robot = c.string("robot");
    o.sensor = c.string("sensor");
    o.plane = c.string("trajectory") == "xz" ? arm::Plane::xz : arm::Plane::xy;
    o.samples = c.integer("samples");
    o.rate = c.real("rate");
    o.radius = c.real("radius");
    o.period = c.real("period");
    o.window = static_cast<int>(c.integer("window"));
    o.seed = static_cast<std::uint64_t>(c.integer("seed"));
    const double total = static_cast<double>(c.integer("records")) * static_cast<double>(o.samples);
    if (total > 1e8) c.fail("records", fmt::format("records × samples = {:.3g}, more than the 1e8 samples allowed", total));
    try {
      return std::make_unique<ArmGenerator>(o, static_cast<std::size_t>(c.integer("records")), c.canonical());
    } catch (const bayesid::DataError& e) {
      // A link the bundled robot does not have is the spec's fault (exit 2, as an unknown robot
      // is), not the data's.
      if (c.string("sensor").empty() || c.string("sensor") == "none") throw;
      throw bayesid::UsageError(fmt::format("arm(sensor='{}'): {}", c.string("sensor"), e.message()));
    }
  });
}

}  // namespace

BAYESID_PLUGIN("arm", "0.1.0", register_components)
