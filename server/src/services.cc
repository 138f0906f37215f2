#include "services.h"

#include "wire.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <spdlog/spdlog.h>
#include <algorithm>

namespace vlmhrl::server {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Runs a handler body: RpcError becomes its status, any other exception INTERNAL with its
// message (one failing request never takes the server down); every call is counted.
template <typename F>
grpc::Status guarded(ServiceState& s, const char* method, F&& body) {
  const Clock::time_point t0 = Clock::now();
  grpc::Status status;
  try {
    status = body();
  } catch (const RpcError& e) {
    status = e.status();
  } catch (const std::exception& e) {
    status = grpc::Status(grpc::StatusCode::INTERNAL, std::string(method) + ": " + e.what());
  } catch (...) {
    status = grpc::Status(grpc::StatusCode::INTERNAL, std::string(method) + ": unknown error");
  }
  s.metrics.observe_rpc(method, status_code_name(status.error_code()), seconds_since(t0));
  if (status.error_code() == grpc::StatusCode::INTERNAL) {
    spdlog::error("rpc={} code=INTERNAL msg=\"{}\"", method, status.error_message());
  } else if (!status.ok()) {
    spdlog::debug("rpc={} code={} msg=\"{}\"", method, status_code_name(status.error_code()),
                  status.error_message());
  }
  return status;
}

std::string deterministic_bytes(const google::protobuf::Message& m) {
  std::string out;
  {
    google::protobuf::io::StringOutputStream raw(&out);
    google::protobuf::io::CodedOutputStream coded(&raw);
    coded.SetSerializationDeterministic(true);
    m.SerializeToCodedStream(&coded);
  }
  return out;
}

// The retry hint of a RESOURCE_EXHAUSTED answer, read by gRPC's retry policy and our clients.
void set_retry_pushback(grpc::ServerContextBase& context, std::uint32_t ms) {
  context.AddTrailingMetadata("grpc-retry-pushback-ms", std::to_string(ms));
}

// The deadline a proposal must be answered by: the client's own, or the default when the
// client set none.
Clock::time_point proposal_deadline(const grpc::CallbackServerContext& ctx,
                                    std::uint32_t default_ms) {
  const auto client = ctx.deadline();
  if (client == std::chrono::system_clock::time_point::max()) {
    return Clock::now() + std::chrono::milliseconds(default_ms);
  }
  const auto remaining = client - std::chrono::system_clock::now();
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(remaining);
}

// A unary call read and answered through its streamer, so that request bytes that do not
// decode are INVALID_ARGUMENT (wire.h).
template <typename Req, typename Resp, typename F>
grpc::Status serve_unary(ServiceState& s, const char* method, grpc::ServerContext& context,
                         grpc::ServerUnaryStreamer<Req, Resp>* stream, F&& body) {
  const grpc::Status status = guarded(s, method, [&]() -> grpc::Status {
    Req req;
    if (!stream->Read(&req)) throw_invalid(undecodable("request", req));
    Resp resp;
    const grpc::Status st = body(req, &resp);
    if (st.ok()) stream->Write(resp);
    return st;
  });
  if (status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
    set_retry_pushback(context, s.config.retry_pushback_ms);
  }
  return status;
}

bool constant_time_equal(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  }
  return diff == 0;
}

}  // namespace

std::size_t EpisodeTracker::touch(const std::string& key) {
  std::lock_guard lock(mu_);
  const Clock::time_point now = Clock::now();
  last_seen_[key] = now;
  if (now - last_prune_ > std::chrono::seconds(1)) {
    last_prune_ = now;
    for (auto it = last_seen_.begin(); it != last_seen_.end();) {
      it = now - it->second > idle_ ? last_seen_.erase(it) : std::next(it);
    }
  }
  return last_seen_.size();
}

std::size_t EpisodeTracker::end(const std::string& key) {
  std::lock_guard lock(mu_);
  last_seen_.erase(key);
  return last_seen_.size();
}

std::size_t EpisodeTracker::size() const {
  std::lock_guard lock(mu_);
  return last_seen_.size();
}

// ---------------------------------------------------------------------------------------
// SubgoalService

