# The secure variant, on top of docker-compose.yml: TLS only, a client certificate per role and
# per agent (its common name is the role), a router that enforces the role table of WIRE.md
# section 8 (default deny), and a web service that requires a bearer token.
#
#     deploy/gen-certs.sh                      # once: writes deploy/certs/ (git-ignored)
#     docker compose -f deploy/docker-compose.yml -f deploy/docker-compose.secure.yml up --build
#     ZENOH_CONFIG=deploy/certs/watcher.host.json5 swarm watch --connect tls/localhost:7447 --prefix fleet
#
# zenohd-secure.json5 is `swarm acl --prefix fleet --agents 1-4 --workers 1-2` (checked by a test). The
# agents are four services with fixed ids 1-4, each with its own certificate: `--scale` does
# not apply. For other ids: SWARM_AGENTS="1 2 3 4 5" deploy/gen-certs.sh, `swarm acl --prefix
# fleet --agents 1-5 --out deploy/zenohd-secure.json5`, and one more agent service below.
# Commands for the operator (e.g. `swarm mission start`) need certs/operator.host.json5; a
# watcher's credential only reads states and events. The coordinator tags every command with
# certs/command.key and the agents refuse commands without that tag (WIRE.md, "Command tags").

x-secure-agent: &secure-agent
  image: swarm-formation:latest
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  init: true
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 10s
  depends_on:
    zenoh:
      condition: service_started
  command: ["agent", "--connect", "tls/zenoh:7447", "--prefix", "fleet"]

services:
  zenoh:
    command: ["-c", "/etc/zenoh/zenohd-secure.json5"]
    volumes:
      - ./zenohd-secure.json5:/etc/zenoh/zenohd-secure.json5:ro
      - ./certs/ca.pem:/etc/zenoh/certs/ca.pem:ro
      - ./certs/router.pem:/etc/zenoh/certs/router.pem:ro
      - ./certs/router-key.pem:/etc/zenoh/certs/router-key.pem:ro

  coordinator:
    environment:
      ZENOH_CONFIG: /etc/swarm/certs/coordinator.json5
      SWARM_COMMAND_KEY_FILE: /etc/swarm/certs/command.key
    volumes:
      - ./certs/ca.pem:/etc/swarm/certs/ca.pem:ro
      - ./certs/command.key:/etc/swarm/certs/command.key:ro
      - ./certs/coordinator.json5:/etc/swarm/certs/coordinator.json5:ro
      - ./certs/coordinator.pem:/etc/swarm/certs/coordinator.pem:ro
      - ./certs/coordinator-key.pem:/etc/swarm/certs/coordinator-key.pem:ro
    command: ["coordinator", "--prefix", "fleet", "--connect", "tls/zenoh:7447"]
    healthcheck:
      # With the coordinator's credential, which may query its own command queryable.
      test: ["CMD", "swarm", "mission", "status", "--connect", "tls/zenoh:7447", "--prefix", "fleet", "--timeout-ms", "2000"]

  web:
    environment:
      ZENOH_CONFIG: /etc/swarm/certs/web.json5
    volumes:
      - ./certs/ca.pem:/etc/swarm/certs/ca.pem:ro
      - ./certs/web.json5:/etc/swarm/certs/web.json5:ro
      - ./certs/web.pem:/etc/swarm/certs/web.pem:ro
      - ./certs/web-key.pem:/etc/swarm/certs/web-key.pem:ro
      - ./certs/web-token:/etc/swarm/certs/web-token:ro
    command: ["web", "--connect", "tls/zenoh:7447", "--prefix", "fleet", "--listen", "0.0.0.0:8080", "--token-file", "/etc/swarm/certs/web-token", "--record-dir", "/var/lib/swarm/recordings"]

  agent:
    environment:
      AGENT_ID: "1"
      ZENOH_CONFIG: /etc/swarm/certs/agent-1.json5
      SWARM_COMMAND_KEY_FILE: /etc/swarm/certs/command.key
    volumes:
      - ./certs/ca.pem:/etc/swarm/certs/ca.pem:ro
      - ./certs/command.key:/etc/swarm/certs/command.key:ro
      - ./certs/agent-1.json5:/etc/swarm/certs/agent-1.json5:ro
      - ./certs/agent-1.pem:/etc/swarm/certs/agent-1.pem:ro
      - ./certs/agent-1-key.pem:/etc/swarm/certs/agent-1-key.pem:ro
    command: ["agent", "--connect", "tls/zenoh:7447", "--prefix", "fleet"]

  agent-2:
    <<: *secure-agent
    environment:
      AGENT_ID: "2"
      RUST_LOG: info,zenoh=warn
      ZENOH_CONFIG: /etc/swarm/certs/agent-2.json5
      SWARM_COMMAND_KEY_FILE: /etc/swarm/certs/command.key
    volumes:
      - ./certs/ca.pem:/etc/swarm/certs/ca.pem:ro
      - ./certs/command.key:/etc/swarm/certs/command.key:ro
      - ./certs/agent-2.json5:/etc/swarm/certs/agent-2.json5:ro
      - ./certs/agent-2.pem:/etc/swarm/certs/agent-2.pem:ro
      - ./certs/agent-2-key.pem:/etc/swarm/certs/agent-2-key.pem:ro

  agent-3:
    <<: *secure-agent
    environment:
      AGENT_ID: "3"
      RUST_LOG: info,zenoh=warn
      ZENOH_CONFIG: /etc/swarm/certs/agent-3.json5
      SWARM_COMMAND_KEY_FILE: /etc/swarm/certs/command.key
    volumes:
      - ./certs/ca.pem:/etc/swarm/certs/ca.pem:ro
      - ./certs/command.key:/etc/swarm/certs/command.key:ro
      - ./certs/agent-3.json5:/etc/swarm/certs/agent-3.json5:ro
      - ./certs/agent-3.pem:/etc/swarm/certs/agent-3.pem:ro
      - ./certs/agent-3-key.pem:/etc/swarm/certs/agent-3-key.pem:ro

  agent-4:
    <<: *secure-agent
    environment:
      AGENT_ID: "4"
      RUST_LOG: info,zenoh=warn
      ZENOH_CONFIG: /etc/swarm/certs/agent-4.json5
      SWARM_COMMAND_KEY_FILE: /etc/swarm/certs/command.key
    volumes:
      - ./certs/ca.pem:/etc/swarm/certs/ca.pem:ro
      - ./certs/command.key:/etc/swarm/certs/command.key:ro
      - ./certs/agent-4.json5:/etc/swarm/certs/agent-4.json5:ro
      - ./certs/agent-4.pem:/etc/swarm/certs/agent-4.pem:ro
      - ./certs/agent-4-key.pem:/etc/swarm/certs/agent-4-key.pem:ro
