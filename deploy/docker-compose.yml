# The swarm on one docker host: a zenoh router, the coordinator, the web service and N agents.
#
#     docker compose -f deploy/docker-compose.yml up --build --scale agent=4
#     docker compose -f deploy/docker-compose.yml run --rm coordinator \
#         swarm mission start --connect tcp/zenoh:7447 --prefix fleet --followers 3
#
# then open http://localhost:8080. Agents get their ids from their container's hostname (see
# entrypoint.sh); every service stops cleanly on `docker compose down` (SIGTERM). The TLS and
# user/password variant is docker-compose.tls.yml on top of this file; the secure one (a
# certificate per role and per agent, access control, a web token) is docker-compose.secure.yml.
# This file is open: any client that reaches port 7447 or 8080 may command the swarm. Commands, flags, ports
# and paths here are checked against the real binaries by tests/tests/deploy_compose.rs.
name: swarm

x-swarm: &swarm
  image: swarm-formation:latest
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  init: true
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 10s
  environment:
    ZENOH_CONFIG: /etc/swarm/zenoh-client.json5
    RUST_LOG: info,zenoh=warn
  depends_on:
    zenoh:
      condition: service_started

services:
  zenoh:
    # Keep the tag at the zenoh version of Cargo.lock (checked by the deploy test).
    image: eclipse/zenoh:1.10.2
    init: true
    restart: unless-stopped
    stop_signal: SIGTERM
    command: ["-c", "/etc/zenoh/zenohd.json5"]
    volumes:
      - ./zenohd.json5:/etc/zenoh/zenohd.json5:ro
    ports:
      # Zenoh clients on other machines (telemetry subscribers, `swarm watch`) connect here.
      - "7447:7447"

  coordinator:
    <<: *swarm
    command: ["coordinator", "--prefix", "fleet", "--connect", "tcp/zenoh:7447"]
    healthcheck:
      # Healthy when the coordinator answers a status query through the router.
      test: ["CMD", "swarm", "mission", "status", "--connect", "tcp/zenoh:7447", "--prefix", "fleet", "--timeout-ms", "2000"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  web:
    <<: *swarm
    # Open on purpose, like the plain router: docker-compose.secure.yml gives it a token.
    command: ["web", "--connect", "tcp/zenoh:7447", "--prefix", "fleet", "--listen", "0.0.0.0:8080", "--insecure-open", "--record-dir", "/var/lib/swarm/recordings"]
    volumes:
      # Every mission's MCAP (GET /api/missions/{id}/recording.mcap), kept across restarts
      # within the web service's budget (--record-max-bytes, 1 GiB by default). The image
      # creates the directory owned by its user, so the new volume is writable.
      - recordings:/var/lib/swarm/recordings
    ports:
      - "8080:8080"
    healthcheck:
      test: ["CMD", "http-ok", "127.0.0.1:8080", "/api/scenarios"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 5s

  agent:
    <<: *swarm
    # No --id: the entrypoint derives it from the hostname, so `--scale agent=N` just works.
    command: ["agent", "--connect", "tcp/zenoh:7447", "--prefix", "fleet"]

volumes:
  recordings:
