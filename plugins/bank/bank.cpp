// The `bank` dataset generator: a data bank of random strictly proper SISO systems,
// each simulated with a band-limited Gaussian (or white) input and white noise at a
// fixed SNR, in the spirit of the D1–D4 banks of Chen, Andersen, Ljung, Chiuso &
// Pillonetto (2014) used in thesis §3.5 and §4.4 (the defaults are D4): by default
// (method=ct) random continuous-time systems sampled at 3 times their bandwidth, as
// those banks were drawn; method=dt draws discrete poles directly (drss-like). How a
// record is drawn is documented precisely in system.hpp.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>

#include "system.hpp"

namespace {

using bayesid::bank::Options;

// One record of either bank: columns u, y at Ts = 1, and its truth g.
bayesid::GeneratedData siso_record(std::string source, const Eigen::VectorXd& u, const Eigen::VectorXd& y,
                                   const Eigen::VectorXd& g) {
  bayesid::GeneratedData out;
  out.data.source = std::move(source);
  out.data.input_names = {"u"};
  out.data.output_names = {"y"};
  out.data.u = u;
  out.data.y = y;
  out.data.ts = 1.0;
  out.truth = g;
  return out;
}

class BankGenerator final : public bayesid::DatasetGenerator {
 public:
  BankGenerator(Options options, std::size_t systems, std::string spec)
      : options_(std::move(options)), systems_(systems), spec_(std::move(spec)) {}

  std::size_t count() const override { return systems_; }

  bayesid::GeneratedData generate(std::size_t index) const override {
    if (index >= systems_)
      throw std::out_of_range(fmt::format("bank record {} requested, the bank has {}", index, systems_));
    const auto record = bayesid::bank::draw_record(options_, index);
    return siso_record(fmt::format("{} record {} of {}", spec_, index + 1, systems_), record.u, record.y, record.g);
  }

 private:
  Options options_;
  std::size_t systems_;
  std::string spec_;
};

// The time-varying bank of thesis §4.4 (system.hpp, draw_switch_record): one record per
// system, the first `switch` samples from a D4 system, the rest from it with two added
// poles and zeros. `truth=both` (default) hands both impulse responses to the pipeline as
// a time-varying truth (GeneratedData::truths: g@1 and g@<switch+1>; `truth` the second,
// in force at the end); `second` or `first` hands one, time-invariant.
enum class TvTruth { both, second, first };

class SwitchGenerator final : public bayesid::DatasetGenerator {
 public:
  SwitchGenerator(Options options, std::size_t systems, Eigen::Index switch_at, TvTruth truth, std::string spec)
      : options_(std::move(options)), systems_(systems), switch_(switch_at), truth_(truth), spec_(std::move(spec)) {}

  std::size_t count() const override { return systems_; }

  bayesid::GeneratedData generate(std::size_t index) const override {
    if (index >= systems_)
      throw std::out_of_range(fmt::format("tvbank record {} requested, the bank has {}", index, systems_));
    auto record = bayesid::bank::draw_switch_record(options_, switch_, index);
    bayesid::GeneratedData out = siso_record(fmt::format("{} record {} of {}", spec_, index + 1, systems_), record.u,
                                             record.y, truth_ == TvTruth::first ? record.g1 : record.g2);
    if (truth_ == TvTruth::both) {
      out.truths.push_back({1, std::move(record.g1)});
      out.truths.push_back({switch_ + 1, std::move(record.g2)});
    }
    return out;
  }

 private:
  Options options_;
  std::size_t systems_;
  Eigen::Index switch_;
  TvTruth truth_;
  std::string spec_;
};

const char* const bank_doc =
    "Record i (0-based) depends only on (seed, i): three std::mt19937_64 engines seeded with "
    "std::seed_seq{seed lo32, seed hi32, i lo32, i hi32, s}, s = 0 system, 1 input, 2 noise; uniforms are "
    "(x>>11)·2^-53 and normals Box–Muller (no std:: distributions), so records are bit-identical across standard "
    "libraries given the same libm and Eigen; the system does "
    "not depend on N/input/snr and the input does not depend on snr.\n"
    "System, method=ct (default; the D1–D4 procedure of Chen et al.): order n (uniform on [min_order, order] when "
    "min_order is given, drawn once); a continuous-time system as rss: slot by slot a real pole −e^Z with "
    "probability 0.6 (always for the last slot), else a pair −e^Z ± 3i·e^Z' (Z, Z' ~ N(0,1)); modal form, B and C "
    "i.i.d. N(0,1), D = 0; bandwidth w_bw = first frequency with |G(iw)| 3 dB below |G(0)| (grid of 400 points per "
    "decade + bisection); zero-order-hold sampling (exact, per mode) with Ts = 1/(3·2π·w_bw) (sampling=matlab, "
    "as c2d(m, 1/f) with f = 3·2π·bandwidth(m)) or Ts = 2π/(3·w_bw) (sampling=nominal); redrawn (same order, same "
    "stream, at most 10000 times) until every discrete pole has modulus < radius, or when G(0) = 0 or no 3 dB "
    "crossing is found; C scaled to unit H2 norm Σ_{k≥1} g(k)² = 1. min_radius must be 0.\n"
    "System, method=dt (as MATLAB drss; the bank before method existed, unchanged bit for bit): each "
    "of n slots is complex with probability 1/2, giving ⌊c/2⌋ conjugate pairs and the rest real poles; every "
    "modulus is uniform on [min_radius, radius) (strictly below radius), pair angles uniform on [0, π), real "
    "poles of random sign; A = blockdiag(p, [[ρcosθ, ρsinθ], [−ρsinθ, ρcosθ]]), B and C i.i.d. N(0,1), D = 0 "
    "(strictly proper: g(0) = 0); C is scaled to unit H2 norm.\n"
    "Both: the modal realisation is simulated from zero state (numerically sound at any order), and the truth "
    "g(1..truth_length) is its impulse response.\n"
    "Input: white = i.i.d. N(0,1); rgs = idinput(N,'rgs',[0 band]): DFT of white noise, keep the bins with "
    "normalised frequency 2k/N ≤ band (1 = Nyquist) except DC, inverse DFT, scale to mean 0 and variance 1.\n"
    "Noise: white Gaussian with variance var(y0)/snr, var the (1/N) sample variance of the record's noiseless "
    "output, so SNR = var(y0)/σ² = snr exactly. Columns u, y; truth column g.\n"
    "Thesis experiments: D4 = bank (defaults) with N = 250, 500, 2500; D2 = bank(input=white); §4.2.3 = "
    "bank(order=10, min_order=5, snr=5, N=5000). Banks drawn before method=ct existed: add method=dt.";

// The most samples (records × (N + truth_length)) one bank may have: ~40 GB of CSV.
constexpr double kMaxBankValues = 1e9;

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::dataset, "bank",
                "data bank of random strictly proper SISO systems with rgs/white input and noise at a fixed SNR "
                "(D4 of Chen et al. 2014, thesis §3.5, §4.4)");
  schema.describe(bank_doc);
  schema.add(param::integer("systems", "number of systems (records) in the bank").def(20).in(Range::closed(1, 1e9)));
  schema.add(param::integer("N", "record length N (rows of u and y), at least 10")
                 .def(500)
                 .in(Range::closed(10, 1e7)));
  schema.add(param::enumeration("method", {"ct", "dt"},
                                "ct = random stable continuous-time system (as rss) sampled by ZOH at 3 times its "
                                "bandwidth, redrawn until every pole is inside radius (the D1–D4 procedure); dt = "
                                "discrete poles drawn directly, moduli uniform on [min_radius, radius) (as drss; "
                                "the bank before method existed)")
                 .def_spec("ct"));
  schema.add(param::enumeration("sampling", {"matlab", "nominal"},
                                "method=ct: sampling period from the bandwidth w_bw (rad/s); matlab: Ts = "
                                "1/(3·2π·w_bw), as c2d(m, 1/f) with f = 3·2π·bandwidth(m) (reproduces the thesis' "
                                "D4 fits); nominal: Ts = 2π/(3·w_bw), sampling frequency exactly 3·w_bw")
                 .def_spec("matlab"));
  schema.add(param::integer("order", "order of every system; the largest order when min_order is given")
                 .def(30)
                 .in(Range::closed(1, 1000)));
  schema.add(param::integer("min_order", "when given, each order is drawn uniformly from [min_order, order]")
                 .in(Range::closed(1, 1000))
                 .opt());
  schema.add(param::real("radius", "every (discrete-time) pole has modulus strictly below radius")
                 .def(0.95)
                 .in(Range{0.0, 1.0, true, true}));
  schema.add(param::real("min_radius", "method=dt: pole moduli are uniform on [min_radius, radius); must be 0 for ct")
                 .def(0.0)
                 .in(Range{0.0, 1.0, false, true}));
  schema.add(param::enumeration("input", {"rgs", "white"},
                                "rgs = unit-variance Gaussian band-limited to [0, band] (idinput 'rgs'); "
                                "white = i.i.d. N(0, 1)")
                 .def_spec("rgs"));
  schema.add(param::real("band", "rgs pass band [0, band] in units of the Nyquist frequency (ignored for white)")
                 .def(0.8)
                 .in(Range{0.0, 1.0, true, false}));
  schema.add(param::real("snr", "signal-to-noise ratio var(y0)/var(e) of every record").def(1.0).in(Range::above(0.0)));
  schema.add(param::integer("truth_length", "length of the true impulse response g(1..truth_length)")
                 .def(100)
                 .in(Range::closed(1, 1e7)));
  schema.add(param::integer("seed", "seed of the bank; record i depends on (seed, i) only")
                 .def(1)
                 .in(Range::closed(0, 9.2e18)));
  registry.add<DatasetGenerator>(schema, [](const Config& c) -> std::unique_ptr<DatasetGenerator> {
    Options o;
    o.method = c.string("method") == "dt" ? bayesid::bank::Method::dt : bayesid::bank::Method::ct;
    o.sampling = c.string("sampling") == "nominal" ? bayesid::bank::Sampling::nominal : bayesid::bank::Sampling::matlab;
    o.samples = c.integer("N");
    o.order = static_cast<int>(c.integer("order"));
    if (c.has("min_order")) {
      o.min_order = static_cast<int>(c.integer("min_order"));
      if (*o.min_order > o.order)
        c.fail("min_order", fmt::format("min_order={} exceeds order={}", *o.min_order, o.order));
    }
    o.radius = c.real("radius");
    o.min_radius = c.real("min_radius");
    if (o.min_radius >= o.radius)
      c.fail("min_radius", fmt::format("min_radius={} must be below radius={}", o.min_radius, o.radius));
    if (o.method == bayesid::bank::Method::ct && o.min_radius > 0.0)
      c.fail("min_radius", fmt::format("min_radius={} applies to method=dt only (method=ct samples continuous-time "
                                       "systems; their discrete poles are not drawn by modulus)",
                                       o.min_radius));
    if (o.method == bayesid::bank::Method::dt && o.sampling != bayesid::bank::Sampling::matlab)
      c.fail("sampling", "sampling applies to method=ct only");
    o.rgs = c.string("input") == "rgs";
    o.band = c.real("band");
    if (o.rgs && bayesid::bank::band_bins(o.samples, o.band) < 1)
      c.fail("band", fmt::format("band={} keeps no frequency bin of a {}-sample record (rgs needs band ≥ 2/N "
                                 "= {:.3g})",
                                 o.band, o.samples, 2.0 / static_cast<double>(o.samples)));
    o.snr = c.real("snr");
    o.truth_length = c.integer("truth_length");
    o.seed = static_cast<std::uint64_t>(c.integer("seed"));
    // A bank is generated record by record, but all of it is written (simulate) or fitted
    // (studies): bound the total so that a typo cannot start a run of days or terabytes.
    const double total = static_cast<double>(c.integer("systems")) *
                         static_cast<double>(o.samples + o.truth_length);
    if (total > kMaxBankValues)
      c.fail("systems", fmt::format("systems={} × (N={} + truth_length={}) = {:.3g} samples, more than the {:.0e} a "
                                    "bank may hold (each sample is about 40 bytes of CSV and a microsecond to "
                                    "generate); use fewer systems or shorter records",
                                    c.integer("systems"), o.samples, o.truth_length, total, kMaxBankValues));
    return std::make_unique<BankGenerator>(o, static_cast<std::size_t>(c.integer("systems")), c.canonical());
  });

  Schema tv(Kind::dataset, "tvbank",
            "the time-varying bank of thesis §4.4: a D4 system until sample `switch`, then the same system with two "
            "added poles and zeros");
  tv.describe(
      "Record i: the system, input and noise streams of bank record i (bank's defaults: D4, method=ct, order 30, "
      "poles |z| < radius, rgs input [0, band]); after the system, a conjugate pair of poles is drawn from the "
      "same stream (modulus 0.6 + 0.35 U, angle π(0.1 + 0.8 U'), B and C entries N(0, 1)), scaled to unit H2 norm "
      "and added to the modal realisation: two more poles and two more zeros (a real order change, no pole-zero "
      "cancellation, a visible change of the frequency response); that second system is renormalised to unit H2 "
      "norm. Samples 1..switch are the first system's output, the rest the second's (both simulated from rest over "
      "the whole input), plus white noise of variance var(y0)/snr over the whole record. The truth (truth=both, the "
      "default) is time-varying: the first system's impulse response from sample 1, the second's from switch+1 "
      "(bayesid simulate writes columns g@1, g@<switch+1>; study, fit and online score each update against the "
      "one in force, a final estimate against the second); truth=second or truth=first keeps one of them, "
      "time-invariant.");
  tv.add(param::integer("systems", "number of systems (records)").def(200).in(Range::closed(1, 1e7)));
  tv.add(param::integer("N", "record length").def(3000).in(Range::closed(10, 1e8)));
  tv.add(param::integer("switch", "the last sample of the first system").def(1000).in(Range::closed(1, 1e8)));
  tv.add(param::integer("order", "order of the first system").def(30).in(Range::closed(1, 200)));
  tv.add(param::real("radius", "every pole of the first system has modulus below radius").def(0.95).in(
      Range{0.0, 1.0, true, true}));
  tv.add(param::real("band", "rgs pass band [0, band] (units of the Nyquist frequency)").def(0.8).in(
      Range{0.0, 1.0, true, false}));
  tv.add(param::real("snr", "signal-to-noise ratio var(y0)/var(e)").def(1.0).in(Range::above(0.0)));
  tv.add(param::integer("truth_length", "length of the true impulse responses").def(100).in(Range::closed(1, 1e7)));
  tv.add(param::enumeration("truth", {"both", "second", "first"},
                            "the record's truth: both systems' impulse responses, each from the sample it is in "
                            "force (time-varying), or one of them")
             .def_spec("both"));
  tv.add(param::integer("seed", "seed of the bank; record i depends on (seed, i) only").def(1).in(Range::closed(0, 9.2e18)));
  registry.add<DatasetGenerator>(tv, [](const Config& c) -> std::unique_ptr<DatasetGenerator> {
    Options o;
    o.samples = c.integer("N");
    o.order = static_cast<int>(c.integer("order"));
    o.radius = c.real("radius");
    o.band = c.real("band");
    if (bayesid::bank::band_bins(o.samples, o.band) < 1) c.fail("band", "band keeps no frequency bin of the record");
    o.snr = c.real("snr");
    o.truth_length = c.integer("truth_length");
    o.seed = static_cast<std::uint64_t>(c.integer("seed"));
    const Eigen::Index switch_at = c.integer("switch");
    if (switch_at >= o.samples)
      c.fail("switch", fmt::format("switch={} must be below N={}", switch_at, o.samples));
    const double total = static_cast<double>(c.integer("systems")) * static_cast<double>(o.samples + 2 * o.truth_length);
    if (total > kMaxBankValues) c.fail("systems", "the bank would hold more than 1e9 samples: use fewer systems");
    return std::make_unique<SwitchGenerator>(o, static_cast<std::size_t>(c.integer("systems")), switch_at,
                                             c.string("truth") == "first"    ? TvTruth::first
                                             : c.string("truth") == "second" ? TvTruth::second
                                                                             : TvTruth::both,
                                             c.canonical());
  });
}

}  // namespace

BAYESID_PLUGIN("bank", "0.1.0", register_components)
