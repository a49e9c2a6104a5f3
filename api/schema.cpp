#include "api/schema.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

namespace shimmercal::api {

Schema::Schema(Type t) : type_(t) {}

namespace {

std::string type_phrase(Schema::Type t) {
  switch (t) {
    case Schema::Type::Any: return "any value";
    case Schema::Type::Null: return "null";
    case Schema::Type::Boolean: return "a boolean";
    case Schema::Type::Integer: return "an integer";
    case Schema::Type::Number: return "a number";
    case Schema::Type::String: return "a string";
    case Schema::Type::Array: return "an array";
    case Schema::Type::Object: return "an object";
  }
  return "a value";
}

// Numbers in messages: no trailing zeros ("at most 1024", "at least 0.5").
std::string number_text(double v) { return fmt::format("{}", v); }

Error violation(const std::string& path, std::string what, std::string* bad_path) {
  if (bad_path) *bad_path = path;
  return make_error("invalidParams", fmt::format("{}: {}", path, what));
}

std::string quoted_list(const std::vector<std::string>& values) {
  std::string out;
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (i) out += ", ";
    out += '"' + values[i] + '"';
  }
  return out;
}

}  // namespace

std::string json_type_phrase(const nlohmann::json& v) {
  switch (v.type()) {
    case nlohmann::json::value_t::null: return "null";
    case nlohmann::json::value_t::boolean: return "a boolean";
    case nlohmann::json::value_t::string: return "a string";
    case nlohmann::json::value_t::array: return "an array";
    case nlohmann::json::value_t::object: return "an object";
    case nlohmann::json::value_t::number_integer:
    case nlohmann::json::value_t::number_unsigned: return "an integer";
    case nlohmann::json::value_t::number_float: return "a number";
    default: return "an unsupported value";
  }
}

Schema Schema::any() { return Schema(Type::Any); }
Schema Schema::null() { return Schema(Type::Null); }
Schema Schema::boolean() { return Schema(Type::Boolean); }
Schema Schema::integer() { return Schema(Type::Integer); }
Schema Schema::number() { return Schema(Type::Number); }
Schema Schema::string() { return Schema(Type::String); }
Schema Schema::array(Schema items) {
  Schema s(Type::Array);
  s.items_ = std::make_shared<const Schema>(std::move(items));
  return s;
}
Schema Schema::object(std::vector<Field> fields) {
  Schema s(Type::Object);
  s.fields_ = std::move(fields);
  return s;
}
Schema Schema::map(Schema values) {
  Schema s(Type::Object);
  s.is_map_ = true;
  s.items_ = std::make_shared<const Schema>(std::move(values));
  return s;
}

Schema& Schema::describe(std::string text) { description_ = std::move(text); return *this; }
Schema& Schema::minimum(double v) { minimum_ = v; return *this; }
Schema& Schema::maximum(double v) { maximum_ = v; return *this; }
Schema& Schema::exclusive_minimum(double v) { exclusive_minimum_ = v; return *this; }
Schema& Schema::one_of(std::vector<std::string> values) { enum_ = std::move(values); return *this; }
Schema& Schema::min_length(std::size_t n) { min_length_ = n; return *this; }
Schema& Schema::max_length(std::size_t n) { max_length_ = n; return *this; }
Schema& Schema::max_items(std::size_t n) { max_items_ = n; return *this; }
Schema& Schema::allow_other_fields() { open_ = true; return *this; }
Schema& Schema::nullable() { nullable_ = true; return *this; }

