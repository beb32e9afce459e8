//! The image and the binaries: the Dockerfile as the checks need it, the zenoh version of
//! Cargo.lock, what each binary's `--help` accepts, and the zenoh configs as zenoh parses them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use integration_tests::deploy::{binary, deploy_dir, workspace};

/// The binaries of the image (the Dockerfile's `cargo build --bin` list is checked against it).
pub(crate) const BINARIES: [&str; 4] = ["agent", "coordinator", "web", "swarm"];

/// The Dockerfile, as far as the checks need it.
pub(crate) struct Dockerfile {
    /// Destination (in the image) -> source (in the repository) of every COPY from the context.
    pub(crate) copies: BTreeMap<String, PathBuf>,
    /// Binaries given to `cargo build --bin`.
    pub(crate) built: BTreeSet<String>,
    /// Binaries copied from the builder into the runtime image.
    pub(crate) installed: BTreeSet<String>,
    pub(crate) entrypoint: Vec<String>,
    pub(crate) user: String,
    pub(crate) env: BTreeMap<String, String>,
    pub(crate) from: Vec<String>,
    /// Directory -> owner of every `install -d -o OWNER ... DIR` in a RUN.
    pub(crate) owned_dirs: BTreeMap<String, String>,
}

pub(crate) fn dockerfile() -> Dockerfile {
    let text = std::fs::read_to_string(deploy_dir().join("Dockerfile")).expect("deploy/Dockerfile");
    // Join continuation lines, drop comments.
    let joined = text
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .collect::<Vec<_>>()
        .join("\n")
        .replace("\\\n", " ");
    let mut d = Dockerfile {
        copies: BTreeMap::new(),
        built: BTreeSet::new(),
        installed: BTreeSet::new(),
        entrypoint: Vec::new(),
        user: String::new(),
        env: BTreeMap::new(),
        from: Vec::new(),
        owned_dirs: BTreeMap::new(),
    };
    for line in joined.lines().map(str::trim).filter(|l| !l.is_empty()) {
        let (instr, rest) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
        let words: Vec<&str> = rest.split_whitespace().collect();
        match instr {
            "FROM" => d.from.push(rest.to_string()),
            "COPY" if words.first().is_some_and(|w| w.starts_with("--from=")) => {
                if words[0] != "--from=builder" {
                    continue;
                }
                for src in &words[1..words.len() - 1] {
                    d.installed.insert(
                        Path::new(src).file_name().and_then(|f| f.to_str()).expect("file name").to_string(),
                    );
                }
            }
            "COPY" => {
                let (dest, srcs) = words.split_last().expect("COPY SRC DEST");
                for src in srcs {
                    d.copies.insert((*dest).to_string(), workspace().join(src));
                }
            }
            "RUN" if rest.contains("cargo build") => {
                for pair in words.windows(2).filter(|w| w[0] == "--bin") {
                    d.built.insert(pair[1].to_string());
                }
            }
            "RUN" => {
                for command in rest.split("&&").map(str::split_whitespace) {
                    let command: Vec<&str> = command.collect();
                    if command.get(..2) != Some(&["install", "-d"][..]) {
                        continue;
                    }
                    let (mut owner, mut args) = (String::new(), command[2..].iter());
                    while let Some(arg) = args.next() {
                        match *arg {
                            "-o" => owner = args.next().map(|o| (*o).to_string()).unwrap_or_default(),
                            "-g" | "-m" => {
                                args.next();
                            }
                            dir => {
                                d.owned_dirs.insert(dir.to_string(), owner.clone());
                            }
                        }
                    }
                }
            }
            "ENTRYPOINT" => d.entrypoint = serde_json::from_str(rest).expect("ENTRYPOINT in exec form"),
            "USER" => d.user = rest.to_string(),
            "ENV" => {
                for w in words {
                    if let Some((k, v)) = w.split_once('=') {
                        d.env.insert(k.to_string(), v.to_string());
                    }
                }
            }
            _ => {}
        }
    }
    d
}

/// The zenoh version Cargo.lock resolves.
pub(crate) fn locked_zenoh_version() -> String {
    let lock = std::fs::read_to_string(workspace().join("Cargo.lock")).expect("Cargo.lock");
    let at = lock.find("name = \"zenoh\"\n").expect("zenoh in Cargo.lock");
    let version_line = lock[at..].lines().nth(1).expect("version line");
    version_line
        .trim()
        .strip_prefix("version = \"")
        .and_then(|v| v.strip_suffix('"'))
        .expect("version = \"...\"")
        .to_string()
}

/// What a binary's `--help` (for a subcommand path) says: its long flags (true when the flag
/// takes a value), the required ones, and its subcommands.
#[derive(Debug, Default)]
pub(crate) struct Help {
    pub(crate) flags: BTreeMap<String, bool>,
    pub(crate) required: BTreeSet<String>,
    pub(crate) commands: BTreeSet<String>,
}

