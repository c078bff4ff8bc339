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
// The registry refuses a plugin whose api_version differs from plugin_api_version,
// and one whose ABI record (below) says that its Eigen objects would be allocated or
// laid out differently from the framework's.
#pragma once

#include <Eigen/Core>
#include <boost/dll/alias.hpp>
#include <cstdint>
#include <string>

#include "bayesid/config.hpp"
#include "bayesid/core.hpp"
#include "bayesid/error.hpp"
#include "bayesid/interfaces.hpp"
#include "bayesid/registry.hpp"
#include "bayesid/schema.hpp"

namespace bayesid {

/// How the plugin's translation unit configured Eigen and the C++ runtime — what
/// decides whether an Eigen object resized on one side of the plugin boundary can be
/// freed on the other, and whether fixed-size members line up. BAYESID_PLUGIN fills it
/// from the macros as the *plugin* was compiled; the loader compares it with the
/// framework's own (abi_mismatch(), framework/src/abi.cpp) and refuses a plugin whose
/// record differs in any field but `vectorization` (informational: the instruction set
/// alone does not change allocation or layout — the alignment it implies does).
struct PluginAbi {
  std::uint32_t size;           ///< sizeof(PluginAbi), so the record can grow
  int eigen_version;            ///< EIGEN_WORLD_VERSION·10000 + MAJOR·100 + MINOR
  int max_align_bytes;          ///< EIGEN_MAX_ALIGN_BYTES (dynamic allocation: 16, 32 with AVX, 64 with AVX-512)
  int max_static_align_bytes;   ///< EIGEN_MAX_STATIC_ALIGN_BYTES (fixed-size members)
  int malloc_already_aligned;   ///< EIGEN_MALLOC_ALREADY_ALIGNED: Eigen frees with free() (1) or its own aligned free (0)
  int index_bytes;              ///< sizeof(Eigen::Index) (EIGEN_DEFAULT_DENSE_INDEX_TYPE)
  int address_sanitizer;        ///< compiled with -fsanitize=address
  int vectorization;            ///< widest SIMD Eigen uses: 0 none, 128 SSE/NEON, 256 AVX, 512 AVX-512
};

/// The descriptor a plugin exports. `api_version` comes first and its position never
/// changes, so a plugin of any version can be identified and refused safely.
struct PluginInfo {
  std::uint32_t api_version;
  const char* name;
  const char* version;
  void (*register_components)(Registry& registry);
  PluginAbi abi;  ///< since plugin API 2
};

/// Why a plugin built with `plugin` cannot share Eigen objects with a framework built
/// with `host` ("EIGEN_MAX_ALIGN_BYTES is 64 in the plugin, 16 in bayesid, ..."), or
/// "" when they are compatible. framework/src/abi.cpp.
[[nodiscard]] std::string abi_mismatch(const PluginAbi& plugin, const PluginAbi& host);
/// The framework's own record (libbayesid.so as it was compiled).
[[nodiscard]] const PluginAbi& framework_abi() noexcept;
/// The loader's check: throws PluginError naming `file` and the mismatch.
void check_plugin_abi(const PluginInfo& info, const std::string& file);

/// The exported symbol's name.
inline constexpr const char* plugin_entry_symbol = "bayesid_plugin";

using PluginEntry = const PluginInfo*();

}  // namespace bayesid

#if defined(__SANITIZE_ADDRESS__)
#define BAYESID_ABI_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define BAYESID_ABI_ASAN 1
#endif
#endif
#ifndef BAYESID_ABI_ASAN
#define BAYESID_ABI_ASAN 0
#endif

#if defined(EIGEN_VECTORIZE_AVX512)
#define BAYESID_ABI_SIMD 512
#elif defined(EIGEN_VECTORIZE_AVX)
#define BAYESID_ABI_SIMD 256
#elif defined(EIGEN_VECTORIZE)
#define BAYESID_ABI_SIMD 128
#else
#define BAYESID_ABI_SIMD 0
#endif

/// The ABI record of the translation unit that expands it (a braced PluginAbi).
#define BAYESID_ABI_RECORD                                                                          \
  ::bayesid::PluginAbi {                                                                            \
    static_cast<std::uint32_t>(sizeof(::bayesid::PluginAbi)),                                       \
        EIGEN_WORLD_VERSION * 10000 + EIGEN_MAJOR_VERSION * 100 + EIGEN_MINOR_VERSION,              \
        EIGEN_MAX_ALIGN_BYTES, EIGEN_MAX_STATIC_ALIGN_BYTES, EIGEN_MALLOC_ALREADY_ALIGNED,          \
        static_cast<int>(sizeof(Eigen::Index)), BAYESID_ABI_ASAN, BAYESID_ABI_SIMD                  \
  }

/// Declare the plugin: NAME and VERSION are string literals, REGISTER a function
/// `void(bayesid::Registry&)`. Use once per plugin library, at namespace scope.
#define BAYESID_PLUGIN(NAME, VERSION, REGISTER)                                       \
  namespace bayesid_plugin_detail {                                                   \
  const ::bayesid::PluginInfo* bayesid_plugin_entry() {                               \
    static const ::bayesid::PluginInfo info{::bayesid::plugin_api_version, (NAME),    \
                                            (VERSION), &(REGISTER), BAYESID_ABI_RECORD}; \
    return &info;                                                                     \
  }                                                                                   \
  }                                                                                   \
  BOOST_DLL_ALIAS(bayesid_plugin_detail::bayesid_plugin_entry, bayesid_plugin)
