# vlmhrl subgoal server. Multi-stage on Debian 12 (BASE_IMAGE, any Debian 12 image): the
# build stage compiles with the project's own setup script; the `server` stage (the default
# target) carries vlmhrl-server, the vlmhrl CLI, the shipped skills and model assets, and only
# the shared libraries they link; the `agent` stage adds the simulated robots (vlmhrl-agent),
# whose episode videos need OpenCV, which the server does not. Both run as uid 10001.
#
#   docker build -f docker/Dockerfile -t vlmhrl .                          (the server)
#   docker build -f docker/Dockerfile --target agent -t vlmhrl-agent .     (simulated robots)
#   docker run -p 50051:50051 -v vlmhrl-data:/var/lib/vlmhrl \
#              -e VLMHRL_ADMIN_TOKEN_FILE=/run/secrets/admin_token ... vlmhrl
#
# The server listens on every interface of the container, so it refuses to start without an
# admin token (VLMHRL_ADMIN_TOKEN, or VLMHRL_ADMIN_TOKEN_FILE naming a mounted secret) unless
# run with --insecure-no-auth. TLS: mount the PEM files under /etc/vlmhrl/tls and add
# `--tls-cert /etc/vlmhrl/tls/server.pem --tls-key /etc/vlmhrl/tls/server.key` after the image
# name; set VLMHRL_HEALTH_FLAGS (e.g. "--tls --ca /etc/vlmhrl/tls/ca.pem") so the health check
# speaks TLS too. Flags after the image name are appended to the entrypoint's and override them
# (`--listen 0.0.0.0:6000` moves the port; the health check follows through the address file).
#
# VLMHRL_MARCH picks the instruction set explicitly (the image runs on other machines than
# the one that built it): x86-64-v3 (AVX2) by default, x86-64-v4 for AVX-512 hosts.

ARG BASE_IMAGE=debian:12

FROM ${BASE_IMAGE} AS build
ARG VLMHRL_MARCH=x86-64-v3
# The source revision the binaries report (the context has no .git): --build-arg
# VLMHRL_REVISION=$(git rev-parse HEAD).
ARG VLMHRL_REVISION=unknown
WORKDIR /src
COPY scripts/setup.sh scripts/setup.sh
RUN scripts/setup.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN VLMHRL_REVISION=${VLMHRL_REVISION} cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DVLMHRL_NATIVE=OFF -DVLMHRL_MPI=OFF \
          -DVLMHRL_MARCH=${VLMHRL_MARCH} \
 && VLMHRL_REVISION=${VLMHRL_REVISION} cmake --build /build -j"$(nproc)" --target vlmhrl-server vlmhrl vlmhrl-agent \
 && mkdir -p /out/bin /out/share/vlmhrl \
 && strip /build/server/vlmhrl-server /build/client/vlmhrl /build/client/vlmhrl-agent \
 && cp /build/server/vlmhrl-server /build/client/vlmhrl /out/bin/ \
 && cp -r model/assets /out/share/vlmhrl/model-assets \
 && cp -r skills/pretrained /out/share/vlmhrl/skills

# What both images share: the server's and the CLI's libraries, the user, the data folder.
FROM ${BASE_IMAGE} AS common
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libsqlite3-0 libspdlog1.10 libpng16-16 libjpeg62-turbo \
      libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 ca-certificates \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/* /var/log/apt /var/log/dpkg.log \
 && useradd --system --create-home --home-dir /var/lib/vlmhrl --uid 10001 vlmhrl \
 && mkdir -p /etc/vlmhrl/tls
COPY --from=build /out/share/vlmhrl/ /usr/local/share/vlmhrl/
COPY --from=build /out/bin/vlmhrl /usr/local/bin/
WORKDIR /var/lib/vlmhrl

# Simulated BabyAI robots against a server (compose's `agent` service).
FROM common AS agent
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends \
      libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 libopencv-videoio406 libgif7 \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/* /var/log/apt /var/log/dpkg.log
COPY --from=build /build/client/vlmhrl-agent /usr/local/bin/
USER vlmhrl
ENTRYPOINT ["vlmhrl-agent", "--skills-dir", "/usr/local/share/vlmhrl/skills"]

# The server: the default target.
FROM common AS server
COPY --from=build /out/bin/vlmhrl-server /usr/local/bin/
USER vlmhrl
# Data and checkpoints: a named volume, or a host folder writable by uid 10001 (the server
# says so at start when it is not).
VOLUME ["/var/lib/vlmhrl"]
EXPOSE 50051 9464
# The server writes the address it listens on here; the health check dials it, so it follows
# a --listen given after the image name.
ENV VLMHRL_ADDRESS_FILE=/tmp/vlmhrl-server.address VLMHRL_HEALTH_FLAGS=""
# Readiness through the CLI: exits non-zero unless the server reports SERVING.
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
  CMD vlmhrl --server-file "$VLMHRL_ADDRESS_FILE" $VLMHRL_HEALTH_FLAGS health
# SIGTERM: the server turns NOT_SERVING, drains in-flight calls, checkpoints running jobs
# and exits 0; give it time before the engine's SIGKILL.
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
