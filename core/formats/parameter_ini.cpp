#include "core/formats/parameter_ini.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fmt/format.h>
#include <limits>
#include <set>
#include <utility>

namespace shimmercal::formats {
namespace {

using calibration::CalibrationParameters;
using calibration::QualityFigure;
using calibration::Warning;
using sensors::Chip;
using sensors::ChipSet;
using sensors::Hardware;
using sensors::SensorKind;

constexpr std::string_view kBlanks = " \t";
constexpr std::string_view kPlusMinus = "\xC2\xB1";  // ± in UTF-8
constexpr std::string_view kQualityPrefix = "quality.";
constexpr std::string_view kChipSuffix = "_chip";
constexpr const char* kFileHint =
    "fix the named line (the format is described in docs/formats.md, \"Parameter files\"), or export the "
    "parameters again";

std::string_view trim(std::string_view s) {
  const auto b = s.find_first_not_of(kBlanks);
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(kBlanks);
  return s.substr(b, e - b + 1);
}

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           auto lower = [](char c) { return c >= 'A' && c <= 'Z' ? char(c - 'A' + 'a') : c; };
           return lower(x) == lower(y);
         });
}

std::vector<std::string_view> split_blanks(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (true) {
    i = s.find_first_not_of(kBlanks, i);
    if (i == std::string_view::npos) break;
    auto e = s.find_first_of(kBlanks, i);
    if (e == std::string_view::npos) e = s.size();
    out.push_back(s.substr(i, e - i));
    i = e;
  }
  return out;
}

// ---------------------------------------------------------------------------- lines

struct Line {
  enum class Kind { Blank, Comment, Section, Entry } kind = Kind::Blank;
  std::size_t number = 0;  // 1-based
  std::string_view raw;    // without the line end
  std::string_view name;   // section name (inside the brackets, trimmed) or key
  std::string_view value;  // entry value, trimmed
};

struct Lexed {
  std::vector<Line> lines;
  bool final_line_end = true;
};

Error file_error(std::size_t line, std::string what, std::string hint = kFileHint) {
  return make_error(kInvalidParameterFile, line ? fmt::format("line {}: {}", line, what) : std::move(what),
                    std::move(hint));
}

Result<Lexed> lex(std::string_view text) {
  Lexed out;
  if (text.starts_with("\xEF\xBB\xBF")) text.remove_prefix(3);  // UTF-8 byte order mark
  out.final_line_end = text.empty() || text.back() == '\n';
  std::size_t pos = 0, number = 0;
  while (pos < text.size()) {
    auto end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view raw = text.substr(pos, end - pos);
    pos = end + 1;
    if (raw.ends_with('\r')) raw.remove_suffix(1);
    Line line;
    line.number = ++number;
    line.raw = raw;
    const std::string_view t = trim(raw);
    if (t.empty()) {
      line.kind = Line::Kind::Blank;
    } else if (t.front() == '#' || t.front() == ';') {
      line.kind = Line::Kind::Comment;
    } else if (t.front() == '[') {
      if (t.back() != ']')
        return file_error(line.number, fmt::format("the section header \"{}\" is not closed with ']'", t),
                          "write the section name in brackets on a line of its own, e.g. [lnAccel ±2 g]; if the "
                          "file ends here it was cut short, export it again");
      line.kind = Line::Kind::Section;
      line.name = trim(t.substr(1, t.size() - 2));
      if (line.name.empty()) return file_error(line.number, "a section header with no name");
    } else if (const auto eq = t.find('='); eq != std::string_view::npos) {
      line.kind = Line::Kind::Entry;
      line.name = trim(t.substr(0, eq));
      line.value = trim(t.substr(eq + 1));
      if (line.name.empty()) return file_error(line.number, fmt::format("\"{}\" has no key before '='", t));
    } else {
      return file_error(line.number,
                        fmt::format("\"{}\" is neither a [section], a key = value line nor a comment", t));
    }
    out.lines.push_back(line);
  }
  return out;
}

// A section: its header line and its body, as indices into the lines.
struct Section {
  std::size_t header = 0;            // index of the header line
  std::size_t begin = 0, end = 0;    // body [begin, end)
};

struct Sections {
  std::size_t preamble_end = 0;  // lines [0, preamble_end) come before the first section
  std::vector<Section> sections;
};

Sections group(const std::vector<Line>& lines) {
  Sections out;
  out.preamble_end = lines.size();
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].kind != Line::Kind::Section) continue;
    if (out.sections.empty()) out.preamble_end = i;
    else out.sections.back().end = i;
    out.sections.push_back({i, i + 1, lines.size()});
  }
  return out;
}

// ---------------------------------------------------------------------------- names

std::string_view full_scale_unit(SensorKind s) {
  switch (s) {
    case SensorKind::LnAccel:
    case SensorKind::WrAccel: return "g";
    case SensorKind::Gyro: return "deg/s";
    case SensorKind::Mag: return "Ga";
  }
  return "";
}

std::string chip_key(SensorKind s) { return fmt::format("{}{}", sensors::sensor_api_name(s), kChipSuffix); }

std::string section_name(const ParameterSet& set) {
  return fmt::format("{} ±{:g} {}", sensors::sensor_api_name(set.sensor), set.full_scale, full_scale_unit(set.sensor));
}

struct SectionName {
  SensorKind sensor;
  std::string_view range;  // the rest of the name, trimmed ("±2 g"), may be empty
};

// "lnAccel ±2 g" -> lnAccel, "±2 g". nullopt when the first word is no sensor.
std::optional<SectionName> parse_section_name(std::string_view name) {
  const auto sp = name.find_first_of(kBlanks);
  const auto word = name.substr(0, sp);
  const auto sensor = sensors::parse_sensor_kind(word);
  if (!sensor) return std::nullopt;
  return SectionName{*sensor, sp == std::string_view::npos ? std::string_view{} : trim(name.substr(sp))};
}

struct RangeText {
  double full_scale = 0;
  std::string_view unit;  // may be empty
};

// "±2 g", "+-2 g", "2 g", "2", "±1.3 Ga".
std::optional<RangeText> parse_range_text(std::string_view r) {
  if (r.starts_with(kPlusMinus)) r.remove_prefix(kPlusMinus.size());
  else if (r.starts_with("+/-")) r.remove_prefix(3);
  else if (r.starts_with("+-")) r.remove_prefix(2);
  r = trim(r);
  RangeText out;
  const auto [p, ec] = std::from_chars(r.data(), r.data() + r.size(), out.full_scale);
  if (ec != std::errc() || !std::isfinite(out.full_scale)) return std::nullopt;
  out.unit = trim(r.substr(std::size_t(p - r.data())));
  return out;
}

// ---------------------------------------------------------------------------- numbers

// Where a value comes from, for messages: "line 12: [lnAccel ±2 g] sensitivity: ...".
struct Where {
  std::size_t line;
  std::string_view section;
  std::string_view key;
};

Error value_error(const Where& w, std::string what, std::string hint = kFileHint) {
  return file_error(w.line, fmt::format("[{}] {}: {}", w.section, w.key, what), std::move(hint));
}

Result<double> parse_number(std::string_view tok, const Where& w) {
  std::string_view t = tok;
  if (t.starts_with('+')) t.remove_prefix(1);
  if (t.find(',') != std::string_view::npos)
    return value_error(w, fmt::format("\"{}\" is not a number", tok),
                       "numbers use a decimal point (2.5, not 2,5) and are separated by spaces");
  double v = 0;
  const auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (ec == std::errc::result_out_of_range)
    return value_error(w, fmt::format("\"{}\" is out of the range of a double", tok));
  if (ec != std::errc() || p != t.data() + t.size() || t.empty())
    return value_error(w, fmt::format("\"{}\" is not a number", tok));
  if (!std::isfinite(v)) return value_error(w, fmt::format("\"{}\" is not a finite number", tok));
  return v;
}

Result<Vec3> parse_vec3(std::string_view value, const Where& w) {
  const auto toks = split_blanks(value);
  if (toks.size() != 3)
    return value_error(w, fmt::format("expected 3 numbers (x y z), found {}", toks.size()),
                       "write three numbers separated by spaces, e.g. 2047 2047 2047; if the file ends here it "
                       "was cut short, export it again");
  Vec3 v;
  for (int i = 0; i < 3; ++i) {
    auto x = parse_number(toks[std::size_t(i)], w);
    if (!x) return x.error();
    v[i] = *x;
  }
  return v;
}

Result<Mat3> parse_mat3(std::string_view value, const Where& w) {
  std::vector<std::string_view> rows;
  for (std::size_t b = 0;;) {
    const auto e = value.find(';', b);
    rows.push_back(value.substr(b, e == std::string_view::npos ? std::string_view::npos : e - b));
    if (e == std::string_view::npos) break;
    b = e + 1;
  }
  const char* hint =
      "write three rows of three numbers separated by ';', e.g. 1 0 0; 0 1 0; 0 0 1 (row i is sensor axis i in "
      "the case frame); if the file ends here it was cut short, export it again";
  if (rows.size() != 3) return value_error(w, fmt::format("expected 3 rows separated by ';', found {}", rows.size()), hint);
  Mat3 m;
  for (int r = 0; r < 3; ++r) {
    const auto toks = split_blanks(rows[std::size_t(r)]);
    if (toks.size() != 3)
      return value_error(w, fmt::format("row {} has {} numbers, expected 3", r + 1, toks.size()), hint);
    for (int c = 0; c < 3; ++c) {
      auto x = parse_number(toks[std::size_t(c)], w);
      if (!x) return x.error();
      m(r, c) = *x;
    }
  }
  return m;
}

// ---------------------------------------------------------------------------- hardware

// Every chip set the project's chip identification can give for a hardware.
std::vector<ChipSet> possible_chip_sets(Hardware hw) {
  std::vector<ChipSet> out{sensors::identify_chips(hw, std::nullopt)};
  if (hw == Hardware::Shimmer3) out.push_back(sensors::identify_chips(hw, sensors::DaughterCard{31, 6, 0}));
  if (hw == Hardware::Shimmer2 || hw == Hardware::Shimmer2r)
    for (Chip m : {Chip::HMC5843, Chip::HMC5883L}) out.push_back(sensors::identify_chips(hw, std::nullopt, m));
  return out;
}

std::vector<Chip> possible_chips(Hardware hw, SensorKind s) {
  std::vector<Chip> out;
  for (const auto& set : possible_chip_sets(hw))
    if (auto c = set.of(s); c && std::find(out.begin(), out.end(), *c) == out.end()) out.push_back(*c);
  return out;
}

std::string chip_list(const std::vector<Chip>& chips) {
  std::string out;
  for (Chip c : chips) out += fmt::format("{}{}", out.empty() ? "" : " or ", sensors::chip_name(c));
  return out;
}

std::string known_hardware() {
  std::string out;
  for (Hardware hw : {Hardware::Shimmer1, Hardware::Shimmer2, Hardware::Shimmer2r, Hardware::Shimmer3, Hardware::Sr30,
                      Hardware::Shimmer3R})
    out += fmt::format("{}{}", out.empty() ? "" : ", ", sensors::hardware_name(hw));
  return out;
}

// ---------------------------------------------------------------------------- reading

bool is_set_key(std::string_view k) {
  return k == "offset" || k == "sensitivity" || k == "alignment" || k == "output_unit" || k == "solved_at" ||
         k == "method" || k == "history_id" || k.starts_with(kQualityPrefix);
}

bool is_device_key(std::string_view k) {
  if (k == "format" || k == "name" || k == "address" || k == "uri" || k == "hardware" || k == "firmware") return true;
  if (!k.ends_with(kChipSuffix)) return false;
  const auto s = sensors::parse_sensor_kind(k.substr(0, k.size() - kChipSuffix.size()));
  return s && k == chip_key(*s);
}

class Reader {
 public:
  explicit Reader(const Lexed& lexed)
      : lines_(lexed.lines), groups_(group(lexed.lines)), final_line_end_(lexed.final_line_end) {}

  Result<ParameterFileRead> run() {
    for (std::size_t i = 0; i < groups_.preamble_end; ++i)
      if (lines_[i].kind == Line::Kind::Entry)
        return file_error(lines_[i].number, fmt::format("key \"{}\" comes before any section", lines_[i].name),
                          "a parameter file starts with a [device] section; put every key under a section");
    if (auto r = check_duplicate_sections(); !r) return r.error();
    const Section* device = nullptr;
    for (const auto& s : groups_.sections)
      if (lines_[s.header].name == "device") device = &s;
    if (!device)
      return file_error(0, "the parameter file has no [device] section",
                        "a parameter file starts with [device] naming at least the hardware and the chip of each "
                        "sensor; export the parameters again");
    if (auto r = read_device(*device); !r) return r.error();
    for (std::size_t i = 0; i < groups_.sections.size(); ++i) {
      const Section& s = groups_.sections[i];
      if (&s == device) continue;
      if (auto r = read_set(s, i + 1 == groups_.sections.size()); !r) return r.error();
    }
    if (!final_line_end_ && !lines_.empty())
      warn(kNoFinalLineEnd, lines_.back().number,
           "the file does not end with a line end; if it was cut short, the last value may be incomplete",
           "compare the last line with the original, or export the file again");
    return ParameterFileRead{std::move(file_), std::move(warnings_)};
  }

 private:
  void warn(const char* code, std::size_t line, std::string what, std::string hint = {}) {
    warnings_.push_back(Warning{code, fmt::format("line {}: {}", line, what), std::move(hint)});
  }

  Result<void> check_duplicate_sections() const {
    for (std::size_t i = 0; i < groups_.sections.size(); ++i)
      for (std::size_t j = 0; j < i; ++j) {
        const Line& a = lines_[groups_.sections[j].header];
        const Line& b = lines_[groups_.sections[i].header];
        if (a.name == b.name)
          return file_error(b.number, fmt::format("a second [{}] section (the first is on line {})", b.name, a.number),
                            "keep one section per name; merge or delete the other");
      }
    return {};
  }

  // The entries of a section by key; a key given twice is an error.
  Result<std::vector<const Line*>> entries(const Section& s) const {
    std::vector<const Line*> out;
    for (std::size_t i = s.begin; i < s.end; ++i) {
      const Line& l = lines_[i];
      if (l.kind != Line::Kind::Entry) continue;
      for (const Line* o : out)
        if (o->name == l.name)
          return file_error(l.number,
                            fmt::format("[{}] {}: given a second time (first on line {})", lines_[s.header].name,
                                        l.name, o->number),
                            "keep one value per key; delete the other line");
      out.push_back(&l);
    }
    return out;
  }

  Result<void> read_device(const Section& s) {
    auto es = entries(s);
    if (!es) return es.error();
    ParameterFileDevice& d = file_.device;
    const Line* hardware = nullptr;
    std::array<const Line*, 4> chip_lines{};
    for (const Line* l : *es) {
      const Where w{l->number, "device", l->name};
      const std::string value(l->value);
      if (l->name == "format") {
        if (l->value != kParameterFileFormat)
          return value_error(w,
                             fmt::format("format \"{}\" is not {}, the format this version reads", l->value,
                                         kParameterFileFormat),
                             l->value.starts_with("shimmercal-parameters/")
                                 ? "the file was written by another version of shimmercal; read it with that version"
                                 : "this is not a shimmercal parameter file");
      } else if (l->name == "name") {
        d.name = value;
      } else if (l->name == "address") {
        d.address = value;
      } else if (l->name == "uri") {
        d.uri = value;
      } else if (l->name == "firmware") {
        d.firmware = value;
      } else if (l->name == "hardware") {
        hardware = l;
      } else if (is_device_key(l->name)) {
        const auto sensor = *sensors::parse_sensor_kind(l->name.substr(0, l->name.size() - kChipSuffix.size()));
        chip_lines[std::size_t(sensor)] = l;
      } else {
        warn(kUnknownParameterKey, l->number, fmt::format("unknown key \"{}\" in [device], ignored", l->name),
             "a later version of shimmercal may have written it; check the spelling otherwise");
      }
    }
    if (!hardware)
      return file_error(lines_[s.header].number, "[device] has no hardware key",
                        fmt::format("add e.g. hardware = Shimmer3 (one of {})", known_hardware()));
    const auto hw = sensors::parse_hardware(hardware->value);
    if (!hw)
      return value_error({hardware->number, "device", "hardware"},
                         fmt::format("unknown hardware \"{}\"", hardware->value),
                         fmt::format("use one of {}", known_hardware()));
    d.hardware = *hw;
    file_.hardware_line = hardware->number;
    for (SensorKind sensor : sensors::kAllSensorKinds) {
      const Line* l = chip_lines[std::size_t(sensor)];
      if (!l) continue;
      const Where w{l->number, "device", l->name};
      const auto chip = sensors::parse_chip(l->value);
      const auto possible = possible_chips(*hw, sensor);
      const std::string expected =
          possible.empty() ? fmt::format("{} has no {} this project calibrates; delete the line",
                                         sensors::hardware_name(*hw), sensors::sensor_display_name(sensor))
                           : fmt::format("the {} of a {} is a {}", sensors::sensor_display_name(sensor),
                                         sensors::hardware_name(*hw), chip_list(possible));
      if (!chip) return value_error(w, fmt::format("unknown chip \"{}\"", l->value), expected);
      if (!sensors::find_sensor_chip(sensor, *chip))
        return value_error(w, fmt::format("{} is not a {} chip", l->value, sensors::sensor_display_name(sensor)),
                           expected);
      if (std::find(possible.begin(), possible.end(), *chip) == possible.end())
        return value_error(w, fmt::format("a {} has no {}", sensors::hardware_name(*hw), l->value), expected);
      switch (sensor) {
        case SensorKind::LnAccel: d.chips.ln_accel = chip; break;
        case SensorKind::WrAccel: d.chips.wr_accel = chip; break;
        case SensorKind::Gyro: d.chips.gyro = chip; break;
        case SensorKind::Mag: d.chips.mag = chip; break;
      }
      file_.chip_lines[std::size_t(sensor)] = l->number;
    }
    return {};
  }

