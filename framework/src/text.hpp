// Small text helpers shared by the framework's sources (not part of the SDK).
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace bayesid::text {

[[nodiscard]] std::vector<std::string> split(std::string_view text, char separator);
[[nodiscard]] std::string join(const std::vector<std::string>& items, std::string_view separator);
[[nodiscard]] std::string_view trim(std::string_view text);
/// Optimal-string-alignment (Damerau–Levenshtein) distance.
[[nodiscard]] std::size_t edit_distance(std::string_view a, std::string_view b);
/// Candidates close to `name`, best first (at most three, ties by name).
[[nodiscard]] std::vector<std::string> closest(std::string_view name, const std::vector<std::string>& candidates);
/// " (did you mean 'a'?)", " (did you mean 'a' or 'b'?)", or "" — for error messages.
[[nodiscard]] std::string did_you_mean(const std::vector<std::string>& suggestions);
/// "'a', 'b' and 'c'"
[[nodiscard]] std::string quoted_list(const std::vector<std::string>& items, std::string_view last = " and ");

}  // namespace bayesid::text