// RunSkill's index among SubgoalService's methods in subgoal.proto (the generated service
// numbers them in declaration order).
constexpr int kRunSkillMethodIndex = 2;

SubgoalServiceImpl::SubgoalServiceImpl(ServiceState& s) : s_(s) {
  using RawStream = grpc::ServerReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>;
  MarkMethodStreamed(kRunSkillMethodIndex,
                     new grpc::internal::BidiStreamingHandler<SubgoalServiceImpl, grpc::ByteBuffer,
                                                              grpc::ByteBuffer>(
                         [](SubgoalServiceImpl* self, grpc::ServerContext* context,
                            RawStream* stream) { return self->run_skill(context, stream); },
                         this));
}

grpc::ServerUnaryReactor* SubgoalServiceImpl::ProposeSubgoal(grpc::CallbackServerContext* context,
                                                             const grpc::ByteBuffer* request_bytes,
                                                             grpc::ByteBuffer* response_bytes) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const Clock::time_point t0 = Clock::now();
  ServiceState& s = s_;
  auto finish = [&s, reactor, t0](const grpc::Status& status) {
    s.metrics.observe_rpc("ProposeSubgoal", status_code_name(status.error_code()),
                          seconds_since(t0));
    if (status.error_code() == grpc::StatusCode::INTERNAL) {
      spdlog::error("rpc=ProposeSubgoal code=INTERNAL msg=\"{}\"", status.error_message());
    } else if (!status.ok()) {
      spdlog::debug("rpc=ProposeSubgoal code={} msg=\"{}\"", status_code_name(status.error_code()),
                    status.error_message());
    }
    reactor->Finish(status);
  };
  try {
    v1::ProposeSubgoalRequest request;
    if (!parse_bytes(*request_bytes, request)) throw_invalid(undecodable("request", request));
    ProposalQuery query =
        proposal_query_from_proto(request, s.registry, s.limits, s.config.default_history_mode);
    s.metrics.set_active_episodes(s.episodes.touch(query.episode_key));
    ProposalBatcher::Item item;
    item.task_name = request.task().kind_case() == v1::Task::kName ? request.task().name() : "";
    item.query = std::move(query);
    item.deadline = proposal_deadline(*context, s.config.default_deadline_ms);
    const std::uint32_t seq = request.subgoal_seq();
    item.done = [finish, response_bytes, seq, &s,
                 task = item.task_name](ProposalBatcher::Result r) {
      grpc::Status status;
      try {
        switch (r.outcome) {
          case ProposalBatcher::Outcome::kOk: {
            Proposal& p = r.proposal;
            // A declared task's subgoal texts are the robot's own: they run as declared.
            if (p.text.empty() && s.subgoal_text && !r.query.task->declared() &&
                p.subgoal_id < r.query.task->subgoals.size())
              p.text = s.subgoal_text(r.query.task->subgoals[p.subgoal_id], r.query.history);
            v1::ProposeSubgoalResponse response;
            proposal_to_proto(r.query, r.proposal, seq, &response);
            *response_bytes = to_bytes(response);
            s.metrics.observe_proposal(r.proposal.cache_hit);
            if (const PolicyPtr p = s.policies.get(task)) {
              const bool own = !task.empty() && p != s.policies.get("");
              s.metrics.set_policy_cache(own ? task : "", p->cache_stats());
            }
            break;
          }
          case ProposalBatcher::Outcome::kNoPolicy:
            status = grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "task: " + r.error);
            break;
          case ProposalBatcher::Outcome::kDeadlineExceeded:
            s.metrics.limit_hit("deadline");
            status = grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, r.error);
            break;
          case ProposalBatcher::Outcome::kRejected:
            if (const CapacityShortfall& c = r.proposal.capacity; !c.resource.empty()) {
              v1::CapacityExceeded detail;
              detail.set_resource(c.resource);
              detail.set_needed(static_cast<std::uint32_t>(c.needed));
              detail.set_limit(static_cast<std::uint32_t>(c.limit));
              status =
                  status_with_detail(grpc::StatusCode::OUT_OF_RANGE, "history: " + r.error, detail);
            } else {
              status = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                    "history: the policy cannot serve it: " + r.error);
            }
            break;
          case ProposalBatcher::Outcome::kPolicyError:
            status = grpc::Status(grpc::StatusCode::INTERNAL, r.error);
            break;
        }
      } catch (const RpcError& e) {
        status = e.status();
      } catch (const std::exception& e) {
        status = grpc::Status(grpc::StatusCode::INTERNAL, e.what());
      }
      finish(status);
    };
    if (!s.batcher.submit(std::move(item))) {
      s.metrics.limit_hit("queue_depth");
      set_retry_pushback(*context, s.config.retry_pushback_ms);
      finish(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          "proposal queue is full (max_queue_depth " +
                              std::to_string(s.config.max_queue_depth) + "); retry later"));
    }
  } catch (const RpcError& e) {
    finish(e.status());
  } catch (const std::exception& e) {
    finish(grpc::Status(grpc::StatusCode::INTERNAL, std::string("ProposeSubgoal: ") + e.what()));
  }
  return reactor;
}

