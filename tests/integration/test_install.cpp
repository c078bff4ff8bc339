// The SDK as a third party sees it: `cmake --install` into a temporary prefix, then
// every template of examples/plugin-templates configured and built against that prefix
// with Ninja (one configure and build), their own tests run (`bayesid check` for each
// kind, the kernel's doctest conformance test), and the kernel plugin used through both
// the build-tree and the installed `bayesid` — the LLVM way: the same spec fails before
// the plugin's folder is on BAYESID_PLUGIN_PATH and works after. Then the kernel
// template built with -march=native and with -fsanitize=address: loaded and fitted,
// or refused with a message that says why (issue 13, defect 9).
#include <fmt/format.h>

#include <bayesid/interfaces.hpp>
#include <bayesid/plugin.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "support.hpp"

namespace fs = std::filesystem;
using bayesid::test::CliResult;
using bayesid::test::run_program;

namespace {

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

std::string first_line(const std::string& text) { return text.substr(0, text.find('\n')); }

/// Run a command that must succeed; its output is shown when it does not.
CliResult must_run(const std::string& program, const std::vector<std::string>& args) {
  const CliResult r = run_program(program, args);
  std::string command = program;
  for (const auto& a : args) command += " " + a;
  INFO("command: " << command);
  INFO("stdout: " << r.out);
  INFO("stderr: " << r.err);
  REQUIRE(r.code == 0);
  return r;
}

/// A FIR data file y(t) = Σ_{k=1..5} 0.6^k u(t−k) + 0.05 e(t).
fs::path write_data(const fs::path& file) {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> normal;
  const int n = 300;
  std::vector<double> u(n);
  for (auto& x : u) x = normal(rng);
  std::string text = "u,y\n";
  for (int t = 0; t < n; ++t) {
    double y = 0.05 * normal(rng);
    for (int k = 1; k <= 5 && k <= t; ++k) y += std::pow(0.6, k) * u[static_cast<std::size_t>(t - k)];
    text += fmt::format("{:.17g},{:.17g}\n", u[static_cast<std::size_t>(t)], y);
  }
  bayesid::test::write_file(file, text);
  return file;
}

}  // namespace

