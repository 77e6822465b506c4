# Two deployments of one image; `.env` picks the SQLite one by default (COMPOSE_PROFILES=sqlite).
#
# `docker compose up -d` (profile `sqlite`): one MagOps on http://127.0.0.1:8080 with its SQLite
# file on a named volume, running as the unprivileged user `magops`. No demo and no token in
# the log: create the first admin with `docker compose exec magops magops token create --db
# /data/magops.db --name NAME --role admin` (the token is printed to your terminal only). For
# the demo (SiriusSat-1, a station and a pass), set MAGOPS_NO_DEMO to "false" below: its admin
# token goes to /data/magops.db.admin-token (mode 0600), read it with `docker compose exec
# magops cat ...`.
#
# `docker compose --profile postgres up -d`: PostgreSQL (official image, its own volume, a
# health check) and four MagOps instances sharing its run queue: two API-only instances on
# http://127.0.0.1:8081 and :8082 (put your reverse proxy in front of both) and two workers.
# First admin: `docker compose --profile postgres exec api-1 magops token create --name NAME
# --role admin` (MAGOPS_DB is set in the container). Set MAGOPS_PG_PASSWORD in `.env` or the
# shell before the first start: it becomes the database's password.
x-magops-postgres: &magops-postgres
  # Every instance builds (from cache after the first) rather than pulls the local image.
  build: .
  image: magops:latest
  environment: &magops-postgres-env
    MAGOPS_DB: "postgres://magops:${MAGOPS_PG_PASSWORD:-magops}@postgres:5432/magops"
    MAGOPS_LOG: info
    MAGOPS_NO_DEMO: "true"
  depends_on:
    postgres:
      condition: service_healthy
  stop_signal: SIGTERM
  stop_grace_period: 15s
  restart: unless-stopped
  profiles: ["postgres"]

services:
  magops:
    build: .
    image: magops:latest
    profiles: ["sqlite"]
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - magops-data:/data
    environment:
      MAGOPS_WORKERS: "1"
      MAGOPS_LOG: info
      # The demo seed is off unless asked for ("false").
      MAGOPS_NO_DEMO: "true"
    stop_signal: SIGTERM
    stop_grace_period: 15s
    healthcheck:
      test: ["CMD", "magops", "healthcheck", "--addr", "127.0.0.1:8080"]
      interval: 15s
      timeout: 3s
      retries: 3
      start_period: 20s
    restart: unless-stopped

  postgres:
    image: postgres:16-bookworm
    profiles: ["postgres"]
    environment:
      POSTGRES_USER: magops
      POSTGRES_PASSWORD: "${MAGOPS_PG_PASSWORD:-magops}"
      POSTGRES_DB: magops
      # Byte order for text: RFC 3339 times and cursors compare as they do on SQLite.
      POSTGRES_INITDB_ARGS: "--encoding=UTF8 --locale=C"
    volumes:
      - magops-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U magops -d magops"]
      interval: 5s
      timeout: 3s
      retries: 10
      start_period: 10s
    restart: unless-stopped

  # API-only instances: any of them answers any request (sessions, throttling and the queue
  # are in the database); their migrations run at start-up, once.
  api-1:
    <<: *magops-postgres
    environment:
      <<: *magops-postgres-env
      MAGOPS_WORKERS: "0"
    ports:
      - "127.0.0.1:8081:8080"
    healthcheck:
      test: ["CMD", "magops", "healthcheck", "--addr", "127.0.0.1:8080"]
      interval: 15s
      timeout: 3s
      retries: 3
      start_period: 20s

  api-2:
    <<: *magops-postgres
    environment:
      <<: *magops-postgres-env
      MAGOPS_WORKERS: "0"
    ports:
      - "127.0.0.1:8082:8080"
    healthcheck:
      test: ["CMD", "magops", "healthcheck", "--addr", "127.0.0.1:8080"]
      interval: 15s
      timeout: 3s
      retries: 3
      start_period: 20s

  # Workers: they claim runs with a lease; one that dies has its run taken by the other once
  # the lease (MAGOPS_RUN_LEASE_S, 30 s) expires. No HTTP, so no health check.
  worker-1:
    <<: *magops-postgres
    entrypoint: ["magops", "worker"]
    environment:
      <<: *magops-postgres-env
      MAGOPS_WORKERS: "1"
    healthcheck:
      disable: true

  worker-2:
    <<: *magops-postgres
    entrypoint: ["magops", "worker"]
    environment:
      <<: *magops-postgres-env
      MAGOPS_WORKERS: "1"
    healthcheck:
      disable: true

volumes:
  magops-data: {}
  magops-pg: {}
