# syntax=docker/dockerfile:1
#
# The swarm image: the `agent`, `coordinator`, `web` and `swarm` binaries in one small runtime
# image, run as a non-root user. Build it from the repository root (docker-compose.yml does):
#
#     docker build -f deploy/Dockerfile -t swarm-formation .
#
# Stages:
#   chef     the Rust toolchain plus cargo-chef
#   planner  reduces the workspace to recipe.json (manifests and Cargo.lock only)
#   builder  builds every dependency from the recipe (a layer that stays cached until a
#            Cargo.toml or Cargo.lock changes), then the workspace's own code
#   runtime  Debian slim with the four binaries, the entrypoint and the zenoh client config
#
# Builder and runtime must use the same Debian release (glibc); change both through DEBIAN.

ARG RUST_VERSION=1.95
ARG DEBIAN=trixie

FROM rust:${RUST_VERSION}-slim-${DEBIAN} AS chef
RUN cargo install cargo-chef --locked --version 0.1.77
WORKDIR /src

FROM chef AS planner
COPY . .
RUN cargo chef prepare --recipe-path recipe.json

FROM chef AS builder
COPY --from=planner /src/recipe.json recipe.json
# The cached dependency layer.
RUN cargo chef cook --release --recipe-path recipe.json
COPY . .
RUN cargo build --release --locked --bin agent --bin coordinator --bin web --bin swarm

FROM debian:${DEBIAN}-slim AS runtime
# The web service's recordings (the compose files mount a volume there; a new volume takes
# this directory's owner, so the unprivileged user can write it).
RUN groupadd --system --gid 10001 swarm \
    && useradd --system --uid 10001 --gid swarm --no-create-home --shell /usr/sbin/nologin swarm \
    && install -d -o swarm -g swarm -m 0750 /var/lib/swarm/recordings
COPY --from=builder /src/target/release/agent /src/target/release/coordinator /src/target/release/web /src/target/release/swarm /usr/local/bin/
COPY deploy/entrypoint.sh /usr/local/bin/swarm-entrypoint
COPY deploy/http-ok.sh /usr/local/bin/http-ok
COPY deploy/zenoh-client.json5 /etc/swarm/zenoh-client.json5
# Every process of the system starts from this zenoh config (wire::session::file_config);
# the TLS variant points it at the generated zenoh-client-tls.json5 instead.
ENV ZENOH_CONFIG=/etc/swarm/zenoh-client.json5 \
    RUST_LOG=info,zenoh=warn
USER swarm:swarm
WORKDIR /tmp
ENTRYPOINT ["swarm-entrypoint"]
CMD ["swarm", "--help"]
