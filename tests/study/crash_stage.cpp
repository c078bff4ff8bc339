// A stage for the study tests only: `study_crash` aborts the process on records whose
// first input sample is positive (and does nothing otherwise), as a plugin bug would.
// With worker processes the study records those runs as failed and completes.
#include <bayesid/plugin.hpp>
#include <cstdlib>

namespace {

class CrashStage final : public bayesid::Stage {
 public:
  void run(bayesid::Workspace& ws) const override {
    if (ws.data().u(0, 0) > 0) std::abort();
  }
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "study_crash", "test only: abort() when u(0) > 0");
  schema.need("model");
  registry.add<Stage>(schema, [](const Config&) -> std::unique_ptr<Stage> { return std::make_unique<CrashStage>(); });
}

}  // namespace

BAYESID_PLUGIN("study-crash", "0.1.0", register_components)
