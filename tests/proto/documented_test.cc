// Every service, method, message, field, oneof, enum and enum value of the wire contract
// carries a comment in the .proto.
#include <google/protobuf/descriptor.h>
#include <google/protobuf/descriptor.pb.h>
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

namespace {

using google::protobuf::SourceLocation;

template <typename T>
void ExpectDocumented(const T* element, std::vector<std::string>* missing) {
  SourceLocation loc;
  const bool has = element->GetSourceLocation(&loc) &&
                   (!loc.leading_comments.empty() || !loc.trailing_comments.empty());
  if (!has) missing->push_back(element->full_name());
}

TEST(ProtoDocumented, EveryElementHasAComment) {
  std::ifstream in(VLMHRL_PROTO_DESCRIPTOR, std::ios::binary);
  ASSERT_TRUE(in.good()) << VLMHRL_PROTO_DESCRIPTOR;
  google::protobuf::FileDescriptorSet set;
  ASSERT_TRUE(set.ParseFromIstream(&in));

  google::protobuf::DescriptorPool pool;
  const google::protobuf::FileDescriptor* file = nullptr;
  for (const auto& proto : set.file()) {
    const auto* built = pool.BuildFile(proto);
    ASSERT_NE(built, nullptr) << proto.name();
    if (built->package() == "vlmhrl.v1") file = built;
  }
  ASSERT_NE(file, nullptr);

  std::vector<std::string> missing;
  for (int s = 0; s < file->service_count(); ++s) {
    ExpectDocumented(file->service(s), &missing);
    for (int m = 0; m < file->service(s)->method_count(); ++m)
      ExpectDocumented(file->service(s)->method(m), &missing);
  }
  for (int e = 0; e < file->enum_type_count(); ++e) {
    ExpectDocumented(file->enum_type(e), &missing);
    for (int v = 0; v < file->enum_type(e)->value_count(); ++v)
      ExpectDocumented(file->enum_type(e)->value(v), &missing);
  }
  for (int t = 0; t < file->message_type_count(); ++t) {
    const auto* d = file->message_type(t);
    ExpectDocumented(d, &missing);
    for (int f = 0; f < d->field_count(); ++f) ExpectDocumented(d->field(f), &missing);
    for (int o = 0; o < d->oneof_decl_count(); ++o) ExpectDocumented(d->oneof_decl(o), &missing);
  }
  EXPECT_GT(file->message_type_count(), 20);
  EXPECT_TRUE(missing.empty()) << "undocumented: " << ::testing::PrintToString(missing);
}

}  // namespace