pub(crate) fn help(bin: &str, path: &[String]) -> Help {
    let out = Command::new(binary(bin))
        .args(path)
        .arg("--help")
        .output()
        .unwrap_or_else(|e| panic!("{bin} --help: {e}"));
    assert!(out.status.success(), "{bin} {} --help failed", path.join(" "));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let mut h = Help::default();
    let mut in_commands = false;
    for line in text.lines() {
        let t = line.trim_start();
        if let Some(usage) = t.strip_prefix("Usage:") {
            // Required flags are the ones outside brackets: `--id <ID>`.
            let words: Vec<&str> = usage.split_whitespace().collect();
            for w in &words {
                if w.starts_with("--") && !w.starts_with("[--") {
                    h.required.insert((*w).to_string());
                }
            }
        }
        if t.starts_with("Commands:") {
            in_commands = true;
            continue;
        }
        if t.ends_with(':') && !t.starts_with('-') {
            in_commands = false;
        }
        if in_commands && line.starts_with("  ") && !line.starts_with("   ") {
            if let Some(name) = t.split_whitespace().next() {
                h.commands.insert(name.to_string());
            }
        }
        let flag_part = t.strip_prefix("-h, ").or_else(|| t.strip_prefix("-V, ")).unwrap_or(t);
        let flag_part = flag_part
            .split_once(", ")
            .filter(|(short, _)| short.len() == 2 && short.starts_with('-'))
            .map_or(flag_part, |(_, long)| long);
        if flag_part.starts_with("--") {
            let mut words = flag_part.split_whitespace();
            let name = words.next().expect("flag").trim_end_matches(',').to_string();
            let takes_value = words.next().is_some_and(|w| w.starts_with('<'));
            h.flags.insert(name, takes_value);
        }
    }
    assert!(!h.flags.is_empty(), "no flags found in `{bin} {} --help`:\n{text}", path.join(" "));
    h
}

/// Checks `argv` (binary, subcommands, flags) against the binaries' `--help`; returns the
/// value of each flag.
pub(crate) fn check_command(argv: &[String], what: &str) -> BTreeMap<String, Vec<String>> {
    let bin = argv.first().unwrap_or_else(|| panic!("{what}: empty command"));
    assert!(BINARIES.contains(&bin.as_str()), "{what}: {bin:?} is not a binary of the image ({BINARIES:?})");
    let split = argv.iter().position(|a| a.starts_with('-')).unwrap_or(argv.len());
    let (subcommands, flags) = (&argv[1..split], &argv[split..]);
    for (i, sub) in subcommands.iter().enumerate() {
        let parent = help(bin, &subcommands[..i]);
        assert!(
            parent.commands.contains(sub),
            "{what}: `{bin} {}` has no subcommand {sub:?} (it has {:?})",
            subcommands[..i].join(" "),
            parent.commands
        );
    }
    let h = help(bin, subcommands);
    let mut values: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut i = 0;
    while i < flags.len() {
        let flag = &flags[i];
        let takes_value = *h.flags.get(flag.as_str()).unwrap_or_else(|| {
            panic!(
                "{what}: `{bin} {}` has no flag {flag} (it has {:?})",
                subcommands.join(" "),
                h.flags.keys()
            )
        });
        if takes_value {
            let value = flags
                .get(i + 1)
                .filter(|v| !v.starts_with("--"))
                .unwrap_or_else(|| panic!("{what}: {flag} needs a value"));
            values.entry(flag.clone()).or_default().push(value.clone());
            i += 2;
        } else {
            values.entry(flag.clone()).or_default();
            i += 1;
        }
    }
    for required in &h.required {
        assert!(
            values.contains_key(required),
            "{what}: `{bin} {}` requires {required}",
            subcommands.join(" ")
        );
    }
    values
}

/// The command the image's entrypoint runs for `args`, with `hostname` as the container's.
pub(crate) fn through_entrypoint(args: &[String], hostname: &str) -> Vec<String> {
    let out = Command::new("sh")
        .arg(deploy_dir().join("entrypoint.sh"))
        .args(args)
        .env("SWARM_DRY_RUN", "1")
        .env("HOSTNAME", hostname)
        .env_remove("AGENT_ID")
        .output()
        .expect("sh runs entrypoint.sh");
    assert!(out.status.success(), "entrypoint.sh {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).lines().map(str::to_string).collect()
}

/// A zenoh config file: parses, scouting off, in the expected mode.
pub(crate) fn check_zenoh_config(path: &Path, mode: &str) -> zenoh::Config {
    let config = zenoh::Config::from_file(path)
        .unwrap_or_else(|e| panic!("{} does not parse as a zenoh config: {e}", path.display()));
    for key in ["scouting/multicast/enabled", "scouting/gossip/enabled"] {
        assert_eq!(
            config.get_json(key).expect("key").as_str(),
            "false",
            "{}: {key} must be false",
            path.display()
        );
    }
    assert_eq!(config.get_json("mode").expect("mode"), format!("\"{mode}\""), "{}: mode", path.display());
    // A router announces the swarm's lease itself (clients get it from wire::session).
    if mode == "router" {
        let lease = [
            ("transport/link/tx/lease", wire::session::LINK_LEASE_MS.to_string()),
            ("transport/link/tx/keep_alive", wire::session::LINK_KEEP_ALIVE.to_string()),
        ];
        for (key, want) in lease {
            assert_eq!(config.get_json(key).expect("key"), want, "{}: {key}", path.display());
        }
    }
    config
}

/// The optional string at `key` of a zenoh config.
pub(crate) fn config_str(config: &zenoh::Config, key: &str) -> Option<String> {
    serde_json::from_str::<Option<String>>(&config.get_json(key).ok()?).ok().flatten()
}
