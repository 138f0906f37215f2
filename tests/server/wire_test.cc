// Raw bytes on the wire: every method answers request bytes that do not decode as its request
// message with INVALID_ARGUMENT and a message naming the type, and RunSkill ends its stream
// with INVALID_ARGUMENT on such a frame (never OK). The server lives on after each.
#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "test_support.h"

namespace vlmhrl::server {
namespace {

using testing::raw_unary;
using testing::Running;
using testing::temp_dir;
using testing::test_config;

// Bytes no proto3 message decodes: wire type 7 does not exist, a length past the end, a varint
// longer than ten bytes.
std::vector<std::string> undecodable_requests() {
  return {std::string("\x0f", 1), std::string("\x0a\x7f\x01", 3), std::string(11, '\xff')};
}

struct Method {
  const char* path;
  const char* request_type;
};

// Every method whose request arrives in one message (WatchTrainJob streams its replies only).
const std::vector<Method>& single_request_methods() {
  static const std::vector<Method> methods = {
      {"/vlmhrl.v1.SubgoalService/ProposeSubgoal", "vlmhrl.v1.ProposeSubgoalRequest"},
      {"/vlmhrl.v1.SubgoalService/ReportSubgoalResult", "vlmhrl.v1.ReportSubgoalResultRequest"},
      {"/vlmhrl.v1.SubgoalService/GetServerInfo", "vlmhrl.v1.GetServerInfoRequest"},
      {"/vlmhrl.v1.TrainingService/Train", "vlmhrl.v1.TrainRequest"},
      {"/vlmhrl.v1.TrainingService/GetTrainJob", "vlmhrl.v1.GetTrainJobRequest"},
      {"/vlmhrl.v1.TrainingService/ListTrainJobs", "vlmhrl.v1.ListTrainJobsRequest"},
      {"/vlmhrl.v1.TrainingService/WatchTrainJob", "vlmhrl.v1.WatchTrainJobRequest"},
      {"/vlmhrl.v1.TrainingService/CancelTrainJob", "vlmhrl.v1.CancelTrainJobRequest"},
  };
  return methods;
}

class WireTest : public ::testing::Test {
 protected:
  std::filesystem::path dir = temp_dir("wire");
  void TearDown() override { std::filesystem::remove_all(dir); }
};

TEST_F(WireTest, UndecodableRequestsAreInvalidArgumentOnEveryMethod) {
  Running r(test_config(dir));
  for (const Method& m : single_request_methods()) {
    for (const std::string& bytes : undecodable_requests()) {
      const testing::RawReply reply = raw_unary(r.channel, m.path, bytes);
      EXPECT_EQ(reply.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << m.path;
      EXPECT_NE(reply.status.error_message().find(m.request_type), std::string::npos)
          << m.path << ": " << reply.status.error_message();
    }
  }
  // The same methods still answer well-formed bytes.
  const testing::RawReply info =
      raw_unary(r.channel, "/vlmhrl.v1.SubgoalService/GetServerInfo", "");
  EXPECT_TRUE(info.status.ok()) << info.status.error_message();
  v1::ServerInfo parsed;
  EXPECT_TRUE(parsed.ParseFromString(info.bytes));
  EXPECT_FALSE(parsed.tasks().empty());
  const testing::RawReply proposal =
      raw_unary(r.channel, "/vlmhrl.v1.SubgoalService/ProposeSubgoal",
                testing::propose_request().SerializeAsString());
  EXPECT_TRUE(proposal.status.ok()) << proposal.status.error_message();
}

// One RunSkill stream over raw bytes: `frames` written in order, each answer read before the
// next write; returns the answers read and the final status.
struct StreamResult {
  int answers = 0;
  grpc::Status status;
};
StreamResult run_skill_raw(const std::shared_ptr<grpc::Channel>& channel,
                           const std::vector<std::string>& frames) {
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  auto call = stub.PrepareCall(&ctx, "/vlmhrl.v1.SubgoalService/RunSkill", &cq);
  auto wait = [&cq] {
    void* tag = nullptr;
    bool ok = false;
    EXPECT_TRUE(cq.Next(&tag, &ok));
    return ok;
  };
  StreamResult result;
  call->StartCall(nullptr);
  EXPECT_TRUE(wait());
  for (const std::string& f : frames) {
    grpc::Slice slice(f);
    call->Write(grpc::ByteBuffer(&slice, 1), nullptr);
    if (!wait()) break;
    grpc::ByteBuffer answer;
    call->Read(&answer, nullptr);
    if (!wait()) break;
    ++result.answers;
  }
  call->WritesDone(nullptr);
  wait();
  call->Finish(&result.status, nullptr);
  wait();
  return result;
}

TEST_F(WireTest, RunSkillEndsWithInvalidArgumentOnAMalformedFrame) {
  ServerComponents comp;
  comp.skills = std::make_shared<testing::TestSkills>();
  Running r(test_config(dir), comp);
  v1::RunSkillRequest good;
  good.set_subgoal_text("go to the red ball");
  *good.mutable_observation() = testing::symbolic_obs();
  for (const std::string& bad : undecodable_requests()) {
    const StreamResult s = run_skill_raw(r.channel, {good.SerializeAsString(), bad});
    EXPECT_EQ(s.answers, 1);
    EXPECT_EQ(s.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.status.error_message().find("message 1"), std::string::npos)
        << s.status.error_message();
    EXPECT_NE(s.status.error_message().find("vlmhrl.v1.RunSkillRequest"), std::string::npos);
  }
  // A stream the client simply closes ends OK.
  const StreamResult clean = run_skill_raw(r.channel, {good.SerializeAsString()});
  EXPECT_EQ(clean.answers, 1);
  EXPECT_TRUE(clean.status.ok()) << clean.status.error_message();
}

}  // namespace
}  // namespace vlmhrl::server
