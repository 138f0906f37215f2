// Every message type of the wire contract survives binary and JSON round trips with every
// field set, including each member of every oneof.
#include <google/protobuf/any.pb.h>
#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "vlmhrl/v1/subgoal.pb.h"

namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// Sets every field of `m` to a non-default value. In each oneof only the member whose
// index equals `variant` modulo the oneof's size is set, so a sweep over variants covers
// every member.
void Fill(Message* m, int variant, int depth) {
  const Descriptor* d = m->GetDescriptor();
  const Reflection* r = m->GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor* f = d->field(i);
    if (const auto* oneof = f->containing_oneof()) {
      if (oneof->field(variant % oneof->field_count()) != f) continue;
    }
    const int copies = f->is_repeated() ? 2 : 1;
    for (int k = 0; k < copies; ++k) {
      const int v = 7 + i + 3 * k;
      switch (f->cpp_type()) {
        case FieldDescriptor::CPPTYPE_INT32:
          f->is_repeated() ? r->AddInt32(m, f, -v) : r->SetInt32(m, f, -v);
          break;
        case FieldDescriptor::CPPTYPE_INT64:
          f->is_repeated() ? r->AddInt64(m, f, -(int64_t{1} << 40) - v)
                           : r->SetInt64(m, f, -(int64_t{1} << 40) - v);
          break;
        case FieldDescriptor::CPPTYPE_UINT32:
          f->is_repeated() ? r->AddUInt32(m, f, v) : r->SetUInt32(m, f, v);
          break;
        case FieldDescriptor::CPPTYPE_UINT64:
          f->is_repeated() ? r->AddUInt64(m, f, (uint64_t{1} << 50) + v)
                           : r->SetUInt64(m, f, (uint64_t{1} << 50) + v);
          break;
        case FieldDescriptor::CPPTYPE_DOUBLE:
          f->is_repeated() ? r->AddDouble(m, f, 0.125 * v) : r->SetDouble(m, f, 0.125 * v);
          break;
        case FieldDescriptor::CPPTYPE_FLOAT:
          f->is_repeated() ? r->AddFloat(m, f, 0.5f * v) : r->SetFloat(m, f, 0.5f * v);
          break;
        case FieldDescriptor::CPPTYPE_BOOL:
          f->is_repeated() ? r->AddBool(m, f, true) : r->SetBool(m, f, true);
          break;
        case FieldDescriptor::CPPTYPE_ENUM: {
          const auto* e = f->enum_type();
          const auto* value = e->value(e->value_count() - 1 - (k % (e->value_count() - 1)));
          f->is_repeated() ? r->AddEnum(m, f, value) : r->SetEnum(m, f, value);
          break;
        }
        case FieldDescriptor::CPPTYPE_STRING: {
          std::string s = f->type() == FieldDescriptor::TYPE_BYTES
                              ? std::string("\x00\x01\xff\x7f", 4) + std::to_string(v)
                              : "text-" + std::to_string(v);
          f->is_repeated() ? r->AddString(m, f, s) : r->SetString(m, f, s);
          break;
        }
        case FieldDescriptor::CPPTYPE_MESSAGE:
          if (depth < 4) {
            Message* child = f->is_repeated() ? r->AddMessage(m, f) : r->MutableMessage(m, f);
            if (auto* any = dynamic_cast<google::protobuf::Any*>(child)) {
              // An Any holds a real message of the contract (JSON needs its type).
              vlmhrl::v1::CapacityExceeded detail;
              Fill(&detail, variant + k, depth + 1);
              any->PackFrom(detail);
            } else {
              Fill(child, variant + k, depth + 1);
            }
          }
          break;
      }
    }
  }
}

int MaxOneofSize(const Descriptor* d) {
  int n = 1;
  for (int i = 0; i < d->oneof_decl_count(); ++i) n = std::max(n, d->oneof_decl(i)->field_count());
  return n;
}

TEST(ProtoRoundTrip, EveryMessageTypeBinaryAndJson) {
  const auto* file = vlmhrl::v1::ProposeSubgoalRequest::descriptor()->file();
  ASSERT_GT(file->message_type_count(), 20);
  for (int t = 0; t < file->message_type_count(); ++t) {
    const Descriptor* d = file->message_type(t);
    const Message* prototype =
        google::protobuf::MessageFactory::generated_factory()->GetPrototype(d);
    ASSERT_NE(prototype, nullptr) << d->full_name();
    for (int variant = 0; variant < MaxOneofSize(d); ++variant) {
      std::unique_ptr<Message> original(prototype->New());
      Fill(original.get(), variant, 0);

      std::string wire;
      ASSERT_TRUE(original->SerializeToString(&wire)) << d->full_name();
      if (d->field_count() > 0) {
        EXPECT_FALSE(wire.empty()) << d->full_name();
      }
      std::unique_ptr<Message> parsed(prototype->New());
      ASSERT_TRUE(parsed->ParseFromString(wire)) << d->full_name();
      EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(*original, *parsed))
          << d->full_name() << " variant " << variant;

      std::string json;
      ASSERT_TRUE(google::protobuf::util::MessageToJsonString(*original, &json).ok());
      std::unique_ptr<Message> from_json(prototype->New());
      ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(json, from_json.get()).ok())
          << d->full_name() << ": " << json;
      EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(*original, *from_json))
          << d->full_name() << " variant " << variant << " json " << json;
    }
  }
}

TEST(ProtoRoundTrip, SymbolicObservationKeepsAllBytes) {
  vlmhrl::v1::Observation obs;
  std::string grid(147, '\0');
  for (int i = 0; i < 147; ++i) grid[i] = static_cast<char>(i % 11);
  obs.mutable_symbolic()->set_grid(grid);
  obs.set_direction(3);
  vlmhrl::v1::Observation back;
  ASSERT_TRUE(back.ParseFromString(obs.SerializeAsString()));
  ASSERT_TRUE(back.has_symbolic());
  EXPECT_EQ(back.symbolic().grid(), grid);
  EXPECT_EQ(back.direction(), 3u);
}

TEST(ProtoRoundTrip, OneofMembersExcludeEachOther) {
  vlmhrl::v1::Task task;
  task.set_name("DiscoverHiddenBallBlueBoxR2");
  task.mutable_custom()->add_subgoals("open the blue box");
  EXPECT_EQ(task.kind_case(), vlmhrl::v1::Task::kCustom);
  EXPECT_TRUE(task.name().empty());
}

}  // namespace