TEST_CASE("the plugin template builds against the installed SDK and is found on BAYESID_PLUGIN_PATH") {
  const fs::path tmp = bayesid::test::temp_dir("integration");
  const fs::path prefix = tmp / "prefix";
  const fs::path templates_build = tmp / "templates-build";
  const fs::path template_build = templates_build / "kernel";
  const std::string cmake = BAYESID_CMAKE;

  // 1. Install the build tree into the temporary prefix.
  must_run(cmake, {"--install", bayesid::test::binary_dir().string(), "--prefix", prefix.string()});
  const fs::path libdir = prefix / BAYESID_INSTALL_LIBDIR;
  const fs::path installed_cli = prefix / BAYESID_INSTALL_BINDIR / "bayesid";
  const fs::path installed_plugins = libdir / "bayesid" / "plugins";
  REQUIRE(fs::exists(installed_cli));
  CHECK(fs::exists(prefix / "include" / "bayesid" / "plugin.hpp"));
  CHECK(fs::exists(libdir / "cmake" / "bayesid" / "bayesidConfig.cmake"));
  CHECK(fs::exists(libdir / "cmake" / "bayesid" / "BayesidPlugin.cmake"));
  CHECK(fs::exists(installed_plugins / "bayesid_kernel_tc.so"));
  for (const auto& e : fs::directory_iterator(installed_plugins))
    CHECK_MESSAGE(!contains(e.path().filename().string(), "fixture"), "a test fixture was installed: " << e.path());

  CHECK(fs::exists(prefix / "include" / "bayesid" / "testing.hpp"));

  // 2. Configure and build every out-of-tree template against it, with warnings as errors
  //    and no build type given (the package makes it Release).
  const fs::path templates = bayesid::test::source_dir() / "examples" / "plugin-templates";
  const auto configure = [&](const fs::path& source, const fs::path& build, const std::string& flags,
                             const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"-S", source.string(), "-B", build.string(), "-G", "Ninja",
                                     "-DCMAKE_MAKE_PROGRAM=" BAYESID_NINJA, "-DCMAKE_CXX_COMPILER=" BAYESID_CXX_COMPILER,
                                     "-DCMAKE_PREFIX_PATH=" + prefix.string(),
                                     // bayesid's own flags first: a plugin is built as bayesid was
                                     // (under an ASan build of bayesid, with ASan).
                                     "-DCMAKE_CXX_FLAGS=" BAYESID_CXX_FLAGS " -Wall -Wextra -Wpedantic -Wshadow "
                                     "-Wold-style-cast -Werror " + flags};
    if (std::string(BAYESID_CXX_LAUNCHER).size()) args.push_back("-DCMAKE_CXX_COMPILER_LAUNCHER=" BAYESID_CXX_LAUNCHER);
    args.insert(args.end(), extra.begin(), extra.end());
    must_run(cmake, args);
  };
  configure(templates, templates_build, "");
  // It found the SDK in the prefix, nowhere else, and defaulted to Release.
  const std::string cache = bayesid::test::read_file(templates_build / "CMakeCache.txt");
  CHECK(contains(cache, "bayesid_DIR:PATH=" + (libdir / "cmake" / "bayesid").string()));
  CHECK(contains(cache, "CMAKE_BUILD_TYPE:STRING=Release"));
  must_run(cmake, {"--build", templates_build.string()});
  for (const char* file : {"model/bayesid_model_template_fir.so", "stage/bayesid_stage_template_ridge.so",
                           "optimizer/bayesid_optimizer_template_spg.so", "sampler/bayesid_sampler_template_rwm.so",
                           "dataset/bayesid_dataset_template_first_order.so", "metric/bayesid_metric_template_gain_error.so"})
    CHECK_MESSAGE(fs::exists(templates_build / file), file);
  const fs::path plugin = template_build / "bayesid_kernel_template_exp.so";
  REQUIRE(fs::exists(plugin));

  // 3. The same spec with both CLIs: unknown before the folder is on the path, fine after.
  const std::string spec = "fir(n=10, kernel=template_exp) | ls";
  const std::string canonical =
      "fir(n=10, kernel=template_exp(ell0=5.0, ell_max=1000.0), ic=zero) | ls(tol=0.0)";
  const fs::path data = write_data(tmp / "data.csv");
  const std::map<std::string, std::string> with = {{"BAYESID_PLUGIN_PATH", template_build.string()}};
  for (const std::string& cli : {std::string(BAYESID_CLI), installed_cli.string()}) {
    CAPTURE(cli);
    const auto before = run_program(cli, {"explain", spec});
    CHECK(before.code == 2);
    CHECK(contains(before.err, "unknown kernel 'template_exp'"));
    const auto fit_before = run_program(cli, {"fit", "--spec", spec, "--data", data.string()});
    CHECK(fit_before.code == 2);
    CHECK(contains(fit_before.err, "unknown kernel 'template_exp'"));
    CHECK(!contains(run_program(cli, {"plugins", "--kind", "kernel"}).out, "template_exp"));

    const auto after = run_program(cli, {"explain", spec}, with);
    INFO(after.err);
    CHECK(after.code == 0);
    CHECK(first_line(after.out) == canonical);
    const auto fit_after = run_program(cli, {"fit", "--spec", spec, "--data", data.string()}, with);
    INFO(fit_after.err);
    REQUIRE(fit_after.code == 0);
    const auto result = nlohmann::json::parse(fit_after.out);
    CHECK(result["spec"] == canonical);
    // ls estimates g(1) = 0.6 (noise std 0.05 over 300 samples: standard error ≈ 0.003).
    CHECK(std::abs(result["g"][0].get<double>() - 0.6) < 0.03);

    const auto listed = run_program(cli, {"plugins", "--kind", "kernel"}, with);
    CHECK(listed.code == 0);
    CHECK(contains(listed.out, "\ntemplate_exp — exponential kernel"));
    CHECK(contains(listed.out, "from bayesid_kernel_template_exp.so"));
    CHECK(contains(listed.out, "\ntc — "));

    // The factory's own check (Config::fail) points a caret at the offending value.
    const std::string bad = "fir(n=10, kernel=template_exp(ell0=50, ell_max=20)) | ls";
    const auto refused = run_program(cli, {"explain", bad}, with);
    CHECK(refused.code == 2);
    CHECK(contains(refused.err, "ell0 = 50 must not exceed ell_max = 20\n  " + bad + "\n  " +
                                    std::string(bad.find("50"), ' ') + "^^\n"));
  }

  // 4. The installed CLI uses the installed plugins (found beside the installed libbayesid).
  const auto json = nlohmann::json::parse(must_run(installed_cli.string(), {"plugins", "--json"}).out);
  bool saw_tc = false;
  for (const auto& e : json) {
    CHECK_MESSAGE(fs::equivalent(fs::path(e["file"].get<std::string>()).parent_path(), installed_plugins), e["file"]);
    saw_tc = saw_tc || e["name"] == "tc";
  }
  CHECK(saw_tc);

  // 5. The templates' own CTest tests: the LLVM-style check through bayesid::cli,
  //    `bayesid check KIND NAME` for every kind, the kernel's doctest conformance test.
  const CliResult tests = must_run(BAYESID_CTEST, {"--test-dir", templates_build.string(), "--output-on-failure"});
  for (const char* name : {"template_exp.check", "template_exp.conformance", "template_fir.check", "template_ridge.check",
                           "template_spg.check", "template_rwm.check", "template_first_order.check", "template_fir.uses",
                           "template_ridge.uses", "template_spg.uses", "template_first_order.uses",
                           "template_gain_error.check", "template_gain_error.study", "template_gain_error.summary"})
    CHECK_MESSAGE(contains(tests.out, std::string(name) + " ") , "missing template test " << name << "\n" << tests.out);

  // 6. The kernel itself, loaded in this process: K and its analytic gradient against
  //    the closed form and central finite differences.
  {
    bayesid::Registry registry;
    registry.load_file(plugin);
    const auto kernel = registry.create<bayesid::Kernel>(*registry.bind_text("template_exp", bayesid::Kind::kernel));
    const auto hypers = kernel->hyperparameters();
    REQUIRE(hypers.size() == 2);
    CHECK(hypers[0].name == "lambda");
    CHECK(hypers[1].name == "ell");
    CHECK(hypers[1].initial == 5.0);
    const Eigen::Index n = 7;
    Eigen::VectorXd eta(2);
    eta << 1.7, 2.3;
    Eigen::MatrixXd K;
    kernel->matrix(n, eta, K);
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = 0; j < n; ++j)
        CHECK(K(i, j) == doctest::Approx(1.7 * std::exp(-std::abs(static_cast<double>(i - j)) / 2.3)));
    std::vector<Eigen::MatrixXd> dK;
    kernel->gradient(n, eta, dK);
    REQUIRE(dK.size() == 2);
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = 0; j < n; ++j) {
        const auto entry = [&](const Eigen::VectorXd& x) {
          Eigen::MatrixXd M;
          kernel->matrix(n, x, M);
          return M(i, j);
        };
        const Eigen::VectorXd fd = bayesid::test::finite_difference(entry, eta);
        CHECK(dK[0](i, j) == doctest::Approx(fd(0)).epsilon(1e-6));
        CHECK(dK[1](i, j) == doctest::Approx(fd(1)).epsilon(1e-6));
      }
  }

  // 7. Installed into bayesid's own prefix (bayesid_add_plugin's own install rule), the
  //    plugin is found without BAYESID_PLUGIN_PATH; its RUNPATH finds libbayesid.so.
  must_run(cmake, {"--install", template_build.string(), "--prefix", prefix.string()});
  CHECK(fs::exists(installed_plugins / "bayesid_kernel_template_exp.so"));
  {
    const auto rpath = run_program("/usr/bin/readelf", {"-d", (installed_plugins / "bayesid_kernel_template_exp.so").string()});
    if (rpath.code == 0) {
      CHECK(contains(rpath.out, "$ORIGIN/../.."));
      CHECK(contains(rpath.out, libdir.string()));  // bayesid's own library folder, absolute
    }
  }
  const auto found = run_program(installed_cli.string(), {"explain", spec});
  INFO(found.err);
  CHECK(found.code == 0);
  CHECK(first_line(found.out) == canonical);
  // The build-tree CLI looks in the build tree's plugin folder only.
  CHECK(run_program(BAYESID_CLI, {"explain", spec}).code == 2);

  // 8. The kernel template built with flags that change Eigen's allocator: -march=native
  //    (AVX-512 here: EIGEN_MAX_ALIGN_BYTES 64) and -mavx2 (32) are refused at load with a
  //    message naming the file and the mismatch, exit 4; where -march=native changes
  //    nothing (no AVX on the machine) it must load and fit. -fsanitize=address: in a
  //    process without ASan the sanitizer runtime itself refuses to start (its message
  //    says why); with the runtime preloaded the loader refuses it (exit 4).
  const auto built_with = [&](const std::string& flags, const std::string& dir) {
    const fs::path build = tmp / dir;
    configure(templates / "kernel", build, flags, {"-DBUILD_TESTING=OFF"});
    must_run(cmake, {"--build", build.string()});
    return build;
  };
  const std::string fit_spec = "fir(n=20, kernel=template_exp) | ml | eb";
  for (const std::string flags : {"-march=native", "-mavx2"}) {
    CAPTURE(flags);
    const fs::path build = built_with(flags, flags == "-mavx2" ? "avx2" : "native");
    const auto r = run_program(BAYESID_CLI, {"fit", "--spec", fit_spec, "--data", data.string()},
                               {{"BAYESID_PLUGIN_PATH", build.string()}});
    INFO(r.err);
    if (r.code == 0) {
      CHECK(flags == "-march=native");
      CHECK(nlohmann::json::parse(r.out).contains("g"));
    } else {
      CHECK(r.code == 4);
      CHECK(contains(r.err, "bayesid_kernel_template_exp.so"));
      CHECK(contains(r.err, "EIGEN_MAX_ALIGN_BYTES is "));
      CHECK(contains(r.err, "rebuild the plugin"));
      CHECK(r.err.find('\n') == r.err.size() - 1);  // one line
    }
  }
  if (bayesid::framework_abi().address_sanitizer) {
    // bayesid itself runs under ASan: a plugin built with it loads and fits.
    const fs::path build = built_with("-fsanitize=address -fno-omit-frame-pointer", "asan");
    const auto r = run_program(BAYESID_CLI, {"fit", "--spec", fit_spec, "--data", data.string()},
                               {{"BAYESID_PLUGIN_PATH", build.string()}});
    INFO(r.err);
    CHECK(r.code == 0);
  } else {
    const fs::path build = built_with("-fsanitize=address -fno-omit-frame-pointer", "asan");
    const std::map<std::string, std::string> env = {{"BAYESID_PLUGIN_PATH", build.string()}};
    const auto plain = run_program(BAYESID_CLI, {"fit", "--spec", fit_spec, "--data", data.string()}, env);
    INFO(plain.err);
    CHECK(plain.code != 0);
    CHECK((contains(plain.err, "ASan runtime") || contains(plain.err, "AddressSanitizer")));
    const auto libasan = run_program(BAYESID_CXX_COMPILER, {"-print-file-name=libasan.so"});
    std::string asan_so = libasan.out.substr(0, libasan.out.find('\n'));
    if (libasan.code == 0 && fs::exists(asan_so)) {
      auto preload = env;
      preload["LD_PRELOAD"] = asan_so;
      preload["ASAN_OPTIONS"] = "detect_leaks=0";
      const auto refused = run_program(BAYESID_CLI, {"fit", "--spec", fit_spec, "--data", data.string()}, preload);
      INFO(refused.err);
      CHECK(refused.code == 4);
      CHECK(contains(refused.err, "AddressSanitizer is on in the plugin, off in bayesid"));
    }
  }

  // 9. A host program (examples/host, docs/embedding.md) built against the installed SDK:
  //    its fit of a file is the installed CLI's, bit for bit on g and the hyperparameters;
  //    a record built in memory fits; a bad spec is a SpecError with the caret.
  {
    const fs::path host_build = tmp / "host-build";
    configure(bayesid::test::source_dir() / "examples" / "host", host_build, "");
    must_run(cmake, {"--build", host_build.string()});
    const std::string host = (host_build / "bayesid_host").string();
    const std::string eb = "fir(n=20, kernel=tc) | ml | eb";
    const auto host_run = must_run(host, {eb, data.string()});
    const auto from_host = nlohmann::json::parse(host_run.out);
    // The typed fields (stderr): g's shape and η in the prior's order.
    CHECK(contains(host_run.err, "g 20 x 1"));
    CHECK(host_run.err.find("eta lambda ") < host_run.err.find("eta beta "));
    CHECK(contains(host_run.err, "sigma2 "));
    const auto from_cli =
        nlohmann::json::parse(must_run(installed_cli.string(), {"fit", "--spec", eb, "--data", data.string()}).out);
    CHECK(from_host["g"] == from_cli["g"]);
    CHECK(from_host["hyperparameters"] == from_cli["hyperparameters"]);
    CHECK(from_host["sigma2"] == from_cli["sigma2"]);
    const auto memory = nlohmann::json::parse(must_run(host, {"fir(n=5) | ls", "-"}).out);
    CHECK(memory["g"][0].get<double>() == doctest::Approx(0.5).epsilon(1e-9));
    CHECK(memory["g"][1].get<double>() == doctest::Approx(0.25).epsilon(1e-9));
    const auto bad = run_program(host, {"fir(n=5) | nosuchstage", "-"});
    CHECK(bad.code == 2);
    CHECK(contains(bad.err, "spec error: "));
    CHECK(contains(bad.err, "nosuchstage"));
  }

