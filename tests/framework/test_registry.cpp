// The registry and the Boost.DLL plugin loader, against real .so files: the
// build-tree plugins and the fixture plugins of tests/fixtures (one folder per case).
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cstdlib>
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
    ScopedEnv env("BAYESID_PLUGIN_PATH", "/first/folder:/second::relative/third:");
    const auto path = Registry::default_search_path();
    REQUIRE(path.size() == 4);
    CHECK(fs::equivalent(path[0], plugin_build_dir()));
    CHECK(path[1] == fs::path("/first/folder"));
    CHECK(path[2] == fs::path("/second"));
    CHECK(path[3] == fs::path("relative/third"));
  }
  {
    ScopedEnv env("BAYESID_PLUGIN_PATH", "");
    const auto path = Registry::default_search_path();
    REQUIRE(path.size() == 1);
    CHECK(fs::equivalent(path[0], plugin_build_dir()));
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

TEST_CASE("(d) a shared library without the plugin symbol is refused") {
  Registry registry;
  const fs::path file = fixture_dir() / "not_plugin" / "libfixture_not_plugin.so";
  REQUIRE(fs::exists(file));
  const PluginError e = load_error(registry, {file.parent_path()});
  CHECK(fs::equivalent(e.file(), file));
  CHECK(contains(e.what(), file.string()));
  CHECK(contains(e.what(), "not a bayesid plugin"));
  CHECK(contains(e.what(), "bayesid_plugin"));
  CHECK(registry.plugins().empty());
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
  const auto result = pipeline.run(fir_record(200, 7));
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
