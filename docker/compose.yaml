# A subgoal server and three simulated robots running BabyAI episodes against it.
#   docker compose -f docker/compose.yaml up --build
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