#ifdef BAYESID_PYTHON_EXECUTABLE
  // 10. The installed Python package imports from the prefix (PYTHONPATH), finds the
  //     installed library and plugins, and fits what the installed CLI fits, bit for bit.
  {
    const fs::path site = prefix / BAYESID_PYTHON_INSTALL_DIR;
    CHECK(fs::exists(site / "bayesid" / "__init__.py"));
    CHECK(fs::exists(site / "bayesid" / "__init__.pyi"));
    const std::string eb = "fir(n=20, kernel=tc) | ml | eb";
    const std::string script =
        "import json, sys, numpy as np, bayesid\n"
        "t = np.genfromtxt(sys.argv[1], delimiter=',', names=True)\n"
        "r = bayesid.fit(sys.argv[2], np.asarray(t['u'], float), np.asarray(t['y'], float))\n"
        "print(json.dumps({'g': r['g'].tolist(), 'hyperparameters': r['hyperparameters'], 'sigma2': r['sigma2'],"
        " 'lib': bayesid.plugin_report()['folders'][0]}))\n";
    const auto py = run_program(BAYESID_PYTHON_EXECUTABLE, {"-c", script, data.string(), eb},
                                {{"PYTHONPATH", site.string()}});
    INFO(py.err);
    REQUIRE(py.code == 0);
    const auto from_python = nlohmann::json::parse(py.out);
    const auto from_cli =
        nlohmann::json::parse(must_run(installed_cli.string(), {"fit", "--spec", eb, "--data", data.string()}).out);
    CHECK(from_python["g"] == from_cli["g"]);
    CHECK(from_python["hyperparameters"] == from_cli["hyperparameters"]);
    CHECK(from_python["sigma2"] == from_cli["sigma2"]);
    // the plugins beside the installed library, not the build tree's
    CHECK(contains(from_python["lib"].get<std::string>(), prefix.string()));
  }
#endif

  fs::remove_all(tmp);
}
