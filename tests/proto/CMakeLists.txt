vlmhrl_test(NAME proto_roundtrip_test SOURCES roundtrip_test.cc DEPS vlmhrl_proto)
vlmhrl_test(NAME proto_documented_test SOURCES documented_test.cc DEPS vlmhrl_proto)
add_dependencies(proto_documented_test vlmhrl_proto_descriptor)
target_compile_definitions(proto_documented_test PRIVATE
  VLMHRL_PROTO_DESCRIPTOR="${VLMHRL_PROTO_DESCRIPTOR}")
