//! `deploy/` checked without a docker engine: the compose files (plain, and plain + TLS
//! override merged the way compose merges them), the zenoh configs and the Dockerfile, against
//! the real binaries.
//!
//! - every command a service runs goes through the image's entrypoint (`SWARM_DRY_RUN=1`), and
//!   each of its subcommands and flags appears in the `--help` of the built binary, with a
//!   value where the flag takes one and every required flag present;
//! - every `--connect` endpoint names the router service, with the protocol and port its
//!   config listens on; published ports are ports something listens on;
//! - every config path a service uses is mounted from a file that exists (or that
//!   `gen-certs.sh` writes) or baked into the image by the Dockerfile, and every zenoh config
//!   parses with `zenoh::Config::from_file`, multicast scouting and gossip off;
//! - the zenoh image tag is the zenoh version of Cargo.lock; the Dockerfile builds and copies
//!   what the services run, and runs them as a non-root user.
//!
//! `zenohd`'s own flags are not checked against a binary: it is not built here (see the
//! README); its config file is.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::str::FromStr;

use integration_tests::deploy::{binary, deploy_dir, gen_certs, workspace, TempDir};
use serde_yaml::{Mapping, Value};
use zenoh::config::EndPoint;

#[path = "deploy_compose/image.rs"]
mod image;
use image::{
    check_command, check_zenoh_config, config_str, dockerfile, locked_zenoh_version, through_entrypoint,
    Dockerfile, BINARIES,
};

fn load(name: &str) -> Value {
    let text = std::fs::read_to_string(deploy_dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut value: Value = serde_yaml::from_str(&text).unwrap_or_else(|e| panic!("{name} is not YAML: {e}"));
    value.apply_merge().unwrap_or_else(|e| panic!("{name}: merge keys: {e}"));
    value
}

/// `over` applied to `base` as compose applies an override file: mappings merge key by key,
/// `volumes` and `ports` add to the base (a volume replaces one with the same target), other
/// sequences and scalars replace.
fn merge(base: &mut Value, over: &Value, key: &str) {
    match (base, over) {
        (Value::Mapping(b), Value::Mapping(o)) => {
            for (k, v) in o {
                let name = k.as_str().unwrap_or_default().to_string();
                match b.get_mut(k) {
                    Some(existing) => merge(existing, v, &name),
                    None => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (Value::Sequence(b), Value::Sequence(o)) if key == "volumes" || key == "ports" => {
            for v in o {
                let target = |x: &Value| x.as_str().and_then(|s| s.split(':').nth(1)).map(str::to_string);
                b.retain(|x| target(x) != target(v));
                b.push(v.clone());
            }
        }
        (b, o) => *b = o.clone(),
    }
}

fn str_of<'a>(v: &'a Value, what: &str) -> &'a str {
    v.as_str().unwrap_or_else(|| panic!("{what} must be a string, got {v:?}"))
}

fn strings(v: &Value, what: &str) -> Vec<String> {
    v.as_sequence()
        .unwrap_or_else(|| panic!("{what} must be a list (exec form), got {v:?}"))
        .iter()
        .map(|x| str_of(x, what).to_string())
        .collect()
}

/// One service of a deployment.
struct Service<'a> {
    name: &'a str,
    def: &'a Mapping,
}

impl Service<'_> {
    fn get(&self, key: &str) -> Option<&Value> {
        self.def.get(key)
    }

    /// `target -> source` of every mount: bind mounts (sources relative to `deploy/`, always
    /// read-only) and named volumes (a source without a `/`, writable).
    fn volumes(&self) -> BTreeMap<String, String> {
        let Some(v) = self.get("volumes") else { return BTreeMap::new() };
        strings(v, "volumes")
            .iter()
            .map(|m| {
                let parts: Vec<&str> = m.split(':').collect();
                assert!(parts.len() >= 2, "{}: volume {m:?} is not SOURCE:TARGET[:ro]", self.name);
                assert!(
                    is_named_volume(parts[0]) || !matches!(parts.get(2), Some(o) if *o != "ro"),
                    "{}: bind mount {m:?} should be read-only",
                    self.name
                );
                (parts[1].to_string(), parts[0].to_string())
            })
            .collect()
    }

    fn environment(&self, key: &str) -> Option<String> {
        self.get("environment")?.as_mapping()?.get(key).map(|v| str_of(v, key).to_string())
    }

    /// Container ports published on the host.
    fn published(&self) -> Vec<u16> {
        let Some(v) = self.get("ports") else { return Vec::new() };
        strings(v, "ports")
            .iter()
            .map(|p| {
                p.rsplit(':')
                    .next()
                    .and_then(|c| c.split('/').next())
                    .and_then(|c| c.parse().ok())
                    .unwrap_or_else(|| panic!("{}: port {p:?}", self.name))
            })
            .collect()
    }
}

/// A compose volume source naming a volume rather than a path on the host.
fn is_named_volume(source: &str) -> bool {
    !source.contains('/') && !source.starts_with('.')
}

/// Resolves a container path of `service` to the file it comes from: a bind mount (from
/// `deploy/`, or from `certs/` as gen-certs.sh writes it into `certs`) or a COPY of the image.
fn resolve(service: &Service<'_>, container_path: &str, image: Option<&Dockerfile>, certs: &Path) -> PathBuf {
    if let Some(source) = service.volumes().get(container_path) {
        let source = source.strip_prefix("./").unwrap_or(source);
        let path = match source.strip_prefix("certs/") {
            Some(generated) => certs.join(generated),
            None => deploy_dir().join(source),
        };
        assert!(
            path.exists(),
            "{}: {container_path} is mounted from {source}, which does not exist (gen-certs.sh \
            writes certs/)",
            service.name
        );
        return path;
    }
    if let Some(path) = image.and_then(|d| d.copies.get(container_path)) {
        assert!(
            path.exists(),
            "the Dockerfile copies {} to {container_path}, but it does not exist",
            path.display()
        );
        return path.clone();
    }
    panic!("{}: {container_path} is neither mounted nor in the image", service.name)
}

/// The listen endpoints of the router service (`zenoh`), as (protocol, port).
fn check_router(services: &BTreeMap<String, Service<'_>>, certs: &Path) -> BTreeSet<(String, u16)> {
    let zenoh = services.get("zenoh").expect("a `zenoh` router service");
    let image = str_of(zenoh.get("image").expect("zenoh image"), "image");
    assert_eq!(
        image,
        format!("eclipse/zenoh:{}", locked_zenoh_version()),
        "the router image must match the zenoh crate of Cargo.lock"
    );
    let command = strings(zenoh.get("command").expect("zenohd command"), "command");
    assert!(
        matches!(command.as_slice(), [c, _] if c == "-c" || c == "--config"),
        "zenohd is started as `-c CONFIG`, got {command:?}"
    );
    let config_path = resolve(zenoh, &command[1], None, certs);
    let config = check_zenoh_config(&config_path, "router");
    for key in [
        "transport/link/tls/listen_certificate",
        "transport/link/tls/listen_private_key",
        "transport/link/tls/root_ca_certificate",
        "transport/auth/usrpwd/dictionary_file",
    ] {
        if let Some(path) = config_str(&config, key) {
            resolve(zenoh, &path, None, certs);
        }
    }
    let endpoints: Vec<String> =
        serde_json::from_str(&config.get_json("listen/endpoints").expect("listen endpoints"))
            .expect("a list of endpoints");
    let listens: BTreeSet<(String, u16)> = endpoints
        .iter()
        .map(|e| {
            let ep = EndPoint::from_str(e).unwrap_or_else(|err| panic!("{e}: {err}"));
            let port = ep.address().as_str().rsplit(':').next().and_then(|p| p.parse().ok()).expect("a port");
            (ep.protocol().as_str().to_string(), port)
        })
        .collect();
    for port in zenoh.published() {
        assert!(
            listens.iter().any(|(_, p)| *p == port),
            "zenoh publishes {port}, which {} does not listen on",
            config_path.display()
        );
    }
    listens
}

