// bayesid — the component registry and the plugin loader (DESIGN.md §4).
//
// One registry per process lives in libbayesid.so (Registry::instance(), defined
// out of line). Plugins are MODULE libraries found on a search path; each exports
// one PluginInfo (see bayesid/plugin.hpp) whose callback adds components here.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <variant>
#include <vector>

#include "bayesid/config.hpp"
#include "bayesid/interfaces.hpp"
#include "bayesid/schema.hpp"

namespace bayesid {

namespace ast {
struct Call;
}

/// The plugin API this build of bayesid speaks. A plugin built for another
/// version is refused. Bump on any change to the SDK headers' ABI.
inline constexpr std::uint32_t plugin_api_version = 3;

/// A component factory: builds the component from its bound configuration.
template <class T>
using Factory = std::function<std::unique_ptr<T>(const Config&)>;

/// What a loaded plugin said about itself.
struct PluginRecord {
  std::string file;  ///< absolute path, or "builtin"
  std::string name;
  std::string version;
  std::vector<std::pair<Kind, std::string>> components;
};

class Registry {
 public:
  using AnyFactory = std::variant<Factory<Kernel>, Factory<Model>, Factory<Optimizer>, Factory<Sampler>,
                                  Factory<Stage>, Factory<DatasetGenerator>>;

  struct Entry {
    /// Keeps the plugin's code mapped while the entry lives (declared first: destroyed last).
    std::shared_ptr<void> library;
    Schema schema;
    AnyFactory factory;
    std::string file;  ///< the plugin that provides it ("builtin" for the framework's own)
  };

  Registry();
  ~Registry();
  Registry(const Registry&) = delete;
  Registry& operator=(const Registry&) = delete;

  /// The process-wide registry, with the default search path loaded on first use.
  static Registry& instance();

  // --- registration (what a plugin's callback calls) -----------------------------

  /// Register component `schema` of kind kind_of<T>. Throws PluginError for an
  /// invalid schema or when a component of the same kind and name exists.
  /// A kernel is also built once with its default configuration (when it has one) and
  /// its hyperparameter names are checked (check_hyperparameter_names; no '.' unless the
  /// kernel nests kernels): a bad name refuses the registration.
  template <class T>
  void add(Schema schema, Factory<T> factory) {
    if (schema.kind != kind_of<T>::value) schema.kind = kind_of<T>::value;
    const std::string name = schema.name;
    add_entry(std::move(schema), AnyFactory{std::move(factory)});
    if constexpr (std::is_same_v<T, Kernel>) check_kernel_defaults(name);
  }

  // --- loading ----------------------------------------------------------------

  /// The default search path: the plugin folder beside libbayesid.so
  /// (build tree: build/lib/bayesid/plugins; installed: PREFIX/lib/bayesid/plugins),
  /// then every folder of BAYESID_PLUGIN_PATH (colon-separated), in order.
  [[nodiscard]] static std::vector<std::filesystem::path> default_search_path();
  /// Load every plugin file (suffix .so) in the folders, in order; a folder that does
  /// not exist is skipped. Throws PluginError at the first bad plugin.
  void load_path(const std::vector<std::filesystem::path>& folders);
  /// Load one plugin file. Registration is all-or-nothing: when it fails, nothing
  /// the plugin added stays. Loading the same file twice is a no-op.
  void load_file(const std::filesystem::path& file);
  /// Plugins loaded so far.
  [[nodiscard]] const std::vector<PluginRecord>& plugins() const noexcept { return plugins_; }

  // --- lookup -----------------------------------------------------------------

  [[nodiscard]] const Entry* find(Kind kind, std::string_view name) const noexcept;
  [[nodiscard]] std::vector<std::string> names(Kind kind) const;
  /// All entries of a kind (or of every kind), sorted by kind then name.
  [[nodiscard]] std::vector<const Entry*> entries(std::optional<Kind> kind = std::nullopt) const;
  /// Registered names closest to `name` (edit distance), best first.
  [[nodiscard]] std::vector<std::string> suggest(std::string_view name, const std::vector<Kind>& kinds) const;

  // --- binding and creation ------------------------------------------------------

  /// Bind a parsed call against the schema of a component of one of `kinds`.
  [[nodiscard]] std::shared_ptr<const Config> bind(const ast::Call& call, const std::vector<Kind>& kinds,
                                                   const std::shared_ptr<const std::string>& spec);
  /// Parse and bind a single component ("tc", "bank(systems=5)").
  [[nodiscard]] std::shared_ptr<const Config> bind_text(std::string_view text, Kind kind);

  /// Create the component a config describes. The returned object keeps its plugin
  /// library alive. Throws std::logic_error when the config's kind is not T's.
  template <class T>
  [[nodiscard]] std::shared_ptr<T> create(const Config& config) const {
    const Entry& entry = entry_for(config, kind_of<T>::value);
    const auto& factory = std::get<Factory<T>>(entry.factory);
    return own(factory(config), entry.library);
  }

 private:
  void add_entry(Schema schema, AnyFactory factory);
  void check_kernel_defaults(const std::string& name);  // framework/src/hyperparameters.cpp
  [[nodiscard]] const Entry& entry_for(const Config& config, Kind kind) const;

  template <class T>
  static std::shared_ptr<T> own(std::unique_ptr<T> object, const std::shared_ptr<void>& library) {
    T* raw = object.release();
    // The deleter destroys the object first, then drops its reference to the library.
    return std::shared_ptr<T>(raw, [library](T* p) { delete p; });
  }

  struct Loading;  // the plugin currently being registered
  std::map<std::pair<Kind, std::string>, Entry, std::less<>> entries_;
  std::vector<PluginRecord> plugins_;
  Loading* loading_ = nullptr;
};

template <class T>
std::shared_ptr<T> Config::make(std::string_view param) const {
  return registry->create<T>(component(param));
}

}  // namespace bayesid
