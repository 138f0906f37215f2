// A real in-process server on 127.0.0.1 (ephemeral port): round trips, idempotent reports,
// errors through the wire, overload, health, reflection, policy swaps under load,
// durability across a restart, admin auth, metrics, crash isolation, RunSkill.
#include <google/protobuf/descriptor.h>
#include <google/protobuf/dynamic_message.h>
#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "test_support.h"
#include "vlmhrl/server/metrics.h"
#include "vlmhrl/server/policy_table.h"
#include "vlmhrl/server/store.h"

namespace vlmhrl::server {
namespace {

using testing::propose_request;
using testing::report_request;
using testing::Running;
using testing::set_deadline;
using testing::temp_dir;
using testing::test_config;

grpc::Status propose(Running& r, const v1::ProposeSubgoalRequest& req,
                     v1::ProposeSubgoalResponse* resp, int deadline_ms = 5000) {
  grpc::ClientContext ctx;
  set_deadline(ctx, deadline_ms);
  return r.subgoal->ProposeSubgoal(&ctx, req, resp);
}

grpc::Status report(Running& r, const v1::ReportSubgoalResultRequest& req,
                    v1::ReportSubgoalResultResponse* resp) {
  grpc::ClientContext ctx;
  set_deadline(ctx);
  return r.subgoal->ReportSubgoalResult(&ctx, req, resp);
}

// grpc.health.v1 Check through a generic call (HealthCheckRequest{string service = 1}).
int health_status(Running& r, const std::string& service) {
  std::string req;
  req.push_back(0x0A);
  req.push_back(static_cast<char>(service.size()));
  req += service;
  const testing::RawReply reply =
      testing::raw_unary(r.channel, "/grpc.health.v1.Health/Check", req);
  if (!reply.status.ok()) return -static_cast<int>(reply.status.error_code());
  const std::string& bytes = reply.bytes;
  if (bytes.empty()) return 0;  // status UNKNOWN(0) is the default, not serialized
  EXPECT_EQ(bytes[0], 0x08);
  return bytes.size() >= 2 ? bytes[1] : -100;
}

class ServerTest : public ::testing::Test {
 protected:
  std::filesystem::path dir = temp_dir("server");
  void TearDown() override { std::filesystem::remove_all(dir); }
};

TEST_F(ServerTest, ProposeRoundTripIsDeterministic) {
  Running r(test_config(dir));
  v1::ProposeSubgoalResponse a, b, c;
  auto req = propose_request("ep-1", 1);
  ASSERT_TRUE(propose(r, req, &a).ok());
  ASSERT_TRUE(propose(r, req, &b).ok());
  EXPECT_EQ(a.SerializeAsString(), b.SerializeAsString()) << "same history, version and seed";
  EXPECT_LT(a.subgoal_id(), 3U);
  EXPECT_EQ(a.probs_size(), 3);
  EXPECT_EQ(a.subgoal_seq(), 1U);
  EXPECT_EQ(a.policy_version(), 1U);
  EXPECT_FALSE(a.subgoal_text().empty());
  EXPECT_FALSE(a.skill().empty());
  // Seeds spread the draws over the whole set.
  std::set<unsigned> seen;
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    req.set_seed(seed);
    ASSERT_TRUE(propose(r, req, &c).ok());
    seen.insert(c.subgoal_id());
  }
  EXPECT_EQ(seen.size(), 3U);
  req.set_greedy(true);
  ASSERT_TRUE(propose(r, req, &c).ok());
  EXPECT_EQ(c.subgoal_id(), 0U);
}

TEST_F(ServerTest, ErrorsCrossTheWireWithFieldNames) {
  Running r(test_config(dir));
  v1::ProposeSubgoalResponse resp;
  auto req = propose_request();
  req.mutable_task()->set_name("Nope");
  grpc::Status st = propose(r, req, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(st.error_message().find("task.name"), std::string::npos);
  req = propose_request();
  req.mutable_history()->mutable_initial_observation()->mutable_symbolic()->set_grid("short");
  st = propose(r, req, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("147"), std::string::npos) << st.error_message();

  v1::ReportSubgoalResultResponse rr;
  st = report(r, report_request("ghost", 3), &rr);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(st.error_message().find("episode_id"), std::string::npos);
  ASSERT_TRUE(report(r, report_request("e", 0), &rr).ok());
  st = report(r, report_request("e", 2), &rr);  // skips subgoal 1
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("record.subgoal_seq"), std::string::npos);
  auto changed = report_request("e", 0);
  changed.mutable_record()->set_reward(0.5);
  st = report(r, changed, &rr);  // same key, different content
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  auto bad = report_request("e", 1);
  bad.mutable_record()->set_subgoal_id(3);
  st = report(r, bad, &rr);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("record.subgoal_id"), std::string::npos);
  ASSERT_TRUE(report(r, report_request("e", 1, /*done=*/true), &rr).ok());
  st = report(r, report_request("e", 2), &rr);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("ended"), std::string::npos);

  v1::TrainJob job;
  grpc::ClientContext ctx;
  v1::GetTrainJobRequest get;
  get.set_job_id("job-999999");
  EXPECT_EQ(r.training->GetTrainJob(&ctx, get, &job).error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext ctx2;
  v1::TrainRequest train;
  train.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
  train.set_level(testing::kTask);
  st = r.training->Train(&ctx2, train, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("no training backend for target HIGH_LEVEL"), std::string::npos)
      << st.error_message();
  grpc::ClientContext ctx3;
  v1::ListTrainJobsRequest list;
  list.set_limit(5000);
  v1::ListTrainJobsResponse jobs;
  EXPECT_EQ(r.training->ListTrainJobs(&ctx3, list, &jobs).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(ServerTest, ReportsAreIdempotent) {
  Running r(test_config(dir));
  v1::ReportSubgoalResultResponse resp;
  ASSERT_TRUE(report(r, report_request("ep", 0), &resp).ok());
  EXPECT_FALSE(resp.duplicate());
  EXPECT_EQ(resp.stored_subgoals(), 1U);
  EXPECT_EQ(resp.policy_version(), 1U);
  ASSERT_TRUE(report(r, report_request("ep", 1), &resp).ok());
  EXPECT_EQ(resp.stored_subgoals(), 2U);
  const std::uint64_t before = r.server->store().count_reports();
  ASSERT_TRUE(report(r, report_request("ep", 1), &resp).ok());  // a retry
  EXPECT_TRUE(resp.duplicate());
  EXPECT_EQ(resp.stored_subgoals(), 2U);
  ASSERT_TRUE(report(r, report_request("ep", 0), &resp).ok());  // an older retry
  EXPECT_TRUE(resp.duplicate());
  EXPECT_EQ(r.server->store().count_reports(), before);
  // A retry of a later subgoal may omit start (ignored after subgoal 0).
  auto with_start = report_request("ep", 1);
  *with_start.mutable_start() = report_request("ep", 0).start();
  ASSERT_TRUE(report(r, with_start, &resp).ok());
  EXPECT_TRUE(resp.duplicate());
  // The same episode id under another run is another episode.
  auto other = report_request("ep", 0);
  other.set_run_id("run-b");
  ASSERT_TRUE(report(r, other, &resp).ok());
  EXPECT_FALSE(resp.duplicate());
  EXPECT_EQ(resp.stored_subgoals(), 1U);
  EXPECT_EQ(r.server->store().count_reports(), before + 1);
}

TEST_F(ServerTest, ReportsSurviveARestart) {
  auto config = test_config(dir);
  {
    Running r(config);
    v1::ReportSubgoalResultResponse resp;
    for (unsigned seq = 0; seq < 3; ++seq) {
      ASSERT_TRUE(report(r, report_request("durable", seq, seq == 2), &resp).ok());
    }
    r.server->shutdown();
  }
  Running r(config);  // same database file
  EXPECT_EQ(r.server->store().count_reports(), 3U);
  EXPECT_EQ(r.server->store().episode_reports("run-a", "durable").size(), 3U);
  v1::ReportSubgoalResultResponse resp;
  ASSERT_TRUE(report(r, report_request("durable", 2, true), &resp).ok());
  EXPECT_TRUE(resp.duplicate()) << "an acknowledged report is remembered across a restart";
  EXPECT_EQ(resp.stored_subgoals(), 3U);
  // The stored bytes are the request: the learner can read the record back.
  v1::ReportSubgoalResultRequest back;
  ASSERT_TRUE(back.ParseFromString(r.server->store().episode_reports("run-a", "durable")[2]));
  EXPECT_TRUE(back.episode_done());
  EXPECT_EQ(back.record().subgoal_seq(), 2U);
  // Versions never repeat across restarts.
  EXPECT_GE(r.server->policies().version(""), 1U);
}

// A policy slow enough to fill a tiny queue.
class SlowPolicy final : public SubgoalPolicy {
 public:
  explicit SlowPolicy(std::uint64_t v, int ms) : v_(v), ms_(ms) {}
  std::vector<Proposal> propose_batch(const std::vector<ProposalQuery>& qs) const override {
    std::this_thread::sleep_for(std::chrono::milliseconds(ms_));
    return UniformRandomPolicy(v_).propose_batch(qs);
  }
  std::uint64_t version() const override { return v_; }
  std::string describe() const override { return "slow uniform (test)"; }

 private:
  std::uint64_t v_;
  int ms_;
};

TEST_F(ServerTest, OverloadAnswersResourceExhausted) {
  auto config = test_config(dir);
  config.max_queue_depth = 1;
  config.max_batch_size = 1;
  config.batch_workers = 1;
  config.max_batch_delay_us = 0;
  ServerComponents comp;
  comp.policy = std::make_shared<SlowPolicy>(1, 300);
  Running r(config, comp);
  std::atomic<int> ok{0}, exhausted{0}, other{0}, hinted{0};
  std::vector<std::thread> agents;
  for (int i = 0; i < 16; ++i) {
    agents.emplace_back([&, i] {
      v1::ProposeSubgoalResponse resp;
      grpc::ClientContext ctx;
      set_deadline(ctx, 10000);
      const grpc::Status st =
          r.subgoal->ProposeSubgoal(&ctx, propose_request("ep-" + std::to_string(i)), &resp);
      if (st.ok()) {
        ++ok;
      } else if (st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
        ++exhausted;
        const auto& trailers = ctx.GetServerTrailingMetadata();
        const auto hint = trailers.find("grpc-retry-pushback-ms");
        if (hint != trailers.end() && std::string(hint->second.data(), hint->second.size()) ==
                                          std::to_string(config.retry_pushback_ms)) {
          ++hinted;
        }
      } else {
        ++other;
      }
    });
  }
  for (auto& t : agents) t.join();
  EXPECT_GE(ok.load(), 1);
  EXPECT_GE(exhausted.load(), 1) << "16 concurrent requests, one worker, a queue of 1";
  EXPECT_EQ(hinted.load(), exhausted.load()) << "every refusal carries the retry hint";
  EXPECT_EQ(other.load(), 0);
  EXPECT_NE(r.server->metrics().scrape().find("vlmhrl_limit_hits_total{limit=\"queue_depth\"}"),
            std::string::npos);
}

TEST_F(ServerTest, QueuedPastItsDeadline) {
  auto config = test_config(dir);
  config.batch_workers = 1;
  config.max_batch_size = 1;
  config.default_deadline_ms = 50;  // applies to requests that set no deadline
  ServerComponents comp;
  comp.policy = std::make_shared<SlowPolicy>(1, 120);
  Running r(config, comp);
  std::atomic<int> default_expired{0}, own_expired{0}, own_ok{0};
  std::vector<std::thread> agents;
  for (int i = 0; i < 8; ++i) {
    agents.emplace_back([&, i] {
      v1::ProposeSubgoalResponse resp;
      grpc::ClientContext ctx;
      const bool own_deadline = i % 2 == 1;  // a long deadline of its own: honoured
      if (own_deadline) set_deadline(ctx, 20000);
      const grpc::Status st =
          r.subgoal->ProposeSubgoal(&ctx, propose_request("d" + std::to_string(i)), &resp);
      const bool expired = st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
      if (own_deadline) {
        (expired ? own_expired : own_ok)++;
      } else if (expired) {
        ++default_expired;
      }
    });
  }
  for (auto& t : agents) t.join();
  EXPECT_GE(default_expired.load(), 1);
  EXPECT_EQ(own_expired.load(), 0);
  EXPECT_EQ(own_ok.load(), 4);
}

TEST_F(ServerTest, HealthLivenessAndReadiness) {
  auto config = test_config(dir);
  config.policy = "none";
  Running r(config);
  EXPECT_EQ(health_status(r, ""), 1);                 // SERVING
  EXPECT_EQ(health_status(r, kReadinessService), 2);  // NOT_SERVING: no policy yet
  EXPECT_EQ(health_status(r, "no.such.Service"), -static_cast<int>(grpc::StatusCode::NOT_FOUND));
  v1::ProposeSubgoalResponse resp;
  const grpc::Status st = propose(r, propose_request(), &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("no policy"), std::string::npos);
  r.server->policies().publish("", std::make_shared<UniformRandomPolicy>(5));
  EXPECT_EQ(health_status(r, kReadinessService), 1);
  ASSERT_TRUE(propose(r, propose_request(), &resp).ok());
  EXPECT_EQ(resp.policy_version(), 5U);
  r.server->shutdown();
}

TEST_F(ServerTest, ReflectionListsTheServices) {
  Running r(test_config(dir));
  const auto* pool = google::protobuf::DescriptorPool::generated_pool();
  const auto* req_desc =
      pool->FindMessageTypeByName("grpc.reflection.v1alpha.ServerReflectionRequest");
  const auto* resp_desc =
      pool->FindMessageTypeByName("grpc.reflection.v1alpha.ServerReflectionResponse");
  ASSERT_NE(req_desc, nullptr) << "reflection descriptors come with gRPC::grpc++_reflection";
  ASSERT_NE(resp_desc, nullptr);
  google::protobuf::DynamicMessageFactory factory(pool);
  std::unique_ptr<google::protobuf::Message> req(factory.GetPrototype(req_desc)->New());
  req->GetReflection()->SetString(req.get(), req_desc->FindFieldByName("list_services"), "*");

  grpc::GenericStub stub(r.channel);
  grpc::ClientContext ctx;
  set_deadline(ctx);
  grpc::CompletionQueue cq;
  auto call =
      stub.PrepareCall(&ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  void* tag = nullptr;
  bool ok = false;
  call->StartCall(reinterpret_cast<void*>(1));
  ASSERT_TRUE(cq.Next(&tag, &ok) && ok);
  const std::string bytes = req->SerializeAsString();
  grpc::Slice slice(bytes);
  grpc::ByteBuffer out(&slice, 1), in;
  call->WriteLast(out, grpc::WriteOptions(), reinterpret_cast<void*>(2));
  ASSERT_TRUE(cq.Next(&tag, &ok) && ok);
  call->Read(&in, reinterpret_cast<void*>(3));
  ASSERT_TRUE(cq.Next(&tag, &ok) && ok);
  grpc::Status status;
  call->Finish(&status, reinterpret_cast<void*>(4));
  ASSERT_TRUE(cq.Next(&tag, &ok));
  EXPECT_TRUE(status.ok()) << status.error_message();
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  std::vector<grpc::Slice> slices;
  (void)in.Dump(&slices);
  std::string got;
  for (auto& s : slices) got.append(reinterpret_cast<const char*>(s.begin()), s.size());
  std::unique_ptr<google::protobuf::Message> resp(factory.GetPrototype(resp_desc)->New());
  ASSERT_TRUE(resp->ParseFromString(got));
  const std::string text = resp->DebugString();
  EXPECT_NE(text.find("vlmhrl.v1.SubgoalService"), std::string::npos) << text;
  EXPECT_NE(text.find("vlmhrl.v1.TrainingService"), std::string::npos) << text;
  EXPECT_NE(text.find("grpc.health.v1.Health"), std::string::npos) << text;
}

TEST_F(ServerTest, PolicySwapUnderConcurrentProposalsFailsNothing) {
  auto config = test_config(dir);
  config.max_batch_delay_us = 200;
  Running r(config);
  std::atomic<bool> stop{false};
  std::atomic<int> ok{0}, failed{0};
  std::atomic<std::uint64_t> max_seen{0};
  std::vector<std::thread> agents;
  for (int a = 0; a < 6; ++a) {
    agents.emplace_back([&, a] {
      // Until the publisher is done, and at least 30 requests each (bounded).
      for (int i = 0; i < 2000 && (i < 30 || !stop.load()); ++i) {
        v1::ProposeSubgoalResponse resp;
        auto req = propose_request("agent-" + std::to_string(a) + "-" + std::to_string(i));
        const grpc::Status st = propose(r, req, &resp);
        if (!st.ok()) {
          ++failed;
          continue;
        }
        ++ok;
        std::uint64_t prev = max_seen.load();
        while (resp.policy_version() > prev &&
               !max_seen.compare_exchange_weak(prev, resp.policy_version())) {
        }
      }
    });
  }
  for (std::uint64_t v = 2; v <= 21; ++v) {
    r.server->policies().publish(v % 2 == 0 ? "" : testing::kTask,
                                 std::make_shared<UniformRandomPolicy>(v));
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  stop = true;
  for (auto& t : agents) t.join();
  EXPECT_EQ(failed.load(), 0);
  EXPECT_GE(ok.load(), 180);
  EXPECT_GE(max_seen.load(), 2U) << "requests saw the new versions";
  EXPECT_EQ(r.server->policies().version(testing::kTask), 21U);
  EXPECT_EQ(r.server->policies().version(""), 20U);
  // A stale or broken policy is rejected and the serving one stays.
  EXPECT_THROW(r.server->policies().publish("", std::make_shared<UniformRandomPolicy>(3)),
               std::invalid_argument);
  EXPECT_EQ(r.server->policies().version(""), 20U);
}

// Records the size of every batch it answers.
class RecordingPolicy final : public SubgoalPolicy {
 public:
  std::vector<Proposal> propose_batch(const std::vector<ProposalQuery>& qs) const override {
    {
      std::lock_guard lock(mu_);
      sizes_.push_back(qs.size());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    return UniformRandomPolicy(1).propose_batch(qs);
  }
  std::uint64_t version() const override { return 1; }
  std::string describe() const override { return "recording uniform (test)"; }
  std::size_t largest() const {
    std::lock_guard lock(mu_);
    std::size_t m = 0;
    for (std::size_t s : sizes_) m = std::max(m, s);
    return m;
  }

 private:
  mutable std::mutex mu_;
  mutable std::vector<std::size_t> sizes_;
};

TEST_F(ServerTest, ConcurrentEpisodesAreMicroBatched) {
  auto config = test_config(dir);
  config.max_batch_delay_us = 20000;  // generous, so concurrent requests meet
  config.max_batch_size = 8;
  auto policy = std::make_shared<RecordingPolicy>();
  ServerComponents comp;
  comp.policy = policy;
  Running r(config, comp);
  std::atomic<int> ok{0};
  std::vector<std::thread> agents;
  for (int a = 0; a < 16; ++a) {
    agents.emplace_back([&, a] {
      for (int i = 0; i < 5; ++i) {
        // Mixed tasks in one batch: each answer must match its own subgoal set.
        // (built with a format string: GCC 12 warns falsely on chained string +)
        char id[32];
        std::snprintf(id, sizeof id, "b%d-%d", a, i);
        auto req = propose_request(id);
        if (a % 2 == 1) req.mutable_task()->set_name("GoToBallNeighborOpenRoomR2");
        v1::ProposeSubgoalResponse resp;
        if (propose(r, req, &resp).ok() && resp.probs_size() == (a % 2 == 1 ? 6 : 3)) ++ok;
      }
    });
  }
  for (auto& t : agents) t.join();
  EXPECT_EQ(ok.load(), 80);
  EXPECT_GT(policy->largest(), 1U) << "requests from different episodes shared a policy call";
  EXPECT_LE(policy->largest(), 8U) << "max_batch_size holds";
}

class ThrowingPolicy final : public SubgoalPolicy {
 public:
  std::vector<Proposal> propose_batch(const std::vector<ProposalQuery>& qs) const override {
    if (qs.size() == 1 && qs[0].history.goal == "boom") throw std::runtime_error("kaboom");
    auto out = UniformRandomPolicy(1).propose_batch(qs);
    for (std::size_t i = 0; i < qs.size(); ++i) {
      if (qs[i].history.goal == "too long for me") out[i].rejected = "exceeds 512 tokens";
      if (qs[i].history.goal == "too many images") {
        out[i].rejected = "the history has 300 images, the model reads 129";
        out[i].capacity = {"images", 300, 129};
      }
    }
    return out;
  }
  std::uint64_t version() const override { return 1; }
  std::string describe() const override { return "throws on goal \"boom\" (test)"; }
};

TEST_F(ServerTest, APolicyExceptionIsInternalAndTheServerLivesOn) {
  auto config = test_config(dir);
  config.max_batch_size = 1;
  ServerComponents comp;
  comp.policy = std::make_shared<ThrowingPolicy>();
  Running r(config, comp);
  auto req = propose_request();
  req.mutable_history()->set_goal("boom");
  v1::ProposeSubgoalResponse resp;
  const grpc::Status st = propose(r, req, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INTERNAL);
  EXPECT_NE(st.error_message().find("kaboom"), std::string::npos);
  EXPECT_TRUE(propose(r, propose_request(), &resp).ok());
  EXPECT_EQ(health_status(r, ""), 1);
  // A query the policy rejects is the client's error, not the server's.
  req.mutable_history()->set_goal("too long for me");
  const grpc::Status rejected = propose(r, req, &resp);
  EXPECT_EQ(rejected.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(rejected.error_message().find("exceeds 512 tokens"), std::string::npos);
  // A capacity refusal is OUT_OF_RANGE with a CapacityExceeded in the status details.
  req.mutable_history()->set_goal("too many images");
  const grpc::Status full = propose(r, req, &resp);
  EXPECT_EQ(full.error_code(), grpc::StatusCode::OUT_OF_RANGE);
  EXPECT_NE(full.error_message().find("the model reads 129"), std::string::npos);
  v1::ErrorStatus details;
  ASSERT_TRUE(details.ParseFromString(full.error_details()));
  EXPECT_EQ(details.code(), static_cast<int>(grpc::StatusCode::OUT_OF_RANGE));
  ASSERT_EQ(details.details_size(), 1);
  v1::CapacityExceeded capacity;
  ASSERT_TRUE(details.details(0).UnpackTo(&capacity));
  EXPECT_EQ(capacity.resource(), "images");
  EXPECT_EQ(capacity.needed(), 300U);
  EXPECT_EQ(capacity.limit(), 129U);
}

TEST_F(ServerTest, AdminCallsRequireTheBearerToken) {
  auto config = test_config(dir);
  config.admin_token = "t0k3n";
  ServerComponents comp;
  comp.backends[TrainTarget::kHighLevel] = std::make_shared<testing::TestBackend>();
  Running r(config, comp);
  v1::TrainRequest train;
  train.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
  train.set_level(testing::kTask);
  train.set_frames(100);
  v1::TrainJob job;
  {
    grpc::ClientContext ctx;
    EXPECT_EQ(r.training->Train(&ctx, train, &job).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer wrong");
    EXPECT_EQ(r.training->Train(&ctx, train, &job).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer t0k3n");
    ASSERT_TRUE(r.training->Train(&ctx, train, &job).ok());
  }
  {
    grpc::ClientContext ctx;
    v1::CancelTrainJobRequest cancel;
    cancel.set_job_id(job.id());
    EXPECT_EQ(r.training->CancelTrainJob(&ctx, cancel, &job).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    grpc::ClientContext ctx;  // reads need no token
    v1::GetTrainJobRequest get;
    get.set_job_id(job.id());
    EXPECT_TRUE(r.training->GetTrainJob(&ctx, get, &job).ok());
  }
  v1::ServerInfo info;
  grpc::ClientContext ctx;
  ASSERT_TRUE(r.subgoal->GetServerInfo(&ctx, v1::GetServerInfoRequest(), &info).ok());
  EXPECT_TRUE(info.admin_token_required());
}

TEST_F(ServerTest, ServerInfoDescribesTasksAndLimits) {
  auto config = test_config(dir);
  config.max_queue_depth = 77;
  Running r(config);
  v1::ServerInfo info;
  grpc::ClientContext ctx;
  ASSERT_TRUE(r.subgoal->GetServerInfo(&ctx, v1::GetServerInfoRequest(), &info).ok());
  EXPECT_EQ(info.tasks_size(), 3);
  EXPECT_EQ(info.policy_version(), 1U);
  EXPECT_EQ(info.limits().max_queue_depth(), 77U);
  EXPECT_EQ(info.limits().max_receive_message_bytes(), 64ULL << 20);
  EXPECT_FALSE(info.admin_token_required());
  EXPECT_EQ(info.model().preset(), "") << "the baseline has no model preset";
  EXPECT_EQ(info.model().max_images(), test_config(dir).max_observations);
  for (const auto& t : info.tasks()) {
    if (t.name() == "MoveToNeighborClosedRoomR2") {
      ASSERT_EQ(t.subgoals_size(), 5);
      EXPECT_EQ(t.subgoals(4).skill(), "DropNextTo");
    }
  }
}

TEST_F(ServerTest, LargeImageHistoriesFitTheDefaultLimit) {
  Running r(test_config(dir));
  // About 6 MiB of PNG-labelled junk: over gRPC's 4 MiB default, under our 64 MiB.
  auto req = propose_request();
  auto* img = req.mutable_history()->mutable_initial_observation()->mutable_image();
  img->set_encoding(v1::IMAGE_ENCODING_PNG);
  img->set_data(std::string("\x89PNG\r\n\x1a\n", 8) + std::string(6 << 20, '\0'));
  v1::ProposeSubgoalResponse resp;
  const grpc::Status st = propose(r, req, &resp);
  // Received and validated (image too big / not decodable), not refused by the transport.
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_NE(st.error_message().find("image.data"), std::string::npos);
}

TEST_F(ServerTest, MetricsEndpointServesCounters) {
  auto config = test_config(dir);
  config.metrics_listen = "127.0.0.1:0";
  Running r(config);
  v1::ProposeSubgoalResponse resp;
  ASSERT_TRUE(propose(r, propose_request(), &resp).ok());
  v1::ReportSubgoalResultResponse rr;
  ASSERT_TRUE(report(r, report_request("m", 0), &rr).ok());
  const std::string text = r.server->metrics().scrape();
  EXPECT_NE(text.find("vlmhrl_rpc_requests_total{code=\"OK\",method=\"ProposeSubgoal\"} 1"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("vlmhrl_rpc_latency_seconds_bucket"), std::string::npos);
  EXPECT_NE(text.find("vlmhrl_reports_stored_total 1"), std::string::npos);
  EXPECT_NE(text.find("vlmhrl_policy_version{task=\"\"} 1"), std::string::npos);
  EXPECT_NE(text.find("vlmhrl_active_episodes 2"), std::string::npos);
  EXPECT_NE(text.find("vlmhrl_proposal_queue_depth"), std::string::npos);
  EXPECT_NE(text.find("vlmhrl_proposals_total{cache=\"miss\"} 1"), std::string::npos) << text;
  EXPECT_NE(text.find("vlmhrl_proposals_total{cache=\"hit\"} 0"), std::string::npos);
  EXPECT_GT(r.server->metrics_port(), 0);
}

TEST_F(ServerTest, RunSkillStreamsActionsWithMemoryPerStream) {
  {
    Running r(test_config(dir));
    grpc::ClientContext ctx;
    auto stream = r.subgoal->RunSkill(&ctx);
    v1::RunSkillRequest req;
    req.set_subgoal_text("go to the red ball");
    *req.mutable_observation() = testing::symbolic_obs();
    stream->Write(req);
    stream->WritesDone();
    v1::RunSkillResponse resp;
    EXPECT_FALSE(stream->Read(&resp));
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  }
  std::filesystem::remove_all(dir / "test.db");
  ServerComponents comp;
  comp.skills = std::make_shared<testing::TestSkills>();
  Running r(test_config(dir), comp);
  grpc::ClientContext ctx;
  auto stream = r.subgoal->RunSkill(&ctx);
  std::vector<std::uint32_t> actions, steps;
  for (int i = 0; i < 5; ++i) {
    v1::RunSkillRequest req;
    req.set_subgoal_text(i < 3 ? "go to the red ball" : "go to the blue ball");
    *req.mutable_observation() = testing::symbolic_obs();
    ASSERT_TRUE(stream->Write(req));
    v1::RunSkillResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    actions.push_back(resp.action());
    steps.push_back(resp.step());
    EXPECT_EQ(resp.skill(), "GoTo");
    EXPECT_EQ(resp.action_probs_size(), 7);
  }
  v1::RunSkillRequest bad;
  bad.set_subgoal_text("juggle");
  *bad.mutable_observation() = testing::symbolic_obs();
  ASSERT_TRUE(stream->Write(bad));
  stream->WritesDone();
  v1::RunSkillResponse resp;
  EXPECT_FALSE(stream->Read(&resp));
  const grpc::Status st = stream->Finish();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(st.error_message().find("subgoal_text"), std::string::npos);
  // The subgoal changed at message 3: memory cleared, the step count restarts.
  EXPECT_EQ(actions, (std::vector<std::uint32_t>{2, 2, 1, 2, 2}));
  EXPECT_EQ(steps, (std::vector<std::uint32_t>{1, 2, 3, 1, 2}));
}

}  // namespace
}  // namespace vlmhrl::server