fn check_deployment(label: &str, doc: &Value, image: &Dockerfile, certs: &Path) {
    let defs =
        doc.get("services").and_then(Value::as_mapping).unwrap_or_else(|| panic!("{label}: no services"));
    let services: BTreeMap<String, Service<'_>> = defs
        .iter()
        .map(|(k, v)| {
            let name = str_of(k, "service name");
            (
                name.to_string(),
                Service {
                    name,
                    def: v.as_mapping().unwrap_or_else(|| panic!("{label}: {name} is not a mapping")),
                },
            )
        })
        .collect();
    for s in ["zenoh", "coordinator", "web", "agent"] {
        assert!(services.contains_key(s), "{label}: no {s} service");
    }
    let listens = check_router(&services, certs);
    let mut prefixes = BTreeSet::new();
    for (name, service) in &services {
        let what = format!("{label}: service {name}");
        assert_eq!(
            service.get("init").and_then(Value::as_bool),
            Some(true),
            "{what}: `init: true` forwards SIGTERM"
        );
        assert_eq!(
            service.get("stop_signal").and_then(Value::as_str),
            Some("SIGTERM"),
            "{what}: stop_signal"
        );
        if name == "zenoh" {
            continue;
        }
        let build = service
            .get("build")
            .and_then(Value::as_mapping)
            .unwrap_or_else(|| panic!("{what}: builds the swarm image"));
        let context = deploy_dir().join(str_of(build.get("context").expect("context"), "context"));
        let dockerfile = context.join(str_of(build.get("dockerfile").expect("dockerfile"), "dockerfile"));
        assert_eq!(
            dockerfile.canonicalize().ok(),
            deploy_dir().join("Dockerfile").canonicalize().ok(),
            "{what}: builds deploy/Dockerfile from the workspace root"
        );

        let zenoh_config =
            service.environment("ZENOH_CONFIG").unwrap_or_else(|| panic!("{what}: sets ZENOH_CONFIG"));
        let client = check_zenoh_config(&resolve(service, &zenoh_config, Some(image), certs), "client");
        let tls = config_str(&client, "transport/link/tls/root_ca_certificate");
        if let Some(ca) = &tls {
            resolve(service, ca, Some(image), certs);
        }

        let command = strings(service.get("command").unwrap_or_else(|| panic!("{what}: command")), "command");
        let argv = through_entrypoint(&command, "0123456789ab");
        assert!(image.installed.contains(&argv[0]), "{what}: the image does not install {}", argv[0]);
        let flags = check_command(&argv, &what);
        for endpoint in flags.get("--connect").unwrap_or_else(|| panic!("{what}: --connect")) {
            let ep =
                EndPoint::from_str(endpoint).unwrap_or_else(|e| panic!("{what}: --connect {endpoint}: {e}"));
            let (host, port) = ep.address().as_str().rsplit_once(':').expect("HOST:PORT");
            assert!(services.contains_key(host), "{what}: --connect {endpoint} names no service");
            let proto = ep.protocol().as_str().to_string();
            assert!(
                listens.contains(&(proto.clone(), port.parse().expect("port"))),
                "{what}: --connect {endpoint}, but the router listens on {listens:?}"
            );
            assert_eq!(
                proto == "tls",
                tls.is_some(),
                "{what}: a tls/ endpoint needs a TLS client config, and only it"
            );
        }
        prefixes.extend(flags.get("--prefix").cloned().unwrap_or_default());
        if let Some(listen) = flags.get("--listen") {
            let port: u16 =
                listen[0].rsplit(':').next().and_then(|p| p.parse().ok()).expect("--listen HOST:PORT");
            assert!(
                service.published().contains(&port),
                "{what}: listens on {port}, which it does not publish"
            );
            assert!(
                listen[0].starts_with("0.0.0.0:"),
                "{what}: must listen on all interfaces to be reachable through the published port"
            );
        }

        let healthcheck = service
            .get("healthcheck")
            .map(|h| strings(h.get("test").expect("healthcheck test"), "healthcheck test"));
        match name.as_str() {
            "coordinator" | "web" => {
                let test = healthcheck.unwrap_or_else(|| panic!("{what}: needs a healthcheck"));
                assert_eq!(test.first().map(String::as_str), Some("CMD"), "{what}: healthcheck in exec form");
                let probe = &test[1..];
                if probe[0] == "http-ok" {
                    assert!(
                        image.copies.contains_key("/usr/local/bin/http-ok"),
                        "{what}: http-ok is not in the image"
                    );
                    let port = flags
                        .get("--listen")
                        .map(|l| l[0].rsplit(':').next().unwrap_or_default().to_string());
                    assert_eq!(
                        probe.get(1).and_then(|a| a.rsplit(':').next()).map(str::to_string),
                        port,
                        "{what}: http-ok probes the --listen port"
                    );
                } else {
                    let probe_flags = check_command(probe, &format!("{what} healthcheck"));
                    assert_eq!(
                        probe_flags.get("--connect"),
                        flags.get("--connect"),
                        "{what}: the healthcheck asks through the same router"
                    );
                    prefixes.extend(probe_flags.get("--prefix").cloned().unwrap_or_default());
                }
            }
            _ => {}
        }
        match name.as_str() {
            "web" => {
                // The recordings outlive the container: --record-dir is a named volume that the
                // file declares, whose mount point the image creates for its user.
                let dir = flags.get("--record-dir").map(|d| d[0].clone());
                let dir = dir.unwrap_or_else(|| panic!("{what}: --record-dir (else recordings go to /tmp)"));
                let source = service.volumes().get(&dir).cloned();
                let source =
                    source.unwrap_or_else(|| panic!("{what}: no volume mounted at --record-dir {dir}"));
                assert!(
                    is_named_volume(&source),
                    "{what}: {dir} is mounted from {source}, not a named volume"
                );
                assert!(
                    doc.get("volumes").and_then(|v| v.get(source.as_str())).is_some(),
                    "{what}: volume {source} is not declared under the top-level `volumes`"
                );
                assert_eq!(
                    image.owned_dirs.get(&dir),
                    image.user.split(':').next().map(str::to_string).as_ref(),
                    "{what}: the image creates {dir} owned by its user (a new volume takes that owner)"
                );
            }
            "agent" => {
                assert!(
                    !command.contains(&"--id".to_string()),
                    "{what}: ids come from the entrypoint, so --scale works"
                );
                let ids: BTreeSet<String> = ["3f2a9c1b7d4e", "8d0e4a7c2b19", "c0ffee000001"]
                    .iter()
                    .map(|h| through_entrypoint(&command, h)[2].clone())
                    .collect();
                assert_eq!(ids.len(), 3, "{what}: distinct hostnames give distinct ids");
                for id in &ids {
                    assert!(
                        id.parse::<u32>().is_ok() && (id == "0" || !id.starts_with('0')),
                        "{what}: id {id} is not a u32 in canonical decimal"
                    );
                }
            }
            _ => {}
        }
    }
    assert_eq!(prefixes.len(), 1, "{label}: every service uses one prefix, got {prefixes:?}");
}

