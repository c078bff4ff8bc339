# A minimal program that embeds bayesid: it builds a pipeline from a spec string, fits a
# CSV record (columns u, y) and prints the result as JSON — the same JSON as `bayesid fit`
# for the same spec and data. docs/embedding.md walks through it; bayesid's test suite
# builds it against the installed SDK and compares its output with the CLI's.
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build && build/bayesid_host "fir(n=50, kernel=tc) | ml | eb" data.csv
cmake_minimum_required(VERSION 3.22)
project(bayesid_host LANGUAGES CXX)

# bayesid::bayesid carries the include paths, the C++20 requirement and the libraries.
find_package(bayesid 0.1 REQUIRED)

add_executable(bayesid_host host.cpp)
target_link_libraries(bayesid_host PRIVATE bayesid::bayesid)
