// The registry and the Boost.DLL plugin loader.
#include "bayesid/registry.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <boost/dll/runtime_symbol_info.hpp>
#include <boost/dll/shared_library.hpp>
#include <cstdlib>
#include <dlfcn.h>
#include <mutex>
#include <set>

#include "bayesid/error.hpp"
#include "bayesid/plugin.hpp"
#include "text.hpp"

namespace bayesid {

namespace fs = std::filesystem;

namespace {

// Text from a plugin or the loader goes into a one-line error report: no line breaks.
std::string one_line(std::string text) {
  std::replace_if(text.begin(), text.end(), [](char c) { return c == '\n' || c == '\r' || c == '\t'; }, ' ');
  return text;
}

// Loaded libraries stay loaded for the life of the process (as LLVM and g2o do):
// a process-wide cache keyed by canonical path, never emptied.
std::shared_ptr<boost::dll::shared_library> open_library(const fs::path& file) {
  // Deliberately never destroyed: no plugin is unloaded at exit while a static
  // object (a registry, a cached component) may still run its code.
  static std::mutex mutex;
  static auto& cache = *new std::map<fs::path, std::shared_ptr<boost::dll::shared_library>>();
  std::lock_guard lock(mutex);
  if (auto it = cache.find(file); it != cache.end()) return it->second;
  // Ask the dynamic loader first, with the flags Boost.DLL uses: its own message
  // ("undefined symbol: f", "libx.so: cannot open shared object file", "invalid ELF
  // header") is what the user needs, while Boost.DLL's wraps it and appends an
  // unrelated errno text ("Bad file descriptor").
  ::dlerror();
  void* probe = ::dlopen(file.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!probe) {
    const char* raw = ::dlerror();
    std::string message = raw ? raw : "the dynamic loader refused it";
    const std::string prefix = file.string() + ": ";
    if (message.rfind(prefix, 0) == 0) message.erase(0, prefix.size());
    throw PluginError(fmt::format("cannot load: {}", one_line(message)), file.string());
  }
  std::shared_ptr<boost::dll::shared_library> lib;
  try {
    lib = std::make_shared<boost::dll::shared_library>(boost::dll::fs::path(file.string()),
                                                       boost::dll::load_mode::rtld_now);
  } catch (const std::exception& e) {
    ::dlclose(probe);
    throw PluginError(fmt::format("cannot load: {}", one_line(e.what())), file.string());
  }
  ::dlclose(probe);  // Boost.DLL holds its own reference now
  cache.emplace(file, lib);
  return lib;
}

void check_schema(const Schema& s) {
  const std::string what = fmt::format("{} '{}'", to_string(s.kind), s.name);
  const bool lower = std::none_of(s.name.begin(), s.name.end(), [](char ch) { return ch >= 'A' && ch <= 'Z'; });
  if (!valid_name(s.name) || !lower)
    throw PluginError(fmt::format("invalid component name '{}' (component names match [a-z][a-z0-9_]*)", s.name));
  if (s.name == "true" || s.name == "false") throw PluginError(fmt::format("{}: reserved name", what));
  if (s.summary.empty()) throw PluginError(fmt::format("{} has no summary line", what));
  std::set<std::string> seen;
  for (const auto& p : s.params) {
    if (!valid_name(p.name)) throw PluginError(fmt::format("{}: invalid parameter name '{}'", what, p.name));
    if (!seen.insert(p.name).second) throw PluginError(fmt::format("{}: parameter '{}' declared twice", what, p.name));
    if (p.type == Type::enumeration) {
      if (p.choices.empty()) throw PluginError(fmt::format("{}: enum parameter '{}' has no choices", what, p.name));
      for (const auto& c : p.choices)
        if (!valid_name(c)) throw PluginError(fmt::format("{}: enum '{}' has invalid choice '{}'", what, p.name, c));
    }
    if (p.doc.empty()) throw PluginError(fmt::format("{}: parameter '{}' has no doc line", what, p.name));
  }
}

}  // namespace

struct Registry::Loading {
  std::string file;
  std::shared_ptr<void> library;
  std::vector<std::pair<Kind, std::string>> added;
};

Registry::Registry() = default;
Registry::~Registry() = default;

Registry& Registry::instance() {
  static Registry registry;
  static bool loaded = false;
  static std::mutex mutex;
  std::lock_guard lock(mutex);
  if (!loaded) {
    registry.load_path(default_search_path());  // throws: retried on the next call
    loaded = true;
  }
  return registry;
}

void Registry::add_entry(Schema schema, AnyFactory factory) {
  check_schema(schema);
  auto key = std::make_pair(schema.kind, schema.name);
  if (auto it = entries_.find(key); it != entries_.end())
    throw PluginError(fmt::format("{} '{}' is already provided by '{}'", to_string(schema.kind), schema.name,
                                  it->second.file));
  Entry entry{loading_ ? loading_->library : nullptr, std::move(schema), std::move(factory),
              loading_ ? loading_->file : "builtin"};
  entries_.emplace(key, std::move(entry));
  if (loading_) loading_->added.push_back(std::move(key));
}

std::vector<fs::path> Registry::default_search_path() {
  std::vector<fs::path> path;
  // libbayesid.so lives in build/lib (build tree) or PREFIX/lib (installed); its
  // plugins live in lib/bayesid/plugins beside it in both layouts.
  const fs::path self(boost::dll::this_line_location().string());
  path.push_back(self.parent_path() / "bayesid" / "plugins");
  if (const char* env = std::getenv("BAYESID_PLUGIN_PATH")) {
    for (const auto& item : text::split(env, ':'))
      if (!item.empty()) path.emplace_back(item);
  }
  return path;
}

void Registry::load_path(const std::vector<fs::path>& folders) {
  for (const auto& folder : folders) {
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) continue;
    std::vector<fs::path> files;
    for (const auto& item : fs::directory_iterator(folder, ec))
      if (item.path().extension() == ".so" && item.is_regular_file(ec)) files.push_back(item.path());
    if (ec) throw PluginError(fmt::format("cannot list plugin folder: {}", ec.message()), folder.string());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) load_file(f);
  }
}

