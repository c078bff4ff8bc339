// The plugin ABI check (bayesid/plugin.hpp, PluginAbi). Eigen decides how it allocates
// from its configuration: with EIGEN_MAX_ALIGN_BYTES = 16 and glibc it uses malloc/free
// directly (EIGEN_MALLOC_ALREADY_ALIGNED), otherwise (AVX: 32, AVX-512: 64, and under
// AddressSanitizer whatever the alignment) it over-allocates and stores an offset in
// front of the block ("handmade" aligned malloc). An Eigen vector resized in a plugin
// and freed in the framework — every `Kernel::matrix(n, eta, K)` that resizes K — then
// frees a pointer that the other allocator never returned: "double free or corruption"
// or an ASan heap-buffer-overflow. A plugin compiled with -march=native on an AVX-512
// machine is the common way to get there. So the loader compares the records and
// refuses, before any of the plugin's code beyond its descriptor runs.
#include <fmt/format.h>

#include "bayesid/error.hpp"
#include "bayesid/plugin.hpp"

namespace bayesid {

const PluginAbi& framework_abi() noexcept {
  static const PluginAbi abi = BAYESID_ABI_RECORD;
  return abi;
}

namespace {
std::string eigen_version_text(int v) { return fmt::format("{}.{}.{}", v / 10000, v / 100 % 100, v % 100); }
std::string simd_text(int bits) { return bits == 0 ? "no SIMD" : fmt::format("{}-bit SIMD", bits); }
}  // namespace

std::string abi_mismatch(const PluginAbi& plugin, const PluginAbi& host) {
  std::vector<std::string> why;
  const auto differ = [&](const char* what, const std::string& p, const std::string& h) {
    if (p != h) why.push_back(fmt::format("{} is {} in the plugin, {} in bayesid", what, p, h));
  };
  if (plugin.size != host.size) {
    why.push_back(fmt::format("its ABI record has {} bytes, bayesid's {}", plugin.size, host.size));
    return why.front();
  }
  differ("the Eigen version", eigen_version_text(plugin.eigen_version), eigen_version_text(host.eigen_version));
  differ("EIGEN_MAX_ALIGN_BYTES", std::to_string(plugin.max_align_bytes), std::to_string(host.max_align_bytes));
  differ("EIGEN_MAX_STATIC_ALIGN_BYTES", std::to_string(plugin.max_static_align_bytes),
         std::to_string(host.max_static_align_bytes));
  differ("EIGEN_MALLOC_ALREADY_ALIGNED", std::to_string(plugin.malloc_already_aligned),
         std::to_string(host.malloc_already_aligned));
  differ("sizeof(Eigen::Index)", std::to_string(plugin.index_bytes), std::to_string(host.index_bytes));
  differ("AddressSanitizer", plugin.address_sanitizer ? "on" : "off", host.address_sanitizer ? "on" : "off");
  if (why.empty()) return {};
  std::string text;
  for (const auto& w : why) text += (text.empty() ? "" : ", ") + w;
  text += fmt::format(" (plugin: {}; bayesid: {})", simd_text(plugin.vectorization), simd_text(host.vectorization));
  return text;
}

void check_plugin_abi(const PluginInfo& info, const std::string& file) {
  const std::string why = abi_mismatch(info.abi, framework_abi());
  if (why.empty()) return;
  throw PluginError(fmt::format("refused: its Eigen objects are not compatible with bayesid's — {}; Eigen objects "
                                "are allocated on one side of the plugin boundary and freed on the other, so rebuild "
                                "the plugin with the compiler flags bayesid was built with (no -march=native, "
                                "-mavx*, -fsanitize=address unless bayesid has them too)",
                                why),
                    file);
}

}  // namespace bayesid
