# A subgoal server and three simulated robots running BabyAI episodes against it.
#   head -c 24 /dev/urandom | base64 > docker/admin_token   # once: the admin token
#   docker compose -f docker/compose.yaml up --build
# The server listens on every interface inside its network, so it requires the admin token
# (a compose secret, read through VLMHRL_ADMIN_TOKEN_FILE) for Train and CancelTrainJob.
# Ports are published on the host's loopback only; change "127.0.0.1:" to publish gRPC on
# every interface (then serve TLS: see the tls secrets below and docker/Dockerfile).
services:
  server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      target: server
    image: vlmhrl:latest
    restart: unless-stopped
    ports:
      - "127.0.0.1:50051:50051"
      - "127.0.0.1:9464:9464"   # Prometheus metrics: loopback only
    volumes:
      - vlmhrl-data:/var/lib/vlmhrl
    secrets:
      - admin_token
    environment:
      VLMHRL_ADMIN_TOKEN_FILE: /run/secrets/admin_token
    # TLS: add the two secrets below to `secrets:` (they appear under /run/secrets) and
    # command: ["--tls-cert", "/run/secrets/tls_cert", "--tls-key", "/run/secrets/tls_key"]
    stop_grace_period: 30s

  agent:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      target: agent
    image: vlmhrl-agent:latest
    restart: on-failure
    depends_on:
      server:
        condition: service_healthy
    deploy:
      replicas: 3
    # The shipped OpenBox and Pickup networks run the subgoals on each robot.
    command: ["--server", "server:50051", "--level", "DiscoverHiddenBallBlueBoxR2",
              "--skills", "pretrained", "--episodes", "1000", "--concurrency", "4"]

volumes:
  vlmhrl-data:

secrets:
  admin_token:
    file: ./admin_token
  # tls_cert:
  #   file: ./tls/server.pem
  # tls_key:
  #   file: ./tls/server.key
