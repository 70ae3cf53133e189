# eTAMP across containers: a Zenoh router, the API with its coordinator, and stream-evaluation workers.
#   docker compose up --build --scale worker=8        (or: docker-compose up --scale worker=8)
#   curl -X POST localhost:8000/jobs -H 'content-type: application/json' \
#        -d '{"task": {"family": "transport", "bodies": 2, "seed": 7}}'
# More hosts join the same deployment with:  etamp worker --connect tcp/<this host>:7447
# (No top-level `name:`: Debian's docker-compose 1.29 rejects it.)

x-etamp-image: &etamp-image
  image: etamp:latest
  build:
    context: .
    dockerfile: docker/Dockerfile
  restart: unless-stopped
  environment:
    RERUN_TELEMETRY: "false"
    ETAMP_DEPLOYMENT: default  # workers and coordinator of one deployment share this name

services:
  router:
    <<: *etamp-image
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "7447:7447"
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 7447), 2).close()"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 5s

  api:
    <<: *etamp-image
    # the coordinator runs inside the API process; it uses the workers reachable through the router
    # working directory /var/lib/etamp (the image's): the job database and recordings/ land in the volumes
    command: ["serve", "--connect", "tcp/router:7447", "--host", "0.0.0.0"]
    ports:
      - "8000:8000"
    volumes:
      - jobs:/var/lib/etamp
      - recordings:/var/lib/etamp/recordings
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8000), 2).close()"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 20s

  worker:
    <<: *etamp-image
    # no container_name and no published ports: `--scale worker=N` runs N identical replicas
    command: ["worker", "--connect", "tcp/router:7447", "--concurrency", "1"]
    depends_on:
      router:
        condition: service_healthy
    stop_signal: SIGTERM
    stop_grace_period: 60s  # a worker finishes the evaluations it holds before exiting
    healthcheck:
      test: ["CMD", "etamp", "worker", "--health-check", "--connect", "tcp/router:7447"]
      interval: 15s
      timeout: 10s
      retries: 3
      start_period: 20s

volumes:
  jobs:
  recordings:
