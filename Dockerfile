# MagOps: build the release binary, then run it from a slim image with its SQLite file on /data.
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p magops

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 magops && mkdir /data && chown magops /data
COPY --from=build /src/target/release/magops /usr/local/bin/magops
USER magops
ENV MAGOPS_ADDR=0.0.0.0:8080 \
    MAGOPS_DB=/data/magops.db
EXPOSE 8080
VOLUME /data
HEALTHCHECK --interval=15s --timeout=3s --start-period=20s CMD ["magops", "healthcheck", "--addr", "127.0.0.1:8080"]
# SIGTERM: stop taking requests, finish the run in hand, exit.
STOPSIGNAL SIGTERM
ENTRYPOINT ["magops", "serve"]
