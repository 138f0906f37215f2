# vlmhrl subgoal server. Multi-stage on Debian 12: the build stage compiles with the
# project's own setup script; the runtime stage carries only the binaries, the shipped
# skills and model assets, and the shared libraries they link, and runs as a non-root user.
#
#   docker build -f docker/Dockerfile -t vlmhrl .
#   docker run -p 50051:50051 -p 9464:9464 -e VLMHRL_ADMIN_TOKEN=... vlmhrl
#
# The server listens on every interface of the container, so it refuses to start without an
# admin token (VLMHRL_ADMIN_TOKEN, or VLMHRL_ADMIN_TOKEN_FILE naming a mounted secret) unless
# run with --insecure-no-auth. TLS: mount a certificate and key and add --tls-cert/--tls-key.
#
# VLMHRL_MARCH picks the instruction set explicitly (the image runs on other machines than
# the one that built it): x86-64-v3 (AVX2) by default, x86-64-v4 for AVX-512 hosts.

FROM debian:12 AS build
ARG VLMHRL_MARCH=x86-64-v3
WORKDIR /src
COPY scripts/setup.sh scripts/setup.sh
RUN scripts/setup.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DVLMHRL_NATIVE=OFF \
          -DVLMHRL_MARCH=${VLMHRL_MARCH} \
 && cmake --build /build -j"$(nproc)" --target vlmhrl-server vlmhrl vlmhrl-agent \
 && mkdir -p /out/bin /out/share/vlmhrl \
 && cp /build/server/vlmhrl-server /build/client/vlmhrl /out/bin/ \
 && (cp /build/client/vlmhrl-agent /out/bin/ 2>/dev/null || true) \
 && cp -r model/assets /out/share/vlmhrl/model-assets \
 && (cp -r skills/pretrained /out/share/vlmhrl/skills 2>/dev/null || mkdir -p /out/share/vlmhrl/skills)

FROM debian:12 AS runtime
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libsqlite3-0 libspdlog1.10 \
      libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 libopencv-videoio406 \
      libgif7 libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --create-home --home-dir /var/lib/vlmhrl --uid 10001 vlmhrl
COPY --from=build /out/bin/ /usr/local/bin/
COPY --from=build /out/share/vlmhrl/ /usr/local/share/vlmhrl/
USER vlmhrl
WORKDIR /var/lib/vlmhrl
EXPOSE 50051 9464
# Readiness through the CLI: exits non-zero unless the server reports SERVING.
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
  CMD ["vlmhrl", "--server", "127.0.0.1:50051", "health"]
# SIGTERM: the server turns NOT_SERVING, drains in-flight calls, checkpoints running jobs
# and exits 0; give it time before Docker's SIGKILL.
STOPSIGNAL SIGTERM
# The flags are vlmhrl-server's own (tests/server/dockerfile_flags_test.sh checks that they
# parse): the Flamingo policy (small, untrained until a job publishes one), data and
# checkpoints in the volume, tokenizer and skills from the image.
ENTRYPOINT ["vlmhrl-server", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9464", \
            "--db", "/var/lib/vlmhrl/vlmhrl.db", \
            "--checkpoint-dir", "/var/lib/vlmhrl/checkpoints", \
            "--policy", "flamingo", \
            "--assets-dir", "/usr/local/share/vlmhrl/model-assets/gpt2", \
            "--skills-dir", "/usr/local/share/vlmhrl/skills"]
