// Shortest action sequences on the true grid for the expert planner. States are (cell,
// direction); actions left/right/forward cost 1, a closed door on the way costs one more
// (toggle, then forward), a locked door is passable only with its key in hand, and (when
// asked) a key/ball/box on the way can be cleared at a higher cost (pick it up).
// Searches reuse their buffers, so a query allocates nothing once warmed up.
#pragma once

#include <cstdint>
#include <vector>

#include "vlmhrl/env/env.h"

namespace vlmhrl::env::expert_detail {

// A set of grid cells, indexed y*W + x.
class CellSet {
 public:
  void reset(int width, int height) {
    w_ = width;
    h_ = height;
    bits_.assign(static_cast<std::size_t>(width) * height, 0);
    count_ = 0;
  }
  void add(Vec2 p) {
    if (p.x < 0 || p.y < 0 || p.x >= w_ || p.y >= h_) return;
    std::uint8_t& b = bits_[static_cast<std::size_t>(p.y) * w_ + p.x];
    count_ += b == 0;
    b = 1;
  }
  bool has(Vec2 p) const {
    return p.x >= 0 && p.y >= 0 && p.x < w_ && p.y < h_ &&
           bits_[static_cast<std::size_t>(p.y) * w_ + p.x] != 0;
  }
  bool empty() const { return count_ == 0; }
  // Adds every cell of o (same size).
  void merge(const CellSet& o) {
    for (std::size_t i = 0; i < bits_.size() && i < o.bits_.size(); ++i)
      if (o.bits_[i] && !bits_[i]) bits_[i] = 1, ++count_;
  }

 private:
  int w_ = 0, h_ = 0, count_ = 0;
  std::vector<std::uint8_t> bits_;
};

// What a search found: the first action of a cheapest path, or that the start already
// satisfies the goal, or nothing.
struct PathStep {
  enum Kind : std::uint8_t { kNone, kAtGoal, kMove } kind = kNone;
  Action action = Action::Done;
  int cost = 0;
  // For kMove: the path goes through a key/ball/box that must be picked up on the way.
  bool uses_blocker = false;
};

class PathPlanner {
 public:
  // Cheapest way from the agent's state to a state whose front cell is in `targets`.
  // `with_blockers` lets the path go through keys/balls/boxes (the action is Pickup when
  // the agent faces one, so the caller must free its hands first).
  // Cells of `avoid` (when given) are never entered.
  PathStep to_facing(const Env& env, const CellSet& targets, bool with_blockers,
                     const CellSet* avoid = nullptr);
  // Cheapest way to any state (cell, dir) flagged in `goal`, indexed (y*W + x)*4 + dir.
  PathStep to_states(const Env& env, const std::vector<std::uint8_t>& goal, bool with_blockers);

  // For the pass-door verifier once it is "inside" with turn count `rot` (mod 4), from the
  // agent state (pos, dir): the cheapest left/right/forward(/toggle) sequence ending in a
  // forward taken with rot = 0 after which the front cell is empty, never moving forward
  // while rot = 2. With empty hands one key/ball/box on the way may be picked up.
  PathStep pass_exit(const Env& env, Vec2 pos, Dir dir, int rot);

 private:
  // Dial's bucket queue: every edge costs less than kBuckets, so the costs waiting at any
  // time span fewer than kBuckets values and each bucket holds a single cost.
  struct Heap {
    static constexpr int kBuckets = 32;
    std::vector<int> buckets[kBuckets];
    int current = 0;
    std::size_t size = 0;
    void clear() {
      for (auto& b : buckets) b.clear();
      current = 0;
      size = 0;
    }
    bool empty() const { return size == 0; }
    void push(int cost, int state) {
      buckets[cost % kBuckets].push_back(state);
      ++size;
    }
    // Returns (cost << 32 | state) of a cheapest entry.
    std::uint64_t pop() {
      while (buckets[current % kBuckets].empty()) ++current;
      std::vector<int>& b = buckets[current % kBuckets];
      const int s = b.back();
      b.pop_back();
      --size;
      return (static_cast<std::uint64_t>(current) << 32) | static_cast<std::uint32_t>(s);
    }
  };
  void prepare(std::size_t states);
  template <class Goal>
  PathStep search(const Env& env, Goal is_goal, bool with_blockers, const CellSet* avoid);

  std::vector<int> dist_;
  std::vector<std::uint8_t> first_;  // first action of the best path, per state
  std::vector<std::uint8_t> uses_;   // the best path goes through a blocker
  Heap heap_;
};

// Cell predicates on the true grid.
bool cell_free(const Env& env, Vec2 p);      // in bounds and empty (no object at all)
bool cell_walkable(const Env& env, Vec2 p);  // the agent may stand there now
bool cell_pickable(const Env& env, Vec2 p);  // a key, ball or box lies there
// A drop here keeps the surroundings connected: no door 4-adjacent, at most one
// free/blocked run around the 8-neighbourhood, and every object next to it keeps another
// free neighbour.
bool safe_drop_cell(const Env& env, Vec2 p);

}  // namespace vlmhrl::env::expert_detail