grpc::Status SubgoalServiceImpl::StreamedReportSubgoalResult(
    grpc::ServerContext* context,
    grpc::ServerUnaryStreamer<v1::ReportSubgoalResultRequest, v1::ReportSubgoalResultResponse>*
        stream) {
  return serve_unary(s_, "ReportSubgoalResult", *context, stream,
                     [this](const auto& req, auto* resp) { return report(req, resp); });
}

grpc::Status SubgoalServiceImpl::report(const v1::ReportSubgoalResultRequest& request,
                                        v1::ReportSubgoalResultResponse* resp) {
  const v1::ReportSubgoalResultRequest* req = &request;
  validate_id("episode_id", req->episode_id());
  validate_id("run_id", req->run_id());
  if (!req->has_record()) throw_invalid("record: must be set");
  const std::uint32_t seq = req->record().subgoal_seq();
  std::shared_ptr<const TaskSpec> episode_task;
  std::string task_name;
  if (seq > 0) {
    auto row = s_.store.find_episode(req->run_id(), req->episode_id());
    if (!row) {
      throw_not_found("episode_id: unknown episode \"" + req->episode_id() + "\" of run_id \"" +
                      req->run_id() + "\" (its subgoal 0 was never reported)");
    }
    v1::Task task;
    if (!task.ParseFromString(row->task_blob)) {
      throw std::runtime_error("stored task of the episode does not parse");
    }
    if (task.kind_case() == v1::Task::kName) task_name = task.name();
    episode_task = resolve_task("stored episode task", task, s_.registry, s_.limits);
  } else if (req->start().task().kind_case() == v1::Task::kName) {
    task_name = req->start().task().name();
  }
  ValidatedReport checked =
      validate_report(*req, episode_task, s_.registry, s_.limits, s_.config.default_history_mode);
  // The stored form: what a retry must repeat exactly (start is ignored after seq 0).
  v1::ReportSubgoalResultRequest canonical = *req;
  if (seq > 0) canonical.clear_start();
  Store::ReportRow row;
  row.run_id = req->run_id();
  row.episode_id = req->episode_id();
  row.subgoal_seq = seq;
  row.report_blob = deterministic_bytes(canonical);
  row.policy_version = req->record().policy_version();
  row.training_enabled = req->training_enabled();
  row.episode_done = req->episode_done();
  row.episode_return = req->episode_return();
  if (seq == 0) {
    Store::EpisodeStartRow start;
    start.task_name = task_name;
    start.task_blob = deterministic_bytes(req->start().task());
    start.goal = req->start().goal();
    start.start_blob = deterministic_bytes(req->start());
    start.training_enabled = req->training_enabled();
    row.start = std::move(start);
  }
  const Store::PutOutcome out = s_.store.put_report(row);
  const std::string at = "record.subgoal_seq: " + std::to_string(seq);
  switch (out.result) {
    case Store::PutResult::kStored:
      s_.metrics.add_reports_stored(1);
      break;
    case Store::PutResult::kDuplicate:
      resp->set_duplicate(true);
      break;
    case Store::PutResult::kConflict:
      throw_precondition(at + ": a different report for this subgoal is already stored");
    case Store::PutResult::kUnknownEpisode:
      throw_not_found("episode_id: unknown episode \"" + req->episode_id() + "\"");
    case Store::PutResult::kGap:
      throw_precondition(at + " but the episode has " + std::to_string(out.stored_subgoals) +
                         " stored subgoals; report subgoal " + std::to_string(out.stored_subgoals) +
                         " first");
    case Store::PutResult::kEpisodeDone:
      throw_precondition("episode_id: the episode already ended after " +
                         std::to_string(out.stored_subgoals) + " subgoals");
  }
  const std::string episode_key = req->run_id() + "/" + req->episode_id();
  if (req->episode_done()) {
    s_.metrics.set_active_episodes(s_.episodes.end(episode_key));
    if (const PolicyPtr p = s_.policies.get(task_name)) p->end_episode(episode_key);
  } else {
    s_.metrics.set_active_episodes(s_.episodes.touch(episode_key));
  }
  resp->set_stored_subgoals(out.stored_subgoals);
  resp->set_policy_version(s_.policies.version(task_name));
  return grpc::Status::OK;
}

