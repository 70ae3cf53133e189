# eTAMP across containers: PostgreSQL (the shared job store and queue), a Zenoh router, the HTTP API (no
# coordinator inside), coordinators that claim and run the jobs, and stream-evaluation workers.
#   docker compose up --build --scale coordinator=2 --scale worker=8   (or: docker-compose up ...)
#   TOKEN=$(docker compose exec api cat /certs/api.token)
#   curl -X POST localhost:8000/jobs -H "authorization: Bearer $TOKEN" -H 'content-type: application/json' \
#        -d '{"task": {"family": "transport", "bodies": 2, "seed": 7}}'
# Secure by default: the `certs` service makes a CA, the router's TLS certificate, one Zenoh password per
# role (api, coordinator, worker), the API token and the database password into the `certs` volume (once;
# kept across restarts). The router admits only those users over TLS; the API needs its token; PostgreSQL
# needs its password. `migrate` creates or upgrades the job store's schema before the API and the
# coordinators start. Recordings: coordinators write them into the `recordings` volume, the API serves them
# from it. Other hosts: see docker/README.md.
# (No top-level `name:`: Debian's docker-compose 1.29 rejects it.)

x-etamp-image: &etamp-image
  image: etamp:latest
  build:
    context: .
    dockerfile: docker/Dockerfile
  restart: unless-stopped
  environment: &etamp-env
    RERUN_TELEMETRY: "false"
    ETAMP_DEPLOYMENT: default  # workers and coordinators of one deployment share this name
    ETAMP_TLS_CA: /certs/ca.pem

x-etamp-db: &etamp-db
  ETAMP_DB: postgresql://etamp@postgres:5432/etamp
  ETAMP_DB_PASSWORD_FILE: /certs/db.password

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

  postgres:
    image: postgres:15
    restart: unless-stopped
    environment:
      POSTGRES_USER: etamp
      POSTGRES_DB: etamp
      # read by the image's entrypoint (as root) when it creates the cluster on an empty volume
      POSTGRES_PASSWORD_FILE: /certs/db.password
    volumes:
      - pgdata:/var/lib/postgresql/data
      - certs:/certs:ro
    depends_on:
      certs:
        condition: service_completed_successfully
    stop_grace_period: 30s
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "etamp", "-d", "etamp"]
      interval: 5s
      timeout: 5s
      retries: 10
      start_period: 10s

  migrate:
    <<: *etamp-image
    restart: "no"
    # creates the schema, or upgrades one made by an older etamp; the API and coordinators refuse any other
    command: ["db", "migrate"]
    environment:
      <<: [*etamp-env, *etamp-db]
    volumes:
      - certs:/certs:ro
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "etamp", "db", "status"]
      interval: 10s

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
    # HTTP only: the jobs live in PostgreSQL and the coordinators run them, so replicas are interchangeable
    # (put several behind one address with a load balancer); recordings are served from the shared volume
    command: ["serve", "--coordinators", "0", "--host", "0.0.0.0"]
    environment:
      <<: *etamp-db
      RERUN_TELEMETRY: "false"
      ETAMP_TOKEN_FILE: /certs/api.token
      ETAMP_RECORDINGS_DIR: /var/lib/etamp/recordings
      # the Host names clients use (the TLS/DNS-rebinding check); add yours, e.g. ETAMP_ALLOWED_HOSTS=...,etamp.lab
      ETAMP_ALLOWED_HOSTS: "${ETAMP_ALLOWED_HOSTS:-localhost,127.0.0.1,api}"
    ports:
      - "8000:8000"
    volumes:
      - recordings:/var/lib/etamp/recordings
      - certs:/certs:ro
    depends_on:
      migrate:
        condition: service_completed_successfully
    stop_signal: SIGTERM
    stop_grace_period: 10s
    healthcheck:
      # readiness: 503 while no coordinator or no worker is live (python: the slim image has no curl)
      test: ["CMD", "python", "-c", "import urllib.request as u; u.urlopen('http://127.0.0.1:8000/health/ready', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s

  coordinator:
    <<: *etamp-image
    # no container_name and no ports: `--scale coordinator=N` runs N identical replicas; each claims jobs
    # from PostgreSQL (SKIP LOCKED) and holds a lease on the jobs it runs, so a dead one's job is re-run
    command: ["coordinator", "--connect", "tls/router:7447"]
    environment:
      <<: [*etamp-env, *etamp-db]
      ETAMP_ZENOH_USER: coordinator
      ETAMP_ZENOH_PASSWORD_FILE: /certs/coordinator.password
      ETAMP_RECORDINGS_DIR: /var/lib/etamp/recordings
    volumes:
      - recordings:/var/lib/etamp/recordings
      - certs:/certs:ro
    depends_on:
      router:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    stop_signal: SIGTERM
    stop_grace_period: 20s  # running jobs are asked to stop and go back to the queue for another coordinator
    healthcheck:
      test: ["CMD", "python", "-c", "import sys; sys.exit(0 if b'coordinator' in open('/proc/1/cmdline','rb').read() else 1)"]
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 20s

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
  pgdata:
  recordings:
  certs:
