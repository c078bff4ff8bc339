// The registry and the Boost.DLL plugin loader, against real .so files: the
// build-tree plugins and the fixture plugins of tests/fixtures (one folder per case).
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <algorithm>
#include <cstdlib>
#include <functional>
#include <map>
#include <optional>
#include <random>
#include <string>

#include "support.hpp"

namespace fs = std::filesystem;
using bayesid::Kind;
using bayesid::PluginError;
using bayesid::Registry;
using bayesid::test::fixture_dir;
using bayesid::test::plugin_build_dir;

namespace {

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

/// A registry with the real build-tree plugins only.
void load_builtin(Registry& registry) { registry.load_path({plugin_build_dir()}); }

/// The one plugin file of a fixture folder.
fs::path fixture_file(const std::string& folder, const std::string& target) {
  const fs::path f = fixture_dir() / folder / ("bayesid_" + target + ".so");
  REQUIRE_MESSAGE(fs::exists(f), "fixture not built: " << f.string());
  return f;
}

/// Load `folder` and return the PluginError it raises (failing the test if none).
PluginError load_error(Registry& registry, const std::vector<fs::path>& folders) {
  try {
    registry.load_path(folders);
  } catch (const PluginError& e) {
    return e;
  } catch (const std::exception& e) {
    FAIL("expected a bayesid::PluginError, got: " << e.what());
  }
  FAIL("loading " << folders.front().string() << " did not fail");
  return PluginError("unreachable");
}

/// Sets an environment variable for one scope and restores it afterwards.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const std::string& value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    ::setenv(name, value.c_str(), 1);
  }
  ~ScopedEnv() {
    if (old_) ::setenv(name_, old_->c_str(), 1);
    else ::unsetenv(name_);
  }
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  const char* name_;
  std::optional<std::string> old_;
};

/// A SISO record from a known FIR system (white input, small noise).
bayesid::Dataset fir_record(Eigen::Index samples, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  bayesid::Dataset d;
  d.source = "memory";
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(samples, 1);
  d.y.setZero(samples, 1);
  for (Eigen::Index t = 0; t < samples; ++t) d.u(t, 0) = normal(rng);
  for (Eigen::Index t = 0; t < samples; ++t) {
    for (Eigen::Index k = 1; k <= 3 && k <= t; ++k) d.y(t, 0) += std::pow(0.5, static_cast<double>(k)) * d.u(t - k, 0);
    d.y(t, 0) += 0.01 * normal(rng);
  }
  return d;
}

}  // namespace

// ------------------------------------------------------------------ the process registry

TEST_CASE("Registry::instance has the build-tree plugins tc, fir and ls") {
  Registry& registry = Registry::instance();
  CHECK(&registry == &Registry::instance());
  const auto* tc = registry.find(Kind::kernel, "tc");
  const auto* fir = registry.find(Kind::model, "fir");
  const auto* ls = registry.find(Kind::stage, "ls");
  REQUIRE(tc);
  REQUIRE(fir);
  REQUIRE(ls);
  CHECK(tc->schema.kind == Kind::kernel);
  CHECK(fs::path(tc->file).filename() == "bayesid_kernel_tc.so");
  CHECK(fs::path(fir->file).filename() == "bayesid_model_fir.so");
  CHECK(fs::equivalent(fs::path(ls->file).parent_path(), plugin_build_dir()));
  CHECK(tc->library != nullptr);
  // The name is looked up per kind: tc is no model.
  CHECK(registry.find(Kind::model, "tc") == nullptr);
  // Every loaded plugin is recorded with what it provides.
  bool found = false;
  for (const auto& p : registry.plugins())
    if (fs::path(p.file).filename() == "bayesid_kernel_tc.so") {
      found = true;
      CHECK(p.name == "tc");
      REQUIRE(p.components.size() == 1);
      CHECK(p.components[0] == std::make_pair(Kind::kernel, std::string("tc")));
    }
  CHECK(found);
}

TEST_CASE("entries, names and suggest") {
  Registry registry;
  load_builtin(registry);
  registry.load_path({fixture_dir() / "good"});

  const auto kernels = registry.names(Kind::kernel);
  CHECK(std::find(kernels.begin(), kernels.end(), "tc") != kernels.end());
  CHECK(std::find(kernels.begin(), kernels.end(), "fixture_white") != kernels.end());
  CHECK(std::find(kernels.begin(), kernels.end(), "fir") == kernels.end());
  CHECK(std::is_sorted(kernels.begin(), kernels.end()));

  // entries(): sorted by kind (in the order of all_kinds), then by name.
  const auto all = registry.entries();
  REQUIRE(all.size() >= 5);
  auto kind_index = [](Kind k) { return std::find(std::begin(bayesid::all_kinds), std::end(bayesid::all_kinds), k) -
                                        std::begin(bayesid::all_kinds); };
  for (std::size_t i = 1; i < all.size(); ++i) {
    const auto& a = all[i - 1]->schema;
    const auto& b = all[i]->schema;
    CHECK((kind_index(a.kind) < kind_index(b.kind) || (a.kind == b.kind && a.name < b.name)));
  }
  const auto stages = registry.entries(Kind::stage);
  CHECK(!stages.empty());
  for (const auto* e : stages) CHECK(e->schema.kind == Kind::stage);
  CHECK(registry.entries(Kind::dataset).size() == registry.names(Kind::dataset).size());

  // suggest(): near misses, best first, only among the kinds asked for.
  const auto s = registry.suggest("tcc", {Kind::kernel});
  REQUIRE(!s.empty());
  CHECK(s.front() == "tc");
  CHECK(registry.suggest("fixture_whit", {Kind::kernel}).front() == "fixture_white");
  const auto wrong_kind = registry.suggest("fri", {Kind::kernel});
  CHECK(std::find(wrong_kind.begin(), wrong_kind.end(), "fir") == wrong_kind.end());
  CHECK(registry.suggest("fri", {Kind::model}).front() == "fir");
  CHECK(registry.suggest("zzzzzzzz", {Kind::kernel}).empty());
}

TEST_CASE("default_search_path: the build plugin folder first, then BAYESID_PLUGIN_PATH in order") {
  {
    const fs::path dir = bayesid::test::temp_dir("registry-search-path");
    fs::create_directories(dir / "first");
    fs::create_directories(dir / "second");
    const fs::path cwd = fs::current_path();
    fs::current_path(dir);
    ScopedEnv env("BAYESID_PLUGIN_PATH", (dir / "first").string() + ":" + (dir / "second").string() + "::second:");
    const auto path = Registry::default_search_path();
    fs::current_path(cwd);
    REQUIRE(path.size() == 4);
    CHECK(fs::equivalent(path[0], plugin_build_dir()));
    CHECK(path[1] == dir / "first");
    CHECK(path[2] == dir / "second");
    CHECK(path[3] == fs::path("second"));  // relative entries stay relative; empty ones are ignored
  }
  {
    ScopedEnv env("BAYESID_PLUGIN_PATH", "");
    const auto path = Registry::default_search_path();
    REQUIRE(path.size() == 1);
    CHECK(fs::equivalent(path[0], plugin_build_dir()));
  }
}

TEST_CASE("a BAYESID_PLUGIN_PATH entry that does not exist or is a file is a PluginError naming it") {
  const fs::path dir = bayesid::test::temp_dir("registry-bad-entries");
  bayesid::test::write_file(dir / "plugin.so", "a file, not a folder");
  for (const auto& [entry, words] : std::vector<std::pair<fs::path, std::string>>{
           {dir / "missing", "does not exist"}, {dir / "plugin.so", "is not a folder"}}) {
    CAPTURE(entry);
    ScopedEnv env("BAYESID_PLUGIN_PATH", plugin_build_dir().string() + ":" + entry.string());
    try {
      (void)Registry::default_search_path();
      FAIL("no error for " << entry.string());
    } catch (const PluginError& e) {
      CHECK(e.file() == entry.string());
      CHECK(contains(e.what(), "BAYESID_PLUGIN_PATH entry '" + entry.string() + "' " + words));
    }
  }
}

// ------------------------------------------------------------------ loading rules

TEST_CASE("load_path skips folders that do not exist, and files without the .so suffix") {
  const fs::path dir = bayesid::test::temp_dir("registry-skip");
  bayesid::test::write_file(dir / "README.txt", "not a plugin, and not named like one\n");
  bayesid::test::write_file(dir / "plugin.so.bak", "garbage");
  Registry registry;
  CHECK_NOTHROW(registry.load_path({dir / "does-not-exist", "/no/such/folder/at/all", dir}));
  CHECK(registry.plugins().empty());
  CHECK(registry.entries().empty());
  CHECK_NOTHROW(load_builtin(registry));
  CHECK(registry.find(Kind::kernel, "tc") != nullptr);
}

TEST_CASE("loading the same file twice is a no-op") {
  Registry registry;
  const fs::path file = fixture_file("good", "fixture_good");
  registry.load_file(file);
  REQUIRE(registry.plugins().size() == 1);
  const auto* entry = registry.find(Kind::kernel, "fixture_white");
  REQUIRE(entry);
  // Again, through another spelling of the same path and through its folder.
  CHECK_NOTHROW(registry.load_file(file));
  CHECK_NOTHROW(registry.load_file(file.parent_path() / "." / file.filename()));
  CHECK_NOTHROW(registry.load_path({file.parent_path()}));
  CHECK(registry.plugins().size() == 1);
  CHECK(registry.find(Kind::kernel, "fixture_white") == entry);
  CHECK(registry.plugins().front().name == "fixture-good");
  CHECK(registry.plugins().front().version == "1.2.3");
  CHECK(registry.plugins().front().components.size() == 2);
}

TEST_CASE("load_file on a missing file is a PluginError naming it") {
  Registry registry;
  const fs::path missing = fixture_dir() / "good" / "bayesid_nothing_here.so";
  try {
    registry.load_file(missing);
    FAIL("no error");
  } catch (const PluginError& e) {
    CHECK(e.file() == missing.string());
    CHECK(contains(e.what(), missing.string()));
  }
}

// ------------------------------------------------------------------ the bad plugins

TEST_CASE("(a) a plugin built for another plugin API is refused with both versions") {
  Registry registry;
  const fs::path file = fixture_file("bad_api", "fixture_bad_api");
  const PluginError e = load_error(registry, {file.parent_path()});
  CHECK(fs::equivalent(e.file(), file));
  CHECK(contains(e.what(), "was built for plugin API 999, this bayesid speaks " + std::to_string(bayesid::plugin_api_version)));
  CHECK(contains(e.what(), "bayesid_fixture_bad_api.so"));
  CHECK(e.exit_code() == bayesid::ExitCode::plugin);
  // Its registration never ran (it would have thrown a logic_error), nothing was recorded.
  CHECK(registry.plugins().empty());
  CHECK(registry.entries().empty());
}

TEST_CASE("(b) registration that throws is rolled back") {
  Registry registry;
  load_builtin(registry);
  const std::size_t before = registry.entries().size();
  const std::size_t plugins_before = registry.plugins().size();
  const fs::path file = fixture_file("throws", "fixture_throws");
  const PluginError e = load_error(registry, {file.parent_path()});
  CHECK(fs::equivalent(e.file(), file));
  CHECK(contains(e.what(), file.filename().string()));
  CHECK(contains(e.what(), "registration failed: fixture failure after one component"));
  // It had registered kernel fixture_partial before throwing: that is gone again.
  CHECK(registry.find(Kind::kernel, "fixture_partial") == nullptr);
  CHECK(registry.entries().size() == before);
  CHECK(registry.plugins().size() == plugins_before);
  // The registry still works, and a spec naming the rolled-back kernel is unknown.
  CHECK_THROWS_AS((void)registry.bind_text("fixture_partial", Kind::kernel), bayesid::SpecError);
  CHECK_NOTHROW((void)registry.bind_text("tc", Kind::kernel));
  // Loading it again fails again (a failed plugin is not recorded as loaded).
  CHECK_THROWS_AS(registry.load_path({file.parent_path()}), PluginError);
  CHECK(registry.find(Kind::kernel, "fixture_partial") == nullptr);
}

TEST_CASE("(c) a plugin registering the name of a real component is refused") {
  Registry registry;
  load_builtin(registry);
  const auto* real = registry.find(Kind::kernel, "tc");
  REQUIRE(real);
  const std::string real_file = real->file;
  const fs::path file = fixture_file("dup_builtin", "fixture_dup_builtin");
  const PluginError e = load_error(registry, {file.parent_path()});
  CHECK(fs::equivalent(e.file(), file));
  CHECK(contains(e.what(), "kernel 'tc' is already provided by"));
  CHECK(contains(e.what(), "bayesid_kernel_tc.so"));
  // The real tc is untouched.
  REQUIRE(registry.find(Kind::kernel, "tc") == real);
  CHECK(registry.find(Kind::kernel, "tc")->file == real_file);
  CHECK(registry.find(Kind::kernel, "tc")->schema.summary.find("impostor") == std::string::npos);
}

TEST_CASE("(c) two plugins in one folder registering the same name: the second is refused") {
  Registry registry;
  const fs::path a = fixture_file("dup_pair", "fixture_dup_a");
  const fs::path b = fixture_file("dup_pair", "fixture_dup_b");
  const PluginError e = load_error(registry, {a.parent_path()});
  // Files load in name order: dup_a wins, dup_b is named as the culprit, dup_a as the owner.
  CHECK(fs::equivalent(e.file(), b));
  CHECK(contains(e.what(), "kernel 'fixture_same' is already provided by"));
  CHECK(contains(e.what(), a.filename().string()));
  REQUIRE(registry.find(Kind::kernel, "fixture_same") != nullptr);
  CHECK(fs::equivalent(registry.find(Kind::kernel, "fixture_same")->file, a));
  REQUIRE(registry.plugins().size() == 1);
  CHECK(registry.plugins().front().name == "dup-a");
}

TEST_CASE("(d) a shared library without the plugin symbol is skipped on the path, refused by load_file") {
  const fs::path file = fixture_dir() / "not_plugin" / "libfixture_not_plugin.so";
  REQUIRE(fs::exists(file));
  {
    // A folder with a helper library next to a plugin: the plugin loads, the helper is
    // listed as skipped (and never opened: its symbol table is read from the file).
    const fs::path dir = bayesid::test::temp_dir("registry-helper-lib");
    fs::copy_file(file, dir / "libhelper.so");
    fs::copy_file(fixture_file("good", "fixture_good"), dir / "bayesid_fixture_good.so");
    Registry registry;
    CHECK_NOTHROW(registry.load_path({dir}));
    CHECK(registry.find(Kind::kernel, "fixture_white") != nullptr);
    REQUIRE(registry.skipped().size() == 1);
    CHECK(fs::path(registry.skipped()[0].file).filename() == "libhelper.so");
    CHECK(contains(registry.skipped()[0].reason, "bayesid_plugin"));
    CHECK(registry.plugins().size() == 1);
  }
  {
    Registry registry;
    try {
      registry.load_file(file);
      FAIL("load_file accepted a library that is no plugin");
    } catch (const PluginError& e) {
      CHECK(fs::equivalent(e.file(), file));
      CHECK(contains(e.what(), "not a bayesid plugin"));
      CHECK(contains(e.what(), "bayesid_plugin"));
    }
    CHECK(registry.plugins().empty());
  }
}

TEST_CASE("(e) a file named .so that is not a shared library is refused") {
  const fs::path dir = bayesid::test::temp_dir("registry-not-elf");
  const fs::path file = dir / "x.so";
  bayesid::test::write_file(file, "this is text, not an ELF file: it is longer than an ELF header, so the loader\n"
                                  "reads it and finds no ELF magic number at its start.\n");
  Registry registry;
  const PluginError e = load_error(registry, {dir});
  CHECK(fs::equivalent(e.file(), file));
  CHECK(contains(e.what(), file.string()));
  CHECK(contains(e.what(), "cannot load: invalid ELF header"));
  // An empty file is no better.
  bayesid::test::write_file(file, "");
  try {
    registry.load_file(file);
    FAIL("an empty x.so loaded");
  } catch (const PluginError& empty) {
    CHECK(contains(empty.what(), file.string() + ": cannot load: "));
  }
  CHECK(registry.plugins().empty());
}

TEST_CASE("(f) a plugin with an invalid schema is refused") {
  SUBCASE("a parameter name that is not a spec NAME") {
    Registry registry;
    const fs::path file = fixture_file("bad_schema_name", "fixture_bad_schema_name");
    const PluginError e = load_error(registry, {file.parent_path()});
    CHECK(fs::equivalent(e.file(), file));
    CHECK(contains(e.what(), file.filename().string()));
    CHECK(contains(e.what(), "kernel 'fixture_bad_schema': invalid parameter name 'Bad-Name'"));
    CHECK(registry.find(Kind::kernel, "fixture_bad_schema") == nullptr);
  }
  SUBCASE("a parameter without a doc line") {
    Registry registry;
    const fs::path file = fixture_file("bad_schema_doc", "fixture_bad_schema_doc");
    const PluginError e = load_error(registry, {file.parent_path()});
    CHECK(fs::equivalent(e.file(), file));
    CHECK(contains(e.what(), "parameter 'undocumented' has no doc line"));
    CHECK(registry.find(Kind::kernel, "fixture_bad_schema") == nullptr);
  }
}

TEST_CASE("(h) a plugin with an undefined symbol or a missing dependency fails to load cleanly") {
  SUBCASE("undefined symbol") {
    Registry registry;
    const fs::path file = fixture_file("undefined", "fixture_undefined");
    const PluginError e = load_error(registry, {file.parent_path()});
    CHECK(fs::equivalent(e.file(), file));
    CHECK(contains(e.what(), "cannot load"));
    CHECK(contains(e.what(), "undefined symbol: bayesid_fixture_symbol_nobody_defines"));
    // the dynamic loader's own words, without Boost.DLL's unrelated errno text
    CHECK(!contains(e.what(), "Bad file descriptor"));
    CHECK(registry.plugins().empty());
  }
  SUBCASE("missing shared-library dependency") {
    Registry registry;
    const fs::path file = fixture_file("missing_dep", "fixture_missing_dep");
    const PluginError e = load_error(registry, {file.parent_path()});
    CHECK(fs::equivalent(e.file(), file));
    CHECK(contains(e.what(), "cannot load"));
    CHECK(contains(e.what(), "libfixture_dependency.so: cannot open shared object file"));
    CHECK(registry.plugins().empty());
  }
}

TEST_CASE("load_path stops at the first bad plugin but keeps the good ones before it") {
  Registry registry;
  const PluginError e = load_error(registry, {plugin_build_dir(), fixture_dir() / "good", fixture_dir() / "bad_api",
                                              fixture_dir() / "does-not-exist"});
  CHECK(contains(e.what(), "plugin API 999"));
  CHECK(registry.find(Kind::kernel, "tc") != nullptr);
  CHECK(registry.find(Kind::kernel, "fixture_white") != nullptr);
}

// ------------------------------------------------------------------ the good plugin

TEST_CASE("plugins are tested the LLVM way: the spec fails before the folder is loaded and runs after") {
  const std::string spec = "fir(n=6, kernel=fixture_white) | ls | fixture_trace(factor=2)";
  Registry registry;
  load_builtin(registry);
  try {
    (void)bayesid::Pipeline::build(spec, registry);
    FAIL("the fixture kernel resolved before its folder was loaded");
  } catch (const bayesid::SpecError& e) {
    CHECK(contains(e.message(), "unknown kernel 'fixture_white'"));
    CHECK(e.position() == spec.find("fixture_white"));
    CHECK(e.length() == std::string("fixture_white").size());
  }

  registry.load_path({fixture_dir() / "good"});
  const auto pipeline = bayesid::Pipeline::build(spec, registry);
  CHECK(pipeline.canonical() == "fir(n=6, kernel=fixture_white, ic=zero) | ls(tol=0.0) | fixture_trace(factor=2.0)");
  const auto result = pipeline.run(fir_record(200, 7)).to_json();
  // fixture_trace ran the plugin's kernel through the model's prior: trace(λ₀ I_6)·2 = 12.
  REQUIRE(result.contains("prior_trace"));
  CHECK(result["prior_trace"].get<double>() == doctest::Approx(12.0));
  // and ls estimated the known system g = (0.5, 0.25, 0.125, 0, 0, 0) (noise std 0.01).
  const auto g = result["g"].get<std::vector<double>>();
  REQUIRE(g.size() == 6);
  // Each coefficient's standard error is about 0.01/sqrt(200) = 7e-4: 0.01 is over 10 of them.
  for (std::size_t k = 0; k < 6; ++k) {
    const double truth = k < 3 ? std::pow(0.5, static_cast<double>(k + 1)) : 0.0;
    CHECK(std::abs(g[k] - truth) < 0.01);
  }
}

TEST_CASE("components created from a plugin keep working after the registry that loaded them is gone") {
  std::shared_ptr<bayesid::Kernel> kernel;
  std::shared_ptr<bayesid::Stage> stage;
  std::weak_ptr<void> library;
  long refs_before_create = 0, refs_after_create = 0;
  {
    Registry registry;
    registry.load_path({fixture_dir() / "good"});
    const auto* entry = registry.find(Kind::kernel, "fixture_white");
    REQUIRE(entry);
    library = entry->library;
    refs_before_create = entry->library.use_count();
    kernel = registry.create<bayesid::Kernel>(*registry.bind_text("fixture_white", Kind::kernel));
    refs_after_create = entry->library.use_count();
    stage = registry.create<bayesid::Stage>(*registry.bind_text("fixture_trace(factor=3)", Kind::stage));
  }
  // The created object holds a reference to its library.
  CHECK(refs_after_create == refs_before_create + 1);
  REQUIRE(!library.expired());
  const long with_objects = library.use_count();
  Eigen::MatrixXd K;
  kernel->matrix(4, Eigen::VectorXd::Constant(1, 2.5), K);
  CHECK(K.isApprox(2.5 * Eigen::MatrixXd::Identity(4, 4)));
  CHECK(kernel->hyperparameters().at(0).name == "lambda");
  kernel.reset();
  CHECK(library.use_count() == with_objects - 1);
  stage.reset();
  CHECK(library.use_count() == with_objects - 2);
}

TEST_CASE("Registry::create refuses a config of another kind") {
  Registry registry;
  registry.load_path({fixture_dir() / "good"});
  const auto config = registry.bind_text("fixture_white", Kind::kernel);
  CHECK_THROWS_AS((void)registry.create<bayesid::Stage>(*config), std::logic_error);
}

TEST_CASE("a component registered in-process (not from a file) is 'builtin'") {
  Registry registry;
  registry.add<bayesid::Kernel>(bayesid::Schema(Kind::kernel, "inline_kernel", "registered by the test itself"),
                                [](const bayesid::Config&) -> std::unique_ptr<bayesid::Kernel> { return nullptr; });
  const auto* e = registry.find(Kind::kernel, "inline_kernel");
  REQUIRE(e);
  CHECK(e->file == "builtin");
  CHECK_THROWS_AS(registry.add<bayesid::Kernel>(bayesid::Schema(Kind::kernel, "inline_kernel", "again"),
                                                [](const bayesid::Config&) -> std::unique_ptr<bayesid::Kernel> {
                                                  return nullptr;
                                                }),
                  PluginError);
  // add<T> files the schema under T's kind, whatever the schema said.
  registry.add<bayesid::Stage>(bayesid::Schema(Kind::kernel, "inline_stage", "a stage declared as a kernel"),
                               [](const bayesid::Config&) -> std::unique_ptr<bayesid::Stage> { return nullptr; });
  CHECK(registry.find(Kind::stage, "inline_stage") != nullptr);
  CHECK(registry.find(Kind::kernel, "inline_stage") == nullptr);
}

// ------------------------------------------------------------------ the registry cache

namespace {

/// A plugin folder: a copy of the good fixture plugin and a helper library (no plugin).
fs::path cache_folder(const std::string& name) {
  const fs::path dir = bayesid::test::temp_dir(name);
  fs::copy_file(fixture_file("good", "fixture_good"), dir / "bayesid_fixture_good.so");
  fs::copy_file(fixture_dir() / "not_plugin" / "libfixture_not_plugin.so", dir / "libhelper.so");
  return dir;
}

bool loaded(const Registry& registry, const std::string& filename) {
  for (const auto& p : registry.loaded())
    if (fs::path(p.file).filename() == filename) return true;
  return false;
}

}  // namespace

TEST_CASE("registry cache: a later registry loads only the plugins its lookups need") {
  const fs::path dir = cache_folder("registry-cache-lazy");
  const fs::path cache = dir / "cache" / "registry.json";
  std::size_t all = 0;
  {
    Registry first;  // no cache yet: everything is loaded and recorded
    first.load_path_cached({plugin_build_dir(), dir}, cache);
    all = first.loaded().size();
    CHECK(all >= 10);
    CHECK(fs::exists(cache));
    REQUIRE(first.skipped().size() == 1);
  }
  Registry registry;
  registry.load_path_cached({plugin_build_dir(), dir}, cache);
  CHECK(registry.loaded().empty());
  registry.load_path_cached({plugin_build_dir(), dir}, cache);  // again: nothing changes
  CHECK(registry.loaded().empty());
  // The helper library is known as "not a plugin" from its record.
  REQUIRE(registry.skipped().size() == 1);
  CHECK(fs::path(registry.skipped()[0].file).filename() == "libhelper.so");
  // Names and suggestions come from the records, without loading anything.
  const auto kernels = registry.names(Kind::kernel);
  CHECK(std::find(kernels.begin(), kernels.end(), "fixture_white") != kernels.end());
  CHECK(std::find(kernels.begin(), kernels.end(), "tc") != kernels.end());
  CHECK(registry.suggest("fixture_whit", {Kind::kernel}).front() == "fixture_white");
  CHECK(registry.loaded().empty());
  // A lookup loads the one file that provides the name.
  const auto* tc = registry.find(Kind::kernel, "tc");
  REQUIRE(tc);
  CHECK(registry.loaded().size() == 1);
  CHECK(loaded(registry, "bayesid_kernel_tc.so"));
  CHECK(registry.find(Kind::model, "tc") == nullptr);  // per kind, still
  CHECK(registry.find(Kind::kernel, "no_such_kernel") == nullptr);
  CHECK(registry.loaded().size() == 1);
  // A pipeline loads what it names (and the defaults it binds): fir, ls — not ipopt.
  const auto pipeline = bayesid::Pipeline::build("fir(n=6, kernel=fixture_white) | ls", registry);
  CHECK(loaded(registry, "bayesid_fixture_good.so"));
  CHECK(loaded(registry, "bayesid_model_fir.so"));
  CHECK_FALSE(loaded(registry, "bayesid_optimizer_ipopt.so"));
  CHECK(pipeline.run(fir_record(100, 3)).to_json().contains("g"));
  // Listing loads the rest.
  CHECK(registry.plugins().size() == all);
  CHECK(registry.entries().size() >= all);
}

TEST_CASE("registry cache: a bad cache means full loading, an unwritable one changes nothing") {
  const fs::path dir = cache_folder("registry-cache-bad");
  const fs::path cache = dir / "registry.json";
  bayesid::test::write_file(cache, "{ this is not json");
  {
    Registry r;
    CHECK_NOTHROW(r.load_path_cached({dir}, cache));
    CHECK(r.loaded().size() == 1);  // everything loaded, as without a cache
    CHECK(r.skipped().size() == 1);
  }
  CHECK(bayesid::test::read_file(cache).find("fixture_white") != std::string::npos);  // and rewritten whole
  {
    Registry r;  // a cache for another plugin API is ignored the same way
    bayesid::test::write_file(cache, R"({"format": 1, "api": 999999, "files": {}})");
    r.load_path_cached({dir}, cache);
    CHECK(r.loaded().size() == 1);
  }
  {
    Registry r;  // its folder is a file: it cannot be written
    CHECK_NOTHROW(r.load_path_cached({dir}, dir / "libhelper.so" / "registry.json"));
    CHECK(r.find(Kind::kernel, "fixture_white") != nullptr);
  }
}

TEST_CASE("registry cache: a file that changed between runs is loaded and recorded again") {
  // Separate processes (the CLI): within one, a path stays bound to the library first loaded.
  const fs::path dir = cache_folder("registry-cache-change");
  const std::map<std::string, std::string> env{{"BAYESID_PLUGIN_PATH", dir.string()},
                                               {"BAYESID_REGISTRY_CACHE", (dir / "cache.json").string()}};
  const std::vector<std::string> list{"plugins", "--kind", "kernel"};
  auto first = bayesid::test::run_cli(list, env);
  REQUIRE(first.code == 0);
  CHECK(contains(first.out, "fixture_white"));
  // Replace the plugin by another one under the same name: its stamp changes.
  fs::remove(dir / "bayesid_fixture_good.so");
  fs::copy_file(fixture_file("dup_pair", "fixture_dup_a"), dir / "bayesid_fixture_good.so");
  for (int run = 0; run < 2; ++run) {  // reloaded and recorded; then trusted from the new record
    CAPTURE(run);
    const auto explain = bayesid::test::run_cli({"explain", "--spec", "fir(n=5, kernel=fixture_same) | ls"}, env);
    CHECK(explain.code == 0);
    const auto gone = bayesid::test::run_cli({"explain", "--spec", "fir(n=5, kernel=fixture_white) | ls"}, env);
    CHECK(gone.code == 2);
    CHECK(contains(gone.err, "unknown kernel 'fixture_white'"));
  }
  CHECK(bayesid::test::read_file(dir / "cache.json").find("fixture_same") != std::string::npos);
}

TEST_CASE("the same plugin installed and in a folder on the path: the duplicate error says what to do") {
  const fs::path a = cache_folder("registry-dup-installed");
  const fs::path b = cache_folder("registry-dup-build");
  const fs::path cache = a / "registry.json";
  const auto check = [&](const std::function<void(Registry&)>& load) {
    Registry registry;
    try {
      load(registry);
      FAIL("no duplicate error");
    } catch (const PluginError& e) {
      CHECK(contains(e.what(), "already provided by"));
      CHECK(contains(e.what(), "the same plugin is on the search path twice"));
      CHECK(contains(e.what(), "remove '" + b.string() + "' from BAYESID_PLUGIN_PATH"));
      CHECK(fs::equivalent(e.file(), b / "bayesid_fixture_good.so"));
    }
  };
  check([&](Registry& r) { r.load_path({a, b}); });  // eager
  { Registry r; r.load_path_cached({a}, cache); }  // a recorded: b is new, loaded against a's record
  check([&](Registry& r) { r.load_path_cached({a, b}, cache); });
  { Registry r; r.load_path_cached({b}, cache); }  // both recorded: found from the records alone
  check([&](Registry& r) { r.load_path_cached({a, b}, cache); });
}

TEST_CASE("CLI: plugins --verbose lists the skipped file, fits and spec hints work from the cache") {
  const fs::path dir = cache_folder("registry-cli");
  const std::map<std::string, std::string> env{{"BAYESID_PLUGIN_PATH", dir.string()},
                                               {"BAYESID_REGISTRY_CACHE", (dir / "cache.json").string()}};
  for (int run = 0; run < 2; ++run) {  // the first run records, the second uses the records
    CAPTURE(run);
    const auto listing = bayesid::test::run_cli({"plugins", "--verbose"}, env);
    CHECK(listing.code == 0);
    CHECK(contains(listing.out, "== skipped files (not plugins) =="));
    CHECK(contains(listing.out, (dir / "libhelper.so").string()));
    CHECK(contains(listing.out, "fixture_white"));
    const auto hint = bayesid::test::run_cli({"explain", "--spec", "fir(n=5, kernel=fixture_whit) | ls"}, env);
    CHECK(hint.code == 2);
    CHECK(contains(hint.err, "did you mean 'fixture_white'?"));
    const auto ok = bayesid::test::run_cli({"explain", "--spec", "fir(n=5, kernel=fixture_white) | ls"}, env);
    CHECK(ok.code == 0);
  }
  const auto missing = bayesid::test::run_cli({"plugins"}, {{"BAYESID_PLUGIN_PATH", (dir / "nope").string()}});
  CHECK(missing.code == 4);
  CHECK(contains(missing.err, "BAYESID_PLUGIN_PATH entry '" + (dir / "nope").string() + "' does not exist"));
  const auto file = bayesid::test::run_cli({"plugins"}, {{"BAYESID_PLUGIN_PATH", (dir / "libhelper.so").string()}});
  CHECK(file.code == 4);
  CHECK(contains(file.err, "is not a folder"));
}
