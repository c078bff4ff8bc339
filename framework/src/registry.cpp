// The registry and the Boost.DLL plugin loader.
#include "bayesid/registry.hpp"

#include <fmt/format.h>

#include <dlfcn.h>
#include <elf.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <boost/dll/runtime_symbol_info.hpp>
#include <boost/dll/shared_library.hpp>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "bayesid/error.hpp"
#include "bayesid/plugin.hpp"
#include "search_path.hpp"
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
//
// `now`: resolve every symbol at load (RTLD_NOW), so that a missing one fails here,
// naming itself. Files whose registry-cache record is current passed that check when
// they were recorded and are opened with lazy binding: resolving all of Ceres' or
// Ipopt's symbols up front is most of a fit's start-up time.
std::shared_ptr<boost::dll::shared_library> open_library(const fs::path& file, bool now) {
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
  const int binding = now ? RTLD_NOW : RTLD_LAZY;
  void* probe = ::dlopen(file.c_str(), binding | RTLD_LOCAL);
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
                                                       now ? boost::dll::load_mode::rtld_now
                                                           : boost::dll::load_mode::rtld_lazy);
  } catch (const std::exception& e) {
    ::dlclose(probe);
    throw PluginError(fmt::format("cannot load: {}", one_line(e.what())), file.string());
  }
  ::dlclose(probe);  // Boost.DLL holds its own reference now
  cache.emplace(file, lib);
  return lib;
}

// --- identifying a plugin file without loading it ------------------------------

// Whether an ELF64 shared object defines the dynamic symbol `name`, read from its
// .dynsym (what dlsym would find) without mapping it: a helper library on the plugin
// path is recognised as "not a plugin" without running any of its code. nullopt:
// not a readable ELF64 file (the dynamic loader then says why).
std::optional<bool> elf_defines(const fs::path& file, std::string_view name) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return std::nullopt;
  Elf64_Ehdr eh{};
  if (!in.read(reinterpret_cast<char*>(&eh), sizeof eh)) return std::nullopt;
  if (std::memcmp(eh.e_ident, ELFMAG, SELFMAG) != 0 || eh.e_ident[EI_CLASS] != ELFCLASS64 ||
      eh.e_shentsize != sizeof(Elf64_Shdr) || eh.e_shnum == 0 || eh.e_shnum > 4096)
    return std::nullopt;
  std::vector<Elf64_Shdr> sections(eh.e_shnum);
  in.seekg(static_cast<std::streamoff>(eh.e_shoff));
  if (!in.read(reinterpret_cast<char*>(sections.data()), static_cast<std::streamsize>(sections.size() * sizeof(Elf64_Shdr))))
    return std::nullopt;
  constexpr std::uint64_t limit = 256u << 20;  // a section larger than this is no plugin's
  for (const auto& sec : sections) {
    if (sec.sh_type != SHT_DYNSYM || sec.sh_link >= sections.size() || sec.sh_entsize != sizeof(Elf64_Sym)) continue;
    const Elf64_Shdr& strtab = sections[sec.sh_link];
    if (sec.sh_size > limit || strtab.sh_size > limit) return std::nullopt;
    std::vector<Elf64_Sym> symbols(sec.sh_size / sizeof(Elf64_Sym));
    std::string strings(strtab.sh_size, '\0');
    in.seekg(static_cast<std::streamoff>(sec.sh_offset));
    if (!in.read(reinterpret_cast<char*>(symbols.data()), static_cast<std::streamsize>(symbols.size() * sizeof(Elf64_Sym))))
      return std::nullopt;
    in.seekg(static_cast<std::streamoff>(strtab.sh_offset));
    if (!in.read(strings.data(), static_cast<std::streamsize>(strings.size()))) return std::nullopt;
    for (const auto& sym : symbols) {
      if (sym.st_shndx == SHN_UNDEF || sym.st_name >= strings.size()) continue;
      if (std::string_view(strings.c_str() + sym.st_name) == name) return true;
    }
    return false;
  }
  return false;  // no dynamic symbols at all
}

// What identifies a version of a file: a cache record is current while these match.
struct FileStamp {
  std::uint64_t size = 0, mtime_ns = 0, inode = 0;
  bool operator==(const FileStamp&) const = default;
};

