// The template kernel's own tests: the plugin file loaded into a registry of our own,
// the conformance checks of <bayesid/testing.hpp> (what `bayesid check kernel` runs) and
// the closed form.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <bayesid/plugin.hpp>
#include <bayesid/testing.hpp>
#include <cmath>

namespace {
std::shared_ptr<bayesid::Kernel> make(bayesid::Registry& registry, const char* spec) {
  return registry.create<bayesid::Kernel>(*registry.bind_text(spec, bayesid::Kind::kernel));
}
}  // namespace

TEST_CASE("template_exp passes the kernel conformance checks") {
  bayesid::Registry registry;  // empty: nothing but what we load
  registry.load_file(PLUGIN_FILE);
  for (const char* spec : {"template_exp", "template_exp(ell0=0.5, ell_max=2.0)"}) {
    CAPTURE(spec);
    const auto violations = bayesid::testing::check_kernel(*make(registry, spec));
    CHECK_MESSAGE(violations.empty(), bayesid::testing::describe(violations));
  }
}

TEST_CASE("template_exp is λ·exp(−|i−j|/ℓ)") {
  bayesid::Registry registry;
  registry.load_file(PLUGIN_FILE);
  const auto kernel = make(registry, "template_exp");
  Eigen::VectorXd eta(2);
  eta << 1.7, 2.3;
  Eigen::MatrixXd K;
  kernel->matrix(6, eta, K);
  for (Eigen::Index i = 0; i < 6; ++i)
    for (Eigen::Index j = 0; j < 6; ++j)
      CHECK(K(i, j) == doctest::Approx(1.7 * std::exp(-std::abs(static_cast<double>(i - j)) / 2.3)));
}
