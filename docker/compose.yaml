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
    entrypoint: ["vlmhrl-agent", "--server", "server:50051",
                 "--level", "DiscoverHiddenBallBlueBoxR2",
                 "--episodes", "1000", "--concurrency", "4"]

volumes:
  vlmhrl-data:
