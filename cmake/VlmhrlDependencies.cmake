# Every dependency is a Debian 12 package installed by scripts/setup.sh; nothing is fetched.
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(GTest REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(OpenCVModules REQUIRED)
find_package(GIF REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
find_package(BLAS)  # OpenBLAS: the GEMM yardstick in bench/, never linked by the engine