#[test]
fn compose_files_match_the_binaries_configs_and_dockerfile() {
    let certs = TempDir::new("compose-certs");
    gen_certs(&certs.0);
    let image = dockerfile();

    // The Dockerfile: builds and installs exactly the binaries, copies files that exist, and
    // runs as a non-root user with the entrypoint it copies.
    let expected: BTreeSet<String> = BINARIES.iter().map(|b| (*b).to_string()).collect();
    assert_eq!(image.built, expected, "cargo build --bin list");
    assert_eq!(image.installed, expected, "binaries copied into the runtime image");
    for name in &expected {
        assert!(binary(name).exists(), "{name} is not a binary of the workspace");
    }
    for (dest, src) in &image.copies {
        if dest != "." {
            assert!(src.exists(), "Dockerfile copies {} (missing) to {dest}", src.display());
        }
    }
    let entry = image.entrypoint.first().expect("an ENTRYPOINT");
    assert!(
        image.copies.contains_key(&format!("/usr/local/bin/{entry}")),
        "ENTRYPOINT {entry} is not copied into the image"
    );
    assert!(
        !image.user.is_empty() && !image.user.starts_with("root") && !image.user.starts_with('0'),
        "USER must be non-root, got {:?}",
        image.user
    );
    let runtime = image.from.last().expect("FROM");
    assert!(
        runtime.contains("slim") && runtime.ends_with("AS runtime"),
        "the runtime stage is a slim image, got {runtime:?}"
    );
    assert!(
        image.from.iter().all(|f| !f.starts_with("rust") || f.contains("${DEBIAN}"))
            && runtime.contains("${DEBIAN}"),
        "builder and runtime share the DEBIAN release"
    );
    let default_config = image.env.get("ZENOH_CONFIG").expect("ENV ZENOH_CONFIG");
    assert!(
        image.copies.contains_key(default_config),
        "ENV ZENOH_CONFIG={default_config} is not copied into the image"
    );

    // Every shipped zenoh config parses (the TLS client template included).
    let mut parsed = 0;
    for entry in std::fs::read_dir(deploy_dir()).expect("deploy/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "json5") {
            let mode = if path.file_name().is_some_and(|n| n.to_string_lossy().starts_with("zenohd")) {
                "router"
            } else {
                "client"
            };
            check_zenoh_config(&path, mode);
            parsed += 1;
        }
    }
    assert!(parsed >= 4, "expected the router and client configs, plain and TLS");

    let plain = load("docker-compose.yml");
    check_deployment("docker-compose.yml", &plain, &image, &certs.0);
    let mut tls = plain.clone();
    merge(&mut tls, &load("docker-compose.tls.yml"), "");
    check_deployment("docker-compose.yml + docker-compose.tls.yml", &tls, &image, &certs.0);
    let mut secure = plain.clone();
    merge(&mut secure, &load("docker-compose.secure.yml"), "");
    check_deployment("docker-compose.yml + docker-compose.secure.yml", &secure, &image, &certs.0);
}

#[test]
fn no_key_or_certificate_is_committed() {
    let run =
        |args: &[&str]| Command::new("git").args(args).current_dir(workspace()).output().expect("git runs");
    let tracked = run(&["ls-files", "--", "*.pem", "*.key", "deploy/certs"]);
    if !tracked.status.success() {
        integration_tests::skip("not a git checkout");
        return;
    }
    assert_eq!(String::from_utf8_lossy(&tracked.stdout).trim(), "", "keys or certificates are tracked");
    let ignored = run(&["check-ignore", "-q", "deploy/certs/router-key.pem"]);
    assert!(ignored.status.success(), "deploy/certs/ must be git-ignored");
}