  Result<void> read_set(const Section& s, bool last) {
    const Line& header = lines_[s.header];
    const auto name = parse_section_name(header.name);
    if (!name) {
      warn(kUnknownParameterSection, header.number, fmt::format("unknown section [{}], ignored", header.name),
           "sections are [device] and one per sensor and range, e.g. [gyro ±500 deg/s]; a later version of "
           "shimmercal may have written it, check the spelling otherwise");
      return {};
    }
    auto header_error = [&](std::string what, std::string hint) {
      return file_error(header.number, fmt::format("[{}]: {}", header.name, what), std::move(hint));
    };
    const auto chip = file_.device.chips.of(name->sensor);
    if (!chip)
      return header_error(fmt::format("[device] names no chip for the {}", sensors::sensor_display_name(name->sensor)),
                          fmt::format("add {} = <chip> to [device]", chip_key(name->sensor)));
    const sensors::SensorChip* sc = sensors::find_sensor_chip(name->sensor, *chip);
    const std::string ranges_hint = fmt::format("the {} {} has {}", sensors::chip_name(*chip),
                                                sensors::sensor_display_name(name->sensor), sc->allowed_ranges());
    if (name->range.empty())
      return header_error("the section names no range",
                          fmt::format("name the sensor and the range, e.g. [{} {}]; {}",
                                      sensors::sensor_api_name(name->sensor), sc->range_label(sc->default_range()),
                                      ranges_hint));
    const auto range = parse_range_text(name->range);
    if (!range) return header_error(fmt::format("\"{}\" is not a range", name->range), ranges_hint);
    if (!range->unit.empty() && !iequals(range->unit, sc->full_scale_unit))
      return header_error(fmt::format("the range of a {} is in {}, not {}", sensors::sensor_display_name(name->sensor),
                                      sc->full_scale_unit, range->unit),
                          ranges_hint);
    const sensors::RangeSpec* spec = sc->find_full_scale(range->full_scale);
    if (!spec)
      return header_error(fmt::format("the {} {} has no ±{:g} {} range", sensors::chip_name(*chip),
                                      sensors::sensor_display_name(name->sensor), range->full_scale,
                                      sc->full_scale_unit),
                          ranges_hint);
    for (const ParameterSet& other : file_.sets)
      if (other.sensor == name->sensor && other.range_code == spec->code)
        return header_error(fmt::format("a second section for the {} range (the first is on line {})",
                                        sc->range_label(*spec), other.lines.section),
                            "keep one section per sensor and range; merge or delete the other");

    ParameterSet set;
    set.sensor = name->sensor;
    set.full_scale = spec->full_scale;
    set.range_code = spec->code;
    set.lines.section = header.number;
    auto es = entries(s);
    if (!es) return es.error();
    bool has_offset = false, has_sens = false, has_align = false;
    for (const Line* l : *es) {
      const Where w{l->number, header.name, l->name};
      if (l->name == "offset") {
        auto v = parse_vec3(l->value, w);
        if (!v) return v.error();
        set.parameters.offset = *v;
        set.lines.offset = l->number;
        has_offset = true;
      } else if (l->name == "sensitivity") {
        auto v = parse_vec3(l->value, w);
        if (!v) return v.error();
        for (int i = 0; i < 3; ++i)
          if ((*v)[i] == 0)
            return value_error(w, fmt::format("the sensitivity of axis {} is zero", "xyz"[i]),
                               "every axis needs a non-zero sensitivity (counts per unit); the datasheet value of "
                               "this range is " +
                                   format_parameter_number(spec->defaults.sensitivity[i]));
        set.parameters.sensitivity = *v;
        set.lines.sensitivity = l->number;
        has_sens = true;
      } else if (l->name == "alignment") {
        auto m = parse_mat3(l->value, w);
        if (!m) return m.error();
        const double det = m->determinant();
        if (!(std::abs(det) > 1e-6))
          return value_error(w, fmt::format("the alignment cannot be inverted (determinant {:.3g})", det),
                             "each row is one sensor axis in the case frame and the three must point in "
                             "independent directions; the identity is 1 0 0; 0 1 0; 0 0 1");
        set.parameters.alignment = *m;
        set.lines.alignment = l->number;
        has_align = true;
      } else if (l->name == "output_unit") {
        const std::string_view natural = sensors::unit_symbol(sc->unit);
        if (l->value != natural && !(set.sensor == SensorKind::Mag && l->value == "local"))
          return value_error(w, fmt::format("unknown output unit \"{}\"", l->value),
                             set.sensor == SensorKind::Mag
                                 ? fmt::format("use {} (datasheet scale) or local (scaled to the local field)", natural)
                                 : fmt::format("the output unit of a {} is {}",
                                               sensors::sensor_display_name(set.sensor), natural));
        set.output_unit = std::string(l->value);
      } else if (l->name == "solved_at") {
        set.provenance.solved_at = std::string(l->value);
      } else if (l->name == "method") {
        set.provenance.method = std::string(l->value);
      } else if (l->name == "history_id") {
        int64_t id = 0;
        const auto [p, ec] = std::from_chars(l->value.data(), l->value.data() + l->value.size(), id);
        if (ec != std::errc() || p != l->value.data() + l->value.size() || id < 1)
          return value_error(w, fmt::format("\"{}\" is not a history id", l->value),
                             "a history id is a positive integer (the id of history.get); delete the line if it is "
                             "not known");
        set.provenance.history_id = id;
      } else if (l->name.starts_with(kQualityPrefix) && l->name.size() > kQualityPrefix.size()) {
        const auto toks = split_blanks(l->value);
        if (toks.empty()) return value_error(w, "expected a number and optionally its unit, found nothing");
        auto v = parse_number(toks[0], w);
        if (!v) return v.error();
        const std::string_view rest = trim(l->value.substr(std::size_t(toks[0].data() + toks[0].size() - l->value.data())));
        set.provenance.quality.push_back(
            QualityFigure{std::string(l->name.substr(kQualityPrefix.size())), *v, std::string(rest), {}});
      } else {
        warn(kUnknownParameterKey, l->number,
             fmt::format("unknown key \"{}\" in [{}], ignored", l->name, header.name),
             "a later version of shimmercal may have written it; check the spelling otherwise");
      }
    }
    std::string missing;
    for (auto [has, key] : {std::pair{has_offset, "offset"}, {has_sens, "sensitivity"}, {has_align, "alignment"}})
      if (!has) missing += fmt::format("{}{}", missing.empty() ? "" : ", ", key);
    if (!missing.empty())
      return header_error(fmt::format("no {} (each section needs offset, sensitivity and alignment){}", missing,
                                      last ? "; the file ends here, it may have been cut short" : ""),
                          "add the missing keys or export the file again");
    file_.sets.push_back(std::move(set));
    return {};
  }

