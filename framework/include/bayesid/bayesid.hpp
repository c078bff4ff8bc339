// bayesid — the header of a host program: everything needed to build a pipeline from a
// spec string, fit records in memory or in files, stream rows, and read typed results
// (docs/embedding.md). It includes Eigen/Core and nlohmann/json_fwd.hpp, not the SDK's
// component interfaces (bayesid/interfaces.hpp, for plugins) nor the JSON library itself:
// include <nlohmann/json.hpp> to use Result::to_json().
#pragma once

#include "bayesid/dataset.hpp"
#include "bayesid/error.hpp"
#include "bayesid/host.hpp"
#include "bayesid/pipeline.hpp"
#include "bayesid/result.hpp"
#include "bayesid/version.hpp"
