// The measured-robot-data components (plugins/robotdata): SARCOS and UR10 .mat files through
// libmatio, the Panda's text files, against the shapes the data README states; and their bad
// input (files written here with libmatio) as one-line data errors naming file, variable, row.
// The real files live in ../shared/data/robots: a test that needs one FAILS when it is missing.
#include <matio.h>

#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "support.hpp"

namespace fs = std::filesystem;

namespace {

fs::path robots(const std::string& name) {
  const auto p = bayesid::test::shared_data("robots/" + name);
  if (!p) FAIL("the measured robot data is missing: " << BAYESID_SHARED_DATA_DIR << "/robots/" << name);
  return *p;
}

bayesid::GeneratedData generate(const std::string& spec) {
  auto& registry = bayesid::Registry::instance();
  const auto config = registry.bind_text(spec, bayesid::Kind::dataset);
  return registry.create<bayesid::DatasetGenerator>(*config)->generate(0);
}

// A .mat file with the given double matrices (column-major) and one char variable.
void write_mat(const fs::path& file, const std::vector<std::pair<std::string, Eigen::MatrixXd>>& vars) {
  mat_t* mat = Mat_CreateVer(file.c_str(), nullptr, MAT_FT_MAT5);
  REQUIRE(mat);
  for (const auto& [name, m] : vars) {
    size_t dims[2] = {static_cast<size_t>(m.rows()), static_cast<size_t>(m.cols())};
    Eigen::MatrixXd copy = m;
    matvar_t* v = Mat_VarCreate(name.c_str(), MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims, copy.data(), 0);
    REQUIRE(v);
    REQUIRE(Mat_VarWrite(mat, v, MAT_COMPRESSION_NONE) == 0);
    Mat_VarFree(v);
  }
  char text[] = "hello";
  size_t dims[2] = {1, 5};
  matvar_t* v = Mat_VarCreate("label", MAT_C_CHAR, MAT_T_UINT8, 2, dims, text, 0);
  REQUIRE(Mat_VarWrite(mat, v, MAT_COMPRESSION_NONE) == 0);
  Mat_VarFree(v);
  Mat_Close(mat);
}

}  // namespace

TEST_CASE("robotdata: SARCOS train and test parts have the README's shapes") {
  const auto file = robots("sarcos_ias.mat").string();
  const auto train = generate("mat(file='" + file + "', inputs='X_train', outputs='Y_train')");
  CHECK(train.data.samples() == 13922);
  CHECK(train.data.inputs() == 21);
  CHECK(train.data.outputs() == 7);
  const auto test = generate("mat(file='" + file + "', inputs='X_test', outputs='Y_test')");
  CHECK(test.data.samples() == 5569);
  // a column range is the same numbers as the whole variable's columns
  const auto q = generate("mat(file='" + file + "', inputs='X_train[1:7]', outputs='Y_train[7:7]')");
  CHECK(q.data.u == train.data.u.leftCols(7));
  CHECK(q.data.y == train.data.y.rightCols(1));
  // torques are not constant and positions vary: real signals
  CHECK((train.data.y.colwise().maxCoeff() - train.data.y.colwise().minCoeff()).minCoeff() > 1.0);
}

TEST_CASE("robotdata: the UR10 pick-and-place variable splits into [q, q̇, q̈] and τ") {
  const auto file = robots("ur10_picknplace.mat").string();
  const auto g = generate("mat(file='" + file + "', inputs='urPicknPlace[1:18]', outputs='urPicknPlace[19:24]')");
  CHECK(g.data.samples() == 12349);
  CHECK(g.data.inputs() == 18);
  CHECK(g.data.outputs() == 6);
  CHECK(generate("mat(file='" + file + "', inputs='urPicknPlaceHyper[1:18]', outputs='urPicknPlaceHyper[19:24]')")
            .data.samples() == 2000);
}

TEST_CASE("robotdata: the Panda files give q, q̇, q̈ → τ at about 1 kHz, q̈ consistent with q̇") {
  const auto folder = robots("panda").string();
  const auto g = generate("panda(folder='" + folder + "')");
  CHECK(g.data.samples() == 20544);
  CHECK(g.data.inputs() == 21);
  CHECK(g.data.outputs() == 7);
  CHECK(g.data.ts == doctest::Approx(1e-3).epsilon(0.1));
  // q̇ integrates q: the measured velocity agrees with the position's central difference over
  // ±20 samples (the positions are rounded to 1e-4 rad: a shorter baseline is mostly rounding)
  const Eigen::Index n = g.data.samples(), h = 20;
  const Eigen::VectorXd dq_fd = (g.data.u.col(0).segment(2 * h, n - 2 * h) - g.data.u.col(0).head(n - 2 * h)) / (2.0 * h * g.data.ts);
  const Eigen::VectorXd dq = g.data.u.col(7).segment(h, n - 2 * h);
  CHECK((dq_fd - dq).norm() / dq.norm() < 0.1);
  // q̈ (derived) integrates to q̇: its running sum follows the measured velocity
  const Eigen::VectorXd ddq = g.data.u.col(14);
  double v = g.data.u(100, 7), worst = 0.0;
  for (Eigen::Index i = 101; i < 5000; ++i) {
    v += ddq(i) * g.data.ts;
    worst = std::max(worst, std::abs(v - g.data.u(i, 7)));
  }
  CHECK(worst < 0.05 + 0.1 * g.data.u.col(7).head(5000).cwiseAbs().maxCoeff());
}

