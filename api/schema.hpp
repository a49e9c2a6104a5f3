#pragma once
// A small declarative schema for method parameters and results. It validates a JSON value
// (naming the offending path: "params.rate_hz: expected a number, got a string"), fills
// defaults, maps positional parameters onto named ones, and renders itself as JSON Schema
// for the OpenRPC document, so the docs and the checks come from one description.
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/util/error.hpp"

namespace shimmercal::api {

struct Field;

class Schema {
 public:
  enum class Type { Any, Null, Boolean, Integer, Number, String, Array, Object };

  static Schema any();
  static Schema null();
  static Schema boolean();
  static Schema integer();
  static Schema number();
  static Schema string();
  static Schema array(Schema items);
  static Schema object(std::vector<Field> fields);
  // An object with free keys whose values all follow `values` (a map).
  static Schema map(Schema values);

  // Chainable refinements; each applies to the types where it makes sense.
  Schema& describe(std::string text);
  Schema& minimum(double v);            // numbers: v <= x
  Schema& maximum(double v);            // numbers: x <= v
  Schema& exclusive_minimum(double v);  // numbers: v < x
  Schema& one_of(std::vector<std::string> values);  // strings: an enumeration
  Schema& min_length(std::size_t n);    // strings
  Schema& max_length(std::size_t n);    // strings
  Schema& max_items(std::size_t n);     // arrays
  // Objects: fields beyond the declared ones are kept (for documents that only fix some
  // fields, such as event payloads); by default they are refused.
  Schema& allow_other_fields();
  // null is accepted besides the type (JSON Schema "type": [T, "null"]): a result field that
  // is null when there is nothing to say, such as a drift without a previous calibration.
  Schema& nullable();

  Type type() const { return type_; }
  const std::string& description() const { return description_; }
  const std::vector<Field>& fields() const { return fields_; }  // in declaration order
  const Schema* items() const { return items_.get(); }          // array items or map values

  // Checks `value` and returns it normalised (defaults filled in, integral numbers given to
  // integer fields as integers), or an Error with code invalidParams whose message starts
  // with the path ("params.kind: expected one of ..."). The error's hint is empty; the
  // offending path is also returned through `bad_path` when given.
  Result<nlohmann::json> validate(const nlohmann::json& value, const std::string& path,
                                  std::string* bad_path = nullptr) const;

  // JSON Schema (draft 7 subset) for documents.
  nlohmann::json to_json_schema() const;
  // The inverse of to_json_schema for the subset it writes, so a value can be checked against
  // a published document (/openrpc.json) with this same validator. Fields come in the
  // document's key order, not the declaration order.
  static Result<Schema> from_json_schema(const nlohmann::json& schema);

 private:
  // Out of line: an inline constructor needs Field complete (clang checks it here).
  explicit Schema(Type t);

  Type type_;
  std::string description_;
  std::optional<double> minimum_, maximum_, exclusive_minimum_;
  std::vector<std::string> enum_;
  std::optional<std::size_t> min_length_, max_length_, max_items_;
  std::shared_ptr<const Schema> items_;  // array items or map values
  std::vector<Field> fields_;
  bool is_map_ = false;
  bool open_ = false;
  bool nullable_ = false;
};

struct Field {
  std::string name;
  Schema schema;
  bool required = false;
  std::optional<nlohmann::json> default_value;  // filled in when the field is absent
};

inline Field required_field(std::string name, Schema s) { return Field{std::move(name), std::move(s), true, {}}; }
inline Field optional_field(std::string name, Schema s, std::optional<nlohmann::json> default_value = {}) {
  return Field{std::move(name), std::move(s), false, std::move(default_value)};
}

// A readable name of a JSON value's type for messages ("a string", "an array").
std::string json_type_phrase(const nlohmann::json& v);

}  // namespace shimmercal::api
