// Request conversion and validation: the input's first byte picks the message
// (ProposeSubgoalRequest, ReportSubgoalResultRequest, TrainRequest), the rest are its bytes.
// Whatever decodes goes through the server's own conversion; a rejection must be an RpcError
// (a status with a message), never another exception, a crash or a hang.
#include <string>

#include "fuzz_target.h"
#include "vlmhrl/server/config.h"
#include "vlmhrl/server/convert.h"
#include "vlmhrl/server/task_registry.h"
#include "vlmhrl/server_app/level_tasks.h"
#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::fuzz {
namespace {

const server::TaskRegistry& registry() {
  static const server::TaskRegistry r(server_app::level_tasks());
  return r;
}

v1::Observation grid_observation() {
  v1::Observation o;
  std::string g(147, '\0');
  for (int i = 0; i < 49; ++i) g[static_cast<std::size_t>(i) * 3] = 1;  // empty floor
  o.mutable_symbolic()->set_grid(g);
  return o;
}

}  // namespace

void FuzzOne(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return;
  const std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  const server::ValidationLimits limits;
  try {
    switch (data[0] % 3) {
      case 0: {
        v1::ProposeSubgoalRequest r;
        if (!r.ParseFromString(bytes)) return;
        (void)server::proposal_query_from_proto(r, registry(), limits,
                                                server::HistoryMode::kAbstract);
        break;
      }
      case 1: {
        v1::ReportSubgoalResultRequest r;
        if (!r.ParseFromString(bytes)) return;
        (void)server::validate_report(r, nullptr, registry(), limits, server::HistoryMode::kFull);
        break;
      }
      default: {
        v1::TrainRequest r;
        if (!r.ParseFromString(bytes)) return;
        (void)server::train_config_from_proto(r, registry(), server::HistoryMode::kAbstract);
        break;
      }
    }
  } catch (const server::RpcError&) {
    // the expected rejection: a status with a message
  }
}

std::vector<std::string> Seeds() {
  v1::ProposeSubgoalRequest p;
  p.set_episode_id("ep");
  p.set_run_id("run");
  p.mutable_task()->set_name("DiscoverHiddenBallBlueBoxR2");
  p.mutable_history()->set_goal("pick up the red ball");
  *p.mutable_history()->mutable_initial_observation() = grid_observation();
  v1::SubgoalRecord* rec = p.mutable_history()->add_subgoals();
  rec->set_subgoal_text("open the blue box");
  rec->set_skill("OpenBox");
  *rec->add_observations() = grid_observation();
  rec->set_status(v1::SUBGOAL_STATUS_SUCCESS);
  p.set_subgoal_seq(1);
  v1::ReportSubgoalResultRequest r;
  r.set_episode_id("ep");
  r.set_run_id("run");
  *r.mutable_record() = *rec;
  r.mutable_record()->set_subgoal_seq(0);
  r.mutable_start()->mutable_task()->set_name("DiscoverHiddenBallBlueBoxR2");
  r.mutable_start()->set_goal("pick up the red ball");
  *r.mutable_start()->mutable_initial_observation() = grid_observation();
  v1::TrainRequest t;
  t.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
  t.set_level("DiscoverHiddenBallBlueBoxR2");
  t.set_frames(1000);
  t.set_label("seed");
  return {std::string(1, '\0') + p.SerializeAsString(),
          std::string(1, '\1') + r.SerializeAsString(),
          std::string(1, '\2') + t.SerializeAsString()};
}

}  // namespace vlmhrl::fuzz