void Registry::load_file(const fs::path& given) {
  std::error_code ec;
  const fs::path file = fs::weakly_canonical(fs::absolute(given), ec);
  const std::string name = file.string();
  if (!fs::is_regular_file(file, ec)) throw PluginError("no such plugin file", given.string());
  for (const auto& p : plugins_)
    if (p.file == name) return;

  auto lib = open_library(file);
  if (!lib->has(plugin_entry_symbol))
    throw PluginError(fmt::format("not a bayesid plugin: it does not export '{}' (declare it with BAYESID_PLUGIN)",
                                  plugin_entry_symbol),
                      name);
  const PluginInfo* info = nullptr;
  try {
    info = lib->get_alias<PluginEntry>(plugin_entry_symbol)();
  } catch (const std::exception& e) {
    throw PluginError(fmt::format("its entry point failed: {}", one_line(e.what())), name);
  }
  if (!info) throw PluginError("its entry point returned no plugin descriptor", name);
  if (info->api_version != plugin_api_version)
    throw PluginError(fmt::format("plugin '{}' was built for plugin API {}, this bayesid speaks {}; rebuild it "
                                  "against this bayesid",
                                  file.filename().string(), info->api_version, plugin_api_version),
                      name);
  if (!info->register_components) throw PluginError("its descriptor has no registration function", name);
  check_plugin_abi(*info, name);

  Loading loading{name, lib, {}};
  loading_ = &loading;
  auto rollback = [&] {
    for (const auto& key : loading.added) entries_.erase(key);
    loading_ = nullptr;
  };
  try {
    info->register_components(*this);
  } catch (const PluginError& e) {
    rollback();
    throw PluginError(one_line(e.what()), name);
  } catch (const std::exception& e) {
    rollback();
    throw PluginError(fmt::format("registration failed: {}", one_line(e.what())), name);
  } catch (...) {
    rollback();
    throw PluginError("registration failed with an unknown exception", name);
  }
  loading_ = nullptr;
  PluginRecord record{name, info->name ? info->name : "?", info->version ? info->version : "?", loading.added};
  plugins_.push_back(std::move(record));
}

const Registry::Entry* Registry::find(Kind kind, std::string_view name) const noexcept {
  auto it = entries_.find(std::make_pair(kind, std::string(name)));
  return it == entries_.end() ? nullptr : &it->second;
}

std::vector<std::string> Registry::names(Kind kind) const {
  std::vector<std::string> out;
  for (const auto& [key, entry] : entries_)
    if (key.first == kind) out.push_back(key.second);
  return out;
}

std::vector<const Registry::Entry*> Registry::entries(std::optional<Kind> kind) const {
  std::vector<const Entry*> out;
  for (Kind k : all_kinds) {
    if (kind && *kind != k) continue;
    for (const auto& [key, entry] : entries_)
      if (key.first == k) out.push_back(&entry);
  }
  return out;
}

std::vector<std::string> Registry::suggest(std::string_view name, const std::vector<Kind>& kinds) const {
  std::vector<std::string> candidates;
  for (Kind k : kinds)
    for (auto& n : names(k)) candidates.push_back(std::move(n));
  return text::closest(name, candidates);
}

const Registry::Entry& Registry::entry_for(const Config& config, Kind kind) const {
  if (!config.schema) throw std::logic_error("bayesid::Registry::create: unbound config");
  if (config.schema->kind != kind)
    throw std::logic_error(fmt::format("bayesid::Registry::create: '{}' is a {}, not a {}", config.schema->name,
                                       to_string(config.schema->kind), to_string(kind)));
  const Entry* entry = find(kind, config.schema->name);
  if (!entry) throw std::logic_error(fmt::format("bayesid::Registry::create: '{}' is not registered here",
                                                 config.schema->name));
  return *entry;
}

}  // namespace bayesid
