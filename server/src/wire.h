// Request and reply bytes handled by the services themselves. gRPC's generated handlers answer
// bytes that do not decode as the request message with INTERNAL or UNIMPLEMENTED and an empty
// message, and end a stream on such a frame as if the client had closed it; the services read
// raw bytes instead so that every such request gets INVALID_ARGUMENT naming the message type.
#pragma once

#include <google/protobuf/message.h>
#include <grpcpp/support/byte_buffer.h>
#include <grpcpp/support/status.h>

#include <string>

namespace vlmhrl::server {

// Parses `bytes` into `out`; false when they do not decode.
bool parse_bytes(const grpc::ByteBuffer& bytes, google::protobuf::Message& out);

// The serialized form of `m`.
grpc::ByteBuffer to_bytes(const google::protobuf::Message& m);

// The INVALID_ARGUMENT message for request bytes (or a missing request) that do not decode as
// `m`'s type; `where` prefixes it ("request", "message 3").
std::string undecodable(const std::string& where, const google::protobuf::Message& m);

// An error status carrying `detail` in its status details (a vlmhrl.v1.ErrorStatus, laid out
// as google.rpc.Status, with `detail` packed as its one Any).
grpc::Status status_with_detail(grpc::StatusCode code, const std::string& message,
                                const google::protobuf::Message& detail);

}  // namespace vlmhrl::server
