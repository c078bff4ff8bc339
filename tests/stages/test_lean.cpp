// A translation unit that includes only the host header: it must compile without the
// SDK's component interfaces and the JSON library (docs/embedding.md, "Compile time").
#include <bayesid/bayesid.hpp>

#ifdef INCLUDE_NLOHMANN_JSON_HPP_
#error "bayesid/bayesid.hpp includes nlohmann/json.hpp"
#endif
#ifdef EIGEN_CHOLESKY_MODULE_H
#error "bayesid/bayesid.hpp includes Eigen/Cholesky (the SDK's interfaces)"
#endif

namespace bayesid_lean {
// Used by test_host.cpp's last case: what a host can name with the lean header alone.
int lean_header_version() { return BAYESID_VERSION_NUMBER; }
}  // namespace bayesid_lean
