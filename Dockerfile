# trirad render service: docker build -t trirad . && docker run -p 8080:8080 trirad
#
# Configure it through the environment: every `trirad serve` flag has a TRIRAD_* variable (the
# README's table), e.g. `docker run -p 9000:9000 -e TRIRAD_ADDR=0.0.0.0:9000 -e TRIRAD_WORKERS=2
# trirad`. Set the address with TRIRAD_ADDR, not a `--addr` after the image name: the HEALTHCHECK
# reads its port from TRIRAD_ADDR.
#
# Uploaded scenes and renders are kept in the volume /var/lib/trirad (TRIRAD_DATA_DIR, i.e.
# `--data-dir`), so they survive a restart of the container; name the volume to keep them for the
# next container too: `-v trirad-data:/var/lib/trirad`. A host directory mounted there instead
# must be writable by uid 10001 (`chown 10001 DIR`); another place: `-e TRIRAD_DATA_DIR=/else`
# with a volume there. To keep everything in memory, run `docker run trirad env -u
# TRIRAD_DATA_DIR trirad serve` (an empty TRIRAD_DATA_DIR is an error, not "none"); `--rm` drops
# the anonymous volume with the container.

# The builder is pinned to the Rust release the project is built and tested with, on the
# runtime's Debian suite (the binary links against bookworm's glibc).
FROM rust:1.95.0-bookworm AS builder
WORKDIR /build
# Release builds without the debug line tables Cargo.toml's release profile asks for: with none
# asked, cargo also strips the standard library's, 70 MB -> 11 MB; symbols stay, for backtraces.
# Set for the whole stage, so the dependency layer below is built as the final build wants it.
ENV CARGO_PROFILE_RELEASE_DEBUG=false
# Dependencies first, so source edits do not rebuild them: a stub crate with the real manifest.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src && echo 'fn main() {}' > src/main.rs && touch src/lib.rs \
    && cargo fetch --locked \
    && (cargo build --release --locked --bin trirad || true) \
    && rm -rf src
# The build context is only what these lines copy (.dockerignore lets nothing else through).
COPY src ./src
COPY scenes ./scenes
COPY openapi.yaml ./
# The stub's artefacts are older than the sources; touch so cargo rebuilds the crate itself.
RUN touch src/lib.rs src/main.rs && cargo build --release --locked --bin trirad

# The runtime stage. Without Docker, .ci/container applies these lines to a debootstrapped root
# of the same suite and runs the CMD there; a kind of line it does not know yet (WORKDIR, ADD,
# ENTRYPOINT, ...) fails it until it is taught that line.
FROM debian:bookworm-slim
# The service's user, and its data folder (a VOLUME starts as a copy of the image's folder, owner
# included, so it must exist here, owned by that user).
RUN useradd --system --user-group --uid 10001 --no-create-home --shell /usr/sbin/nologin trirad \
    && mkdir -p /var/lib/trirad && chown trirad:trirad /var/lib/trirad && chmod 0750 /var/lib/trirad
COPY --from=builder /build/target/release/trirad /usr/local/bin/trirad
USER trirad
ENV RUST_LOG=info
# All interfaces, the EXPOSEd port. The CMD passes no --addr, so `docker run -e TRIRAD_ADDR=...`
# moves it (and the HEALTHCHECK with it).
ENV TRIRAD_ADDR=0.0.0.0:8080
ENV TRIRAD_DATA_DIR=/var/lib/trirad
# `docker stop` sends SIGTERM and kills after 10 s: running renders get 5 s to finish, then are
# cancelled (they stop within a second), so the drain ends before the kill.
ENV TRIRAD_SHUTDOWN_GRACE_S=5
VOLUME ["/var/lib/trirad"]
EXPOSE 8080
# No curl in the image: bash's /dev/tcp sends the request and checks the status line. Host and
# port come from TRIRAD_ADDR as the service reads it (an any-address, 0.0.0.0 or [::], is asked
# on loopback; brackets of an IPv6 literal dropped).
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
    CMD ["bash", "-c", "a=${TRIRAD_ADDR:-127.0.0.1:8080} && h=${a%:*} && h=${h#\\[} && h=${h%\\]} && case $h in ''|0.0.0.0) h=127.0.0.1 ;; ::) h=::1 ;; esac && exec 3<>/dev/tcp/$h/${a##*:} && printf 'GET /healthz HTTP/1.1\\r\\nHost: localhost\\r\\nConnection: close\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '"]
CMD ["trirad", "serve"]
