// The tests' main(): doctest's, plus one rule. CTest runs each test case as
// `test_x --test-case=NAME`; a NAME that matches nothing (e.g. a test case whose name
// holds a ';', which CMake splits into two broken tests) would otherwise "pass" with
// zero test cases run. Here a --test-case filter that selects no test case fails.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <string_view>

namespace {

unsigned selected = 0;
bool finished = false;

struct SelectionCounter : doctest::IReporter {
  explicit SelectionCounter(const doctest::ContextOptions&) {}
  void report_query(const doctest::QueryData&) override {}
  void test_run_start() override {}
  void test_run_end(const doctest::TestRunStats& stats) override {
    selected = stats.numTestCasesPassingFilters;
    finished = true;
  }
  void test_case_start(const doctest::TestCaseData&) override {}
  void test_case_reenter(const doctest::TestCaseData&) override {}
  void test_case_end(const doctest::CurrentTestCaseStats&) override {}
  void test_case_exception(const doctest::TestCaseException&) override {}
  void subcase_start(const doctest::SubcaseSignature&) override {}
  void subcase_end() override {}
  void log_assert(const doctest::AssertData&) override {}
  void log_message(const doctest::MessageData&) override {}
  void test_case_skipped(const doctest::TestCaseData&) override {}
};

REGISTER_LISTENER("bayesid_selection_counter", 1, SelectionCounter);

bool has_test_case_filter(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string_view a(argv[i]);
    for (std::string_view flag : {"--test-case=", "-tc=", "--dt-test-case=", "--dt-tc="})
      if (a.substr(0, flag.size()) == flag) return true;
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  // The registry cache of the build tree, not the user's ~/.cache (unless one is given):
  // every test and every CLI it runs use the cached, lazy loading users get.
  ::setenv("BAYESID_REGISTRY_CACHE", BAYESID_BINARY_DIR "/tests/registry-cache.json", 0);
  doctest::Context context(argc, argv);
  const int rc = context.run();
  if (context.shouldExit()) return rc;
  if (rc == 0 && finished && selected == 0 && has_test_case_filter(argc, argv)) {
    std::fprintf(stderr, "no test case matches the --test-case filter (is there a ';' in a test case name?)\n");
    return 1;
  }
  return rc;
}
