// Writes the seed corpus of jsonrpc_fuzz (tests/fuzz/corpus/jsonrpc/): one request per method
// of the daemon's real method table (rpc_world.hpp) with parameters made from its schema, and
// the envelope's other shapes (a notification, positional parameters, a string id, batches).
//   make_jsonrpc_corpus OUT_DIR   (scripts/fuzz --make-corpus)
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "api/jsonrpc.hpp"
#include "core/formats/parameter_ini.hpp"
#include "tests/fuzz/rpc_world.hpp"

namespace {

namespace fs = std::filesystem;
using namespace shimmercal;
using nlohmann::json;

fs::path out_dir;
int written_files = 0;

void write_seed(const std::string& name, const json& message) {
  fs::create_directories(out_dir);
  std::ofstream out(out_dir / name, std::ios::binary | std::ios::trunc);
  out << api::to_text(message);
  if (!out) throw std::runtime_error("cannot write " + (out_dir / name).string());
  ++written_files;
}

// A value for a JSON Schema (the subset api::Schema writes): the first of an enumeration, the
// minimum of a number, every field of an object.
json example_of(const json& schema, const std::string& name) {
  if (schema.contains("enum")) return schema["enum"].front();
  std::string type = schema.value("type", "");
  if (schema.contains("type") && schema["type"].is_array()) type = schema["type"].front();
  if (type == "object") {
    json o = json::object();
    const json properties = schema.value("properties", json::object());  // items() must not outlive it
    for (const auto& [field, sub] : properties.items()) o[field] = example_of(sub, field);
    return o;
  }
  if (type == "array") return json::array({example_of(schema.value("items", json::object()), name)});
  if (type == "integer") return schema.contains("minimum") ? schema["minimum"].get<int64_t>() : int64_t(1);
  if (type == "number") return schema.contains("minimum") ? schema["minimum"].get<double>() : 1.5;
  if (type == "boolean") return true;
  if (type == "null") return nullptr;
  if (type == "string") {
    if (name == "device") return "sim-1";
    if (name == "uri") return "tcp://127.0.0.1:5000";
    if (name == "text") return formats::write_parameter_file(formats::default_parameter_files().front().file);
    return name;
  }
  return nullptr;
}

void jsonrpc_seeds() {
  fuzz::RpcWorld world;
  int id = 0;
  std::vector<json> requests;
  for (const api::MethodSpec* m : world.table().methods()) {
    json request = {{"jsonrpc", "2.0"}, {"id", ++id}, {"method", m->name}};
    const json params = example_of(m->params.to_json_schema(), "params");
    if (!params.empty()) request["params"] = params;
    requests.push_back(request);
    write_seed(m->name, (request));
  }
  // The envelope's other shapes: a notification, positional parameters, a string id, a batch.
  write_seed("notification", (json{{"jsonrpc", "2.0"}, {"method", "server.status"}}));
  write_seed("positional-params",
             (json{{"jsonrpc", "2.0"}, {"id", "a"}, {"method", "devices.get"}, {"params", {"sim-1"}}}));
  write_seed("batch",
             (json::array({requests.front(), json{{"jsonrpc", "2.0"}, {"method", "devices.list"}},
                                       requests.back()})));
  // devices.add then calls on the device it registered, in one batch.
  json add = {{"jsonrpc", "2.0"}, {"id", 1}, {"method", "devices.add"}, {"params", {{"uri", "tcp://127.0.0.1:5000"}}}};
  json get = {{"jsonrpc", "2.0"}, {"id", 2}, {"method", "devices.list"}};
  write_seed("batch-add-list", (json::array({add, get})));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_jsonrpc_corpus OUT_DIR\n");
    return 2;
  }
  fuzz::silence_logs();
  out_dir = argv[1];
  try {
    jsonrpc_seeds();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_jsonrpc_corpus: %s\n", e.what());
    return 1;
  }
  std::printf("make_jsonrpc_corpus: %d seed files in %s\n", written_files, out_dir.c_str());
  return 0;
}
