// The binder: checks a parsed call against its component's schema (names, types,
// ranges, required parameters), fills in defaults and builds an immutable Config.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <set>

#include "bayesid/error.hpp"
#include "bayesid/registry.hpp"
#include "bayesid/spec.hpp"
#include "text.hpp"

namespace bayesid {

namespace {

std::string kinds_text(const std::vector<Kind>& kinds) {
  std::vector<std::string> names;
  for (Kind k : kinds) names.emplace_back(to_string(k));
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i) out += (i + 1 == names.size()) ? " or " : ", ";
    out += names[i];
  }
  return out;
}

const char* article(const std::string& word) {
  return (!word.empty() && std::string_view("aeiou").find(word[0]) != std::string_view::npos) ? "an" : "a";
}

// Defaults may name components whose defaults name components...; a schema whose
// default names itself would recurse forever, so the chain is cut at this depth.
constexpr int max_default_depth = 32;

// Thrown when that depth is reached; passed through the enclosing defaults unwrapped.
class DefaultCycle : public SpecError {
 public:
  using SpecError::SpecError;
};

class Binder {
 public:
  /// Binds user text (`anchor` empty) or a schema's default text. For a default,
  /// `anchor` is where the component that owns the default sits in the user's
  /// spec: components bound from the default text take it as their `where`, so a
  /// factory's Config::fail still points into the user's spec.
  Binder(Registry& registry, std::shared_ptr<const std::string> spec, std::optional<SourceRange> anchor = {},
         int default_depth = 0)
      : registry_(registry),
        spec_(std::move(spec)),
        from_default_(anchor.has_value()),
        anchor_(std::move(anchor)),
        default_depth_(default_depth) {}

  std::shared_ptr<const Config> call(const ast::Call& call, const std::vector<Kind>& kinds) {
    const Registry::Entry* entry = nullptr;
    for (Kind k : kinds)
      if ((entry = registry_.find(k, call.name))) break;
    if (!entry) unknown_component(call, kinds);

    auto config = std::make_shared<Config>();
    config->schema = &entry->schema;
    config->registry = &registry_;
    config->where = anchor_ ? *anchor_ : range(call.position, call.name.size());
    const Schema& schema = entry->schema;

    // Match arguments to parameters: positional ones first, in schema order.
    std::vector<const ast::Arg*> given(schema.params.size(), nullptr);
    bool seen_named = false;
    std::size_t positional = 0;
    for (const auto& arg : call.args) {
      if (!arg.name) {
        if (seen_named) fail("a positional argument cannot follow a named one", arg.value.position, arg.value.length);
        if (positional >= schema.params.size())
          fail(fmt::format("'{}' takes {} argument{}, got more", schema.name, schema.params.size(),
                           schema.params.size() == 1 ? "" : "s"),
               arg.value.position, arg.value.length);
        given[positional++] = &arg;
        continue;
      }
      seen_named = true;
      std::size_t index = schema.params.size();
      for (std::size_t i = 0; i < schema.params.size(); ++i)
        if (schema.params[i].name == *arg.name) index = i;
      if (index == schema.params.size()) {
        if (schema.open_reals) {
          config->extras.emplace_back(*arg.name, extra(schema, arg, *config));
          continue;
        }
        unknown_parameter(schema, arg);
      }
      if (given[index]) fail(fmt::format("parameter '{}' is given twice", *arg.name), arg.name_position, arg.name->size());
      given[index] = &arg;
    }

    for (std::size_t i = 0; i < schema.params.size(); ++i) {
      const ParamSpec& p = schema.params[i];
      if (given[i]) {
        config->params.emplace_back(p.name, value(p, given[i]->value, schema));
      } else if (p.default_text) {
        config->params.emplace_back(p.name, default_value(p, schema, config->where));
      } else if (!p.optional) {
        fail(fmt::format("'{}' needs parameter '{}' ({}{}): {}", schema.name, p.name, p.type_name(),
                         p.range.unbounded() ? "" : " in " + p.range.str(), p.doc),
             call.position, call.length);
      }
    }
    return config;
  }

 private:
  [[noreturn]] void fail(const std::string& message, std::size_t position, std::size_t length) const {
    throw SpecError(message, *spec_, position, length);
  }

  SourceRange range(std::size_t position, std::size_t length) const {
    return SourceRange{spec_, position, length, from_default_};
  }