std::optional<FileStamp> stamp(const fs::path& file) {
  struct ::stat st {};
  if (::stat(file.c_str(), &st) != 0) return std::nullopt;
  return FileStamp{static_cast<std::uint64_t>(st.st_size),
                   static_cast<std::uint64_t>(st.st_mtim.tv_sec) * 1000000000u + static_cast<std::uint64_t>(st.st_mtim.tv_nsec),
                   static_cast<std::uint64_t>(st.st_ino)};
}

// Whether this bayesid can run the plugin a descriptor describes (before any of the
// plugin's registration code runs). Every load-time compatibility check goes here.
void check_descriptor(const PluginInfo& info, const fs::path& file) {
  const std::string name = file.string();
  if (info.api_version != plugin_api_version)
    throw PluginError(fmt::format("plugin '{}' was built for plugin API {}, this bayesid speaks {}; rebuild it "
                                  "against this bayesid",
                                  file.filename().string(), info.api_version, plugin_api_version),
                      name);
  if (!info.register_components) throw PluginError("its descriptor has no registration function", name);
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
  std::string plugin;  ///< the plugin's own name (PluginInfo::name)
  std::shared_ptr<void> library;
  std::vector<std::pair<Kind, std::string>> added;
};

// What the registry knows of files it has not loaded (from the registry cache).
struct Registry::Lazy {
  struct Record {  // one plugin file as the cache describes it
    std::string name, version;
    std::vector<std::pair<Kind, std::string>> components;
  };
  std::map<std::pair<Kind, std::string>, std::string, std::less<>> index;  // component → file, not loaded yet
  std::map<std::string, Record> pending;                                    // file → record, not loaded yet
  std::vector<SkippedFile> skipped;
  bool bind_lazily = false;  // set while loading a file whose current record says it loaded before
  std::recursive_mutex mutex;  // find() may load: lookups from several threads stay safe
};

Registry::Registry() : lazy_(std::make_unique<Lazy>()) {}
Registry::~Registry() = default;

Registry& Registry::instance() {
  static Registry registry;
  static bool loaded = false;
  static std::mutex mutex;
  std::lock_guard lock(mutex);
  if (!loaded) {
    // throws: retried on the next call
    if (const auto cache = default_cache_file()) registry.load_path_cached(default_search_path(), *cache);
    else registry.load_path(default_search_path());
    loaded = true;
  }
  return registry;
}

namespace {

// The error for a second provider of kind+name. When both files are the same plugin
// (an installed copy and its build folder on BAYESID_PLUGIN_PATH), say what to do.
PluginError duplicate(Kind kind, const std::string& name, const std::string& existing_file,
                      const std::string& existing_plugin, const std::string& file, const std::string& plugin) {
  std::string message = fmt::format("{} '{}' is already provided by '{}'", to_string(kind), name, existing_file);
  const bool same_plugin = (!plugin.empty() && plugin == existing_plugin) ||
                           fs::path(file).filename() == fs::path(existing_file).filename();
  if (same_plugin)
    message += fmt::format(": the same plugin is on the search path twice (installed, and a build folder on "
                           "BAYESID_PLUGIN_PATH?); remove '{}' from BAYESID_PLUGIN_PATH or uninstall the other copy",
                           fs::path(file).parent_path().string());
  return PluginError(message, file);
}

}  // namespace

void Registry::add_entry(Schema schema, AnyFactory factory) {
  check_schema(schema);
  auto key = std::make_pair(schema.kind, schema.name);
  const auto plugin_of = [&](const std::string& file) -> std::string {
    for (const auto& p : plugins_)
      if (p.file == file) return p.name;
    if (auto it = lazy_->pending.find(file); it != lazy_->pending.end()) return it->second.name;
    return {};
  };
  const std::string file = loading_ ? loading_->file : "builtin";
  const std::string plugin = loading_ ? loading_->plugin : "";
  if (auto it = entries_.find(key); it != entries_.end())
    throw duplicate(schema.kind, schema.name, it->second.file, plugin_of(it->second.file), file, plugin);
  if (auto it = lazy_->index.find(key); it != lazy_->index.end() && it->second != file)
    throw duplicate(schema.kind, schema.name, it->second, plugin_of(it->second), file, plugin);
  Entry entry{loading_ ? loading_->library : nullptr, std::move(schema), std::move(factory), file};
  entries_.emplace(key, std::move(entry));
  if (loading_) loading_->added.push_back(std::move(key));
}

