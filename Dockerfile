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
    MAGOPS_DB=/data/magops.db \
    MAGOPS_NO_DEMO=true
EXPOSE 8080
VOLUME /data
HEALTHCHECK --interval=15s --timeout=3s --start-period=20s CMD ["magops", "healthcheck", "--addr", "127.0.0.1:8080"]
# SIGTERM: stop taking requests, put the run in hand back in the queue, exit within seconds.
STOPSIGNAL SIGTERM
ENTRYPOINT ["magops", "serve"]