  const std::vector<Line>& lines_;
  Sections groups_;
  bool final_line_end_ = true;
  ParameterFile file_;
  std::vector<Warning> warnings_;
};

// ---------------------------------------------------------------------------- writing

using Entries = std::vector<std::pair<std::string, std::string>>;

std::string vec3_text(const Vec3& v) {
  return fmt::format("{} {} {}", format_parameter_number(v[0]), format_parameter_number(v[1]),
                     format_parameter_number(v[2]));
}

std::string mat3_text(const Mat3& m) {
  std::string out;
  for (int r = 0; r < 3; ++r) out += fmt::format("{}{}", r ? "; " : "", vec3_text(m.row(r).transpose()));
  return out;
}

Entries device_entries(const ParameterFileDevice& d) {
  Entries e{{"format", std::string(kParameterFileFormat)}};
  if (!d.name.empty()) e.emplace_back("name", d.name);
  if (!d.address.empty()) e.emplace_back("address", d.address);
  if (!d.uri.empty()) e.emplace_back("uri", d.uri);
  e.emplace_back("hardware", std::string(sensors::hardware_name(d.hardware)));
  if (!d.firmware.empty()) e.emplace_back("firmware", d.firmware);
  for (SensorKind s : sensors::kAllSensorKinds)
    if (auto c = d.chips.of(s)) e.emplace_back(chip_key(s), std::string(sensors::chip_name(*c)));
  return e;
}

Entries set_entries(const ParameterSet& set) {
  Entries e{{"offset", vec3_text(set.parameters.offset)},
            {"sensitivity", vec3_text(set.parameters.sensitivity)},
            {"alignment", mat3_text(set.parameters.alignment)}};
  if (!set.output_unit.empty()) e.emplace_back("output_unit", set.output_unit);
  const ParameterProvenance& p = set.provenance;
  if (!p.method.empty()) e.emplace_back("method", p.method);
  if (!p.solved_at.empty()) e.emplace_back("solved_at", p.solved_at);
  if (p.history_id) e.emplace_back("history_id", fmt::format("{}", *p.history_id));
  for (const QualityFigure& q : p.quality)
    e.emplace_back(fmt::format("{}{}", kQualityPrefix, q.name),
                   q.unit.empty() ? format_parameter_number(q.value)
                                  : fmt::format("{} {}", format_parameter_number(q.value), q.unit));
  return e;
}

std::string unit_words(const ParameterSet& set) {
  if (set.output_unit == "local") return "counts per local field unit";
  switch (set.sensor) {
    case SensorKind::LnAccel:
    case SensorKind::WrAccel: return "counts per m/s^2";
    case SensorKind::Gyro: return "counts per deg/s";
    case SensorKind::Mag: return "counts per Ga";
  }
  return "counts per unit";
}

std::string set_comment(const ParameterFile& file, const ParameterSet& set) {
  std::string chip;
  if (auto c = file.device.chips.of(set.sensor)) chip = fmt::format("{} ", sensors::chip_name(*c));
  return fmt::format("# {}{}, range code {}: offset in counts, sensitivity in {}", chip,
                     sensors::sensor_display_name(set.sensor), set.range_code, unit_words(set));
}

void append_entries(std::string& out, const Entries& e) {
  for (const auto& [k, v] : e) out += v.empty() ? fmt::format("{} =\n", k) : fmt::format("{} = {}\n", k, v);
}

void append_set(std::string& out, const ParameterFile& file, const ParameterSet& set) {
  out += fmt::format("\n[{}]\n{}\n", section_name(set), set_comment(file, set));
  append_entries(out, set_entries(set));
}

constexpr std::string_view kFileComment =
    "# shimmercal calibration parameters, one section per sensor and range.\n"
    "# offset in counts; sensitivity in counts per unit; alignment: rows are the sensor's\n"
    "# x, y, z axes in the case frame. Lines starting with # or ; are comments.\n";

// A section of `base` that matches a set of the new file, by sensor and full scale.
const ParameterSet* matching_set(const ParameterFile& file, std::string_view section) {
  const auto name = parse_section_name(section);
  if (!name) return nullptr;
  const auto range = parse_range_text(name->range);
  if (!range) return nullptr;
  for (const ParameterSet& s : file.sets)
    if (s.sensor == name->sensor && std::abs(s.full_scale - range->full_scale) <= 1e-6 * std::max(1.0, s.full_scale))
      return &s;
  return nullptr;
}

}  // namespace

const ParameterSet* ParameterFile::find(sensors::SensorKind sensor, uint8_t range_code) const {
  for (const auto& s : sets)
    if (s.sensor == sensor && s.range_code == range_code) return &s;
  return nullptr;
}

ParameterSet parameter_set_from_solution(const calibration::Solution& solution, const sensors::RangeSpec& range,
                                         std::string solved_at, std::optional<int64_t> history_id) {
  ParameterSet set;
  set.sensor = solution.sensor;
  set.full_scale = range.full_scale;
  set.range_code = range.code;
  set.parameters = solution.parameters;
  set.output_unit = solution.output_unit;
  set.provenance.method = std::string(calibration::method_name(solution.method));
  set.provenance.solved_at = std::move(solved_at);
  set.provenance.history_id = history_id;
  for (const QualityFigure& q : solution.quality) set.provenance.quality.push_back({q.name, q.value, q.unit, {}});
  return set;
}

