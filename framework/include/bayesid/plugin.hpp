// bayesid — everything a plugin includes.
//
// A plugin is a MODULE library built with hidden visibility that exports exactly one
// symbol, `bayesid_plugin` (a Boost.DLL alias), returning a PluginInfo:
//
//     #include <bayesid/plugin.hpp>
//     namespace {
//     void register_components(bayesid::Registry& registry) {
//       registry.add<bayesid::Kernel>(schema, [](const bayesid::Config& c) { ... });
//     }
//     }  // namespace
//     BAYESID_PLUGIN("my-kernels", "1.0.0", register_components)
//
// The registry refuses a plugin whose api_version differs from plugin_api_version.
#pragma once

#include <boost/dll/alias.hpp>
#include <cstdint>

#include "bayesid/config.hpp"
#include "bayesid/core.hpp"
#include "bayesid/error.hpp"
#include "bayesid/interfaces.hpp"
#include "bayesid/registry.hpp"
#include "bayesid/schema.hpp"

namespace bayesid {

/// The descriptor a plugin exports. `api_version` comes first and its position never
/// changes, so a plugin of any version can be identified and refused safely.
struct PluginInfo {
  std::uint32_t api_version;
  const char* name;
  const char* version;
  void (*register_components)(Registry& registry);
};

/// The exported symbol's name.
inline constexpr const char* plugin_entry_symbol = "bayesid_plugin";

using PluginEntry = const PluginInfo*();

}  // namespace bayesid

/// Declare the plugin: NAME and VERSION are string literals, REGISTER a function
/// `void(bayesid::Registry&)`. Use once per plugin library, at namespace scope.
#define BAYESID_PLUGIN(NAME, VERSION, REGISTER)                                       \
  namespace bayesid_plugin_detail {                                                   \
  const ::bayesid::PluginInfo* bayesid_plugin_entry() {                               \
    static const ::bayesid::PluginInfo info{::bayesid::plugin_api_version, (NAME),    \
                                            (VERSION), &(REGISTER)};                  \
    return &info;                                                                     \
  }                                                                                   \
  }                                                                                   \
  BOOST_DLL_ALIAS(bayesid_plugin_detail::bayesid_plugin_entry, bayesid_plugin)
