# `docker compose up -d`: MagOps on http://127.0.0.1:8080 with its database on a named volume.
# The first start seeds the demo and prints an admin token: `docker compose logs magops`.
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
    stop_signal: SIGTERM
    stop_grace_period: 60s
    healthcheck:
      test: ["CMD", "magops", "healthcheck", "--addr", "127.0.0.1:8080"]
      interval: 15s
      timeout: 3s
      retries: 3
      start_period: 20s
    restart: unless-stopped

volumes:
  magops-data: {}
