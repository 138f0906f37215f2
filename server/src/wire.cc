#include "wire.h"

#include <google/protobuf/descriptor.h>
#include <grpcpp/support/proto_buffer_reader.h>
#include <grpcpp/support/slice.h>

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

}  // namespace vlmhrl::server
