# `docker compose up -d`: MagOps on http://127.0.0.1:8080 with its database on a named volume,
# running as the unprivileged user `magops`. No demo and no token in the log: create the first
# admin with `docker compose exec magops magops token create --db /data/magops.db --name NAME
# --role admin` (the token is printed to your terminal only). For the demo (SiriusSat-1, a
# station and a pass), set MAGOPS_NO_DEMO to "false" below: its admin token goes to
# /data/magops.db.admin-token (mode 0600), read it with `docker compose exec magops cat ...`.
services:
  magops:
    build: .
    image: magops:latest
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

volumes:
  magops-data: {}