grpc::Status SubgoalServiceImpl::run_skill(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>* stream) {
  return guarded(s_, "RunSkill", [&]() -> grpc::Status {
    if (!s_.skills) throw_precondition("skill: no skill library is loaded in this server");
    std::unique_ptr<SkillSession> session;
    std::string session_skill;
    std::string last_text;
    std::uint32_t steps = 0;
    grpc::ByteBuffer frame;
    v1::RunSkillRequest req;
    std::uint64_t n = 0;
    while (!context->IsCancelled() && stream->Read(&frame)) {
      const std::string at = "message " + std::to_string(n) + ": ";
      if (!parse_bytes(frame, req)) throw_invalid(undecodable("message " + std::to_string(n), req));
      ++n;
      if (req.subgoal_text().empty()) throw_invalid(at + "subgoal_text: must not be empty");
      if (req.subgoal_text().size() > s_.limits.max_text_bytes) {
        throw_invalid(at + "subgoal_text: exceeds the text limit");
      }
      if (req.episode_id().size() > 128) throw_invalid(at + "episode_id: exceeds 128 characters");
      std::string skill = req.skill();
      if (skill.empty()) skill = s_.skills->skill_for(req.subgoal_text());
      if (skill.empty()) {
        throw_not_found(at + "subgoal_text: no loaded skill serves \"" + req.subgoal_text() + "\"");
      }
      if (!req.has_observation()) throw_invalid(at + "observation: must be set");
      const Observation obs = observation_from_proto("observation", req.observation(), s_.limits);
      if (!session || skill != session_skill) {
        try {
          session = s_.skills->open(skill);
        } catch (const std::invalid_argument& e) {
          throw_not_found(at + "skill: " + e.what());
        }
        session_skill = skill;
        steps = 0;
      } else if (req.reset_memory() || req.subgoal_text() != last_text) {
        session->reset();
        steps = 0;
      }
      last_text = req.subgoal_text();
      const SkillStep step = session->step(req.subgoal_text(), obs);
      if (step.action >= kNumActions) {
        throw std::runtime_error("skill " + skill + " answered action " +
                                 std::to_string(step.action));
      }
      v1::RunSkillResponse resp;
      resp.set_action(step.action);
      resp.mutable_action_probs()->Assign(step.action_probs.begin(), step.action_probs.end());
      resp.set_value(step.value);
      resp.set_step(++steps);
      resp.set_skill(skill);
      if (!stream->Write(to_bytes(resp))) break;
    }
    return grpc::Status::OK;
  });
}

grpc::Status SubgoalServiceImpl::StreamedGetServerInfo(
    grpc::ServerContext* context,
    grpc::ServerUnaryStreamer<v1::GetServerInfoRequest, v1::ServerInfo>* stream) {
  return serve_unary(s_, "GetServerInfo", *context, stream,
                     [this](const v1::GetServerInfoRequest&, v1::ServerInfo* info) {
                       server_info(info);
                       return grpc::Status::OK;
                     });
}

