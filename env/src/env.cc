#include "vlmhrl/env/env.h"

namespace vlmhrl::env {

double success_reward(int step_count, int max_steps) {
  const double q = static_cast<double>(step_count) / static_cast<double>(max_steps);
  // volatile keeps the compiler from contracting 1 - 0.9 * q into one FMA, which rounds once
  // instead of twice and changes the last bits of the reward.
  volatile double p = 0.9 * q;
  return 1.0 - p;
}

void Env::clear(const RoomLayout& layout) {
  clear(layout.grid_width(), layout.grid_height(), layout);
}

void Env::clear(int width, int height, const RoomLayout& layout) {
  grid_ = Grid(width, height);
  layout_ = layout;
  objects_.clear();
  agent_pos_ = {0, 0};
  agent_dir_ = 0;
  carrying_ = kNoObj;
  step_count_ = 0;
  ++episode_serial_;
  grid_changed_ = false;
  box_opened_ = kNoObj;
  clear_mission();
}

ObjId Env::add_object(const Object& o) {
  objects_.push_back(o);
  return static_cast<ObjId>(objects_.size() - 1);
}

ObjId Env::add_object(Type t, Color c) {
  Object o;
  o.type = t;
  o.color = c;
  return add_object(o);
}

void Env::place_at(ObjId id, Vec2 p) {
  grid_.set(p, id);
  Object& o = objects_[static_cast<size_t>(id)];
  o.init_pos = p;
  o.cur_pos = p;
}

ObjId Env::put_new(Type t, Color c, Vec2 p) {
  ObjId id = add_object(t, c);
  place_at(id, p);
  return id;
}

void Env::wall_rect(int x, int y, int w, int h) {
  for (int i = x; i < x + w; ++i) {
    put_new(Type::Wall, Color::Grey, {i, y});
    put_new(Type::Wall, Color::Grey, {i, y + h - 1});
  }
  for (int j = y + 1; j < y + h - 1; ++j) {
    put_new(Type::Wall, Color::Grey, {x, j});
    put_new(Type::Wall, Color::Grey, {x + w - 1, j});
  }
}

void Env::set_carrying(ObjId id) {
  carrying_ = id;
  if (id != kNoObj) objects_[static_cast<size_t>(id)].cur_pos = kCarriedPos;
}

void Env::set_mission(const Instr& instr) {
  mission_ = instr;
  has_mission_ = true;
  mission_text_ = mission_.surface(*this);
  mission_.reset(*this);
}

void Env::set_mission_raw(const Instr& instr, std::string text) {
  mission_ = instr;
  has_mission_ = true;
  mission_text_ = std::move(text);
}

void Env::clear_mission() {
  mission_ = Instr();
  has_mission_ = false;
  mission_text_.clear();
}

StepResult Env::step(Action a) {
  StepResult res;
  ++step_count_;
  grid_changed_ = false;
  box_opened_ = kNoObj;

  const Vec2 fp = front_pos();
  const bool front_in = grid_.in_bounds(fp);
  const ObjId fid = front_in ? grid_.get(fp) : kNoObj;

  switch (a) {
    case Action::Left:
      agent_dir_ = (agent_dir_ + 3) & 3;
      break;
    case Action::Right:
      agent_dir_ = (agent_dir_ + 1) & 3;
      break;
    case Action::Forward:
      if (front_in && (fid == kNoObj || object(fid).can_overlap())) {
        agent_pos_ = fp;
        if (fid != kNoObj) {
          const Type t = object(fid).type;
          if (t == Type::Goal) {
            res.terminated = true;
            res.reward = success_reward(step_count_, max_steps_);
          } else if (t == Type::Lava) {
            res.terminated = true;
          }
        }
      }
      break;
    case Action::Pickup:
      if (fid != kNoObj && carrying_ == kNoObj && object(fid).can_pickup()) {
        carrying_ = fid;
        objects_[static_cast<size_t>(fid)].cur_pos = kCarriedPos;
        grid_.set(fp, kNoObj);
        grid_changed_ = true;
      }
      break;
    case Action::Drop:
      if (front_in && fid == kNoObj && carrying_ != kNoObj) {
        grid_.set(fp, carrying_);
        objects_[static_cast<size_t>(carrying_)].cur_pos = fp;
        carrying_ = kNoObj;
        grid_changed_ = true;
      }
      break;
    case Action::Toggle:
      if (fid != kNoObj) {
        Object& o = objects_[static_cast<size_t>(fid)];
        if (o.type == Type::Box) {
          box_opened_ = fid;
          grid_changed_ = true;
          const ObjId inner = o.contains;
          o.cur_pos.reset();
          grid_.set(fp, inner);
          if (inner != kNoObj) {
            Object& in = objects_[static_cast<size_t>(inner)];
            in.init_pos = fp;
            in.cur_pos = fp;
          }
        } else if (o.type == Type::Door) {
          if (o.is_locked) {
            if (carrying_ != kNoObj && object(carrying_).type == Type::Key &&
                object(carrying_).color == o.color) {
              o.is_locked = false;
              o.is_open = true;
            }
          } else {
            o.is_open = !o.is_open;
          }
        }
      }
      break;
    case Action::Done:
      break;
  }

  res.truncated = step_count_ >= max_steps_;

  if (has_mission_) {
    if (grid_changed_) mission_.update_objs_poss(*this);
    res.has_status = true;
    res.status = mission_.verify(*this, a);
    if (res.status == Status::Success) {
      res.terminated = true;
      res.reward = success_reward(step_count_, max_steps_);
    } else if (res.status == Status::Failure) {
      res.terminated = true;
      res.reward = 0.0;
    }
  }
  return res;
}

}  // namespace vlmhrl::env