  [[noreturn]] void unknown_component(const ast::Call& call, const std::vector<Kind>& kinds) const {
    // Known, but of another kind?
    for (Kind k : all_kinds) {
      if (std::find(kinds.begin(), kinds.end(), k) != kinds.end()) continue;
      if (registry_.find(k, call.name))
        fail(fmt::format("'{}' is {} {}, but {} {} is expected here", call.name, article(std::string(to_string(k))),
                         to_string(k), article(kinds_text(kinds)), kinds_text(kinds)),
             call.position, call.name.size());
    }
    const auto suggestions = registry_.suggest(call.name, kinds);
    std::string hint = text::did_you_mean(suggestions);
    if (hint.empty()) {
      std::vector<std::string> known;
      for (Kind k : kinds)
        for (auto& n : registry_.names(k)) known.push_back(std::move(n));
      hint = known.empty() ? " (none is registered: is the plugin folder on BAYESID_PLUGIN_PATH?)"
                           : fmt::format(" (known: {}; see 'bayesid plugins')", text::join(known, ", "));
    }
    fail(fmt::format("unknown {} '{}'{}", kinds_text(kinds), call.name, hint), call.position, call.name.size());
  }

  [[noreturn]] void unknown_parameter(const Schema& schema, const ast::Arg& arg) const {
    std::vector<std::string> names;
    for (const auto& p : schema.params) names.push_back(p.name);
    std::string hint = text::did_you_mean(text::closest(*arg.name, names));
    if (hint.empty())
      hint = names.empty() ? fmt::format(" ('{}' takes no parameters)", schema.name)
                           : fmt::format(" (its parameters: {})", text::join(names, ", "));
    fail(fmt::format("'{}' has no parameter '{}'{}", schema.name, *arg.name, hint), arg.name_position,
         arg.name->size());
  }

  Value extra(const Schema& schema, const ast::Arg& arg, const Config& config) {
    for (const auto& [name, v] : config.extras)
      if (name == *arg.name) fail(fmt::format("parameter '{}' is given twice", *arg.name), arg.name_position, arg.name->size());
    const auto* number = std::get_if<ast::Number>(&arg.value.data);
    if (!number)
      fail(fmt::format("'{}' expects a number for '{}'", schema.name, *arg.name), arg.value.position, arg.value.length);
    if (!std::isfinite(number->real)) fail("value must be finite", arg.value.position, arg.value.length);
    Value v;
    v.data = number->real;
    v.where = range(arg.value.position, arg.value.length);
    return v;
  }

  // `owner` is the Config::where of the component the parameter belongs to.
  Value default_value(const ParamSpec& p, const Schema& schema, const SourceRange& owner) {
    // Defaults are spec text, parsed and bound exactly like user text. An invalid
    // default is the plugin's bug, but the user sees it at the component that has it.
    const std::string& user_spec = owner.spec ? *owner.spec : *spec_;
    if (default_depth_ >= max_default_depth)
      throw DefaultCycle(fmt::format("defaults of '{}' nest deeper than {} levels (does a default name its own "
                                  "component?)",
                                  schema.name, max_default_depth),
                      user_spec, owner.position, owner.length);
    auto text = std::make_shared<const std::string>(*p.default_text);
    try {
      const ast::Value parsed = ast::parse_value(*text);
      Binder inner(registry_, text, owner, default_depth_ + 1);
      return inner.value(p, parsed, schema);
    } catch (const DefaultCycle&) {
      throw;
    } catch (const SpecError& e) {
      throw SpecError(fmt::format("default '{}' of parameter '{}' of '{}' is invalid: {}", *p.default_text, p.name,
                                  schema.name, e.message()),
                      user_spec, owner.position, owner.length);
    }
  }

