# eTAMP across containers: a Zenoh router, the API with its coordinator, and stream-evaluation workers.
#   docker compose up --build --scale worker=8        (or: docker-compose up --scale worker=8)
#   TOKEN=$(docker compose exec api cat /certs/api.token)
#   curl -X POST localhost:8000/jobs -H "authorization: Bearer $TOKEN" -H 'content-type: application/json' \
#        -d '{"task": {"family": "transport", "bodies": 2, "seed": 7}}'
# Secure by default: the `certs` service makes a CA, the router's TLS certificate, one Zenoh password per
# role and the API token into the `certs` volume (once; kept across restarts). The router admits only those
# users over TLS; the API needs its token. A worker on another host joins with a copy of ca.pem and
# worker.password:  etamp worker --connect tls/<this host>:7447 --tls-ca ca.pem --zenoh-user worker \
#   --zenoh-password-file worker.password   (start compose with ETAMP_ROUTER_HOST=<this host> so the
# router's certificate names it).
# (No top-level `name:`: Debian's docker-compose 1.29 rejects it.)

x-etamp-image: &etamp-image
  image: etamp:latest
  build:
    context: .
    dockerfile: docker/Dockerfile
  restart: unless-stopped
  environment: &etamp-env
    RERUN_TELEMETRY: "false"
    ETAMP_DEPLOYMENT: default  # workers and coordinator of one deployment share this name
    ETAMP_TLS_CA: /certs/ca.pem

services:
  certs:
    <<: *etamp-image
    restart: "no"
    command: ["certs", "--out", "/certs", "--host", "router,localhost,127.0.0.1,${ETAMP_ROUTER_HOST:-router}"]
    volumes:
      - certs:/certs
    healthcheck:
      test: ["CMD", "test", "-s", "/certs/users.txt"]
      interval: 5s

  router:
    <<: *etamp-image
    command: ["router", "--listen", "tls/0.0.0.0:7447", "--tls-cert", "/certs/router.pem",
              "--tls-key", "/certs/router.key", "--zenoh-users", "/certs/users.txt"]
    ports:
      - "7447:7447"
    volumes:
      - certs:/certs:ro
    depends_on:
      certs:
        condition: service_completed_successfully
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
    command: ["serve", "--connect", "tls/router:7447", "--host", "0.0.0.0"]
    environment:
      <<: *etamp-env
      ETAMP_ZENOH_USER: api
      ETAMP_ZENOH_PASSWORD_FILE: /certs/api.password
      ETAMP_TOKEN_FILE: /certs/api.token
      # the Host names clients use (the TLS/DNS-rebinding check); add yours, e.g. ETAMP_ALLOWED_HOSTS=...,etamp.lab
      ETAMP_ALLOWED_HOSTS: "${ETAMP_ALLOWED_HOSTS:-localhost,127.0.0.1,api}"
    ports:
      - "8000:8000"
    volumes:
      - jobs:/var/lib/etamp
      - recordings:/var/lib/etamp/recordings
      - certs:/certs:ro
    depends_on:
      router:
        condition: service_healthy
    stop_signal: SIGTERM
    stop_grace_period: 20s  # running jobs are asked to stop, the rest resume at the next start
    healthcheck:
      # readiness: 503 while no worker is live (python: the slim image has no curl)
      test: ["CMD", "python", "-c", "import urllib.request as u; u.urlopen('http://127.0.0.1:8000/health/ready', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s

  worker:
    <<: *etamp-image
    # no container_name and no published ports: `--scale worker=N` runs N identical replicas
    command: ["worker", "--connect", "tls/router:7447", "--concurrency", "1"]
    environment:
      <<: *etamp-env
      ETAMP_ZENOH_USER: worker
      ETAMP_ZENOH_PASSWORD_FILE: /certs/worker.password
    volumes:
      - certs:/certs:ro
    depends_on:
      router:
        condition: service_healthy
    stop_signal: SIGTERM
    stop_grace_period: 60s  # a worker finishes the evaluations it holds before exiting
    healthcheck:
      test: ["CMD", "etamp", "worker", "--health-check", "--connect", "tls/router:7447"]
      interval: 15s
      timeout: 10s
      retries: 3
      start_period: 20s

volumes:
  jobs:
  recordings:
  certs:
