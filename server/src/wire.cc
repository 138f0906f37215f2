#include "wire.h"

#include <google/protobuf/descriptor.h>
#include <grpcpp/support/proto_buffer_reader.h>
#include <grpcpp/support/slice.h>

#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::server {

bool parse_bytes(const grpc::ByteBuffer& bytes, google::protobuf::Message& out) {
  grpc::ByteBuffer copy(bytes);  // the reader consumes its buffer; copies share the slices
  grpc::ProtoBufferReader reader(&copy);
  return out.ParseFromZeroCopyStream(&reader) && reader.status().ok();
}

grpc::ByteBuffer to_bytes(const google::protobuf::Message& m) {
  const std::string bytes = m.SerializeAsString();
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

std::string undecodable(const std::string& where, const google::protobuf::Message& m) {
  return where + ": the bytes do not decode as " + m.GetDescriptor()->full_name();
}

grpc::Status status_with_detail(grpc::StatusCode code, const std::string& message,
                                const google::protobuf::Message& detail) {
  v1::ErrorStatus status;
  status.set_code(static_cast<std::int32_t>(code));
  status.set_message(message);
  status.add_details()->PackFrom(detail);
  return grpc::Status(code, message, status.SerializeAsString());
}

}  // namespace vlmhrl::server
