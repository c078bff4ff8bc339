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
inline constexpr std::uint32_t plugin_api_version = 13;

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

/// A `.so` file on the search path that is not a bayesid plugin (it does not export
/// `bayesid_plugin`): skipped, never opened, and listed by `bayesid plugins --verbose`.
struct SkippedFile {
  std::string file;
  std::string reason;
};

class Registry {
 public:
  using AnyFactory = std::variant<Factory<Kernel>, Factory<Model>, Factory<Optimizer>, Factory<Sampler>,
                                  Factory<Stage>, Factory<DatasetGenerator>, Factory<Metric>>;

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
  /// then every folder of BAYESID_PLUGIN_PATH (colon-separated, empty items ignored),
  /// in order. Throws PluginError naming a BAYESID_PLUGIN_PATH entry that does not
  /// exist or is not a folder.
  [[nodiscard]] static std::vector<std::filesystem::path> default_search_path();
  /// The plugin folder beside libbayesid.so (the first entry of the default search path).
  [[nodiscard]] static std::filesystem::path builtin_plugin_folder();
  /// Load every plugin file (suffix .so) in the folders, in order; a folder that does
  /// not exist is skipped, a `.so` that is not a plugin too (see skipped()). Throws
  /// PluginError at the first bad plugin.
  void load_path(const std::vector<std::filesystem::path>& folders);
  /// The same, for a host that wants every plugin that can load: a file that fails
  /// (a broken or foreign plugin, another plugin API version, a duplicate component) is
  /// returned with the reason instead of thrown, and the files after it still load.
  [[nodiscard]] std::vector<SkippedFile> load_path_reporting(const std::vector<std::filesystem::path>& folders);
  /// The same, lazily, through the registry cache `cache` (what each plugin file
  /// provides, keyed by path, size, mtime and inode): a file with a current record is
  /// not opened until one of its components is looked up (find) or every component
  /// is listed (entries, plugins); a new or changed file is loaded now and recorded.
  /// Duplicates are found from the records, before anything is loaded. A cache that
  /// cannot be read counts as empty; one that cannot be written is left alone.
  void load_path_cached(const std::vector<std::filesystem::path>& folders, const std::filesystem::path& cache);
  /// The registry cache of the process registry: $BAYESID_REGISTRY_CACHE when set
  /// ("" or "off": none, every plugin is loaded), else $XDG_CACHE_HOME/bayesid/registry.json,
  /// else ~/.cache/bayesid/registry.json; nullopt when there is none.
  [[nodiscard]] static std::optional<std::filesystem::path> default_cache_file();
  /// Load one plugin file. Registration is all-or-nothing: when it fails, nothing
  /// the plugin added stays. Loading the same file twice is a no-op. A file without
  /// the `bayesid_plugin` symbol is a PluginError here (load_path skips it).
  void load_file(const std::filesystem::path& file);
  /// Every plugin on the path (loading those not loaded yet).
  [[nodiscard]] const std::vector<PluginRecord>& plugins() const;
  /// The plugins loaded so far (loading nothing).
  [[nodiscard]] const std::vector<PluginRecord>& loaded() const noexcept { return plugins_; }
  /// The `.so` files on the path that are not plugins.
  [[nodiscard]] const std::vector<SkippedFile>& skipped() const noexcept;

  // --- lookup -----------------------------------------------------------------

  /// The entry, or nullptr. A component of a plugin that is known from the registry
  /// cache but not loaded yet is loaded now (so this may throw PluginError).
  [[nodiscard]] const Entry* find(Kind kind, std::string_view name) const;
  /// Every registered name of a kind, loaded or not, sorted.
  [[nodiscard]] std::vector<std::string> names(Kind kind) const;
  /// All entries of a kind (or of every kind), sorted by kind then name (the plugins
  /// that provide them are loaded first).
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
  // The loader's steps (registry.cpp): open and identify one file; load the plugins
  // known from the cache that provide `kind` (every kind: nullopt).
  void load_checked(const std::filesystem::path& file);
  void load_recorded(const std::string& file);
  void load_pending(std::optional<Kind> kind) const;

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
  struct Lazy;  // what the registry cache says about files not loaded yet, the skipped files
  std::unique_ptr<Lazy> lazy_;
};

// --- the catalog (what `bayesid plugins` lists; framework/src/catalog.cpp) ------------

/// A kernel's hyperparameters with its default configuration (empty when it needs
/// parameters to be built).
[[nodiscard]] std::vector<Hyper> default_hyperparameters(Registry& registry, const Registry::Entry& entry);
/// "[lo, hi]", "(0, inf)", … for a hyperparameter's box.
[[nodiscard]] std::string range_text(double lo, double hi);
/// The entries as `bayesid plugins --json` lists them: kind, name, summary, doc, file,
/// params (name, type, doc, default, range, required, choices), open_reals, needs,
/// provides, and a kernel's hyperparameters (name, range, initial, log, magnitude, doc).
[[nodiscard]] nlohmann::json components_json(Registry& registry, const std::vector<const Registry::Entry*>& entries);

template <class T>
std::shared_ptr<T> Config::make(std::string_view param) const {
  return registry->create<T>(component(param));
}

}  // namespace bayesid