void SubgoalServiceImpl::model_info(const PolicyPtr& policy, HistoryMode mode,
                                    v1::ModelInfo* m) const {
  const ModelSummary summary = policy ? policy->model() : ModelSummary{};
  m->set_preset(summary.preset);
  m->set_parameters(summary.parameters);
  if (!summary.preset.empty()) {
    m->set_lm_mode(summary.lm_mode == LmMode::kTuneAll     ? v1::LM_MODE_TUNE_ALL
                   : summary.lm_mode == LmMode::kFrozenAll ? v1::LM_MODE_FROZEN_ALL
                                                           : v1::LM_MODE_RANDOM_INIT);
  }
  m->set_max_tokens(summary.max_tokens);
  m->set_history_mode(history_mode_to_proto(mode));
  m->set_max_images(summary.max_images != 0
                        ? std::min(summary.max_images, s_.config.max_observations)
                        : s_.config.max_observations);
}

void SubgoalServiceImpl::server_info(v1::ServerInfo* info) const {
  info->set_version(s_.version);
  info->set_source_revision(s_.source_revision);
  info->set_policy_version(s_.policies.version(""));
  for (const auto& task : s_.registry.tasks()) {
    v1::TaskInfo* t = info->add_tasks();
    t->set_name(task->name);
    for (std::size_t i = 0; i < task->subgoals.size(); ++i) {
      v1::SubgoalInfo* sg = t->add_subgoals();
      sg->set_id(static_cast<std::uint32_t>(i));
      sg->set_text(task->subgoals[i].text);
      sg->set_skill(task->subgoals[i].skill);
    }
    t->set_policy_version(s_.policies.version(task->name));
    t->set_declared(task->declared());
    for (const std::string& g : task->goals) t->add_goals(g);
    if (task->history_mode) t->set_history_mode(history_mode_to_proto(*task->history_mode));
    model_info(s_.policies.get(task->name),
               task->history_mode.value_or(s_.config.default_history_mode), t->mutable_model());
    if (const PolicyPtr policy = s_.policies.get(task->name)) {
      const ObservationSpec o = policy->observations();
      v1::ObservationSpec* spec = t->mutable_observations();
      spec->set_symbolic(o.symbolic);
      spec->set_images(o.images);
      if (o.images) {
        spec->set_image_width(o.image_width);
        spec->set_image_height(o.image_height);
        for (const auto e :
             {v1::IMAGE_ENCODING_PNG, v1::IMAGE_ENCODING_JPEG, v1::IMAGE_ENCODING_RAW_RGB}) {
          spec->add_encodings(e);
        }
      }
    }
  }
  if (s_.skills) {
    for (const SkillDescription& d : s_.skills->skills()) {
      v1::SkillInfo* k = info->add_skills();
      k->set_name(d.name);
      k->set_level(d.level);
      k->set_success_rate(d.success_rate);
      k->set_checkpoint(d.checkpoint);
    }
  }
  model_info(s_.policies.get(""), s_.config.default_history_mode, info->mutable_model());
  v1::Limits* l = info->mutable_limits();
  l->set_max_receive_message_bytes(s_.config.max_receive_message_bytes);
  l->set_max_send_message_bytes(s_.config.max_send_message_bytes);
  l->set_max_queue_depth(s_.config.max_queue_depth);
  l->set_default_deadline_ms(s_.config.default_deadline_ms);
  l->set_episode_idle_timeout_s(s_.config.episode_idle_timeout_s);
  l->set_max_batch_delay_us(s_.config.max_batch_delay_us);
  l->set_max_batch_size(s_.config.max_batch_size);
  l->set_max_train_jobs(s_.config.max_train_jobs);
  l->set_retry_pushback_ms(s_.config.retry_pushback_ms);
  info->set_admin_token_required(!s_.config.admin_token.empty());
}

// ---------------------------------------------------------------------------------------
// TrainingService

void TrainingServiceImpl::check_admin(const grpc::ServerContext& context) const {
  if (s_.config.admin_token.empty()) return;
  const auto& md = context.client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) {
    throw RpcError(grpc::StatusCode::UNAUTHENTICATED,
                   "authorization: this call requires \"authorization: Bearer <token>\"");
  }
  const std::string presented(it->second.data(), it->second.size());
  if (!constant_time_equal(presented, "Bearer " + s_.config.admin_token)) {
    throw RpcError(grpc::StatusCode::UNAUTHENTICATED, "authorization: wrong bearer token");
  }
}

grpc::Status TrainingServiceImpl::StreamedTrain(
    grpc::ServerContext* context,
    grpc::ServerUnaryStreamer<v1::TrainRequest, v1::TrainJob>* stream) {
  return serve_unary(s_, "Train", *context, stream,
                     [&](const v1::TrainRequest& request, v1::TrainJob* job) {
                       check_admin(*context);
                       *job = s_.jobs.submit(request);
                       return grpc::Status::OK;
                     });
}

grpc::Status TrainingServiceImpl::StreamedGetTrainJob(
    grpc::ServerContext* context,
    grpc::ServerUnaryStreamer<v1::GetTrainJobRequest, v1::TrainJob>* stream) {
  return serve_unary(s_, "GetTrainJob", *context, stream,
                     [&](const v1::GetTrainJobRequest& request, v1::TrainJob* job) {
                       validate_id("job_id", request.job_id());
                       auto found = s_.jobs.get(request.job_id());
                       if (!found) {
                         throw_not_found("job_id: unknown job \"" + request.job_id() + "\"");
                       }
                       *job = std::move(*found);
                       return grpc::Status::OK;
                     });
}

grpc::Status TrainingServiceImpl::StreamedListTrainJobs(
    grpc::ServerContext* context,
    grpc::ServerUnaryStreamer<v1::ListTrainJobsRequest, v1::ListTrainJobsResponse>* stream) {
  return serve_unary(
      s_, "ListTrainJobs", *context, stream,
      [&](const v1::ListTrainJobsRequest& request, v1::ListTrainJobsResponse* response) {
        std::uint32_t limit = request.limit() == 0 ? 50 : request.limit();
        if (limit > 1000) throw_invalid("limit: " + std::to_string(limit) + " exceeds 1000");
        std::vector<v1::JobState> states;
        for (int i = 0; i < request.states_size(); ++i) {
          const int st = request.states(i);
          if (st < v1::JOB_STATE_QUEUED || st > v1::JOB_STATE_CANCELLED) {
            throw_invalid("states[" + std::to_string(i) + "]: " + std::to_string(st) +
                          " is not a job state");
          }
          states.push_back(static_cast<v1::JobState>(st));
        }
        for (auto& j : s_.jobs.list(limit, states)) *response->add_jobs() = std::move(j);
        return grpc::Status::OK;
      });
}

grpc::Status TrainingServiceImpl::StreamedWatchTrainJob(
    grpc::ServerContext* context,
    grpc::ServerSplitStreamer<v1::WatchTrainJobRequest, v1::TrainProgress>* stream) {
  return guarded(s_, "WatchTrainJob", [&]() -> grpc::Status {
    v1::WatchTrainJobRequest request;
    if (!stream->Read(&request)) throw_invalid(undecodable("request", request));
    validate_id("job_id", request.job_id());
    const bool known = s_.jobs.watch(
        request.job_id(), [&](const v1::TrainProgress& p) { return stream->Write(p); },
        [&] { return context->IsCancelled(); });
    if (!known) throw_not_found("job_id: unknown job \"" + request.job_id() + "\"");
    return grpc::Status::OK;
  });
}

grpc::Status TrainingServiceImpl::StreamedCancelTrainJob(
    grpc::ServerContext* context,
    grpc::ServerUnaryStreamer<v1::CancelTrainJobRequest, v1::TrainJob>* stream) {
  return serve_unary(s_, "CancelTrainJob", *context, stream,
                     [&](const v1::CancelTrainJobRequest& request, v1::TrainJob* job) {
                       check_admin(*context);
                       validate_id("job_id", request.job_id());
                       *job = s_.jobs.cancel(request.job_id());
                       return grpc::Status::OK;
                     });
}

}  // namespace vlmhrl::server
