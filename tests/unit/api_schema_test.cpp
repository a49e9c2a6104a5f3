// The declarative schema: every violation names the field path, defaults fill in,
// integral numbers count as integers, and the JSON Schema rendering matches.
#include <gtest/gtest.h>

#include "api/schema.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;

Schema device_config() {
  return Schema::object({
      required_field("device", Schema::string().min_length(1)),
      optional_field("rate_hz", Schema::number().exclusive_minimum(0).maximum(1024)),
      optional_field("kind", Schema::string().one_of({"raw", "calibrated"}), "raw"),
      optional_field("count", Schema::integer().minimum(1)),
      optional_field("accel", Schema::object({required_field("range", Schema::number())})),
      optional_field("sensors", Schema::array(Schema::string().one_of({"gyro", "mag"})).max_items(2)),
      optional_field("labels", Schema::map(Schema::string())),
  });
}

std::string violation(const json& params, std::string* path = nullptr) {
  auto r = device_config().validate(params, "params", path);
  EXPECT_FALSE(r.ok()) << params.dump();
  if (r.ok()) return "";
  EXPECT_EQ(r.error().code, "invalidParams");
  return r.error().message;
}

TEST(Schema, ErrorsNameTheFieldPath) {
  std::string path;
  EXPECT_EQ(violation({{"device", "d"}, {"rate_hz", "fast"}}, &path), "params.rate_hz: expected a number, got a string");
  EXPECT_EQ(path, "params.rate_hz");
  EXPECT_EQ(violation(json::object(), &path), "params.device: required field is missing");
  EXPECT_EQ(path, "params.device");
  EXPECT_EQ(violation({{"device", "d"}, {"rate", 5}}, &path),
            R"(params.rate: unknown field (accepted: "device", "rate_hz", "kind", "count", "accel", "sensors", "labels"))");
  EXPECT_EQ(path, "params.rate");
  EXPECT_EQ(violation({{"device", "d"}, {"kind", "cooked"}}), R"(params.kind: expected one of "raw", "calibrated")");
  EXPECT_EQ(violation({{"device", "d"}, {"rate_hz", 0}}), "params.rate_hz: must be greater than 0");
  EXPECT_EQ(violation({{"device", "d"}, {"rate_hz", 2048.5}}), "params.rate_hz: must be at most 1024");
  EXPECT_EQ(violation({{"device", "d"}, {"count", 0}}), "params.count: must be at least 1");
  EXPECT_EQ(violation({{"device", "d"}, {"count", 2.5}}), "params.count: expected an integer, got a number");
  EXPECT_EQ(violation({{"device", ""}}), "params.device: must not be empty");
  EXPECT_EQ(violation({{"device", "d"}, {"accel", {{"range", true}}}}, &path),
            "params.accel.range: expected a number, got a boolean");
  EXPECT_EQ(path, "params.accel.range");
  EXPECT_EQ(violation({{"device", "d"}, {"sensors", {"gyro", "acc"}}}, &path),
            R"(params.sensors[1]: expected one of "gyro", "mag")");
  EXPECT_EQ(path, "params.sensors[1]");
  EXPECT_EQ(violation({{"device", "d"}, {"sensors", {"gyro", "mag", "gyro"}}}), "params.sensors: must have at most 2 items");
  EXPECT_EQ(violation({{"device", "d"}, {"labels", {{"x", 1}}}}), "params.labels.x: expected a string, got an integer");
  EXPECT_EQ(violation(json::array()), "params: expected an object, got an array");
  EXPECT_EQ(violation({{"device", nullptr}}), "params.device: expected a string, got null");
}

TEST(Schema, NormalisesValidInput) {
  auto r = device_config().validate({{"device", "d"}, {"count", 5.0}, {"rate_hz", 51.2}}, "params");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->at("kind"), "raw");  // default filled in
  EXPECT_TRUE(r->at("count").is_number_integer());
  EXPECT_EQ(r->at("count"), 5);
  EXPECT_EQ(r->at("rate_hz"), 51.2);
  EXPECT_FALSE(r->contains("accel"));  // no default: stays absent
}

TEST(Schema, OpenObjectsKeepOtherFields) {
  Schema s = Schema::object({required_field("type", Schema::string())}).allow_other_fields();
  auto r = s.validate({{"type", "x"}, {"extra", 1}}, "result");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->at("extra"), 1);
  EXPECT_EQ(s.to_json_schema()["additionalProperties"], true);
}

TEST(Schema, JsonSchemaRendering) {
  const json s = device_config().to_json_schema();
  EXPECT_EQ(s["type"], "object");
  EXPECT_EQ(s["required"], json::array({"device"}));
  EXPECT_EQ(s["additionalProperties"], false);
  EXPECT_EQ(s["properties"]["rate_hz"]["exclusiveMinimum"], 0);
  EXPECT_EQ(s["properties"]["kind"]["enum"], json::array({"raw", "calibrated"}));
  EXPECT_EQ(s["properties"]["kind"]["default"], "raw");
  EXPECT_EQ(s["properties"]["sensors"]["items"]["type"], "string");
  EXPECT_EQ(s["properties"]["labels"]["additionalProperties"]["type"], "string");
}

TEST(Schema, NullableAcceptsNullAndSaysSo) {
  Schema s = Schema::object({required_field("drift", Schema::object({required_field("norm", Schema::number())}).nullable()),
                             required_field("flag", Schema::boolean().nullable())});
  EXPECT_TRUE(s.validate({{"drift", nullptr}, {"flag", nullptr}}, "result").ok());
  EXPECT_TRUE(s.validate({{"drift", {{"norm", 1.5}}}, {"flag", true}}, "result").ok());
  EXPECT_FALSE(s.validate({{"drift", 3}, {"flag", true}}, "result").ok());
  EXPECT_FALSE(Schema::boolean().validate(nullptr, "x").ok());  // only when asked for
  const json j = s.to_json_schema();
  EXPECT_EQ(j["properties"]["drift"]["type"], json::array({"object", "null"}));
  EXPECT_EQ(j["properties"]["flag"]["type"], json::array({"boolean", "null"}));
}

// A published document read back (what a client or the result schema test does) is the same
// schema: it renders the same JSON Schema and judges values the same way.
TEST(Schema, ReadBackFromJsonSchema) {
  const Schema s = Schema::object({
      required_field("config", device_config()),
      required_field("drift", Schema::object({required_field("norm", Schema::number())}).nullable()),
      optional_field("event", Schema::object({required_field("type", Schema::string())}).allow_other_fields()),
      optional_field("anything", Schema::any().describe("free")),
      optional_field("rows", Schema::array(Schema::array(Schema::number()).max_items(3)).max_items(3)),
  });
  const json published = s.to_json_schema();
  auto back = Schema::from_json_schema(published);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->to_json_schema(), published);
  const json good = {{"config", {{"device", "d"}, {"labels", {{"a", "b"}}}}}, {"drift", nullptr},
                     {"event", {{"type", "x"}, {"extra", 1}}}, {"rows", {{1, 2, 3}}}};
  EXPECT_TRUE(back->validate(good, "result").ok());
  std::string path;
  json bad = good;
  bad["config"]["kind"] = "cooked";
  EXPECT_FALSE(back->validate(bad, "result", &path).ok());
  EXPECT_EQ(path, "result.config.kind");
  EXPECT_FALSE(Schema::from_json_schema({{"type", "tuple"}}).ok());
}

}  // namespace
}  // namespace shimmercal::api
