# A subgoal server and three simulated robots running BabyAI episodes against it.
#   head -c 24 /dev/urandom | base64 > docker/admin_token   # once: the admin token
#   docker compose -f docker/compose.yaml up --build
# The server listens on every interface inside its network, so it requires the admin token
# (a compose secret, read through VLMHRL_ADMIN_TOKEN_FILE) for Train and CancelTrainJob.
services:
  server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: vlmhrl:latest
    ports:
      - "50051:50051"
      - "9464:9464"
    volumes:
      - vlmhrl-data:/var/lib/vlmhrl
    secrets:
      - admin_token
    environment:
      VLMHRL_ADMIN_TOKEN_FILE: /run/secrets/admin_token
    stop_grace_period: 30s

  agent:
    image: vlmhrl:latest
    depends_on:
      server:
        condition: service_healthy
    deploy:
      replicas: 3
    # The shipped OpenBox and Pickup networks run the subgoals on each robot.
    entrypoint: ["vlmhrl-agent", "--server", "server:50051",
                 "--level", "DiscoverHiddenBallBlueBoxR2",
                 "--skills", "pretrained", "--skills-dir", "/usr/local/share/vlmhrl/skills",
                 "--episodes", "1000", "--concurrency", "4"]

volumes:
  vlmhrl-data:

secrets:
  admin_token:
    file: ./admin_token