Result<nlohmann::json> Schema::validate(const nlohmann::json& value, const std::string& path,
                                        std::string* bad_path) const {
  auto wrong_type = [&] {
    return violation(path, fmt::format("expected {}, got {}", type_phrase(type_), json_type_phrase(value)), bad_path);
  };
  if (nullable_ && value.is_null()) return value;
  switch (type_) {
    case Type::Any: return value;
    case Type::Null:
      if (!value.is_null()) return wrong_type();
      return value;
    case Type::Boolean:
      if (!value.is_boolean()) return wrong_type();
      return value;
    case Type::Integer:
    case Type::Number: {
      if (!value.is_number()) return wrong_type();
      const double x = value.get<double>();
      nlohmann::json out = value;
      if (type_ == Type::Integer) {
        if (value.is_number_float()) {
          // JSON has one number type; 5.0 is a fine integer, 5.5 is not.
          if (std::trunc(x) != x || std::fabs(x) > 9.0e15) return wrong_type();
          out = static_cast<int64_t>(x);
        }
      }
      if (minimum_ && x < *minimum_) return violation(path, "must be at least " + number_text(*minimum_), bad_path);
      if (exclusive_minimum_ && x <= *exclusive_minimum_) {
        return violation(path, "must be greater than " + number_text(*exclusive_minimum_), bad_path);
      }
      if (maximum_ && x > *maximum_) return violation(path, "must be at most " + number_text(*maximum_), bad_path);
      return out;
    }
    case Type::String: {
      if (!value.is_string()) return wrong_type();
      const auto& s = value.get_ref<const std::string&>();
      if (!enum_.empty() && std::find(enum_.begin(), enum_.end(), s) == enum_.end()) {
        return violation(path, "expected one of " + quoted_list(enum_), bad_path);
      }
      if (min_length_ && s.size() < *min_length_) {
        return violation(path,
                         *min_length_ == 1 ? std::string("must not be empty")
                                           : fmt::format("must be at least {} characters long", *min_length_),
                         bad_path);
      }
      if (max_length_ && s.size() > *max_length_) {
        return violation(path, fmt::format("must be at most {} characters long", *max_length_), bad_path);
      }
      return value;
    }
    case Type::Array: {
      if (!value.is_array()) return wrong_type();
      if (max_items_ && value.size() > *max_items_) {
        return violation(path, fmt::format("must have at most {} items", *max_items_), bad_path);
      }
      nlohmann::json out = nlohmann::json::array();
      for (std::size_t i = 0; i < value.size(); ++i) {
        auto item = items_->validate(value[i], fmt::format("{}[{}]", path, i), bad_path);
        if (!item) return item.error();
        out.push_back(std::move(*item));
      }
      return out;
    }
    case Type::Object: {
      if (!value.is_object()) return wrong_type();
      nlohmann::json out = nlohmann::json::object();
      if (is_map_) {
        for (const auto& [key, v] : value.items()) {
          auto item = items_->validate(v, path + "." + key, bad_path);
          if (!item) return item.error();
          out[key] = std::move(*item);
        }
        return out;
      }
      for (const auto& [key, v] : value.items()) {
        const bool known = std::any_of(fields_.begin(), fields_.end(), [&key = key](const Field& f) { return f.name == key; });
        if (!known && open_) {
          out[key] = v;
        } else if (!known) {
          std::vector<std::string> names;
          for (const auto& f : fields_) names.push_back(f.name);
          return violation(path + "." + key,
                           names.empty() ? std::string("unknown field (this takes no fields)")
                                         : "unknown field (accepted: " + quoted_list(names) + ")",
                           bad_path);
        }
      }
      for (const auto& f : fields_) {
        const auto it = value.find(f.name);
        if (it == value.end()) {
          if (f.required) return violation(path + "." + f.name, "required field is missing", bad_path);
          if (f.default_value) out[f.name] = *f.default_value;
          continue;
        }
        auto item = f.schema.validate(*it, path + "." + f.name, bad_path);
        if (!item) return item.error();
        out[f.name] = std::move(*item);
      }
      return out;
    }
  }
  return value;
}

