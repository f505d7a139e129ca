# trirad render service: docker build -t trirad . && docker run -p 8080:8080 trirad
FROM rust:1-bookworm AS builder
WORKDIR /build
# Dependencies first, so source edits do not rebuild them: a stub crate with the real manifest.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src && echo 'fn main() {}' > src/main.rs && touch src/lib.rs \
    && cargo fetch --locked \
    && (cargo build --release --locked --bin trirad || true) \
    && rm -rf src
COPY src ./src
COPY scenes ./scenes
COPY openapi.yaml ./
# The stub's artefacts are older than the sources; touch so cargo rebuilds the crate itself.
RUN touch src/lib.rs src/main.rs && cargo build --release --locked --bin trirad

# The runtime stage. Without Docker, .ci/container applies these lines to a debootstrapped root
# of the same suite and runs the CMD there; a kind of line it does not know yet (WORKDIR, ADD,
# ENTRYPOINT, ...) fails it until it is taught that line.
FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin trirad
COPY --from=builder /build/target/release/trirad /usr/local/bin/trirad
USER trirad
EXPOSE 8080
ENV RUST_LOG=info
# `docker stop` sends SIGTERM and kills after 10 s: running renders get 5 s to finish, then are
# cancelled (they stop within a second), so the drain ends before the kill.
ENV TRIRAD_SHUTDOWN_GRACE_S=5
# No curl in the image: bash's /dev/tcp sends the request and checks the status line.
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
    CMD ["bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.1\\r\\nHost: localhost\\r\\nConnection: close\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '"]
CMD ["trirad", "serve", "--addr", "0.0.0.0:8080"]