fs::path Registry::builtin_plugin_folder() {
  // libbayesid.so lives in build/lib (build tree) or PREFIX/lib (installed); its
  // plugins live in lib/bayesid/plugins beside it in both layouts.
  const fs::path self(boost::dll::this_line_location().string());
  return self.parent_path() / "bayesid" / "plugins";
}

std::vector<fs::path> detail::search_path(std::vector<PluginProblem>* problems) {
  std::vector<fs::path> path;
  path.push_back(Registry::builtin_plugin_folder());
  // Loading is strict: an entry that names nothing is a mistake the user must hear about.
  if (const char* env = std::getenv("BAYESID_PLUGIN_PATH")) {
    for (const auto& item : text::split(env, ':')) {
      if (item.empty()) continue;
      std::error_code ec;
      const auto status = fs::status(item, ec);
      std::string problem;
      if (!fs::exists(status))
        problem = fmt::format("BAYESID_PLUGIN_PATH entry '{}' does not exist", one_line(item));
      else if (!fs::is_directory(status))
        problem = fmt::format("BAYESID_PLUGIN_PATH entry '{}' is not a folder (list folders that hold "
                              "plugins, not plugin files)",
                              one_line(item));
      if (problem.empty()) path.emplace_back(item);
      else if (problems) problems->push_back({item, std::move(problem)});
      else throw PluginError(problem, item);
    }
  }
  return path;
}

std::vector<fs::path> Registry::default_search_path() { return detail::search_path(nullptr); }

std::optional<fs::path> Registry::default_cache_file() {
  if (const char* env = std::getenv("BAYESID_REGISTRY_CACHE")) {
    const std::string value = env;
    if (value.empty() || value == "off" || value == "none") return std::nullopt;
    return fs::path(value);
  }
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg == '/') return fs::path(xdg) / "bayesid" / "registry.json";
  if (const char* home = std::getenv("HOME"); home && *home == '/') return fs::path(home) / ".cache" / "bayesid" / "registry.json";
  return std::nullopt;
}

namespace {

// The plugin files of the folders, in search order (name order within a folder).
std::vector<fs::path> plugin_files(const std::vector<fs::path>& folders) {
  std::vector<fs::path> out;
  for (const auto& folder : folders) {
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) continue;
    std::vector<fs::path> files;
    for (const auto& item : fs::directory_iterator(folder, ec))
      if (item.path().extension() == ".so" && item.is_regular_file(ec)) files.push_back(item.path());
    if (ec) throw PluginError(fmt::format("cannot list plugin folder: {}", ec.message()), folder.string());
    std::sort(files.begin(), files.end());
    for (auto& f : files) {
      std::error_code canonical_ec;
      fs::path c = fs::weakly_canonical(fs::absolute(f), canonical_ec);
      out.push_back(canonical_ec ? f : c);
    }
  }
  return out;
}

const char* not_plugin_reason() { return "not a bayesid plugin: it does not export 'bayesid_plugin'"; }

}  // namespace

void Registry::load_path(const std::vector<fs::path>& folders) {
  for (const auto& f : plugin_files(folders)) load_checked(f);
}

std::vector<SkippedFile> Registry::load_path_reporting(const std::vector<fs::path>& folders) {
  std::vector<SkippedFile> failed;
  std::vector<fs::path> files;
  try {
    files = plugin_files(folders);
  } catch (const Error& e) {
    failed.push_back({folders.empty() ? std::string() : folders.front().string(), e.what()});
    return failed;
  }
  for (const auto& f : files) {
    try {
      load_checked(f);
    } catch (const Error& e) {  // registration is all-or-nothing: nothing of it stays
      // the reason without the file's name in front (the messages start with it)
      std::string reason = e.what();
      for (const std::string prefix = f.string() + ": "; reason.rfind(prefix, 0) == 0;) reason.erase(0, prefix.size());
      failed.push_back({f.string(), std::move(reason)});
    }
  }
  return failed;
}

// A file on the search path: a plugin is loaded, a shared library that does not
// export the entry symbol is skipped (and listed), anything else fails in load_file.
void Registry::load_checked(const fs::path& file) {
  if (elf_defines(file, plugin_entry_symbol) == false) {
    for (const auto& s : lazy_->skipped)
      if (s.file == file.string()) return;
    lazy_->skipped.push_back({file.string(), not_plugin_reason()});
    return;
  }
  load_file(file);
}