nlohmann::json Schema::to_json_schema() const {
  nlohmann::json s = nlohmann::json::object();
  switch (type_) {
    case Type::Any: break;
    case Type::Null: s["type"] = "null"; break;
    case Type::Boolean: s["type"] = "boolean"; break;
    case Type::Integer: s["type"] = "integer"; break;
    case Type::Number: s["type"] = "number"; break;
    case Type::String: s["type"] = "string"; break;
    case Type::Array:
      s["type"] = "array";
      s["items"] = items_->to_json_schema();
      break;
    case Type::Object:
      s["type"] = "object";
      if (is_map_) {
        s["additionalProperties"] = items_->to_json_schema();
        break;
      }
      s["properties"] = nlohmann::json::object();
      {
        nlohmann::json required = nlohmann::json::array();
        for (const auto& f : fields_) {
          nlohmann::json p = f.schema.to_json_schema();
          if (f.default_value) p["default"] = *f.default_value;
          s["properties"][f.name] = std::move(p);
          if (f.required) required.push_back(f.name);
        }
        if (!required.empty()) s["required"] = std::move(required);
      }
      s["additionalProperties"] = open_;
      break;
  }
  if (nullable_ && s.contains("type")) s["type"] = nlohmann::json::array({s["type"], "null"});
  if (!description_.empty()) s["description"] = description_;
  if (minimum_) s["minimum"] = *minimum_;
  if (maximum_) s["maximum"] = *maximum_;
  if (exclusive_minimum_) s["exclusiveMinimum"] = *exclusive_minimum_;
  if (!enum_.empty()) s["enum"] = enum_;
  if (min_length_) s["minLength"] = *min_length_;
  if (max_length_) s["maxLength"] = *max_length_;
  if (max_items_) s["maxItems"] = *max_items_;
  return s;
}

Result<Schema> Schema::from_json_schema(const nlohmann::json& s) {
  const auto invalid = [](std::string what) { return make_error("invalidSchema", std::move(what)); };
  if (!s.is_object()) return invalid("a schema must be an object, not " + json_type_phrase(s));
  std::string type;
  bool nullable = false;
  if (const auto t = s.find("type"); t != s.end()) {
    if (t->is_array() && t->size() == 2 && (*t)[0].is_string() && (*t)[1] == "null") {
      type = (*t)[0].get<std::string>();
      nullable = true;
    } else if (t->is_string()) {
      type = t->get<std::string>();
    } else {
      return invalid("type must be a name or [name, \"null\"]");
    }
  }
  Schema out = any();
  if (type == "null") out = null();
  else if (type == "boolean") out = boolean();
  else if (type == "integer") out = integer();
  else if (type == "number") out = number();
  else if (type == "string") out = string();
  else if (type == "array") {
    auto items = from_json_schema(s.value("items", nlohmann::json::object()));
    if (!items) return items.error();
    out = array(std::move(*items));
  } else if (type == "object") {
    const auto extra = s.find("additionalProperties");
    if (!s.contains("properties") && extra != s.end() && extra->is_object()) {
      auto values = from_json_schema(*extra);
      if (!values) return values.error();
      out = map(std::move(*values));
    } else {
      const nlohmann::json required = s.value("required", nlohmann::json::array());
      std::vector<Field> fields;
      // A local: items() refers to its json, which a temporary would not outlive.
      const nlohmann::json properties = s.value("properties", nlohmann::json::object());
      for (const auto& [name, p] : properties.items()) {
        auto f = from_json_schema(p);
        if (!f) return f.error();
        const bool is_required = std::find(required.begin(), required.end(), name) != required.end();
        std::optional<nlohmann::json> default_value;
        if (p.contains("default")) default_value = p["default"];
        fields.push_back(Field{name, std::move(*f), is_required, std::move(default_value)});
      }
      out = object(std::move(fields));
      if (extra == s.end() || *extra == true) out.allow_other_fields();
    }
  } else if (!type.empty()) {
    return invalid("unknown type \"" + type + "\"");
  }
  if (nullable) out.nullable();
  if (const auto d = s.find("description"); d != s.end() && d->is_string()) out.describe(d->get<std::string>());
  if (s.contains("minimum")) out.minimum(s["minimum"].get<double>());
  if (s.contains("maximum")) out.maximum(s["maximum"].get<double>());
  if (s.contains("exclusiveMinimum")) out.exclusive_minimum(s["exclusiveMinimum"].get<double>());
  if (s.contains("enum")) out.one_of(s["enum"].get<std::vector<std::string>>());
  if (s.contains("minLength")) out.min_length(s["minLength"].get<std::size_t>());
  if (s.contains("maxLength")) out.max_length(s["maxLength"].get<std::size_t>());
  if (s.contains("maxItems")) out.max_items(s["maxItems"].get<std::size_t>());
  return out;
}

}  // namespace shimmercal::api