TEST_CASE("robotdata: bad .mat input is a data error naming the file, the variable and the row") {
  const fs::path dir = bayesid::test::temp_dir("robotdata_bad");
  Eigen::MatrixXd x = Eigen::MatrixXd::Random(5, 3), y = Eigen::MatrixXd::Random(5, 1), z = Eigen::MatrixXd::Random(4, 1);
  Eigen::MatrixXd bad = x;
  bad(3, 1) = std::nan("");
  const auto file = (dir / "d.mat").string();
  write_mat(file, {{"X", x}, {"Y", y}, {"Z", z}, {"B", bad}});
  const auto spec = [&](const std::string& in, const std::string& out) {
    return "mat(file='" + file + "', inputs='" + in + "', outputs='" + out + "')";
  };
  CHECK(generate(spec("X", "Y")).data.u == x);
  const auto data_error = [&](const std::string& s, const std::string& needle, std::size_t row = 0) {
    CAPTURE(s);
    try {
      (void)generate(s);
      FAIL("accepted");
    } catch (const bayesid::DataError& e) {
      CHECK(e.file() == file);
      CHECK(std::string(e.what()).find(needle) != std::string::npos);
      CHECK(e.row() == row);
    }
  };
  data_error(spec("W", "Y"), "no variable 'W' can be read (the file has: X, Y, Z, B, label;");
  data_error(spec("label", "Y"), "variable 'label' is not a real double matrix");
  data_error(spec("X[2:4]", "Y"), "asks for columns 2..4, variable 'X' is 5×3");
  data_error(spec("X", "Z"), "inputs 'X' have 5 rows, outputs 'Z' 4");
  data_error(spec("B", "Y"), "variable 'B' has a non-finite value (nan) in row 4, column 2", 4);
  bayesid::test::write_file(dir / "text.mat", "not a mat file");
  try {
    (void)generate("mat(file='" + (dir / "text.mat").string() + "', inputs='X', outputs='Y')");
    FAIL("accepted");
  } catch (const bayesid::DataError& e) {
    CHECK(std::string(e.what()).find("not a MATLAB .mat file") != std::string::npos);
  }
  CHECK_THROWS_AS((void)generate(spec("X[0:2]", "Y")), bayesid::UsageError);
  CHECK_THROWS_AS((void)generate(spec("X[2", "Y")), bayesid::UsageError);

  // A header that declares more values than the file stores, or a size no double matrix has:
  // a data error — not rows of uninitialised memory (matio allocates what the header says).
  const auto element = [](std::uint32_t type, const std::string& body) {
    std::string out(8, '\0');
    const auto size = static_cast<std::uint32_t>(body.size());
    std::memcpy(out.data(), &type, 4);
    std::memcpy(out.data() + 4, &size, 4);
    out += body;
    out.append((8 - body.size() % 8) % 8, '\0');
    return out;
  };
  const auto pack = [](auto... v) {
    std::string out;
    ((out.append(reinterpret_cast<const char*>(&v), sizeof(v))), ...);
    return out;
  };
  const auto variable = [&](const std::string& name, const Eigen::MatrixXd& m, std::int32_t rows, std::int32_t cols) {
    const std::string values(reinterpret_cast<const char*>(m.data()), static_cast<std::size_t>(m.size()) * 8);
    return element(14, element(6, pack(std::uint32_t{6}, std::uint32_t{0})) + element(5, pack(rows, cols)) +
                           element(1, name) + element(9, values));
  };
  std::string header = "MATLAB 5.0 MAT-file";
  header.resize(124, ' ');
  header += pack(std::uint16_t{0x100}) + "IM";
  const Eigen::MatrixXd small = Eigen::MatrixXd::Random(20, 3);
  const auto declared = [&](const char* name, std::int32_t rows, const std::string& needle) {
    const fs::path f = dir / name;
    bayesid::test::write_file(f, header + variable("X", small, rows, 3) + variable("Y", small.leftCols(1), rows, 1));
    CAPTURE(name);
    try {
      (void)generate("mat(file='" + f.string() + "', inputs='X', outputs='Y')");
      FAIL("accepted");
    } catch (const bayesid::DataError& e) {
      CHECK_MESSAGE(std::string(e.what()).find(needle) != std::string::npos, e.what());
    }
  };
  const fs::path honest = dir / "honest.mat";
  bayesid::test::write_file(honest, header + variable("X", small, 20, 3) + variable("Y", small.leftCols(1), 20, 1));
  CHECK(generate("mat(file='" + honest.string() + "', inputs='X', outputs='Y')").data.u == small);
  declared("more.mat", 2000, "declares 2000×3 values, more than the file holds");
  declared("negative.mat", -20, "beyond what bayesid reads");
}

TEST_CASE("robotdata: bad Panda files name the file and the line") {
  const fs::path dir = bayesid::test::temp_dir("robotdata_panda");
  std::string seven, one;
  for (int s = 0; s < 4; ++s) {
    for (int j = 0; j < 7; ++j) seven += std::to_string(0.1 * (s + j)) + "\n";
    one += std::to_string(0.001 * s) + "\n";
  }
  for (const char* f : {"positions.txt", "velocity.txt", "torques.txt"}) bayesid::test::write_file(dir / f, seven);
  bayesid::test::write_file(dir / "time.txt", one);
  const std::string spec = "panda(folder='" + dir.string() + "', window=3)";
  CHECK(generate(spec).data.samples() == 4);
  bayesid::test::write_file(dir / "torques.txt", seven + "1\n");
  CHECK_THROWS_WITH_AS((void)generate(spec), doctest::Contains("29 numbers, not a whole number of 7-value samples"),
                       bayesid::DataError);
  bayesid::test::write_file(dir / "torques.txt", seven.substr(0, 10) + "x\n" + seven.substr(10));
  try {
    (void)generate(spec);
    FAIL("accepted");
  } catch (const bayesid::DataError& e) {
    CHECK(e.file() == (dir / "torques.txt").string());
    CHECK(e.row() == 2);  // "0x": the second line
  }
}