std::string format_parameter_number(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);  // shortest round trip, C locale
  return std::string(buf, r.ptr);
}

Result<ParameterFileRead> read_parameter_file(std::string_view text) {
  auto lexed = lex(text);
  if (!lexed) return lexed.error();
  return Reader(*lexed).run();
}

std::string write_parameter_file(const ParameterFile& file) {
  std::string out(kFileComment);
  out += "\n[device]\n";
  append_entries(out, device_entries(file.device));
  for (const ParameterSet& set : file.sets) append_set(out, file, set);
  return out;
}

Result<std::string> update_parameter_file(std::string_view base, const ParameterFile& file) {
  auto lexed = lex(base);
  if (!lexed) return lexed.error();
  const std::vector<Line>& lines = lexed->lines;
  const Sections groups = group(lines);
  auto is_note = [&](std::size_t i) {
    return lines[i].kind == Line::Kind::Blank || lines[i].kind == Line::Kind::Comment;
  };
  // The comment and blank lines at the end of a section's body belong to the next section
  // (they are usually its heading): `lead[k]` is the first line of section k's lead.
  std::vector<std::size_t> lead(groups.sections.size()), body_end(groups.sections.size());
  for (std::size_t k = 0; k < groups.sections.size(); ++k) {
    const Section& s = groups.sections[k];
    std::size_t e = s.end;
    if (k + 1 < groups.sections.size())
      while (e > s.begin && is_note(e - 1)) --e;
    body_end[k] = e;
  }
  for (std::size_t k = 0; k < groups.sections.size(); ++k)
    lead[k] = k == 0 ? groups.sections[0].header : body_end[k - 1];

  std::string out;
  for (std::size_t i = 0; i < groups.preamble_end; ++i) out += fmt::format("{}\n", lines[i].raw);
  std::set<const ParameterSet*> written;
  bool device_written = false;
  for (std::size_t k = 0; k < groups.sections.size(); ++k) {
    const Section& s = groups.sections[k];
    const std::string_view name = lines[s.header].name;
    Entries entries;
    bool known = true;
    bool (*is_known_key)(std::string_view) = nullptr;
    if (name == "device" && !device_written) {
      entries = device_entries(file.device);
      is_known_key = is_device_key;
      device_written = true;
    } else if (const ParameterSet* set = matching_set(file, name); set && !written.count(set)) {
      entries = set_entries(*set);
      is_known_key = is_set_key;
      written.insert(set);
    } else if (parse_section_name(name)) {
      continue;  // a set the new file no longer has: dropped with its lead
    } else {
      known = false;  // an unknown section: kept as it is
    }
    for (std::size_t i = lead[k]; i < s.header; ++i) out += fmt::format("{}\n", lines[i].raw);
    out += fmt::format("{}\n", lines[s.header].raw);
    if (!known) {
      for (std::size_t i = s.begin; i < body_end[k]; ++i) out += fmt::format("{}\n", lines[i].raw);
      continue;
    }
    std::size_t last_entry = s.begin;  // new keys go after the section's last key
    for (std::size_t i = s.begin; i < body_end[k]; ++i)
      if (lines[i].kind == Line::Kind::Entry) last_entry = i + 1;
    std::vector<bool> used(entries.size(), false);
    auto emit_rest = [&] {
      for (std::size_t j = 0; j < entries.size(); ++j)
        if (!used[j]) {
          append_entries(out, {entries[j]});
          used[j] = true;
        }
    };
    for (std::size_t i = s.begin; i < body_end[k]; ++i) {
      if (i == last_entry) emit_rest();
      const Line& l = lines[i];
      if (l.kind == Line::Kind::Entry && is_known_key(l.name)) {
        const auto it = std::find_if(entries.begin(), entries.end(), [&](const auto& e) { return e.first == l.name; });
        if (it == entries.end() || used[std::size_t(it - entries.begin())]) continue;  // no longer set: dropped
        used[std::size_t(it - entries.begin())] = true;
        append_entries(out, {*it});
      } else {
        out += fmt::format("{}\n", l.raw);
      }
    }
    emit_rest();
  }
  if (!device_written) {
    out += "\n[device]\n";
    append_entries(out, device_entries(file.device));
  }
  for (const ParameterSet& set : file.sets)
    if (!written.count(&set)) append_set(out, file, set);
  return out;
}

Result<ParameterImport> check_parameter_file(const ParameterFile& file, const ParameterTarget& target,
                                             const ParameterImportOptions& options) {
  ParameterImport out;
  for (SensorKind s : options.sensors)
    if (std::none_of(file.sets.begin(), file.sets.end(), [&](const ParameterSet& p) { return p.sensor == s; }))
      return file_error(0, fmt::format("the file has no parameters for the {}", sensors::sensor_display_name(s)),
                        "choose a file that holds them, or load the sensors it has");
  const char* override_hint = "check that the file belongs to this device; load it with the hardware override if its "
                              "parameters are meant for it anyway";
  if (file.device.hardware != target.hardware) {
    const std::string what = fmt::format("the file is for a {}, the device is a {}",
                                         sensors::hardware_name(file.device.hardware),
                                         sensors::hardware_name(target.hardware));
    if (!options.override_hardware)
      return make_error(kHardwareMismatch,
                        file.hardware_line ? fmt::format("line {}: [device] hardware: {}", file.hardware_line, what)
                                           : what,
                        override_hint);
    out.warnings.push_back(Warning{"hardwareOverridden", what + " (loaded with the hardware override)", {}});
  }
  for (const ParameterSet& set : file.sets) {
    if (!options.sensors.empty() &&
        std::find(options.sensors.begin(), options.sensors.end(), set.sensor) == options.sensors.end())
      continue;
    const std::string section = section_name(set);
    const auto chip = target.chips.of(set.sensor);
    if (!chip)
      return file_error(set.lines.section,
                        fmt::format("[{}]: the device has no {}", section, sensors::sensor_display_name(set.sensor)),
                        "load the other sensors of the file only");
    const auto file_chip = file.device.chips.of(set.sensor);
    if (file_chip != chip) {
      const std::size_t line = file.chip_lines[std::size_t(set.sensor)];
      const std::string what =
          fmt::format("[device] {}: the file's {} is a {}, the device's a {}", chip_key(set.sensor),
                      sensors::sensor_display_name(set.sensor),
                      file_chip ? sensors::chip_name(*file_chip) : std::string_view("unknown chip"),
                      sensors::chip_name(*chip));
      if (!options.override_hardware)
        return make_error(kHardwareMismatch, line ? fmt::format("line {}: {}", line, what) : what, override_hint);
      if (std::none_of(out.warnings.begin(), out.warnings.end(),
                       [&](const Warning& w) { return w.message.find(what) != std::string::npos; }))
        out.warnings.push_back(Warning{"hardwareOverridden", what + " (loaded with the hardware override)", {}});
    }
    const sensors::SensorChip* sc = sensors::find_sensor_chip(set.sensor, *chip);
    const sensors::RangeSpec* spec = sc ? sc->find_full_scale(set.full_scale) : nullptr;
    if (!spec)
      return file_error(set.lines.section,
                        fmt::format("[{}]: the device's {} {} has no ±{:g} {} range", section,
                                    sensors::chip_name(*chip), sensors::sensor_display_name(set.sensor),
                                    set.full_scale, full_scale_unit(set.sensor)),
                        sc ? fmt::format("it has {}; load the other ranges of the file only", sc->allowed_ranges())
                           : std::string("load the other sensors of the file only"));
    ParameterSet loaded = set;
    loaded.range_code = spec->code;
    out.sets.push_back(std::move(loaded));
  }
  return out;
}

Result<ParameterFile> default_parameter_file(sensors::Hardware hardware, const sensors::ChipSet& chips) {
  ParameterFile file;
  file.device.hardware = hardware;
  file.device.chips = chips;
  for (SensorKind s : sensors::kAllSensorKinds) {
    const auto chip = chips.of(s);
    if (!chip) continue;
    const sensors::SensorChip* sc = sensors::find_sensor_chip(s, *chip);
    if (!sc) continue;
    for (const sensors::RangeSpec& r : sc->ranges) {
      ParameterSet set;
      set.sensor = s;
      set.full_scale = r.full_scale;
      set.range_code = r.code;
      set.parameters = r.defaults;
      set.output_unit = std::string(sensors::unit_symbol(sc->unit));
      set.provenance.method = "datasheet";
      file.sets.push_back(std::move(set));
    }
  }
  if (file.sets.empty())
    return make_error("unsupportedHardware",
                      fmt::format("{} has no sensor this project calibrates", sensors::hardware_name(hardware)),
                      "default files exist for Shimmer2, Shimmer2r and Shimmer3");
  return file;
}

std::vector<DefaultParameterFile> default_parameter_files() {
  struct Variant {
    const char* file_name;
    Hardware hw;
    ChipSet chips;
  };
  const Variant variants[] = {
      {"Shimmer2_default.ini", Hardware::Shimmer2, sensors::identify_chips(Hardware::Shimmer2, std::nullopt)},
      {"Shimmer2r_default.ini", Hardware::Shimmer2r, sensors::identify_chips(Hardware::Shimmer2r, std::nullopt)},
      {"Shimmer3_oldIMU_default.ini", Hardware::Shimmer3, sensors::identify_chips(Hardware::Shimmer3, std::nullopt)},
      {"Shimmer3_newIMU_default.ini", Hardware::Shimmer3,
       sensors::identify_chips(Hardware::Shimmer3, sensors::DaughterCard{31, 6, 0})},
  };
  std::vector<DefaultParameterFile> out;
  for (const Variant& v : variants) out.push_back({v.file_name, default_parameter_file(v.hw, v.chips).value()});
  return out;
}

}  // namespace shimmercal::formats
