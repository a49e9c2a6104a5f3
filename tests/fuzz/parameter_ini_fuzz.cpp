// libFuzzer target for the parameter-file reader (core/formats/parameter_ini). The input is a
// file's text. Oracles: no crash or sanitizer report; a file the reader accepts, written back
// with write_parameter_file and read again, gives the same values (every field, numbers bit for
// bit); update_parameter_file with the input as its base succeeds and reads back to the same
// values too; the import check against the file's own device accepts every set.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "core/formats/parameter_ini.hpp"

namespace {

using namespace shimmercal;
using formats::ParameterFile;

bool same(double a, double b) {
  return (a == b && std::signbit(a) == std::signbit(b)) || (std::isnan(a) && std::isnan(b));
}

template <class M>
bool same_matrix(const M& a, const M& b) {
  for (int i = 0; i < a.size(); ++i)
    if (!same(a.data()[i], b.data()[i])) return false;
  return true;
}

// The first field that differs, or nullptr.
const char* difference(const ParameterFile& a, const ParameterFile& b) {
  const auto &da = a.device, &db = b.device;
  if (da.name != db.name || da.address != db.address || da.uri != db.uri || da.firmware != db.firmware)
    return "a [device] text field";
  if (da.hardware != db.hardware) return "hardware";
  if (da.chips.ln_accel != db.chips.ln_accel || da.chips.wr_accel != db.chips.wr_accel ||
      da.chips.gyro != db.chips.gyro || da.chips.mag != db.chips.mag)
    return "a chip";
  if (a.sets.size() != b.sets.size()) return "the number of sections";
  for (std::size_t i = 0; i < a.sets.size(); ++i) {
    const auto &sa = a.sets[i], &sb = b.sets[i];
    if (sa.sensor != sb.sensor || !same(sa.full_scale, sb.full_scale) || sa.range_code != sb.range_code)
      return "a section's sensor or range";
    if (!same_matrix(sa.parameters.offset, sb.parameters.offset)) return "an offset";
    if (!same_matrix(sa.parameters.sensitivity, sb.parameters.sensitivity)) return "a sensitivity";
    if (!same_matrix(sa.parameters.alignment, sb.parameters.alignment)) return "an alignment";
    if (sa.output_unit != sb.output_unit) return "an output_unit";
    const auto &pa = sa.provenance, &pb = sb.provenance;
    if (pa.solved_at != pb.solved_at || pa.method != pb.method || pa.history_id != pb.history_id)
      return "a provenance field";
    if (pa.quality.size() != pb.quality.size()) return "the number of quality figures";
    for (std::size_t q = 0; q < pa.quality.size(); ++q)
      if (pa.quality[q].name != pb.quality[q].name || !same(pa.quality[q].value, pb.quality[q].value) ||
          pa.quality[q].unit != pb.quality[q].unit)
        return "a quality figure";
  }
  return nullptr;
}

[[noreturn]] void fail(const char* what, const char* field, const std::string& text) {
  std::fprintf(stderr, "parameter_ini_fuzz: %s (%s)\n--- text ---\n%s\n", what, field ? field : "", text.c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto read = formats::read_parameter_file(text);
  if (!read) {
    if (read.error().code != formats::kInvalidParameterFile) fail("an error of another code", "", read.error().code);
    return 0;
  }
  const ParameterFile& file = read->file;

  const std::string written = formats::write_parameter_file(file);
  const auto again = formats::read_parameter_file(written);
  if (!again) fail("the writer's text is refused", again.error().message.c_str(), written);
  if (const char* field = difference(file, again->file)) fail("written and read again, a value changed", field, written);

  const auto updated = formats::update_parameter_file(text, file);
  if (!updated) fail("update_parameter_file refuses the text the reader accepted", updated.error().message.c_str(), "");
  const auto reread = formats::read_parameter_file(*updated);
  if (!reread) fail("the updated text is refused", reread.error().message.c_str(), *updated);
  if (const char* field = difference(file, reread->file)) fail("updated and read again, a value changed", field, *updated);

  const auto import = formats::check_parameter_file(file, formats::ParameterTarget{file.device.hardware, file.device.chips});
  if (!import) fail("the file does not fit its own device", import.error().message.c_str(), written);
  if (import->sets.size() != file.sets.size()) fail("the import check dropped a set", "", written);
  return 0;
}
