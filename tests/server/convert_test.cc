// Validation and translation of requests (server/src/convert.cc), table-driven, plus the
// uniform baseline policy, the task registry and the config file.
#include "vlmhrl/server/convert.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "test_support.h"
#include "vlmhrl/server/config.h"
#include "vlmhrl/server/task_registry.h"
#include "vlmhrl/server/uniform_random_policy.h"

namespace vlmhrl::server {
namespace {

using testing::propose_request;
using testing::record;
using testing::report_request;
using testing::symbolic_obs;
using testing::valid_grid;

struct Case {
  const char* name;
  std::function<void(v1::ProposeSubgoalRequest&)> mutate;
  grpc::StatusCode code;
  const char* field;  // must appear in the message
};

std::string png_bytes(int w, int h) {
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(10, 20, 30));
  std::vector<unsigned char> buf;
  cv::imencode(".png", img, buf);
  return std::string(buf.begin(), buf.end());
}

std::string jpeg_bytes(int w, int h) {
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(200, 100, 50));
  std::vector<unsigned char> buf;
  cv::imencode(".jpg", img, buf);
  return std::string(buf.begin(), buf.end());
}

class ConvertTest : public ::testing::Test {
 protected:
  TaskRegistry registry{testing::level_tasks_fixture()};
  ValidationLimits limits;
};

void set_byte(v1::Observation* o, int i, int v) {
  (*o->mutable_symbolic()->mutable_grid())[static_cast<std::size_t>(i)] = static_cast<char>(v);
}

TEST_F(ConvertTest, ProposeRequestRejections) {
  const grpc::StatusCode kInvalid = grpc::StatusCode::INVALID_ARGUMENT;
  const grpc::StatusCode kNotFound = grpc::StatusCode::NOT_FOUND;
  using R = v1::ProposeSubgoalRequest;
  auto init = [](R& r) { return r.mutable_history()->mutable_initial_observation(); };
  const std::vector<Case> cases = {
      {"empty episode_id", [](R& r) { r.set_episode_id(""); }, kInvalid, "episode_id"},
      {"long episode_id", [](R& r) { r.set_episode_id(std::string(129, 'e')); }, kInvalid,
       "episode_id"},
      {"episode_id with space", [](R& r) { r.set_episode_id("a b"); }, kInvalid, "episode_id"},
      {"episode_id non-ascii", [](R& r) { r.set_episode_id("\xC3\xA9"); }, kInvalid, "episode_id"},
      {"empty run_id", [](R& r) { r.set_run_id(""); }, kInvalid, "run_id"},
      {"task unset", [](R& r) { r.clear_task(); }, kInvalid, "task"},
      {"task kind unset", [](R& r) { r.mutable_task()->Clear(); }, kInvalid, "task"},
      {"unknown task", [](R& r) { r.mutable_task()->set_name("NoSuchLevel"); }, kNotFound,
       "task.name"},
      {"empty task name", [](R& r) { r.mutable_task()->set_name(""); }, kInvalid, "task.name"},
      {"empty custom list", [](R& r) { r.mutable_task()->mutable_custom(); }, kInvalid,
       "task.custom.subgoals"},
      {"custom text outside vocabulary",
       [](R& r) { r.mutable_task()->mutable_custom()->add_subgoals("fly to the moon"); }, kInvalid,
       "task.custom.subgoals[0]"},
      {"custom text repeated",
       [](R& r) {
         auto* c = r.mutable_task()->mutable_custom();
         c->add_subgoals("open the blue box");
         c->add_subgoals("open the blue box");
       },
       kInvalid, "task.custom.subgoals[1]"},
      {"history unset", [](R& r) { r.clear_history(); }, kInvalid, "history"},
      {"subgoal_seq ahead of history", [](R& r) { r.set_subgoal_seq(3); }, kInvalid, "subgoal_seq"},
      {"empty goal", [](R& r) { r.mutable_history()->set_goal(""); }, kInvalid, "history.goal"},
      {"goal too long", [](R& r) { r.mutable_history()->set_goal(std::string(2000, 'g')); },
       kInvalid, "history.goal"},
      {"initial observation unset", [](R& r) { r.mutable_history()->clear_initial_observation(); },
       kInvalid, "history.initial_observation"},
      {"observation kind unset", [&](R& r) { init(r)->clear_kind(); }, kInvalid,
       "history.initial_observation"},
      {"grid of 146 bytes",
       [&](R& r) { init(r)->mutable_symbolic()->set_grid(std::string(146, '\1')); }, kInvalid,
       "history.initial_observation.symbolic.grid"},
      {"grid of 148 bytes",
       [&](R& r) { init(r)->mutable_symbolic()->set_grid(std::string(148, '\1')); }, kInvalid,
       "history.initial_observation.symbolic.grid"},
      {"empty grid", [&](R& r) { init(r)->mutable_symbolic()->set_grid(""); }, kInvalid,
       "symbolic.grid"},
      {"object type 11", [&](R& r) { set_byte(init(r), 30, 11); }, kInvalid, "type"},
      {"colour 6", [&](R& r) { set_byte(init(r), 31, 6); }, kInvalid, "colour"},
      {"state 3", [&](R& r) { set_byte(init(r), 32, 3); }, kInvalid, "state"},
      {"direction 4", [&](R& r) { init(r)->set_direction(4); }, kInvalid,
       "history.initial_observation.direction"},
      {"image encoding unset", [&](R& r) { init(r)->mutable_image()->set_data(png_bytes(4, 4)); },
       kInvalid, "image.encoding"},
      {"image encoding unknown",
       [&](R& r) {
         init(r)->mutable_image()->set_data(png_bytes(4, 4));
         init(r)->mutable_image()->set_encoding(static_cast<v1::ImageEncoding>(9));
       },
       kInvalid, "image.encoding"},
      {"PNG label on JPEG bytes",
       [&](R& r) {
         init(r)->mutable_image()->set_data(jpeg_bytes(4, 4));
         init(r)->mutable_image()->set_encoding(v1::IMAGE_ENCODING_PNG);
       },
       kInvalid, "image.data"},
      {"truncated PNG",
       [&](R& r) {
         init(r)->mutable_image()->set_data(png_bytes(8, 8).substr(0, 30));
         init(r)->mutable_image()->set_encoding(v1::IMAGE_ENCODING_PNG);
       },
       kInvalid, "image.data"},
      {"garbage JPEG",
       [&](R& r) {
         init(r)->mutable_image()->set_data(std::string("\xFF\xD8\xFF") + std::string(50, 'x'));
         init(r)->mutable_image()->set_encoding(v1::IMAGE_ENCODING_JPEG);
       },
       kInvalid, "image.data"},
      {"history_mode unknown", [](R& r) { r.set_history_mode(static_cast<v1::HistoryMode>(7)); },
       kInvalid, "history_mode"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    R r = propose_request();
    c.mutate(r);
    try {
      proposal_query_from_proto(r, registry, limits, HistoryMode::kFull);
      ADD_FAILURE() << "accepted: " << c.name;
    } catch (const RpcError& e) {
      EXPECT_EQ(e.code(), c.code) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos)
          << "message \"" << e.what() << "\" does not name " << c.field;
    }
  }
}

TEST_F(ConvertTest, HistoryRecordRejections) {
  const grpc::StatusCode kInvalid = grpc::StatusCode::INVALID_ARGUMENT;
  using R = v1::ProposeSubgoalRequest;
  auto sg = [](R& r, int i) { return r.mutable_history()->mutable_subgoals(i); };
  const std::vector<Case> cases = {
      {"subgoal_id outside the set", [&](R& r) { sg(r, 0)->set_subgoal_id(3); }, kInvalid,
       "history.subgoals[0].subgoal_id"},
      {"records out of order", [&](R& r) { sg(r, 1)->set_subgoal_seq(0); }, kInvalid,
       "history.subgoals[1].subgoal_seq"},
      {"status unset", [&](R& r) { sg(r, 0)->set_status(v1::SUBGOAL_STATUS_UNSPECIFIED); },
       kInvalid, "history.subgoals[0].status"},
      {"status unknown", [&](R& r) { sg(r, 0)->set_status(static_cast<v1::SubgoalStatus>(8)); },
       kInvalid, "history.subgoals[0].status"},
      {"wrong skill", [&](R& r) { sg(r, 1)->set_skill("GoTo"); }, kInvalid,
       "history.subgoals[1].skill"},
      {"empty subgoal text", [&](R& r) { sg(r, 0)->set_subgoal_text(""); }, kInvalid,
       "history.subgoals[0].subgoal_text"},
      {"end before start", [&](R& r) { sg(r, 0)->set_end_step(0), sg(r, 0)->set_start_step(5); },
       kInvalid, "history.subgoals[0].end_step"},
      {"reward NaN", [&](R& r) { sg(r, 0)->set_reward(std::numeric_limits<double>::quiet_NaN()); },
       kInvalid, "history.subgoals[0].reward"},
      {"positive log_prob", [&](R& r) { sg(r, 0)->set_log_prob(0.5F); }, kInvalid,
       "history.subgoals[0].log_prob"},
      {"value infinite", [&](R& r) { sg(r, 1)->set_value(std::numeric_limits<float>::infinity()); },
       kInvalid, "history.subgoals[1].value"},
      {"bad observation in a record",
       [&](R& r) { sg(r, 0)->mutable_observations(1)->mutable_symbolic()->set_grid("x"); },
       kInvalid, "history.subgoals[0].observations[1].symbolic.grid"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    R r = propose_request("ep", 2);
    c.mutate(r);
    try {
      proposal_query_from_proto(r, registry, limits, HistoryMode::kFull);
      ADD_FAILURE() << "accepted: " << c.name;
    } catch (const RpcError& e) {
      EXPECT_EQ(e.code(), c.code) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
}

TEST_F(ConvertTest, SizeLimits) {
  ValidationLimits small = limits;
  small.max_history_subgoals = 3;
  small.max_observations = 6;
  auto expect_invalid = [&](const v1::ProposeSubgoalRequest& r, const char* field) {
    try {
      proposal_query_from_proto(r, registry, small, HistoryMode::kFull);
      ADD_FAILURE() << "accepted";
    } catch (const RpcError& e) {
      EXPECT_EQ(e.code(), grpc::StatusCode::INVALID_ARGUMENT);
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  expect_invalid(propose_request("ep", 4), "history.subgoals");
  expect_invalid(propose_request("ep", 3), "observations");  // 1 + 3*2 = 7 > 6
  EXPECT_NO_THROW(
      proposal_query_from_proto(propose_request("ep", 2), registry, small, HistoryMode::kFull));
  ValidationLimits tiny_images = limits;
  tiny_images.max_image_side = 16;
  auto r = propose_request();
  auto* img = r.mutable_history()->mutable_initial_observation()->mutable_image();
  img->set_data(png_bytes(32, 8));
  img->set_encoding(v1::IMAGE_ENCODING_PNG);
  try {
    proposal_query_from_proto(r, registry, tiny_images, HistoryMode::kFull);
    ADD_FAILURE() << "accepted a 32-pixel-wide image with a 16-pixel limit";
  } catch (const RpcError& e) {
    EXPECT_NE(std::string(e.what()).find("side limit"), std::string::npos) << e.what();
  }
}

// RAW_RGB pixels with their stated size; a stated size must match what PNG/JPEG decode to;
// each refusal names what was expected.
TEST_F(ConvertTest, RawRgbAndStatedImageSizes) {
  auto with_image = [&](const std::function<void(v1::EncodedImage*)>& set) {
    auto r = propose_request();
    set(r.mutable_history()->mutable_initial_observation()->mutable_image());
    return r;
  };
  auto refused = [&](const v1::ProposeSubgoalRequest& r, const std::string& want) {
    try {
      proposal_query_from_proto(r, registry, limits, HistoryMode::kFull);
      ADD_FAILURE() << "accepted; wanted a refusal naming: " << want;
    } catch (const RpcError& e) {
      EXPECT_EQ(e.code(), grpc::StatusCode::INVALID_ARGUMENT);
      EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
    }
  };
  std::string pixels;
  for (int i = 0; i < 4 * 2 * 3; ++i) pixels.push_back(static_cast<char>(i));
  const ProposalQuery q = proposal_query_from_proto(with_image([&](v1::EncodedImage* im) {
                                                      im->set_encoding(v1::IMAGE_ENCODING_RAW_RGB);
                                                      im->set_width(4);
                                                      im->set_height(2);
                                                      im->set_data(pixels);
                                                    }),
                                                    registry, limits, HistoryMode::kFull);
  const Observation& o = q.history.initial_observation;
  ASSERT_EQ(o.kind, Observation::Kind::kImage);
  EXPECT_EQ(o.image.width, 4);
  EXPECT_EQ(o.image.height, 2);
  EXPECT_EQ(std::string(o.image.rgb.begin(), o.image.rgb.end()), pixels) << "R G B as sent";
  refused(with_image([&](v1::EncodedImage* im) {
            im->set_encoding(v1::IMAGE_ENCODING_RAW_RGB);
            im->set_width(4);
            im->set_height(3);
            im->set_data(pixels);
          }),
          "24 bytes, but a RAW_RGB image of 4x3 is 36 (width x height x 3");
  refused(with_image([&](v1::EncodedImage* im) {
            im->set_encoding(v1::IMAGE_ENCODING_RAW_RGB);
            im->set_data(pixels);
          }),
          "RAW_RGB needs width and height (got 0x0)");
  refused(with_image([&](v1::EncodedImage* im) {
            im->set_encoding(v1::IMAGE_ENCODING_PNG);
            im->set_data(png_bytes(5, 3));
            im->set_width(6);
          }),
          "width x height says 6x0 but the image decodes to 5x3");
  refused(with_image([&](v1::EncodedImage* im) {
            im->set_encoding(static_cast<v1::ImageEncoding>(9));
            im->set_data(pixels);
          }),
          "unknown value 9 (PNG, JPEG or RAW_RGB)");
  // A stated size that matches is fine.
  EXPECT_NO_THROW(proposal_query_from_proto(with_image([&](v1::EncodedImage* im) {
                                              im->set_encoding(v1::IMAGE_ENCODING_JPEG);
                                              im->set_data(jpeg_bytes(8, 8));
                                              im->set_width(8);
                                              im->set_height(8);
                                            }),
                                            registry, limits, HistoryMode::kFull));
}

TEST_F(ConvertTest, ValidRequestTranslates) {
  auto r = propose_request("ep-7", 2);
  r.set_seed(42);
  r.set_history_mode(v1::HISTORY_MODE_ABSTRACT);
  auto* png = r.mutable_history()->mutable_subgoals(1)->add_observations()->mutable_image();
  png->set_data(png_bytes(5, 3));
  png->set_encoding(v1::IMAGE_ENCODING_PNG);
  auto* jpg = r.mutable_history()->mutable_subgoals(1)->add_observations()->mutable_image();
  jpg->set_data(jpeg_bytes(8, 8));
  jpg->set_encoding(v1::IMAGE_ENCODING_JPEG);
  const ProposalQuery q = proposal_query_from_proto(r, registry, limits, HistoryMode::kFull);
  EXPECT_EQ(q.task->name, testing::kTask);
  EXPECT_EQ(q.task->subgoals.size(), 3U);
  EXPECT_EQ(q.history_mode, HistoryMode::kAbstract);
  EXPECT_EQ(q.seed, 42U);
  EXPECT_EQ(q.episode_key, "run-a/ep-7");
  ASSERT_EQ(q.history.subgoals.size(), 2U);
  EXPECT_EQ(q.history.goal, "pick up the red ball");
  EXPECT_EQ(q.history.initial_observation.grid[(3 * 7 + 3) * 3], 6);
  const auto& obs = q.history.subgoals[1].observations;
  ASSERT_EQ(obs.size(), 4U);
  ASSERT_EQ(obs[2].kind, Observation::Kind::kImage);
  EXPECT_EQ(obs[2].image.width, 5);
  EXPECT_EQ(obs[2].image.height, 3);
  ASSERT_EQ(obs[2].image.rgb.size(), 5U * 3U * 3U);
  // cv::Scalar(10, 20, 30) is BGR; the decoded image is RGB.
  EXPECT_EQ(obs[2].image.rgb[0], 30);
  EXPECT_EQ(obs[2].image.rgb[2], 10);
  EXPECT_EQ(obs[3].image.width, 8);
  // Unset history_mode takes the server default.
  r.clear_history_mode();
  EXPECT_EQ(proposal_query_from_proto(r, registry, limits, HistoryMode::kAbstract).history_mode,
            HistoryMode::kAbstract);
}

TEST_F(ConvertTest, CustomTaskTakesSkillsFromVocabulary) {
  auto r = propose_request();
  auto* c = r.mutable_task()->mutable_custom();
  c->add_subgoals("go to the blue ball");
  c->add_subgoals("open the yellow door");
  const ProposalQuery q = proposal_query_from_proto(r, registry, limits, HistoryMode::kFull);
  ASSERT_EQ(q.task->subgoals.size(), 2U);
  EXPECT_TRUE(q.task->name.empty());
  EXPECT_EQ(q.task->subgoals[0].skill, "GoTo");
  EXPECT_EQ(q.task->subgoals[1].skill, "OpenDoor");
}

TEST_F(ConvertTest, DerivedSeedIsStableAndDistinct) {
  auto r = propose_request();
  const std::uint64_t a = proposal_query_from_proto(r, registry, limits, HistoryMode::kFull).seed;
  EXPECT_NE(a, 0U);
  EXPECT_EQ(a, derive_seed("run-a", "ep-1", 0));
  EXPECT_NE(a, derive_seed("run-a", "ep-1", 1));
  EXPECT_NE(a, derive_seed("run-b", "ep-1", 0));
  EXPECT_NE(derive_seed("ab", "c", 0), derive_seed("a", "bc", 0));
}

TEST_F(ConvertTest, ReportRejections) {
  using R = v1::ReportSubgoalResultRequest;
  struct ReportCase {
    const char* name;
    unsigned seq;
    std::function<void(R&)> mutate;
    grpc::StatusCode code;
    const char* field;
  };
  const grpc::StatusCode kInvalid = grpc::StatusCode::INVALID_ARGUMENT;
  const std::vector<ReportCase> cases = {
      {"empty run_id", 0, [](R& r) { r.set_run_id(""); }, kInvalid, "run_id"},
      {"bad episode_id", 0, [](R& r) { r.set_episode_id(std::string(200, 'x')); }, kInvalid,
       "episode_id"},
      {"record unset", 0, [](R& r) { r.clear_record(); }, kInvalid, "record"},
      {"first report without start", 0, [](R& r) { r.clear_start(); }, kInvalid, "start"},
      {"start task unset", 0, [](R& r) { r.mutable_start()->clear_task(); }, kInvalid,
       "start.task"},
      {"start task unknown", 0, [](R& r) { r.mutable_start()->mutable_task()->set_name("X"); },
       grpc::StatusCode::NOT_FOUND, "start.task.name"},
      {"start goal empty", 0, [](R& r) { r.mutable_start()->set_goal(""); }, kInvalid,
       "start.goal"},
      {"start observation unset", 0, [](R& r) { r.mutable_start()->clear_initial_observation(); },
       kInvalid, "start.initial_observation"},
      {"start observation bad", 0,
       [](R& r) {
         r.mutable_start()->mutable_initial_observation()->mutable_symbolic()->set_grid("abc");
       },
       kInvalid, "start.initial_observation.symbolic.grid"},
      {"start history_mode unknown", 0,
       [](R& r) { r.mutable_start()->set_history_mode(static_cast<v1::HistoryMode>(5)); }, kInvalid,
       "start.history_mode"},
      {"subgoal_id outside the set", 0, [](R& r) { r.mutable_record()->set_subgoal_id(9); },
       kInvalid, "record.subgoal_id"},
      {"status unset", 0,
       [](R& r) { r.mutable_record()->set_status(v1::SUBGOAL_STATUS_UNSPECIFIED); }, kInvalid,
       "record.status"},
      {"episode_return infinite", 0,
       [](R& r) { r.set_episode_return(std::numeric_limits<double>::infinity()); }, kInvalid,
       "episode_return"},
      {"later report of an unknown episode", 1, [](R&) {}, grpc::StatusCode::NOT_FOUND,
       "episode_id"},
  };
  for (const ReportCase& c : cases) {
    SCOPED_TRACE(c.name);
    R r = report_request("ep", c.seq);
    c.mutate(r);
    try {
      validate_report(r, nullptr, registry, limits, HistoryMode::kFull);
      ADD_FAILURE() << "accepted: " << c.name;
    } catch (const RpcError& e) {
      EXPECT_EQ(e.code(), c.code) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
  // A later report validates against the episode's task.
  const ValidatedReport ok = validate_report(report_request("ep", 1), registry.find(testing::kTask),
                                             registry, limits, HistoryMode::kFull);
  EXPECT_EQ(ok.record.subgoal_id, 2U);
  EXPECT_EQ(ok.record.status, SubgoalStatus::kSuccess);
}

TEST_F(ConvertTest, TrainRequestRejectionsAndDefaults) {
  using R = v1::TrainRequest;
  struct TrainCase {
    const char* name;
    std::function<void(R&)> mutate;
    grpc::StatusCode code;
    const char* field;
  };
  const grpc::StatusCode kInvalid = grpc::StatusCode::INVALID_ARGUMENT;
  const grpc::StatusCode kNotFound = grpc::StatusCode::NOT_FOUND;
  const std::vector<TrainCase> cases = {
      {"target unset", [](R& r) { r.set_target(v1::TRAIN_TARGET_UNSPECIFIED); }, kInvalid,
       "target"},
      {"target unknown", [](R& r) { r.set_target(static_cast<v1::TrainTarget>(9)); }, kInvalid,
       "target"},
      {"level missing", [](R& r) { r.set_level(""); }, kInvalid, "level"},
      {"level unknown", [](R& r) { r.set_level("BossLevel"); }, kNotFound, "level"},
      {"skill on a high-level job", [](R& r) { r.set_skill("GoTo"); }, kInvalid, "skill"},
      {"skill job with a level", [](R& r) { r.set_target(v1::TRAIN_TARGET_SKILL); }, kInvalid,
       "level"},
      {"skill job without skill",
       [](R& r) {
         r.set_target(v1::TRAIN_TARGET_SKILL);
         r.set_level("");
       },
       kInvalid, "skill"},
      {"unknown skill",
       [](R& r) {
         r.set_target(v1::TRAIN_TARGET_SKILL);
         r.set_level("");
         r.set_skill("Fly");
       },
       kNotFound, "skill"},
      {"source unknown", [](R& r) { r.set_source(static_cast<v1::ExperienceSource>(4)); }, kInvalid,
       "source"},
      {"lm_mode unknown", [](R& r) { r.set_lm_mode(static_cast<v1::LmMode>(4)); }, kInvalid,
       "lm_mode"},
      {"lm_preset unknown", [](R& r) { r.set_lm_preset("gpt4"); }, kInvalid, "lm_preset"},
      {"history_mode unknown", [](R& r) { r.set_history_mode(static_cast<v1::HistoryMode>(3)); },
       kInvalid, "history_mode"},
      {"negative lr", [](R& r) { r.set_lr(-1e-3F); }, kInvalid, "lr"},
      {"NaN lr", [](R& r) { r.set_lr(std::nanf("")); }, kInvalid, "lr"},
      {"frames beyond 1e10", [](R& r) { r.set_frames(20'000'000'000ULL); }, kInvalid, "frames"},
      {"minibatch above iteration",
       [](R& r) {
         r.set_episodes_per_iteration(2);
         r.set_minibatch_episodes(3);
       },
       kInvalid, "minibatch_episodes"},
      {"epochs above 1000", [](R& r) { r.set_epochs(5000); }, kInvalid, "epochs"},
      {"label too long", [](R& r) { r.set_label(std::string(300, 'l')); }, kInvalid, "label"},
      {"missing init checkpoint", [](R& r) { r.set_init_checkpoint("/no/such/file.st"); },
       kNotFound, "init_checkpoint"},
  };
  for (const TrainCase& c : cases) {
    SCOPED_TRACE(c.name);
    R r;
    r.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
    r.set_level(testing::kTask);
    c.mutate(r);
    try {
      train_config_from_proto(r, registry, HistoryMode::kFull);
      ADD_FAILURE() << "accepted: " << c.name;
    } catch (const RpcError& e) {
      EXPECT_EQ(e.code(), c.code) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
  R r;
  r.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
  r.set_level(testing::kTask);
  r.set_frames(2000);
  const TrainConfig c = train_config_from_proto(r, registry, HistoryMode::kAbstract);
  EXPECT_EQ(r.lr(), 1e-4F);
  EXPECT_EQ(r.seed(), 1U);
  EXPECT_EQ(r.episodes_per_iteration(), 4U);
  EXPECT_EQ(r.epochs(), 4U);
  EXPECT_EQ(r.skill_budget_steps(), 16U);
  EXPECT_EQ(r.eval_interval_frames(), 100U);
  EXPECT_EQ(r.eval_episodes(), 100U);
  EXPECT_EQ(r.lm_preset(), "small");
  EXPECT_EQ(r.source(), v1::EXPERIENCE_SOURCE_SIMULATED);
  EXPECT_EQ(r.lm_mode(), v1::LM_MODE_RANDOM_INIT);
  EXPECT_EQ(r.history_mode(), v1::HISTORY_MODE_ABSTRACT);
  EXPECT_EQ(c.frames, 2000U);
  EXPECT_EQ(c.history_mode, HistoryMode::kAbstract);
  ASSERT_TRUE(c.task);
  EXPECT_EQ(c.task->name, testing::kTask);
}

TEST_F(ConvertTest, ProposalCheckedAgainstTheQuery) {
  ProposalQuery q;
  q.task = registry.find(testing::kTask);
  Proposal p;
  p.subgoal_id = 5;
  p.probs.assign(3, 1.0F / 3);
  v1::ProposeSubgoalResponse resp;
  try {
    proposal_to_proto(q, p, 0, &resp);
    ADD_FAILURE() << "accepted an out-of-range subgoal id";
  } catch (const RpcError& e) {
    EXPECT_EQ(e.code(), grpc::StatusCode::INTERNAL);
  }
  p.subgoal_id = 1;
  p.probs.assign(2, 0.5F);
  EXPECT_THROW(proposal_to_proto(q, p, 0, &resp), RpcError);
  p.probs.assign(3, 1.0F / 3);
  p.policy_version = 7;
  proposal_to_proto(q, p, 4, &resp);
  EXPECT_EQ(resp.subgoal_text(), "pick up the green ball");
  EXPECT_EQ(resp.skill(), "Pickup");
  EXPECT_EQ(resp.subgoal_seq(), 4U);
  EXPECT_EQ(resp.policy_version(), 7U);
}

TEST(UniformRandomPolicy, UniformDeterministicAndCoversTheSet) {
  TaskRegistry registry(testing::level_tasks_fixture());
  UniformRandomPolicy policy(3);
  std::vector<ProposalQuery> qs;
  for (std::uint64_t seed = 1; seed <= 600; ++seed) {
    ProposalQuery q;
    q.task = registry.find("GoToBallNeighborOpenRoomR2");
    q.seed = seed;
    qs.push_back(q);
  }
  const auto a = policy.propose_batch(qs);
  const auto b = policy.propose_batch(qs);
  ASSERT_EQ(a.size(), qs.size());
  std::vector<int> counts(6, 0);
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].subgoal_id, b[i].subgoal_id);
    ASSERT_LT(a[i].subgoal_id, 6U);
    ++counts[a[i].subgoal_id];
    ASSERT_EQ(a[i].probs.size(), 6U);
    for (float p : a[i].probs) EXPECT_FLOAT_EQ(p, 1.0F / 6);
    EXPECT_FLOAT_EQ(a[i].log_prob, -std::log(6.0F));
    EXPECT_EQ(a[i].value, 0.0F);
    EXPECT_EQ(a[i].policy_version, 3U);
  }
  for (int c : counts) {  // 100 expected each; 5 sigma is about 46
    EXPECT_GT(c, 50);
    EXPECT_LT(c, 150);
  }
  qs.resize(1);
  qs[0].greedy = true;
  EXPECT_EQ(policy.propose_batch(qs)[0].subgoal_id, 0U);
}

TEST(TaskRegistry, DefaultsAndConflicts) {
  TaskRegistry r(testing::level_tasks_fixture());
  EXPECT_EQ(r.tasks().size(), 3U);
  EXPECT_EQ(r.find("GoToBallNeighborOpenRoomR2")->subgoals.size(), 6U);
  EXPECT_EQ(r.find("MoveToNeighborClosedRoomR2")->subgoals[4].text, "drop next to the blue box");
  EXPECT_EQ(r.skill_of("pass the red door"), "PassDoor");
  EXPECT_FALSE(r.skill_of("dance"));
  EXPECT_TRUE(r.has_skill("OpenBox"));
  EXPECT_THROW(TaskRegistry({{"A", {{"go to the red ball", "GoTo"}}},
                             {"B", {{"go to the red ball", "Pickup"}}}}),
               std::invalid_argument);
  EXPECT_THROW(TaskRegistry(std::vector<TaskSpec>{TaskSpec{"A", {}}}), std::invalid_argument);
}

TEST(Config, JsonFileOverridesDefaultsAndRoundTrips) {
  ServerConfig c = default_config();
  apply_config_json(R"({"listen": "127.0.0.1:6000", "max_queue_depth": 7,
                        "default_history_mode": "abstract", "admin_token": "s3cret",
                        "tasks": {"Tiny": [{"text": "go to the red ball", "skill": "GoTo"}]}})",
                    c);
  EXPECT_EQ(c.listen, "127.0.0.1:6000");
  EXPECT_EQ(c.max_queue_depth, 7U);
  EXPECT_EQ(c.default_history_mode, HistoryMode::kAbstract);
  ASSERT_EQ(c.tasks.size(), 1U);
  EXPECT_EQ(c.tasks[0].subgoals[0].skill, "GoTo");
  EXPECT_NO_THROW(validate_config(c));
  const std::string printed = config_to_json(c);
  EXPECT_EQ(printed.find("s3cret"), std::string::npos) << "the token must be redacted";
  ServerConfig again = default_config();
  apply_config_json(printed, again);
  EXPECT_EQ(again.listen, c.listen);
  EXPECT_EQ(again.max_queue_depth, 7U);
  EXPECT_EQ(again.tasks[0].name, "Tiny");
  EXPECT_EQ(c.max_receive_message_bytes, 64ULL << 20);

  auto rejects = [](const std::string& json, const char* key) {
    ServerConfig x = default_config();
    try {
      apply_config_json(json, x);
      validate_config(x);
      ADD_FAILURE() << "accepted " << json;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  rejects(R"({"lisen": "x"})", "lisen");
  rejects(R"({"max_queue_depth": -1})", "max_queue_depth");
  rejects(R"({"max_queue_depth": "many"})", "max_queue_depth");
  rejects(R"({"max_queue_depth": 0})", "max_queue_depth");
  rejects(R"({"policy": "gpt"})", "policy");
  rejects(R"({"log_level": "loud"})", "log_level");
  rejects(R"({"tasks": {"T": [{"text": "x"}]}})", "tasks.T[0]");
  rejects("[1, 2]", "object");
  rejects("{not json", "JSON");
}

TEST(Config, TaskFilesDeclareRobotTasksWithTheirOwnModel) {
  const auto dir = testing::temp_dir("task-file");
  const auto file = dir / "tasks.json";
  std::ofstream(file) << R"({"tasks": {"Fetch": {
      "goals": ["bring the mug"], "history_mode": "full", "observations": "rgb",
      "image_size": 84, "model_seed": 9,
      "subgoals": [{"text": "go to the kitchen", "skill": "Navigate"},
                   {"text": "go to the red ball", "skill": "Navigate"}]}}})";
  ServerConfig c = default_config();
  c.tasks = {{"Tiny", {{"go to the red ball", "GoTo"}}}};
  apply_config_json(R"({"task_files": [")" + file.string() + R"("]})", c);
  const std::vector<TaskSpec> all = resolved_tasks(c);
  ASSERT_EQ(all.size(), 2U);
  const TaskSpec& t = all[1];
  EXPECT_EQ(t.name, "Fetch");
  ASSERT_TRUE(t.declared());
  EXPECT_EQ(t.goals, std::vector<std::string>{"bring the mug"});
  EXPECT_EQ(t.history_mode, HistoryMode::kFull);
  EXPECT_TRUE(t.own_model->rgb);
  EXPECT_EQ(t.own_model->image_size, 84U);
  EXPECT_EQ(t.own_model->preset, "small");
  EXPECT_EQ(t.own_model->seed, 9U);
  EXPECT_NO_THROW(validate_config(c));
  // A declared task's texts are its own: the same text may name another skill elsewhere, and
  // custom lists do not draw on them.
  const TaskRegistry registry(all);
  EXPECT_EQ(registry.skill_of("go to the red ball"), "GoTo");
  EXPECT_FALSE(registry.skill_of("go to the kitchen"));
  EXPECT_FALSE(registry.has_skill("Navigate"));

  // The printed configuration reads back to the same tasks (a declaration inline here).
  ServerConfig inline_decl = default_config();
  inline_decl.tasks = all;
  ServerConfig again = default_config();
  apply_config_json(config_to_json(inline_decl), again);
  ASSERT_EQ(again.tasks.size(), 2U);
  const TaskSpec& back = again.tasks[0];  // JSON objects print in name order
  EXPECT_EQ(back.name, "Fetch");
  ASSERT_TRUE(back.declared());
  EXPECT_EQ(back.own_model->image_size, 84U);
  EXPECT_EQ(back.goals, t.goals);
  EXPECT_EQ(back.history_mode, HistoryMode::kFull);

  auto rejects = [&dir](const std::string& tasks, const char* what) {
    const auto bad = dir / "bad.json";
    std::ofstream(bad) << tasks;
    try {
      const TaskRegistry r(load_task_file(bad.string()));
      ADD_FAILURE() << "accepted " << tasks;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  const std::string sub = R"("subgoals": [{"text": "a", "skill": "A"}])";
  rejects(R"({"tasks": {"T": {)" + sub + R"(, "observations": "symbolic"}}})", "T.history_mode");
  rejects(R"({"tasks": {"T": {)" + sub + R"(, "history_mode": "full"}}})", "T.observations");
  rejects(R"({"tasks": {"T": {)" + sub + R"(, "history_mode": "full", "observations": "lidar"}}})",
          "\"lidar\" is not");
  rejects(R"({"tasks": {"T": {)" + sub +
              R"(, "history_mode": "full", "observations": "rgb", "image_size": 50}}})",
          "T.image_size");
  rejects(R"({"tasks": {"T": {)" + sub +
              R"(, "history_mode": "full", "observations": "symbolic", "image_size": 56}}})",
          "only for");
  rejects(R"({"tasks": {"T": {)" + sub +
              R"(, "history_mode": "full", "observations": "symbolic", "colour": 1}}})",
          "T.colour");
  rejects(R"({"tasks": {"T": {"subgoals": [{"text": "a", "skill": "A"},
                                          {"text": "a", "skill": "B"}],
                              "history_mode": "full", "observations": "symbolic"}}})",
          "repeats");
  rejects(R"({"tasks": {"T": {)" + sub +
              R"(, "history_mode": "full", "observations": "symbolic", "goals": ["g", "g"]}}})",
          "repeats");
  rejects(R"({"task": {}})", "expected {\"tasks\"");
  rejects("{oops", "not valid JSON");
  try {
    load_task_file((dir / "missing.json").string());
    ADD_FAILURE() << "read a missing file";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("missing.json: cannot read"), std::string::npos);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vlmhrl::server
