// MarginalLikelihood::evaluate allocates nothing after its first call (core.hpp), for
// the real kernel plugins on both paths, one block and several.
//
// The count comes from replacing malloc, calloc and realloc for this executable (the
// glibc way: a definition in the program wins over libc's for every library in the
// process, the plugins and Eigen included — Eigen allocates with std::malloc, not
// operator new). Each forwards to glibc's own __libc_* entry. Under AddressSanitizer
// the sanitizer owns malloc, so there the replacement is left out and nothing is counted.
#include <bayesid/core.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <execinfo.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <cstddef>
#include <random>
#include <string>

#include "support.hpp"

#if defined(__SANITIZE_ADDRESS__)
#define BAYESID_COUNT_ALLOCATIONS 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer)
#define BAYESID_COUNT_ALLOCATIONS 0
#endif
#endif
#ifndef BAYESID_COUNT_ALLOCATIONS
#define BAYESID_COUNT_ALLOCATIONS 1
#endif

namespace {
std::atomic<bool> counting{false};
std::atomic<long> allocations{0};
#if BAYESID_COUNT_ALLOCATIONS
// BAYESID_ALLOC_TRACE=1: print a backtrace of each counted allocation (to find it).
thread_local bool tracing = false;
void counted() {
  allocations.fetch_add(1, std::memory_order_relaxed);
  static const bool trace = std::getenv("BAYESID_ALLOC_TRACE") != nullptr;
  if (!trace || tracing) return;
  tracing = true;
  void* frames[16];
  const int n = ::backtrace(frames, 16);
  ::backtrace_symbols_fd(frames, n, STDERR_FILENO);
  (void)!::write(STDERR_FILENO, "--\n", 3);
  tracing = false;
}
#endif
}  // namespace

#if BAYESID_COUNT_ALLOCATIONS
extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* p, std::size_t size);
void __libc_free(void* p);

void* malloc(std::size_t size) {
  if (counting.load(std::memory_order_relaxed)) counted();
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) {
  if (counting.load(std::memory_order_relaxed)) counted();
  return __libc_calloc(count, size);
}
void* realloc(void* p, std::size_t size) {
  if (counting.load(std::memory_order_relaxed)) counted();
  return __libc_realloc(p, size);
}
void free(void* p) { __libc_free(p); }
}
#endif

namespace {

using namespace bayesid;
using Eigen::Index;
using Eigen::VectorXd;

/// Allocations made by f (counting on this thread's calls only matters: the test is
/// single-threaded).
template <class F>
long allocations_of(F&& f) {
  allocations = 0;
  counting = true;
  f();
  counting = false;
  return allocations.load();
}

Dataset record(Index N, Index inputs, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  Dataset d;
  d.source = "memory";
  d.u.resize(N, inputs);
  d.y.setZero(N, 1);
  for (Index i = 0; i < inputs; ++i) d.input_names.push_back("u" + std::to_string(i + 1));
  d.output_names = {"y"};
  for (Index t = 0; t < N; ++t)
    for (Index i = 0; i < inputs; ++i) d.u(t, i) = g(rng);
  for (Index t = 1; t < N; ++t) {
    d.y(t, 0) = 0.6 * d.y(t - 1, 0) + 0.1 * g(rng);
    for (Index i = 0; i < inputs; ++i) d.y(t, 0) += d.u(t - 1, i);
  }
  return d;
}

Registry& plugins() {
  static Registry* registry = [] {
    auto* r = new Registry();
    r->load_path({test::plugin_build_dir()});
    return r;
  }();
  return *registry;
}

struct Case {
  Stats stats;
  Prior prior;
};

Case make_case(const std::string& model_spec, Index N, Index inputs) {
  Registry& registry = plugins();
  const Dataset data = record(N, inputs, 7);
  const auto model = registry.create<Model>(*registry.bind_text(model_spec, Kind::model));
  return Case{model->statistics(data, 0), model->prior(data)};
}

// Evaluate at a few points of the box after one warm-up call; count what the later
// calls allocate.
void check_allocation_free(const std::string& model_spec, Index N, Index inputs, bool generic) {
  CAPTURE(model_spec);
  CAPTURE(generic);
  const Case c = make_case(model_spec, N, inputs);
  MarginalLikelihood ml(c.stats, c.prior);
  ml.force_generic(generic);
  const VectorXd eta0 = c.prior.initial();
  const double sigma2 = least_squares(c.stats).sigma2;
  Evidence e;
  ml.evaluate(eta0, sigma2, true, e);
  const bool fast = e.fast_path;
  CHECK(fast == !generic);  // the bundled tc/dc/diag take the fast path unless told not to
  // A segment of a longer vector (as an optimiser over (η, σ²) passes it) needs no copy either.
  VectorXd x(eta0.size() + 1);
  x.head(eta0.size()) = eta0;
  x(eta0.size()) = sigma2;
  double total = 0;
  const long count = allocations_of([&] {
    for (int k = 0; k < 20; ++k) {
      x.head(eta0.size()) = eta0 * (1.0 - 0.01 * k);  // inside every box (scales and decays shrink)
      ml.evaluate(x.head(eta0.size()), sigma2 * (1.0 + 0.05 * k), k % 2 == 0, e);
      total += e.value;
    }
  });
  CHECK(std::isfinite(total));
  CHECK_MESSAGE(count == 0, count << " allocations in 20 evaluations");
}

}  // namespace

TEST_CASE("MarginalLikelihood::evaluate allocates nothing after its first call") {
  if (!BAYESID_COUNT_ALLOCATIONS) {
    MESSAGE("not counted: under AddressSanitizer the sanitizer owns malloc (the normal build counts)");
    return;
  }
  // The counter itself counts (so a zero below means something).
  CHECK(allocations_of([] {
          VectorXd v(1000);
          v.setOnes();
          CHECK(v.sum() == 1000.0);
        }) >= 1);
  for (const bool generic : {false, true}) {
    check_allocation_free("fir(n=100, kernel=tc)", 1000, 1, generic);   // the bench fit's size
    check_allocation_free("fir(n=30, kernel=dc)", 300, 1, generic);
    check_allocation_free("fir(n=30, kernel=diag)", 300, 1, generic);
    check_allocation_free("fir(n=20, kernel=tc)", 300, 2, generic);     // two blocks (MISO)
    check_allocation_free("arx(na=5, nb=10)", 400, 1, generic);          // two groups: y. and u.
  }
  check_allocation_free("fir(n=40, kernel=ss)", 300, 1, true);  // no closed form: generic only
}