// The registry cache, one JSON file shared by every bayesid on the machine (records
// are keyed by absolute path):
//   {"format": 1, "api": API, "files": {PATH: {"size", "mtime_ns", "inode",
//     "plugin": true, "name", "version", "components": [[KIND, NAME], ...]}
//    | {..., "plugin": false, "reason"}}}
// Only plugins that loaded and files that are no plugin are recorded: a broken plugin
// is loaded (and fails) on every run.
void Registry::load_path_cached(const std::vector<fs::path>& folders, const fs::path& cache) {
  std::lock_guard lock(lazy_->mutex);
  nlohmann::json old;
  {
    std::ifstream in(cache);
    if (in) {
      try {
        old = nlohmann::json::parse(in);
        if (!old.is_object() || old.value("format", 0) != 1 || old.value("api", 0u) != plugin_api_version ||
            !old.contains("files") || !old["files"].is_object())
          old = nlohmann::json();
      } catch (const std::exception&) {
        old = nlohmann::json();  // unreadable: as if there were none
      }
    }
  }
  nlohmann::json files = old.is_object() ? old["files"] : nlohmann::json::object();
  bool changed = !old.is_object();

  const auto record_of = [](const nlohmann::json& j, Lazy::Record& r) {
    try {
      r.name = j.at("name").get<std::string>();
      r.version = j.at("version").get<std::string>();
      for (const auto& c : j.at("components")) {
        const auto kind = kind_from_string(c.at(0).get<std::string>());
        if (!kind) return false;
        r.components.emplace_back(*kind, c.at(1).get<std::string>());
      }
      return true;
    } catch (const std::exception&) {
      return false;
    }
  };

  const std::vector<fs::path> paths = plugin_files(folders);
  std::set<std::string> seen;
  for (const auto& file : paths) {
    const std::string name = file.string();
    if (!seen.insert(name).second) continue;  // the same file reached twice
    bool known = false;
    for (const auto& p : plugins_) known = known || p.file == name;
    for (const auto& skip : lazy_->skipped) known = known || skip.file == name;
    if (known || lazy_->pending.count(name)) continue;
    const auto st = stamp(file);
    const auto it = files.find(name);
    if (st && it != files.end() && it->is_object()) {
      const nlohmann::json& j = *it;
      const FileStamp recorded{j.value("size", std::uint64_t{0}), j.value("mtime_ns", std::uint64_t{0}),
                               j.value("inode", std::uint64_t{0})};
      Lazy::Record r;
      if (recorded == *st && j.value("plugin", true) == false) {
        lazy_->skipped.push_back({name, j.value("reason", std::string(not_plugin_reason()))});
        continue;
      }
      if (recorded == *st && record_of(j, r)) {
        // Duplicates are errors before anything is loaded, as in eager loading.
        for (const auto& key : r.components) {
          if (auto e = entries_.find(key); e != entries_.end()) {
            std::string other;
            for (const auto& p : plugins_)
              if (p.file == e->second.file) other = p.name;
            throw duplicate(key.first, key.second, e->second.file, other, name, r.name);
          }
          if (auto x = lazy_->index.find(key); x != lazy_->index.end())
            throw duplicate(key.first, key.second, x->second, lazy_->pending[x->second].name, name, r.name);
        }
        for (const auto& key : r.components) lazy_->index.emplace(key, name);
        lazy_->pending.emplace(name, std::move(r));
        continue;
      }
    }
    // New or changed: identify and load it now, then record what it is.
    changed = true;
    const std::size_t skipped_before = lazy_->skipped.size();
    load_checked(file);
    nlohmann::json j = {{"size", st ? st->size : 0}, {"mtime_ns", st ? st->mtime_ns : 0}, {"inode", st ? st->inode : 0}};
    if (lazy_->skipped.size() > skipped_before) {
      j["plugin"] = false;
      j["reason"] = lazy_->skipped.back().reason;
    } else {
      const PluginRecord& p = plugins_.back();
      j["plugin"] = true;
      j["name"] = p.name;
      j["version"] = p.version;
      j["components"] = nlohmann::json::array();
      for (const auto& [kind, component] : p.components) j["components"].push_back({to_string(kind), component});
    }
    if (st) files[name] = std::move(j);
  }
  // Forget records of files that are gone from the folders searched now.
  for (auto it = files.begin(); it != files.end();) {
    const fs::path f(it.key());
    const bool here = std::any_of(folders.begin(), folders.end(), [&](const fs::path& folder) {
      std::error_code ec;
      return fs::equivalent(f.parent_path(), folder, ec);
    });
    if (here && !seen.count(it.key())) {
      it = files.erase(it);
      changed = true;
    } else {
      ++it;
    }
  }
  if (!changed) return;
  // Written whole or not at all (a temporary file renamed over the old one); any
  // failure leaves the cache as it was and loading is unaffected.
  std::error_code ec;
  fs::create_directories(cache.parent_path(), ec);
  const fs::path tmp = cache.string() + fmt::format(".{}.tmp", ::getpid());
  {
    std::ofstream out(tmp, std::ios::trunc);
    if (!out) return;
    out << nlohmann::json({{"format", 1}, {"api", plugin_api_version}, {"files", files}}).dump() << "\n";
    out.close();
    if (!out) {
      fs::remove(tmp, ec);
      return;
    }
  }
  fs::rename(tmp, cache, ec);
  if (ec) fs::remove(tmp, ec);
}