  Value value(const ParamSpec& p, const ast::Value& v, const Schema& schema) {
    Value out;
    out.where = range(v.position, v.length);
    switch (p.type) {
      case Type::integer: {
        const auto* n = std::get_if<ast::Number>(&v.data);
        if (!n || !n->integral) wrong_type(p, schema, v, "an integer");
        check_range(p, static_cast<double>(n->integer), n->text, v, schema);
        out.data = n->integer;
        return out;
      }
      case Type::real: {
        const auto* n = std::get_if<ast::Number>(&v.data);
        if (!n) wrong_type(p, schema, v, "a number");
        if (!std::isfinite(n->real)) fail("value must be finite", v.position, v.length);
        check_range(p, n->real, n->text, v, schema);
        out.data = n->real;
        return out;
      }
      case Type::boolean: {
        const auto* b = std::get_if<bool>(&v.data);
        if (!b) wrong_type(p, schema, v, "true or false");
        out.data = *b;
        return out;
      }
      case Type::string: {
        const auto* s = std::get_if<std::string>(&v.data);
        if (!s) wrong_type(p, schema, v, "a quoted string");
        out.data = *s;
        return out;
      }
      case Type::enumeration: {
        std::string word;
        if (const auto* c = std::get_if<std::shared_ptr<ast::Call>>(&v.data); c && !(*c)->has_parens)
          word = (*c)->name;
        else if (const auto* s = std::get_if<std::string>(&v.data))
          word = *s;
        else
          wrong_type(p, schema, v, fmt::format("one of {}", text::join(p.choices, ", ")));
        // A quoted word is shown quoted (escaped), so a "\n" in it cannot break the caret block.
        if (std::find(p.choices.begin(), p.choices.end(), word) == p.choices.end())
          fail(fmt::format("{} is not a valid value of '{}' (choose {}){}",
                           std::holds_alternative<std::string>(v.data) ? ast::quote(word) : "'" + word + "'", p.name,
                           text::quoted_list(p.choices, " or "), text::did_you_mean(text::closest(word, p.choices))),
               v.position, v.length);
        out.data = Symbol{word};
        return out;
      }
      case Type::list: {
        const auto* items = std::get_if<std::vector<ast::Value>>(&v.data);
        if (!items) wrong_type(p, schema, v, "a list [...]");
        if (!p.range.contains(static_cast<double>(items->size())))
          fail(fmt::format("parameter '{}' of '{}' needs a list with a length in {}, got {} item{}", p.name,
                           schema.name, p.range.str(), items->size(), items->size() == 1 ? "" : "s"),
               v.position, v.length);
        ParamSpec element = p;
        element.type = p.element;
        element.range = Range{};
        Value::List list;
        for (const auto& item : *items) list.push_back(value(element, item, schema));
        out.data = std::move(list);
        return out;
      }
      case Type::component: {
        const auto* c = std::get_if<std::shared_ptr<ast::Call>>(&v.data);
        if (!c) {
          const std::string kind(to_string(p.component_kind));
          const auto* s = std::get_if<std::string>(&v.data);
          wrong_type(p, schema, v, fmt::format("{} {}", article(kind), kind),
                     s && valid_name(*s) ? fmt::format(" (name it without quotes: {}={})", p.name, *s) : "");
        }
        out.data = Value::Component(call(**c, {p.component_kind}));
        return out;
      }
    }
    fail("internal: unknown parameter type", v.position, v.length);
  }

  [[noreturn]] void wrong_type(const ParamSpec& p, const Schema& schema, const ast::Value& v,
                              const std::string& wanted, const std::string& hint = {}) const {
    fail(fmt::format("parameter '{}' of '{}' must be {}, got {}{}", p.name, schema.name, wanted, describe(v), hint),
         v.position, v.length);
  }

  void check_range(const ParamSpec& p, double x, const std::string& text, const ast::Value& v,
                   const Schema& schema) const {
    if (!p.range.contains(x))
      fail(fmt::format("parameter '{}' of '{}' must be in {}, got {}", p.name, schema.name, p.range.str(), text),
           v.position, v.length);
  }

  static std::string describe(const ast::Value& v) {
    if (const auto* n = std::get_if<ast::Number>(&v.data)) return n->text;
    if (const auto* s = std::get_if<std::string>(&v.data)) return "the string " + ast::quote(*s);
    if (const auto* b = std::get_if<bool>(&v.data)) return *b ? "true" : "false";
    if (std::holds_alternative<std::vector<ast::Value>>(v.data)) return "a list";
    if (const auto* c = std::get_if<std::shared_ptr<ast::Call>>(&v.data)) return fmt::format("'{}'", (*c)->name);
    return "?";
  }

  Registry& registry_;
  std::shared_ptr<const std::string> spec_;
  bool from_default_;
  std::optional<SourceRange> anchor_;
  int default_depth_;
};

}  // namespace

std::shared_ptr<const Config> Registry::bind(const ast::Call& call, const std::vector<Kind>& kinds,
                                             const std::shared_ptr<const std::string>& spec) {
  return Binder(*this, spec).call(call, kinds);
}

std::shared_ptr<const Config> Registry::bind_text(std::string_view text, Kind kind) {
  auto spec = std::make_shared<const std::string>(text);
  const ast::Call call = ast::parse_call(*spec);
  return bind(call, {kind}, spec);
}

}  // namespace bayesid
