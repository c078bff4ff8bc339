#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>

#include "support.hpp"

TEST_CASE("the CLI prints its version") {
  const auto r = bayesid::test::run_cli({"--version"});
  CHECK(r.code == 0);
  CHECK(r.out.find(bayesid::version()) != std::string::npos);
}

TEST_CASE("the process registry loads the build-tree plugins") {
  auto& registry = bayesid::Registry::instance();
  CHECK(registry.find(bayesid::Kind::kernel, "tc") != nullptr);
  CHECK(registry.find(bayesid::Kind::model, "fir") != nullptr);
}