void Registry::load_pending(std::optional<Kind> kind) const {
  auto& self = const_cast<Registry&>(*this);  // loading what the cache promised is logically const
  std::lock_guard lock(lazy_->mutex);
  std::vector<std::string> files;
  for (const auto& [file, record] : lazy_->pending)
    if (!kind || std::any_of(record.components.begin(), record.components.end(),
                             [&](const auto& c) { return c.first == *kind; }))
      files.push_back(file);
  for (const auto& f : files) self.load_recorded(f);
}

// A file known from a current cache record: it loaded with RTLD_NOW when recorded.
void Registry::load_recorded(const std::string& file) {
  lazy_->bind_lazily = true;
  try {
    load_file(file);
  } catch (...) {
    lazy_->bind_lazily = false;
    throw;
  }
  lazy_->bind_lazily = false;
}

const std::vector<PluginRecord>& Registry::plugins() const {
  load_pending(std::nullopt);
  return plugins_;
}

const std::vector<SkippedFile>& Registry::skipped() const noexcept { return lazy_->skipped; }

void Registry::load_file(const fs::path& given) {
  std::error_code ec;
  const fs::path file = fs::weakly_canonical(fs::absolute(given), ec);
  const std::string name = file.string();
  if (!fs::is_regular_file(file, ec)) throw PluginError("no such plugin file", given.string());
  for (const auto& p : plugins_)
    if (p.file == name) return;
  // Known from the cache: from now on what it registers counts, not the record.
  if (lazy_->pending.erase(name))
    for (auto x = lazy_->index.begin(); x != lazy_->index.end();)
      x = x->second == name ? lazy_->index.erase(x) : std::next(x);

  auto lib = open_library(file, !lazy_->bind_lazily);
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
  check_descriptor(*info, file);
  check_plugin_abi(*info, name);

  Loading loading{name, info->name ? info->name : "", lib, {}};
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

const Registry::Entry* Registry::find(Kind kind, std::string_view name) const {
  std::lock_guard lock(lazy_->mutex);
  const auto key = std::make_pair(kind, std::string(name));
  auto it = entries_.find(key);
  if (it != entries_.end()) return &it->second;
  auto x = lazy_->index.find(key);
  if (x == lazy_->index.end()) return nullptr;
  const std::string file = x->second;
  const_cast<Registry&>(*this).load_recorded(file);  // loading what the cache promised is logically const
  it = entries_.find(key);
  return it == entries_.end() ? nullptr : &it->second;
}

std::vector<std::string> Registry::names(Kind kind) const {
  std::lock_guard lock(lazy_->mutex);
  std::set<std::string> out;
  for (const auto& [key, entry] : entries_)
    if (key.first == kind) out.insert(key.second);
  for (const auto& [key, file] : lazy_->index)
    if (key.first == kind) out.insert(key.second);
  return {out.begin(), out.end()};
}

std::vector<const Registry::Entry*> Registry::entries(std::optional<Kind> kind) const {
  load_pending(kind);
  std::lock_guard lock(lazy_->mutex);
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
