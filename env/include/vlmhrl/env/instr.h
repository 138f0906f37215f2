// Object descriptions, instruction trees and their verifiers (docs/design/environment.md §6).
//
// An instruction is a flat tree of nodes (value type, cheap to copy with the Env). Leaves
// hold their object descriptions with the object sets resolved at reset; verify() is called
// once per step after the world changed.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "vlmhrl/env/object.h"
#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

class Env;

enum class Status : uint8_t { Continue = 0, Success = 1, Failure = 2 };
std::string_view status_name(Status s);  // "continue", "success", "failure"

enum class Loc : uint8_t { None = 0, Left, Right, Front, Behind };
std::string_view loc_name(Loc l);  // "left", ...; "" for None
std::optional<Loc> parse_loc(std::string_view s);

struct ObjDesc {
  std::optional<Type> type;
  std::optional<Color> color;
  Loc loc = Loc::None;

  // Resolved by find_matching(): matching instances (hidden box contents included) and the
  // grid positions of those on the grid.
  std::vector<ObjId> obj_set;
  std::vector<Vec2> obj_poss;

  ObjDesc() = default;
  ObjDesc(std::optional<Type> t, std::optional<Color> c, Loc l = Loc::None)
      : type(t), color(c), loc(l) {}

  // use_location: fresh resolution (clears obj_set, applies loc); otherwise only re-locate the
  // objects already in obj_set (position refresh).
  void find_matching(const Env& env, bool use_location = true);
  // "red ball", "red ball on your left", "object", ...
  std::string noun_phrase() const;
  // With article: "the red ball" / "a red ball" (counted against env without modifying this);
  // is_carried forces "the".
  std::string surface(const Env& env, bool is_carried = false) const;
  // Same description fields (type, colour, loc), ignoring resolution state.
  bool same_description(const ObjDesc& o) const {
    return type == o.type && color == o.color && loc == o.loc;
  }
};

enum class InstrKind : uint8_t {
  GoTo,
  Pickup,
  Open,
  OpenBox,
  Pass,
  PutNext,
  DropNext,
  DropNotNext,
  DropNothing,
  Before,
  After,
  And,
};
// Scene-file names: "goto", "pickup", "open", "open_box", "pass", "put_next", "drop_next",
// "drop_not_next", "drop_nothing", "before", "after", "and".
std::string_view instr_kind_name(InstrKind k);
std::optional<InstrKind> parse_instr_kind(std::string_view s);
inline bool is_leaf(InstrKind k) {
  return k != InstrKind::Before && k != InstrKind::After && k != InstrKind::And;
}

struct InstrNode {
  InstrKind kind = InstrKind::GoTo;
  bool strict = false;
  // desc: the object of GoTo/Pickup/Open/OpenBox/Pass/DropNothing, the moved object of PutNext,
  // the (optional, has_desc) carried description of DropNext/DropNotNext.
  bool has_desc = true;
  ObjDesc desc;
  // fixed: the reference object of PutNext/DropNext/DropNotNext.
  ObjDesc fixed;
  // Children of Before/After/And (indices into Instr::nodes()).
  int a = -1, b = -1;

  // Verifier state.
  ObjId carried_obj = kNoObj;  // drop leaves: designated object (carried at reset)
  ObjId pre = kNoObj;          // carried object after the previous verify
  Status a_st = Status::Continue, b_st = Status::Continue;
  bool a_done = false, b_done = false;  // a_st / b_st hold a verify result
  ObjId approached = kNoObj;            // Pass state machine
  bool inside = false;
  int rot = 0;
  bool last_match = false;  // done-action mode: the previous step verified as success
};

class Instr {
 public:
  Instr() = default;

  // Leaves.
  static Instr go_to(ObjDesc d);
  static Instr pickup(ObjDesc d, bool strict = false);
  static Instr open(ObjDesc d, bool strict = false);
  static Instr open_box(ObjDesc d, bool strict = false);
  static Instr pass(ObjDesc d, bool strict = false);
  static Instr put_next(ObjDesc move, ObjDesc fixed, bool strict = false);
  // carried: optional description of the carried object (only changes the text).
  static Instr drop_next(std::optional<ObjDesc> carried, ObjDesc fixed, bool strict = false);
  static Instr drop_not_next(std::optional<ObjDesc> carried, ObjDesc fixed, bool strict = false);
  static Instr drop_nothing(ObjDesc d, bool strict = false);
  // Compositions.
  static Instr before(const Instr& a, const Instr& b);
  static Instr after(const Instr& a, const Instr& b);
  static Instr and_(const Instr& a, const Instr& b);

  bool empty() const { return nodes_.empty(); }
  const std::vector<InstrNode>& nodes() const { return nodes_; }
  std::vector<InstrNode>& mutable_nodes() { return nodes_; }
  int root_index() const { return root_; }
  const InstrNode& root() const { return nodes_[root_]; }
  const InstrNode& node(int i) const { return nodes_[i]; }

  // Mission / subgoal text, articles counted against env's current state.
  std::string surface(const Env& env) const;
  // reset_verifier: resolve every description against env (use_location), clear verifier
  // state, designate the carried object for drop leaves, arm PassInstr.
  void reset(const Env& env);
  // Re-locate tracked objects after a grid change (fork: on every grid change).
  void update_objs_poss(const Env& env);
  // Verify one step (call after the world changed).
  Status verify(const Env& env, Action action);

  // Done-action mode (off by default, unused by the paper): a leaf reports success on `done`
  // iff its previous verification succeeded and failure otherwise; other actions continue.
  void set_done_actions(bool on) { done_actions_ = on; }
  bool done_actions() const { return done_actions_; }

  // Number of navigations (PutNext 2, other leaves 1, compositions sum).
  int num_navs() const;
  // Generation-time validation of docs/design/environment.md §6.10 for PutNext leaves (also inside
  // compositions): no object in both sets, no on-grid moved object already next to a fixed
  // position, not the same single object. Requires reset() against env first.
  bool valid_for_generation(const Env& env) const;

 private:
  int append(const Instr& sub);  // copies sub's nodes, returns the index of its root
  std::string surface_node(const Env& env, int i) const;
  void reset_node(const Env& env, int i);
  Status verify_node(const Env& env, int i, Action action);

  // The per-kind rules of docs/design/environment.md §6.3-§6.9, without the done-action wrapper.
  Status verify_rules(const Env& env, int i, Action action);

  std::vector<InstrNode> nodes_;
  int root_ = -1;
  bool done_actions_ = false;
};

}  // namespace vlmhrl::env
