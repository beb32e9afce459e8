//! Command line and configuration file, validated into [`Settings`]. The file is optional;
//! command-line flags override it.
//!
//! ```toml
//! # agent.toml: every key optional
//! connect = ["tcp/127.0.0.1:7447"]   # zenoh endpoints (usually the coordinator as router)
//! prefix = "fleet-1"                 # deployment prefix, swarm/{prefix}/...
//! heartbeat_ms = 200                 # state period while not flying
//! lockstep_wait_ms = 2000            # longest wait for a leader sample in lockstep
//! ```

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use serde::Deserialize;
use wire::auth::CommandKey;
use wire::{AgentId, Prefix};

use crate::stepper::Timing;
use crate::AgentError;

#[derive(Debug, Clone, clap::Parser)]
#[command(name = "agent", version, about = "One quadrotor of the swarm: flies its assignment over Zenoh")]
pub struct Args {
    /// This agent's id (u32, unique under the prefix).
    #[arg(long)]
    pub id: AgentId,
    /// Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Deployment prefix: keys live under swarm/{prefix}/.
    #[arg(long)]
    pub prefix: Option<Prefix>,
    /// TOML configuration file (see the `args` module docs); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Fault injection for failover tests: leave (close the session, as a crash would drop the
    /// link, but after everything computed went out) once control step N of a mission is done.
    #[arg(long, value_name = "N")]
    pub exit_after_step: Option<u64>,
    /// Hex key file shared with the coordinator: refuse assignments, ticks and lifecycle events
    /// without its tag (wire::auth; or set SWARM_COMMAND_KEY_FILE).
    #[arg(long)]
    pub command_key_file: Option<PathBuf>,
}

/// The configuration file, as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConfigFile {
    pub connect: Vec<String>,
    pub prefix: Option<String>,
    pub heartbeat_ms: u64,
    pub lockstep_wait_ms: u64,
}

impl Default for ConfigFile {
    fn default() -> Self {
        Self { connect: Vec::new(), prefix: None, heartbeat_ms: 200, lockstep_wait_ms: 2000 }
    }
}

impl ConfigFile {
    pub fn load(path: &Path) -> Result<Self, AgentError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| AgentError::Config { path: path.to_owned(), reason: e.to_string() })?;
        toml::from_str(&text).map_err(|e| AgentError::Config { path: path.to_owned(), reason: e.to_string() })
    }
}

/// Everything the agent runs with, validated.
#[derive(Debug, Clone)]
pub struct Settings {
    pub id: AgentId,
    pub connect: Vec<String>,
    pub prefix: Prefix,
    pub timing: Timing,
    /// The coordinator's command key, when commands must carry its tag.
    pub command_key: Option<Arc<CommandKey>>,
}

impl Args {
    pub fn settings(&self) -> Result<Settings, AgentError> {
        let file = match &self.config {
            Some(path) => ConfigFile::load(path)?,
            None => ConfigFile::default(),
        };
        let connect = if self.connect.is_empty() { file.connect } else { self.connect.clone() };
        if connect.is_empty() {
            return Err(AgentError::Usage(
                "no endpoint: give --connect tcp/HOST:PORT (or `connect` in the config file)".into(),
            ));
        }
        let prefix = match (&self.prefix, file.prefix) {
            (Some(p), _) => p.clone(),
            (None, Some(p)) => {
                p.parse().map_err(|e| AgentError::Usage(format!("prefix in the config file: {e}")))?
            }
            (None, None) => {
                return Err(AgentError::Usage(
                    "no prefix: give --prefix P (or `prefix` in the config file)".into(),
                ))
            }
        };
        let command_key = CommandKey::load(self.command_key_file.as_deref())
            .map_err(|e| AgentError::Usage(e.to_string()))?
            .map(Arc::new);
        Ok(Settings {
            id: self.id,
            connect,
            prefix,
            command_key,
            timing: Timing {
                heartbeat: Duration::from_millis(file.heartbeat_ms.max(10)),
                lockstep_wait: Duration::from_millis(file.lockstep_wait_ms),
                exit_after_step: self.exit_after_step,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn the_shipped_example_config_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("agent.example.toml");
        let file = ConfigFile::load(&path).expect("example config");
        assert_eq!(file.prefix.as_deref(), Some("fleet-1"));
    }

    #[test]
    fn flags_override_the_file_and_unknown_keys_are_refused() {
        let args = Args::parse_from(["agent", "--id", "3", "--connect", "tcp/127.0.0.1:1", "--prefix", "p"]);
        let s = args.settings().expect("settings");
        assert_eq!((s.id, s.prefix.as_str()), (AgentId(3), "p"));
        assert!(toml::from_str::<ConfigFile>("colour = 1").is_err());
        let missing = Args::parse_from(["agent", "--id", "3"]);
        assert!(missing.settings().is_err());
    }

    #[test]
    fn the_shared_launch_line_parses() {
        let prefix: Prefix = "launch".parse().expect("prefix");
        let line = wire::launch::agent_args(AgentId(7), &prefix, "tcp/127.0.0.1:9");
        let s = Args::try_parse_from(std::iter::once("agent".to_owned()).chain(line))
            .expect("agent takes wire::launch::agent_args")
            .settings()
            .expect("settings");
        assert_eq!((s.id, s.prefix, s.connect), (AgentId(7), prefix, vec!["tcp/127.0.0.1:9".to_owned()]));
    }
}
