#include "core/sim/control.hpp"

#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <vector>

#include "core/sim/motion.hpp"

namespace shimmercal::sim {
namespace {

using json = nlohmann::json;
using Kind = ControlCommand::Kind;

std::vector<std::string_view> split(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    std::size_t j = i;
    while (j < s.size() && s[j] != ' ' && s[j] != '\t' && s[j] != '\r') ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

Result<double> number(std::string_view word, std::string_view what) {
  double v = 0;
  const auto [p, ec] = std::from_chars(word.data(), word.data() + word.size(), v);
  if (ec != std::errc() || p != word.data() + word.size() || !std::isfinite(v))
    return make_error("badArgument", fmt::format("{} must be a number, got '{}'", what, word));
  return v;
}

Result<double> non_negative(std::string_view word, std::string_view what) {
  auto v = number(word, what);
  if (v && *v < 0) return make_error("badArgument", fmt::format("{} must not be negative, got {}", what, *v));
  return v;
}

Result<Vec3> parse_axis(std::string_view w) {
  double sign = 1;
  if (!w.empty() && (w.front() == '-' || w.front() == '+')) {
    sign = w.front() == '-' ? -1 : 1;
    w.remove_prefix(1);
  } else if (w.size() == 2 && (w.back() == '-' || w.back() == '+')) {
    sign = w.back() == '-' ? -1 : 1;
    w.remove_suffix(1);
  }
  if (w == "x") return Vec3(Vec3::UnitX() * sign);
  if (w == "y") return Vec3(Vec3::UnitY() * sign);
  if (w == "z") return Vec3(Vec3::UnitZ() * sign);
  return make_error("badArgument", fmt::format("'{}' is not an axis", w), "use x, y or z, optionally signed: -x, y-");
}

json vec(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }
json mat(const Mat3& m) {
  json rows = json::array();
  for (int r = 0; r < 3; ++r) rows.push_back(json::array({m(r, 0), m(r, 1), m(r, 2)}));
  return rows;
}

json ok(int device) { return json{{"ok", true}, {"device", device}}; }

}  // namespace

std::string control_help() {
  return "list | face D x+|x-|y+|y-|z+|z- [placement_deg] [move_s] | turn D [-]x|y|z ANGLE_DEG SECONDS | "
         "tumble D SECONDS [RATE_DPS] | pose D ROLL PITCH YAW | pose D QW QX QY QZ | hold D SECONDS | "
         "fault D drop|stall S|mute S|lose P|corrupt P|lose-at N|corrupt-at N|omit-ack|delay-ack MS|nack|status|"
         "bad-write|clear | dock D on|off | truth D | wait-idle D | quit";
}

json error_json(const Error& e) {
  json err{{"code", e.code}, {"message", e.message}};
  if (!e.hint.empty()) err["hint"] = e.hint;
  return json{{"ok", false}, {"error", err}};
}

Result<ControlCommand> parse_control_line(std::string_view line) {
  const auto w = split(line);
  if (w.empty()) return make_error("emptyCommand", "the line holds no command", control_help());
  ControlCommand c;
  const std::string_view verb = w[0];
  auto need = [&](std::size_t min, std::size_t max, std::string_view usage) -> Result<void> {
    if (w.size() < min || w.size() > max)
      return make_error("badArguments", fmt::format("'{}' takes {}", verb, usage), control_help());
    return {};
  };
  if (verb == "list" || verb == "help" || verb == "quit") {
    if (auto r = need(1, 1, "no arguments"); !r) return r.error();
    c.kind = verb == "list" ? Kind::List : verb == "help" ? Kind::Help : Kind::Quit;
    return c;
  }
  struct VerbKind {
    std::string_view verb;
    Kind kind;
  };
  constexpr VerbKind kVerbs[] = {{"wait-idle", Kind::WaitIdle}, {"truth", Kind::Truth}, {"face", Kind::Face},
                                 {"turn", Kind::Turn},          {"tumble", Kind::Tumble}, {"pose", Kind::Pose},
                                 {"hold", Kind::Hold},          {"fault", Kind::Fault},  {"dock", Kind::Dock}};
  const VerbKind* vk = nullptr;
  for (const auto& v : kVerbs)
    if (v.verb == verb) vk = &v;
  if (!vk) return make_error("unknownCommand", fmt::format("no command '{}'", verb), control_help());
  c.kind = vk->kind;
  if (w.size() < 2) return make_error("badArguments", fmt::format("'{}' needs a device index", verb), control_help());
  {
    int d = -1;
    const auto [p, ec] = std::from_chars(w[1].data(), w[1].data() + w[1].size(), d);
    if (ec != std::errc() || p != w[1].data() + w[1].size() || d < 0)
      return make_error("badDevice", fmt::format("'{}' is not a device index", w[1]), "devices are numbered from 0");
    c.device = d;
  }

  switch (c.kind) {
    case Kind::WaitIdle:
    case Kind::Truth:
      if (auto r = need(2, 2, "a device index"); !r) return r.error();
      return c;
    case Kind::Face: {
      if (auto r = need(3, 5, "a device, a face and optionally a placement error (deg) and a move time (s)"); !r)
        return r.error();
      const auto f = calibration::parse_face(w[2]);
      if (!f) return make_error("badArgument", fmt::format("'{}' is not a face", w[2]), "faces: x+ x- y+ y- z+ z-");
      c.face = *f;
      c.seconds = 1.5;
      if (w.size() > 3) {
        auto v = non_negative(w[3], "the placement error");
        if (!v) return v.error();
        c.angle_deg = *v;
      }
      if (w.size() > 4) {
        auto v = non_negative(w[4], "the move time");
        if (!v) return v.error();
        c.seconds = *v;
      }
      return c;
    }
    case Kind::Turn: {
      if (auto r = need(5, 5, "a device, an axis, an angle (deg) and a duration (s)"); !r) return r.error();
      auto axis = parse_axis(w[2]);
      if (!axis) return axis.error();
      auto angle = number(w[3], "the angle");
      if (!angle) return angle.error();
      auto s = non_negative(w[4], "the duration");
      if (!s) return s.error();
      if (*s <= 0) return make_error("badArgument", "a turn needs a duration above 0 s");
      c.axis = *axis;
      c.angle_deg = *angle;
      c.seconds = *s;
      return c;
    }
    case Kind::Tumble: {
      if (auto r = need(3, 4, "a device, a duration (s) and optionally a rate (deg/s)"); !r) return r.error();
      auto s = non_negative(w[2], "the duration");
      if (!s) return s.error();
      c.seconds = *s;
      c.value = 90.0;
      if (w.size() > 3) {
        auto r = non_negative(w[3], "the rate");
        if (!r) return r.error();
        c.value = *r;
      }
      return c;
    }
    case Kind::Pose: {
      if (w.size() != 5 && w.size() != 6)
        return make_error("badArguments", "'pose' takes a device and roll pitch yaw (deg) or a quaternion w x y z",
                          control_help());
      double v[4] = {0, 0, 0, 0};
      for (std::size_t i = 2; i < w.size(); ++i) {
        auto n = number(w[i], "a pose component");
        if (!n) return n.error();
        v[i - 2] = *n;
      }
      if (w.size() == 5) {
        // roll about x, pitch about y, yaw about z, applied z-y-x: R = Rz(yaw) Ry(pitch) Rx(roll).
        c.attitude = (Eigen::AngleAxisd(v[2] * kRadPerDeg, Vec3::UnitZ()) *
                      Eigen::AngleAxisd(v[1] * kRadPerDeg, Vec3::UnitY()) *
                      Eigen::AngleAxisd(v[0] * kRadPerDeg, Vec3::UnitX()))
                         .toRotationMatrix();
      } else {
        Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
        if (q.norm() < 1e-9) return make_error("badArgument", "the quaternion has zero length");
        c.attitude = q.normalized().toRotationMatrix();
      }
      c.seconds = 1.0;
      return c;
    }
    case Kind::Hold: {
      if (auto r = need(3, 3, "a device and a duration (s)"); !r) return r.error();
      auto s = non_negative(w[2], "the duration");
      if (!s) return s.error();
      c.seconds = *s;
      return c;
    }
    case Kind::Dock: {
      if (auto r = need(3, 3, "a device and on|off"); !r) return r.error();
      if (w[2] != "on" && w[2] != "off") return make_error("badArgument", "dock takes on or off");
      c.on = w[2] == "on";
      return c;
    }
    case Kind::Fault: {
      if (w.size() < 3) return make_error("badArguments", "'fault' needs a device and a fault", control_help());
      c.fault = std::string(w[2]);
      const bool takes_value = c.fault == "stall" || c.fault == "mute" || c.fault == "lose" ||
                               c.fault == "corrupt" || c.fault == "lose-at" || c.fault == "corrupt-at" ||
                               c.fault == "delay-ack";
      const bool plain = c.fault == "drop" || c.fault == "omit-ack" || c.fault == "nack" || c.fault == "status" ||
                         c.fault == "bad-write" || c.fault == "clear";
      if (!takes_value && !plain) return make_error("badArgument", fmt::format("no fault '{}'", c.fault), control_help());
      if (plain) {
        if (w.size() != 3) return make_error("badArguments", fmt::format("fault '{}' takes no value", c.fault));
        return c;
      }
      if (w.size() != 4) return make_error("badArguments", fmt::format("fault '{}' takes one value", c.fault));
      auto v = non_negative(w[3], "the fault value");
      if (!v) return v.error();
      if ((c.fault == "lose" || c.fault == "corrupt") && *v > 1)
        return make_error("badArgument", "a probability lies between 0 and 1");
      c.value = *v;
      return c;
    }
    default: break;
  }
  return make_error("unknownCommand", fmt::format("no command '{}'", verb), control_help());
}

json apply_control(const ControlCommand& c, ShimmerDevice& d, Rng& rng) {
  MotionModel& m = d.motion();
  json reply = ok(c.device);
  switch (c.kind) {
    case Kind::Face: {
      Mat3 target = face_up_attitude(c.face);
      if (c.angle_deg > 0) {
        const double a = rng.uniform(0, 2 * kPi);
        target = Eigen::AngleAxisd(c.angle_deg * kRadPerDeg, Vec3(std::cos(a), std::sin(a), 0)).toRotationMatrix() * target;
      }
      m.move_to(target, c.seconds);
      break;
    }
    case Kind::Turn: m.turn(c.axis, c.angle_deg, c.seconds); break;
    case Kind::Tumble: m.tumble(c.seconds, rng.next(), c.value); break;
    case Kind::Pose: m.move_to(c.attitude, c.seconds); break;
    case Kind::Hold: m.hold(c.seconds); break;
    case Kind::Dock: d.set_docked(c.on); break;
    case Kind::Truth: {
      json t = truth_json(d);
      t["device"] = c.device;
      return t;
    }
    case Kind::Fault: {
      FaultPlan& f = d.faults();
      reply["fault"] = c.fault;
      if (c.fault == "drop") d.drop_link();
      else if (c.fault == "stall") d.stall(c.value);
      else if (c.fault == "mute") d.mute(c.value);
      else if (c.fault == "lose") f.lose_probability = c.value;
      else if (c.fault == "corrupt") f.corrupt_probability = c.value;
      else if (c.fault == "lose-at") f.lose_at_byte = d.output_position() + uint64_t(c.value);
      else if (c.fault == "corrupt-at") f.corrupt_at_byte = d.output_position() + uint64_t(c.value);
      else if (c.fault == "omit-ack") f.omit_next_ack = true;
      else if (c.fault == "delay-ack") f.ack_delay_s = c.value / 1000.0;
      else if (c.fault == "nack") f.nack_next_command = true;
      else if (c.fault == "bad-write") f.corrupt_next_calibration_write = true;
      else if (c.fault == "clear") {
        f = FaultPlan{};
        d.mute(0);
      }
      else if (c.fault == "status") {
        if (auto r = d.send_unsolicited_status(); !r) return error_json(r.error());
      }
      break;
    }
    default:
      return error_json(make_error("badCommand", "this command is handled by the emulator host"));
  }
  reply["queuedMotion_s"] = m.queued_seconds();
  return reply;
}

json truth_json(const ShimmerDevice& d) {
  json sensors_json = json::object();
  const ImuModel& model = d.model();
  for (SensorKind k : sensors::kAllSensorKinds) {
    const auto& s = model.sensor(k);
    if (!s) continue;
    const sensors::SensorChip* table = sensors::find_sensor_chip(k, s->chip);
    json ranges = json::array();
    if (table) {
      for (const auto& r : table->ranges) {
        const auto t = s->error.truth(r.defaults, d.time_s());
        ranges.push_back(json{{"code", r.code},
                              {"fullScale", r.full_scale},
                              {"offset", vec(t.offset)},
                              {"sensitivity", vec(t.sensitivity)},
                              {"alignment", mat(t.alignment)}});
      }
    }
    sensors_json[std::string(sensors::sensor_api_name(k))] =
        json{{"chip", std::string(sensors::chip_name(s->chip))}, {"rangeCode", s->range_code}, {"ranges", ranges}};
  }
  const auto& env = model.environment();
  return json{{"ok", true},
              {"sensors", sensors_json},
              {"environment",
               {{"gravity_mps2", env.gravity_mps2}, {"field_gauss", env.field_gauss}, {"dip_deg", env.dip_deg}}},
              {"worldFromCase", mat(d.motion().state().world_from_case)},
              {"time_s", d.time_s()}};
}

}  // namespace shimmercal::sim
