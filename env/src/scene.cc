#include "vlmhrl/env/scene.h"

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace vlmhrl::env {

using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

namespace {

constexpr int kMaxNesting = 32;

[[noreturn]] void fail(const std::string& field, const std::string& msg) {
  throw std::invalid_argument("scene: " + field + ": " + msg);
}

std::string show(const json& v) {
  std::string s = v.dump();
  if (s.size() > 60) s = s.substr(0, 57) + "...";
  return s;
}

const json* find(const json& obj, const char* key) {
  auto it = obj.find(key);
  return it == obj.end() ? nullptr : &*it;
}

const json& require(const json& obj, const char* key, const std::string& path) {
  const json* v = find(obj, key);
  if (!v) fail(path + "." + key, "missing");
  return *v;
}

long long get_int(const json& v, const std::string& path, long long lo, long long hi) {
  if (!v.is_number_integer()) fail(path, "expected an integer, got " + show(v));
  const long long x = v.get<long long>();
  if (x < lo || x > hi)
    fail(path, "value " + std::to_string(x) + " out of range [" + std::to_string(lo) + ", " +
                   std::to_string(hi) + "]");
  return x;
}

std::string get_string(const json& v, const std::string& path) {
  if (!v.is_string()) fail(path, "expected a string, got " + show(v));
  return v.get<std::string>();
}

bool get_bool(const json& v, const std::string& path) {
  if (!v.is_boolean()) fail(path, "expected true or false, got " + show(v));
  return v.get<bool>();
}

void require_object(const json& v, const std::string& path) {
  if (!v.is_object()) fail(path, "expected an object, got " + show(v));
}

Color parse_color_field(const json& obj, const std::string& path) {
  const json* c = find(obj, "color");
  if (!c || c->is_null()) fail(path + ".color", "missing (every object needs a colour)");
  const std::string s = get_string(*c, path + ".color");
  auto col = parse_color(s);
  if (!col) fail(path + ".color", "unknown colour '" + s + "'");
  return *col;
}

// An object (with or without position); returns its pool id.
ObjId parse_object(Env& env, const json& o, const std::string& path, bool positioned, int depth) {
  if (depth > kMaxNesting) fail(path, "objects nested too deeply");
  require_object(o, path);
  const std::string ts = get_string(require(o, "type", path), path + ".type");
  auto t = parse_type(ts);
  if (!t || *t == Type::Unseen || *t == Type::Empty || *t == Type::Agent)
    fail(path + ".type", "unknown object type '" + ts + "'");
  Object obj;
  obj.type = *t;
  obj.color = parse_color_field(o, path);
  const json* st = find(o, "state");
  if (*t == Type::Door) {
    if (!st || st->is_null()) fail(path + ".state", "missing (doors need open, closed or locked)");
    const std::string ss = get_string(*st, path + ".state");
    auto ds = parse_door_state(ss);
    if (!ds) fail(path + ".state", "unknown door state '" + ss + "'");
    obj.is_open = *ds == DoorState::Open;
    obj.is_locked = *ds == DoorState::Locked;
  } else if (st && !st->is_null()) {
    fail(path + ".state", "only doors have a state, got " + show(*st));
  }
  if (!positioned && (find(o, "x") || find(o, "y")))
    fail(path, "an object without position must not have x or y");
  const json* c = find(o, "contains");
  ObjId inner = kNoObj;
  if (c && !c->is_null()) {
    if (*t != Type::Box) fail(path + ".contains", "only boxes can contain objects");
    inner = parse_object(env, *c, path + ".contains", false, depth + 1);
  }
  obj.contains = inner;
  const ObjId id = env.add_object(obj);
  if (inner != kNoObj) {
    Object& in = env.mutable_object(inner);
    in.init_pos.reset();
    in.cur_pos.reset();
  }
  return id;
}

ObjDesc parse_desc(const json& d, const std::string& path, bool need_match) {
  require_object(d, path);
  ObjDesc desc;
  const json* t = find(d, "type");
  if (t && !t->is_null()) {
    const std::string ts = get_string(*t, path + ".type");
    auto ty = parse_type(ts);
    if (!ty || (*ty != Type::Box && *ty != Type::Ball && *ty != Type::Key && *ty != Type::Door))
      fail(path + ".type", "unknown description type '" + ts + "' (box, ball, key or door)");
    desc.type = *ty;
  }
  const json* c = find(d, "color");
  if (c && !c->is_null()) {
    const std::string cs = get_string(*c, path + ".color");
    auto col = parse_color(cs);
    if (!col) fail(path + ".color", "unknown colour '" + cs + "'");
    desc.color = *col;
  }
  const json* l = find(d, "loc");
  if (l && !l->is_null()) {
    const std::string ls = get_string(*l, path + ".loc");
    auto lc = parse_loc(ls);
    if (!lc) fail(path + ".loc", "unknown location '" + ls + "'");
    desc.loc = *lc;
  }
  if (need_match && (!desc.type || !desc.color))
    fail(path, "a description with a null type or colour matches nothing: " + show(d));
  return desc;
}

Instr parse_instr(const json& in, const std::string& path, bool default_strict, int depth,
                  bool leaf_only, bool and_child) {
  if (depth > kMaxNesting) fail(path, "instruction nested too deeply");
  require_object(in, path);
  const std::string ks = get_string(require(in, "kind", path), path + ".kind");
  auto k = parse_instr_kind(ks);
  if (!k) fail(path + ".kind", "unknown instruction kind '" + ks + "'");
  if (leaf_only && !is_leaf(*k))
    fail(path + ".kind", "expected a leaf instruction, got '" + ks + "'");
  if (and_child && !is_leaf(*k))
    fail(path + ".kind", "the parts of 'and' must be leaf instructions, got '" + ks + "'");
  bool strict = default_strict;
  const json* sj = find(in, "strict");
  bool explicit_strict = false;
  if (sj && !sj->is_null()) {
    strict = get_bool(*sj, path + ".strict");
    explicit_strict = strict;
  }
  auto desc_type_check = [&](const ObjDesc& d, const std::string& p, bool must_door, bool must_box,
                             bool not_door) {
    if (must_door && d.type != Type::Door) fail(p + ".type", "must be door");
    if (must_box && d.type != Type::Box) fail(p + ".type", "must be box");
    if (not_door && d.type == Type::Door) fail(p + ".type", "cannot be door");
  };
  switch (*k) {
    case InstrKind::GoTo: {
      if (explicit_strict) fail(path + ".strict", "goto has no strict mode");
      ObjDesc d = parse_desc(require(in, "obj", path), path + ".obj", true);
      return Instr::go_to(d);
    }
    case InstrKind::Pickup:
    case InstrKind::Open:
    case InstrKind::OpenBox:
    case InstrKind::Pass:
    case InstrKind::DropNothing: {
      const std::string p = path + ".obj";
      ObjDesc d = parse_desc(require(in, "obj", path), p, *k != InstrKind::DropNothing);
      if (*k == InstrKind::Pickup) {
        desc_type_check(d, p, false, false, true);
        return Instr::pickup(d, strict);
      }
      if (*k == InstrKind::Open) {
        desc_type_check(d, p, true, false, false);
        return Instr::open(d, strict);
      }
      if (*k == InstrKind::OpenBox) {
        desc_type_check(d, p, false, true, false);
        return Instr::open_box(d, strict);
      }
      if (*k == InstrKind::Pass) {
        desc_type_check(d, p, true, false, false);
        return Instr::pass(d, strict);
      }
      desc_type_check(d, p, false, false, true);
      return Instr::drop_nothing(d, strict);
    }
    case InstrKind::PutNext: {
      ObjDesc m = parse_desc(require(in, "move", path), path + ".move", true);
      desc_type_check(m, path + ".move", false, false, true);
      ObjDesc f = parse_desc(require(in, "fixed", path), path + ".fixed", true);
      return Instr::put_next(m, f, strict);
    }
    case InstrKind::DropNext:
    case InstrKind::DropNotNext: {
      std::optional<ObjDesc> carried;
      const json* cj = find(in, "carried");
      if (cj && !cj->is_null()) {
        carried = parse_desc(*cj, path + ".carried", false);
        desc_type_check(*carried, path + ".carried", false, false, true);
      }
      ObjDesc f = parse_desc(require(in, "fixed", path), path + ".fixed", true);
      return *k == InstrKind::DropNext ? Instr::drop_next(carried, f, strict)
                                       : Instr::drop_not_next(carried, f, strict);
    }
    case InstrKind::Before:
    case InstrKind::After:
    case InstrKind::And: {
      const bool is_and = *k == InstrKind::And;
      Instr a = parse_instr(require(in, "a", path), path + ".a", default_strict, depth + 1, false,
                            is_and);
      Instr b = parse_instr(require(in, "b", path), path + ".b", default_strict, depth + 1, false,
                            is_and);
      if (!is_and) {
        for (const Instr* sub : {&a, &b}) {
          const InstrKind rk = sub->root().kind;
          if (rk == InstrKind::Before || rk == InstrKind::After)
            fail(path, "the parts of before/after must be leaves or 'and'");
        }
      }
      Instr out = *k == InstrKind::Before  ? Instr::before(a, b)
                  : *k == InstrKind::After ? Instr::after(a, b)
                                           : Instr::and_(a, b);
      // Sequences carry the mission-wide strict flag; And ignores it.
      out.mutable_nodes()[out.root_index()].strict = is_and ? false : strict;
      return out;
    }
  }
  fail(path + ".kind", "unhandled kind");
}

// ---- Writing ----------------------------------------------------------------------------

ojson object_json(const Env& env, ObjId id, bool with_pos) {
  const Object& o = env.object(id);
  ojson j;
  if (with_pos) {
    j["x"] = o.cur_pos->x;
    j["y"] = o.cur_pos->y;
  }
  j["type"] = std::string(type_name(o.type));
  j["color"] = std::string(color_name(o.color));
  if (o.type == Type::Door) j["state"] = std::string(door_state_name(o.door_state()));
  if (o.type == Type::Box)
    j["contains"] = o.contains == kNoObj ? ojson(nullptr) : object_json(env, o.contains, false);
  return j;
}

ojson desc_json(const ObjDesc& d) {
  ojson j;
  j["type"] = d.type ? ojson(std::string(type_name(*d.type))) : ojson(nullptr);
  j["color"] = d.color ? ojson(std::string(color_name(*d.color))) : ojson(nullptr);
  j["loc"] = d.loc == Loc::None ? ojson(nullptr) : ojson(std::string(loc_name(d.loc)));
  return j;
}

ojson instr_json(const Instr& in, int i) {
  const InstrNode& n = in.node(i);
  ojson j;
  j["kind"] = std::string(instr_kind_name(n.kind));
  switch (n.kind) {
    case InstrKind::PutNext:
      j["move"] = desc_json(n.desc);
      j["fixed"] = desc_json(n.fixed);
      break;
    case InstrKind::DropNext:
    case InstrKind::DropNotNext:
      j["carried"] = n.has_desc ? desc_json(n.desc) : ojson(nullptr);
      j["fixed"] = desc_json(n.fixed);
      break;
    case InstrKind::Before:
    case InstrKind::After:
    case InstrKind::And:
      j["a"] = instr_json(in, n.a);
      j["b"] = instr_json(in, n.b);
      break;
    default:
      j["obj"] = desc_json(n.desc);
      break;
  }
  if (n.strict && n.kind != InstrKind::And) j["strict"] = true;
  return j;
}

ojson carrying_json(const Env& env) {
  if (env.carrying() == kNoObj) return nullptr;
  const Object& o = env.object(env.carrying());
  ojson j;
  j["type"] = std::string(type_name(o.type));
  j["color"] = std::string(color_name(o.color));
  return j;
}

ojson image_json(const Env& env) {
  uint8_t obs[kObsSize];
  env.observe(obs);
  ojson a = ojson::array();
  for (int i = 0; i < kObsSize; ++i) a.push_back(int(obs[i]));
  return a;
}

}  // namespace

std::string format_reward(double r) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", r);
  return buf;
}

Scene load_scene(std::string_view text) {
  json doc;
  try {
    doc = json::parse(text.begin(), text.end());
  } catch (const json::exception& e) {
    throw std::invalid_argument(std::string("scene: not valid JSON: ") + e.what());
  }
  const std::string root = "scene";
  require_object(doc, root);
  const std::string fmt = get_string(require(doc, "format", root), "format");
  if (fmt != "babyai-scene/1") fail("format", "expected 'babyai-scene/1', got '" + fmt + "'");
  const int width = static_cast<int>(get_int(require(doc, "width", root), "width", 1, 1024));
  const int height = static_cast<int>(get_int(require(doc, "height", root), "height", 1, 1024));

  const json& rooms = require(doc, "rooms", root);
  require_object(rooms, "rooms");
  RoomLayout lay;
  lay.room_size =
      static_cast<int>(get_int(require(rooms, "room_size", "rooms"), "rooms.room_size", 3, 1024));
  lay.num_rows =
      static_cast<int>(get_int(require(rooms, "num_rows", "rooms"), "rooms.num_rows", 1, 1024));
  lay.num_cols =
      static_cast<int>(get_int(require(rooms, "num_cols", "rooms"), "rooms.num_cols", 1, 1024));
  if (lay.grid_width() < width)
    fail("rooms", "num_cols " + std::to_string(lay.num_cols) + " x room_size " +
                      std::to_string(lay.room_size) + " does not cover width " +
                      std::to_string(width));
  if (lay.grid_height() < height)
    fail("rooms", "num_rows " + std::to_string(lay.num_rows) + " x room_size " +
                      std::to_string(lay.room_size) + " does not cover height " +
                      std::to_string(height));

  Scene sc;
  Env& env = sc.env;
  env.clear(width, height, lay);

  const json& rows = require(doc, "rows", root);
  if (!rows.is_array()) fail("rows", "expected an array of strings, got " + show(rows));
  if (static_cast<int>(rows.size()) != height)
    fail("rows",
         "expected " + std::to_string(height) + " rows, got " + std::to_string(rows.size()));
  for (int y = 0; y < height; ++y) {
    const std::string path = "rows[" + std::to_string(y) + "]";
    const std::string r = get_string(rows[size_t(y)], path);
    if (static_cast<int>(r.size()) != width)
      fail(path,
           "expected " + std::to_string(width) + " characters, got " + std::to_string(r.size()));
    for (int x = 0; x < width; ++x) {
      if (r[size_t(x)] == '#')
        env.put_new(Type::Wall, Color::Grey, {x, y});
      else if (r[size_t(x)] != '.')
        fail(path, std::string("unknown cell character '") + r[size_t(x)] + "' at x=" +
                       std::to_string(x) + " (use '#' or '.', other things go in objects)");
    }
  }

  std::vector<uint8_t> listed(size_t(width) * height, 0);
  if (const json* objs = find(doc, "objects"); objs && !objs->is_null()) {
    if (!objs->is_array()) fail("objects", "expected an array, got " + show(*objs));
    for (size_t k = 0; k < objs->size(); ++k) {
      const std::string path = "objects[" + std::to_string(k) + "]";
      const json& o = (*objs)[k];
      require_object(o, path);
      const int x = static_cast<int>(get_int(require(o, "x", path), path + ".x", 0, width - 1));
      const int y = static_cast<int>(get_int(require(o, "y", path), path + ".y", 0, height - 1));
      if (listed[size_t(y) * width + x])
        fail(path, "a second object at (" + std::to_string(x) + ", " + std::to_string(y) + ")");
      listed[size_t(y) * width + x] = 1;
      const ObjId id = parse_object(env, o, path, true, 0);
      env.place_at(id, {x, y});
    }
  }

  // Carried object.
  if (const json* cj = find(doc, "carrying"); cj && !cj->is_null()) {
    const ObjId id = parse_object(env, *cj, "carrying", false, 0);
    if (!env.object(id).can_pickup())
      fail("carrying.type", "cannot carry a " + std::string(type_name(env.object(id).type)));
    env.set_carrying(id);
  }

  // Outer ring: walls, or locked doors that no key in the scene opens.
  auto key_opens = [&](Color c) {
    for (const Object& o : env.objects())
      if (o.type == Type::Key && o.color == c) return true;
    return false;
  };
  for (int x = 0; x < width; ++x)
    for (int y = 0; y < height; ++y) {
      if (x != 0 && y != 0 && x != width - 1 && y != height - 1) continue;
      const ObjId id = env.cell(x, y);
      const std::string at = "(" + std::to_string(x) + ", " + std::to_string(y) + ")";
      if (id == kNoObj) fail("rows", "outer cell " + at + " must be a wall, got empty");
      const Object& o = env.object(id);
      if (o.type == Type::Wall) continue;
      if (o.type == Type::Door && o.is_locked && !o.is_open && !key_opens(o.color)) continue;
      fail("objects", "outer cell " + at + " must be a wall or a locked door no key opens, got " +
                          std::string(type_name(o.type)));
    }

  // Agent.
  const json& ag = require(doc, "agent", root);
  require_object(ag, "agent");
  const int ax = static_cast<int>(get_int(require(ag, "x", "agent"), "agent.x", 0, width - 1));
  const int ay = static_cast<int>(get_int(require(ag, "y", "agent"), "agent.y", 0, height - 1));
  const int ad = static_cast<int>(get_int(require(ag, "dir", "agent"), "agent.dir", 0, 3));
  if (const ObjId under = env.cell(ax, ay); under != kNoObj && !env.object(under).can_overlap())
    fail("agent", "agent at (" + std::to_string(ax) + ", " + std::to_string(ay) + ") is inside a " +
                      std::string(type_name(env.object(under).type)));
  env.set_agent({ax, ay}, ad);

  env.set_max_steps(
      static_cast<int>(get_int(require(doc, "max_steps", root), "max_steps", 1, 1 << 30)));
  int step_count = 0;
  if (const json* s = find(doc, "step_count"); s && !s->is_null())
    step_count = static_cast<int>(get_int(*s, "step_count", 0, 1 << 30));
  env.set_step_count(step_count);

  // Mission.
  if (const json* m = find(doc, "mission"); m && !m->is_null()) {
    require_object(*m, "mission");
    bool strict = false;
    if (const json* s = find(*m, "strict"); s && !s->is_null())
      strict = get_bool(*s, "mission.strict");
    Instr instr =
        parse_instr(require(*m, "instr", "mission"), "mission.instr", strict, 0, false, false);
    std::string surface;
    try {
      surface = instr.surface(env);
    } catch (const std::invalid_argument& e) {
      fail("mission.instr", e.what());
    }
    const json* tj = find(*m, "text");
    if (tj && !tj->is_null()) {
      const std::string text = get_string(*tj, "mission.text");
      if (text != surface)
        fail("mission.text",
             "'" + text + "' does not match the instruction's text '" + surface + "'");
    }
    env.set_mission_raw(instr, surface);
    env.mutable_mission_instr().reset(env);
  }

  // Probes.
  if (const json* ps = find(doc, "probes"); ps && !ps->is_null()) {
    if (!ps->is_array()) fail("probes", "expected an array, got " + show(*ps));
    for (size_t k = 0; k < ps->size(); ++k) {
      const std::string path = "probes[" + std::to_string(k) + "]";
      const json& p = (*ps)[k];
      require_object(p, path);
      Probe pr;
      pr.reset_at =
          static_cast<int>(get_int(require(p, "reset_at", path), path + ".reset_at", 0, 1 << 30));
      if (pr.reset_at < step_count)
        fail(path + ".reset_at", std::to_string(pr.reset_at) + " is below the scene's step_count " +
                                     std::to_string(step_count));
      pr.instr = parse_instr(require(p, "instr", path), path + ".instr", false, 0, true, false);
      if (pr.reset_at == step_count) {
        pr.instr.reset(env);
        pr.active = true;
      }
      sc.probes.push_back(std::move(pr));
    }
  }

  // Actions.
  if (const json* as = find(doc, "actions"); as && !as->is_null()) {
    if (!as->is_array()) fail("actions", "expected an array of integers, got " + show(*as));
    for (size_t k = 0; k < as->size(); ++k)
      sc.actions.push_back(static_cast<Action>(
          get_int((*as)[k], "actions[" + std::to_string(k) + "]", 0, kNumActions - 1)));
  }
  return sc;
}

Scene load_scene_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("cannot open scene file '" + path + "'");
  std::ostringstream ss;
  ss << f.rdbuf();
  return load_scene(ss.str());
}

std::string save_scene(const Env& env, const std::vector<Action>& actions) {
  ojson doc;
  doc["format"] = "babyai-scene/1";
  doc["width"] = env.width();
  doc["height"] = env.height();
  doc["rooms"] = {{"room_size", env.layout().room_size},
                  {"num_rows", env.layout().num_rows},
                  {"num_cols", env.layout().num_cols}};
  ojson rows = ojson::array();
  ojson objs = ojson::array();
  for (int y = 0; y < env.height(); ++y) {
    std::string r(size_t(env.width()), '.');
    for (int x = 0; x < env.width(); ++x) {
      const ObjId id = env.cell(x, y);
      if (id == kNoObj) continue;
      const Object& o = env.object(id);
      if (o.type == Type::Wall && o.color == Color::Grey) {
        r[size_t(x)] = '#';
        continue;
      }
      ojson j = object_json(env, id, false);
      ojson pj;
      pj["x"] = x;
      pj["y"] = y;
      for (auto& [k, v] : j.items()) pj[k] = v;
      objs.push_back(pj);
    }
    rows.push_back(r);
  }
  doc["rows"] = rows;
  doc["objects"] = objs;
  doc["agent"] = {{"x", env.agent_pos().x}, {"y", env.agent_pos().y}, {"dir", env.agent_dir()}};
  doc["carrying"] =
      env.carrying() == kNoObj ? ojson(nullptr) : object_json(env, env.carrying(), false);
  if (env.has_mission() && !env.mission_instr().empty()) {
    const Instr& in = env.mission_instr();
    doc["mission"] = {
        {"text", env.mission()}, {"instr", instr_json(in, in.root_index())}, {"strict", false}};
  } else {
    doc["mission"] = nullptr;
  }
  doc["max_steps"] = env.max_steps();
  doc["step_count"] = env.step_count();
  doc["probes"] = ojson::array();
  ojson acts = ojson::array();
  for (Action a : actions) acts.push_back(int(a));
  doc["actions"] = acts;
  return doc.dump(2) + "\n";
}

std::string replay_trace(Scene& sc, bool with_grid) {
  Env& env = sc.env;
  ojson doc;
  doc["format"] = "babyai-trace/1";
  doc["mission"] = env.has_mission() ? ojson(env.mission()) : ojson(nullptr);
  doc["max_steps"] = env.max_steps();
  ojson init;
  init["agent"] = {env.agent_pos().x, env.agent_pos().y, env.agent_dir()};
  init["carrying"] = carrying_json(env);
  init["image"] = image_json(env);
  doc["initial"] = init;
  ojson steps = ojson::array();
  std::vector<uint8_t> grid(size_t(env.width()) * env.height() * 3);
  for (Action a : sc.actions) {
    const StepResult r = env.step(a);
    ojson probes = ojson::array();
    for (Probe& p : sc.probes) {
      if (p.active)
        probes.push_back(std::string(status_name(p.instr.verify(env, a))));
      else
        probes.push_back(nullptr);
    }
    ojson s;
    s["t"] = env.step_count();
    s["action"] = int(a);
    s["reward"] = format_reward(r.reward);
    s["terminated"] = r.terminated;
    s["truncated"] = r.truncated;
    s["status"] = r.has_status ? ojson(std::string(status_name(r.status))) : ojson(nullptr);
    s["agent"] = {env.agent_pos().x, env.agent_pos().y, env.agent_dir()};
    s["carrying"] = carrying_json(env);
    s["image"] = image_json(env);
    s["probes"] = probes;
    if (with_grid) {
      env.encode_grid(grid.data());
      ojson g = ojson::array();
      for (uint8_t v : grid) g.push_back(int(v));
      s["grid"] = g;
    }
    steps.push_back(std::move(s));
    // Probes due now are reset just before the next step.
    for (Probe& p : sc.probes)
      if (!p.active && p.reset_at == env.step_count()) {
        p.instr.reset(env);
        p.active = true;
      }
    if (r.done()) break;
  }
  doc["steps"] = steps;
  return doc.dump() + "\n";
}

}  // namespace vlmhrl::env
