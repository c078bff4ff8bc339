// Registration-time check of a kernel's hyperparameter names (bayesid/registry.hpp,
// Registry::add<Kernel>): the kernel is built once with its default configuration and
// the names it declares are checked. A kernel that cannot be built without arguments
// (sum needs its kernels) or whose defaults name a component not loaded yet is checked
// later, when the framework first reads an instance's hyperparameters (Prior::add_block).
#include <fmt/format.h>

#include "bayesid/error.hpp"
#include "bayesid/registry.hpp"

namespace bayesid {

void Registry::check_kernel_defaults(const std::string& name) {
  const Entry* entry = find(Kind::kernel, name);
  if (!entry) return;
  // A kernel that nests kernels (sum, scaled) returns their names with prefixes.
  bool composite = false;
  for (const auto& p : entry->schema.params)
    composite = composite || (p.component_kind == Kind::kernel && (p.type == Type::component ||
                                                                  (p.type == Type::list && p.element == Type::component)));
  std::vector<Hyper> hypers;
  try {
    const auto config = bind_text(name, Kind::kernel);
    const auto kernel = create<Kernel>(*config);
    if (!kernel) return;  // a factory that returns nothing fails where it is used
    hypers = kernel->hyperparameters();
  } catch (const std::exception&) {
    return;  // no default configuration: checked when an instance is first used
  }
  try {
    check_hyperparameter_names(hypers, fmt::format("kernel '{}'", name), composite);
  } catch (...) {
    entries_.erase(std::make_pair(Kind::kernel, name));
    throw;
  }
}

}  // namespace bayesid
