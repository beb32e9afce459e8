# The TLS + user/password variant, on top of docker-compose.yml:
#
#     deploy/gen-certs.sh          # once: writes deploy/certs/ (git-ignored)
#     docker compose -f deploy/docker-compose.yml -f deploy/docker-compose.tls.yml up --build --scale agent=4
#
# The router accepts only TLS links from sessions with a user and password of
# certs/users.txt; every service connects with tls/zenoh:7447 and certs/zenoh-client-tls.json5.
# Port 7447 stays published, now TLS only. Every role shares one user and the router has no
# access control: docker-compose.secure.yml is the variant that tells roles apart.
x-tls-client: &tls-client
  environment:
    ZENOH_CONFIG: /etc/swarm/certs/zenoh-client-tls.json5
  volumes:
    - ./certs/ca.pem:/etc/swarm/certs/ca.pem:ro
    - ./certs/zenoh-client-tls.json5:/etc/swarm/certs/zenoh-client-tls.json5:ro

services:
  zenoh:
    command: ["-c", "/etc/zenoh/zenohd-tls.json5"]
    volumes:
      - ./zenohd-tls.json5:/etc/zenoh/zenohd-tls.json5:ro
      - ./certs/router.pem:/etc/zenoh/certs/router.pem:ro
      - ./certs/router-key.pem:/etc/zenoh/certs/router-key.pem:ro
      - ./certs/users.txt:/etc/zenoh/certs/users.txt:ro

  coordinator:
    <<: *tls-client
    command: ["coordinator", "--prefix", "fleet", "--connect", "tls/zenoh:7447"]
    healthcheck:
      test: ["CMD", "swarm", "mission", "status", "--connect", "tls/zenoh:7447", "--prefix", "fleet", "--timeout-ms", "2000"]

  web:
    <<: *tls-client
    command: ["web", "--connect", "tls/zenoh:7447", "--prefix", "fleet", "--listen", "0.0.0.0:8080", "--insecure-open", "--record-dir", "/var/lib/swarm/recordings"]

  agent:
    <<: *tls-client
    command: ["agent", "--connect", "tls/zenoh:7447", "--prefix", "fleet"]
