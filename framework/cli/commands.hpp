// The bayesid command-line tool's commands.
#pragma once

#include <string>
#include <vector>

namespace bayesid::cli {

/// Run the CLI with argv[1..]; returns the process exit code. Errors are reported on
/// stderr as one line (plus the caret block for spec errors).
int run(const std::vector<std::string>& args);

}  // namespace bayesid::cli
