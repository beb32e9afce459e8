//! [`Decoder`]: one wire sample in, the messages of every channel it feeds out (its raw channel,
//! and the decoded ones). Library-neutral and sans-IO: the caller passes the receipt time and
//! decides where the messages go (an MCAP file, a WebSocket server).
//!
//! What the decoder remembers (bounded by the roster bound, [`wire::bounds::MAX_AGENTS`]
//! agents): each agent's newest state and assignment (role, leader, geometry), the current
//! mission and its reference path. From them it derives each follower's target point
//! `p_Fd = p_L - Rz(psi_L) delta` (the leader's newest state and the follower's geometry, as
//! the agent computes it; known only when the follower's assignment was seen) and each agent's
//! distance to the leader.
//!
//! Rates, in mission time ([`DecoderConfig`]): raw channels carry every sample; `/tf` an
//! agent's states every 0.05 s (20 Hz, smooth enough to watch; 0 decodes every state) and its
//! telemetry channel every 0.1 s (10 Hz, 1600 points of a 160 s plot: at 20 Hz it was a fifth of
//! a mission file's bytes), and at most 1000 decoded states per second of mission time in all
//! (beyond 50 agents each agent's period grows with their number: 100 agents at 10 Hz each),
//! which bounds what decoding,
//! JSON and compression cost whatever the swarm's size; the scene topics are sent when the
//! current mission's time passes a tick (targets every 0.1 s, vehicle markers every 1 s and on
//! a role change, the reference path every 30 s and on a new mission: up to 2000 points that
//! never change), so a reader that seeks finds each within one tick. Numbers are rounded to
//! what they mean (`foxglove::micro`: 1 um, 1 urad, 1 us; torques 1 nN m); raw channels keep
//! every bit.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use serde::Serialize;
use wire::keys::Key;
use wire::{AgentId, AgentState, Assignment, DecodeCounts, DecodeStats, Event, Prefix, Role};

use crate::channels::{self, Channel, Message, Schema};
use crate::foxglove::{
    micro, Color, FrameTransform, FrameTransforms, LinePrimitive, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, TextPrimitive, Time, Vector3,
};
use crate::schemas::{self, RawKind};

mod scene;
pub use scene::reference_path;
use scene::*;

/// The largest payload recorded (the biggest message, `Completed` with its 1 MiB metrics, fits
/// with room); larger ones are dropped and counted.
pub const MAX_PAYLOAD_BYTES: usize = 2 << 20;
/// The most points of a reference path drawn.
pub const MAX_PATH_POINTS: usize = 2000;

/// Decoded rates, as periods in mission time (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecoderConfig {
    /// `/tf` per agent; 0: every state.
    pub decoded_period_s: f64,
    /// Telemetry per agent; 0: every state.
    pub telemetry_period_s: f64,
    /// Decoded states per second of mission time, all agents together (0: no bound): each
    /// agent's period is at least `agents / max_decoded_per_s`.
    pub max_decoded_per_s: f64,
    pub targets_period_s: f64,
    pub vehicles_period_s: f64,
    pub reference_period_s: f64,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        Self {
            decoded_period_s: 0.05,
            telemetry_period_s: 0.1,
            max_decoded_per_s: 1000.0,
            targets_period_s: 0.1,
            vehicles_period_s: 1.0,
            reference_period_s: 30.0,
        }
    }
}

/// What the decoder refused or could not read, besides what [`DecodeStats`] counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Refused {
    /// Keys outside the prefix or not recorded (presence, command, history, beacons).
    pub foreign_keys: u64,
    /// Payloads over [`MAX_PAYLOAD_BYTES`].
    pub oversized: u64,
    /// Samples of agents beyond [`wire::bounds::MAX_AGENTS`].
    pub agents_over_bound: u64,
}

/// Which key of the protocol a sample came on, as far as recording cares.
fn raw_kind(key: &Key) -> Option<RawKind> {
    Some(match key {
        Key::State { .. } => RawKind::AgentState,
        Key::Ack { .. } => RawKind::TickAck,
        Key::Assignment { .. } => RawKind::Assignment,
        Key::Clock { .. } => RawKind::ClockTick,
        Key::Event { .. } | Key::AgentEvent { .. } => RawKind::Event,
        Key::EStop { .. } => RawKind::EStop,
        Key::Journal { .. } => RawKind::CommandJournal,
        // A beacon is a thinned copy of a state already recorded whole.
        Key::Beacon { .. }
        | Key::History { .. }
        | Key::Current { .. }
        | Key::Command { .. }
        | Key::AgentPresence { .. }
        | Key::CoordinatorPresence { .. } => return None,
    })
}

/// What the decoder knows of one agent.
#[derive(Debug, Default)]
struct Member {
    last: Option<AgentState>,
    /// From the newest assignment: (mission, epoch), leader, geometry (followers).
    assigned: Option<((u64, u64), AgentId, Option<wire::Geometry>)>,
    /// The role its marker was last drawn with.
    drawn: Option<Role>,
    /// Mission time from which its next state is decoded (`/tf`).
    next_decoded_s: f64,
    /// Mission time from which its next telemetry is decoded.
    next_telemetry_s: f64,
}

/// A channel and the sequence number of its next message.
struct Open {
    channel: Arc<Channel>,
    next_sequence: u32,
    /// A raw channel's key, parsed once.
    raw: Option<Route>,
}

/// What a raw channel's key is: its kind and the agent it names.
type Route = (RawKind, Option<AgentId>);

/// The decoded schemas, created once.
struct Schemas {
    tf: Arc<Schema>,
    scene: Arc<Schema>,
    telemetry: Arc<Schema>,
    event: Arc<Schema>,
    raw: BTreeMap<RawKind, Arc<Schema>>,
}

impl Schemas {
    fn new() -> Self {
        let json = |id, value: serde_json::Value| {
            let name = value["title"].as_str().unwrap_or_default().to_owned();
            Arc::new(Schema {
                id,
                name,
                encoding: channels::JSON_SCHEMA.into(),
                data: value.to_string().into_bytes(),
            })
        };
        let raw = RawKind::ALL
            .iter()
            .enumerate()
            .map(|(i, kind)| {
                let schema = Schema {
                    id: 10 + i as u16,
                    name: kind.schema_name(),
                    encoding: channels::raw_encoding(),
                    data: kind.schema_text().into_bytes(),
                };
                (*kind, Arc::new(schema))
            })
            .collect();
        Self {
            tf: json(1, schemas::frame_transforms()),
            scene: json(2, schemas::scene_update()),
            telemetry: json(3, schemas::telemetry()),
            event: json(4, schemas::event()),
            raw,
        }
    }
}

/// Next tick times of the scene topics, in the current mission's time.
#[derive(Debug, Clone, Copy, Default)]
struct Ticks {
    targets_s: f64,
    vehicles_s: f64,
    reference_s: f64,
}

/// Wire samples to channel messages (module docs).
pub struct Decoder {
    prefix: Prefix,
    config: DecoderConfig,
    schemas: Schemas,
    channels: HashMap<String, Open>,
    next_channel_id: u16,
    members: BTreeMap<AgentId, Member>,
    /// The newest mission seen in a state or an assignment.
    mission: Option<u64>,
    /// The agent whose newest state of the current mission says it leads.
    leader: Option<AgentId>,
    /// The current mission's reference path, from its first assignment.
    reference: Option<(u64, Vec<[f64; 3]>)>,
    ticks: Ticks,
    stats: DecodeStats,
    refused: Refused,
}

impl Decoder {
    #[must_use]
    pub fn new(prefix: Prefix, config: DecoderConfig) -> Self {
        Self {
            prefix,
            config,
            schemas: Schemas::new(),
            channels: HashMap::new(),
            next_channel_id: 1,
            members: BTreeMap::new(),
            mission: None,
            leader: None,
            reference: None,
            ticks: Ticks::default(),
            stats: DecodeStats::new(),
            refused: Refused::default(),
        }
    }

    /// The prefix whose keys are recorded.
    #[must_use]
    pub fn prefix(&self) -> &Prefix {
        &self.prefix
    }

    /// Every channel created so far, by id.
    #[must_use]
    pub fn channels(&self) -> Vec<Arc<Channel>> {
        let mut all: Vec<_> = self.channels.values().map(|o| o.channel.clone()).collect();
        all.sort_by_key(|c| c.id);
        all
    }

    /// How many channels exist so far (cheap: [`Self::channels`] without building the list).
    #[must_use]
    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    /// Payloads that did not decode or were out of bounds (raw channels still carry them).
    #[must_use]
    pub fn decode_counts(&self) -> DecodeCounts {
        self.stats.snapshot()
    }

    /// Samples not recorded at all.
    #[must_use]
    pub fn refused(&self) -> Refused {
        self.refused
    }

    /// One sample received on `key` at `receipt_ns` (ns since the Unix epoch): its raw message,
    /// then what it decodes to, appended to `out`. Keys outside the prefix or not recorded,
    /// oversized payloads and agents beyond the bound add nothing (counted in [`Self::refused`]).
    pub fn sample(&mut self, key: &str, payload: &[u8], receipt_ns: u64, out: &mut Vec<Message>) {
        if let Some(raw) = self.sample_in(key, payload, receipt_ns, out).and_then(|at| out.get_mut(at)) {
            raw.data = payload.to_vec();
        }
    }

    /// [`Self::sample`] of a payload the caller owns: the raw message takes it without a copy
    /// (what a recorder does with every sample it has received).
    pub fn sample_owned(&mut self, key: &str, payload: Vec<u8>, receipt_ns: u64, out: &mut Vec<Message>) {
        if let Some(at) = self.sample_in(key, &payload, receipt_ns, out) {
            if let Some(raw) = out.get_mut(at) {
                raw.data = payload;
            }
        }
    }

    /// [`Self::sample`] with the raw message's data left empty, for the caller to fill in:
    /// where in `out` it is, if the sample is recorded.
    fn sample_in(
        &mut self,
        key: &str,
        payload: &[u8],
        receipt_ns: u64,
        out: &mut Vec<Message>,
    ) -> Option<usize> {
        let raw_at = out.len();
        // A key seen before is neither parsed nor looked up again (this runs for every sample:
        // one hash lookup finds the route and appends the raw message).
        if let Some(open) = self.channels.get_mut(key) {
            if let Some((kind, agent)) = open.raw {
                if refuses(&mut self.refused, &self.members, payload, agent) {
                    return None;
                }
                append(open, receipt_ns, receipt_ns, Vec::new(), out);
                self.decode_raw(kind, key, payload, receipt_ns, raw_at, out);
                return Some(raw_at);
            }
        }
        let Some((kind, agent)) = key
            .parse::<Key>()
            .ok()
            .filter(|k| *k.prefix() == self.prefix)
            .and_then(|parsed| raw_kind(&parsed).map(|kind| (kind, parsed.agent())))
        else {
            self.refused.foreign_keys += 1;
            return None;
        };
        if refuses(&mut self.refused, &self.members, payload, agent) {
            return None;
        }
        let schema = self.schemas.raw[&kind].clone();
        let metadata = BTreeMap::from([("wire_schema_version".to_owned(), wire::SCHEMA_VERSION.to_string())]);
        // A raw channel's message encoding is its schema's (`channels::raw_encoding`).
        let route = Some((kind, agent));
        self.push(key, &schema, &schema.encoding, metadata, route, receipt_ns, receipt_ns, Vec::new(), out);
        self.decode_raw(kind, key, payload, receipt_ns, raw_at, out);
        Some(raw_at)
    }

    /// What the raw message at `out[raw_at]` decodes to, appended to `out`; the raw message
    /// gets the mission time as its publish time.
    fn decode_raw(
        &mut self,
        kind: RawKind,
        key: &str,
        payload: &[u8],
        receipt_ns: u64,
        raw_at: usize,
        out: &mut Vec<Message>,
    ) {
        let mission_time = match kind {
            RawKind::AgentState => self.stats.accept::<AgentState>(key, payload).map(|s| {
                let t = ns(s.time_s);
                self.state(&s, receipt_ns, out);
                t
            }),
            RawKind::Assignment => self.stats.accept::<Assignment>(key, payload).map(|a| {
                self.assignment(&a);
                receipt_ns
            }),
            RawKind::Event => self.stats.accept::<Event>(key, payload).map(|e| {
                let t = ns(e.time_s);
                self.event(&e, receipt_ns, out);
                t
            }),
            RawKind::TickAck => self.stats.accept::<wire::TickAck>(key, payload).map(|_| receipt_ns),
            RawKind::ClockTick => self.stats.accept::<wire::ClockTick>(key, payload).map(|_| receipt_ns),
            RawKind::EStop => self.stats.decode::<wire::EStop>(key, payload).map(|_| receipt_ns),
            RawKind::CommandJournal => {
                self.stats.decode::<wire::CommandJournal>(key, payload).map(|_| receipt_ns)
            }
        };
        if let (Some(t), Some(raw)) = (mission_time, out.get_mut(raw_at)) {
            raw.publish_time_ns = t;
        }
    }

    /// A state (decoded from the wire, or made by the offline runner) logged at `log_ns`:
    /// its transform and telemetry, and the scene topics when a tick is due.
    pub fn state(&mut self, s: &AgentState, log_ns: u64, out: &mut Vec<Message>) {
        if !self.current(s.agent, s.mission) {
            return;
        }
        if s.role == Role::Leader {
            self.leader = Some(s.agent);
        }
        let (tf_s, telemetry_s) = self.decoded_periods_s();
        // One lookup of the member. Its newest state can be set before the telemetry: that
        // reads only the leader's, and never for the leader itself.
        let member = self.members.entry(s.agent).or_default();
        let tf = due(s.time_s, &mut member.next_decoded_s, tf_s);
        let telemetry = due(s.time_s, &mut member.next_telemetry_s, telemetry_s);
        member.last = Some(s.clone());
        let redraw = member.drawn != Some(s.role);
        if tf {
            self.transform(s, log_ns, out);
        }
        if telemetry {
            self.telemetry(s, log_ns, out);
        }
        self.scene(s.time_s, redraw, log_ns, ns(s.time_s), out);
    }

    /// Each agent's `/tf` and telemetry periods: the configured ones, longer when the agents
    /// known would exceed [`DecoderConfig::max_decoded_per_s`].
    fn decoded_periods_s(&self) -> (f64, f64) {
        let DecoderConfig { decoded_period_s, telemetry_period_s, max_decoded_per_s, .. } = self.config;
        let bounded = |period_s: f64| {
            if max_decoded_per_s > 0.0 && period_s > 0.0 {
                period_s.max(self.members.len() as f64 / max_decoded_per_s)
            } else {
                period_s
            }
        };
        (bounded(decoded_period_s), bounded(telemetry_period_s))
    }

    /// The `/tf` of a state.
    fn transform(&mut self, s: &AgentState, log_ns: u64, out: &mut Vec<Message>) {
        let p = [s.state[0], s.state[1], s.state[2]];
        let tf = FrameTransforms {
            transforms: vec![FrameTransform {
                timestamp: Time::from_ns(log_ns),
                parent_frame_id: channels::WORLD_FRAME.into(),
                child_frame_id: channels::agent_frame(s.agent),
                translation: p.into(),
                rotation: Quaternion::from_zyx_euler(s.state[6], s.state[7], s.state[8]),
            }],
        };
        let schema = self.schemas.tf.clone();
        self.push_json(channels::TF_TOPIC, &schema, BTreeMap::new(), log_ns, ns(s.time_s), &tf, out);
    }

    /// The telemetry of a state.
    fn telemetry(&mut self, s: &AgentState, log_ns: u64, out: &mut Vec<Message>) {
        let p = [s.state[0], s.state[1], s.state[2]];
        let leader_p = self
            .leader
            .filter(|l| *l != s.agent)
            .and_then(|l| self.members.get(&l)?.last.as_ref())
            .map(|l| [l.state[0], l.state[1], l.state[2]]);
        let telemetry = Telemetry::of(s, leader_p.map(|l| distance(&l, &p)));
        let schema = self.schemas.telemetry.clone();
        let metadata = BTreeMap::from([("agent".to_owned(), s.agent.to_string())]);
        let topic = channels::telemetry_topic(s.agent);
        self.push_json(&topic, &schema, metadata, log_ns, ns(s.time_s), &telemetry, out);
    }

    /// An assignment: the agent's leader and geometry, and the mission's reference path.
    pub fn assignment(&mut self, a: &Assignment) {
        if !self.current(a.agent, a.mission) {
            return;
        }
        let member = self.members.entry(a.agent).or_default();
        if member.assigned.is_none_or(|(at, ..)| (a.mission, a.epoch) > at) {
            member.assigned = Some(((a.mission, a.epoch), a.leader, a.geometry));
        }
        if self.reference.as_ref().is_none_or(|(m, _)| *m != a.mission) {
            if let Some(path) = reference_path_of_assignment(a) {
                self.reference = Some((a.mission, path));
                self.ticks.reference_s = 0.0;
            }
        }
    }

    /// An event, readable on [`channels::EVENTS_TOPIC`].
    pub fn event(&mut self, e: &Event, log_ns: u64, out: &mut Vec<Message>) {
        let text = format!("{:?}", e.kind);
        let kind = text.split(|c: char| !c.is_alphanumeric()).next().unwrap_or_default().to_owned();
        let json = EventJson { mission: e.mission, epoch: e.epoch, time_s: micro(e.time_s), kind, text };
        let schema = self.schemas.event.clone();
        self.push_json(channels::EVENTS_TOPIC, &schema, BTreeMap::new(), log_ns, ns(e.time_s), &json, out);
    }

    /// Sets what an assignment would (the offline runner has none): `agent` flies under
    /// `leader`, with `geometry` when it follows.
    pub fn set_member(
        &mut self,
        mission: u64,
        agent: AgentId,
        leader: AgentId,
        geometry: Option<wire::Geometry>,
    ) {
        if !self.current(agent, mission) {
            return;
        }
        self.members.entry(agent).or_default().assigned = Some(((mission, 0), leader, geometry));
    }

    /// Sets the current mission's reference path (the offline runner knows it directly).
    pub fn set_reference(&mut self, mission: u64, path: Vec<[f64; 3]>) {
        self.reference = Some((mission, path));
        self.ticks.reference_s = 0.0;
    }

    /// Whether a message of `agent` about `mission` is to be decoded: the agent is admitted
    /// and the mission is the current one (a newer one becomes current; a late message of an
    /// older mission gets its raw message only).
    fn current(&mut self, agent: AgentId, mission: u64) -> bool {
        if !self.admit(agent) {
            return false;
        }
        if self.mission.is_none_or(|m| mission > m) {
            self.new_mission(mission);
        }
        Some(mission) == self.mission
    }

    /// Whether `agent` is known or there is room for it.
    fn admit(&mut self, agent: AgentId) -> bool {
        admitted(&mut self.refused, &self.members, agent)
    }

    fn new_mission(&mut self, mission: u64) {
        self.mission = Some(mission);
        self.leader = None;
        self.ticks = Ticks::default();
        for member in self.members.values_mut() {
            member.last = None;
            member.drawn = None;
            member.next_decoded_s = 0.0;
            member.next_telemetry_s = 0.0;
        }
        if self.reference.as_ref().is_some_and(|(m, _)| *m != mission) {
            self.reference = None;
        }
    }

    /// The scene topics whose tick `t_s` has reached (vehicles also when `redraw`).
    fn scene(&mut self, t_s: f64, redraw: bool, log_ns: u64, publish_ns: u64, out: &mut Vec<Message>) {
        let stamp = Time::from_ns(log_ns);
        let schema = self.schemas.scene.clone();
        let vehicles = due(t_s, &mut self.ticks.vehicles_s, self.config.vehicles_period_s);
        if redraw || vehicles {
            let entities = self.members.iter_mut().filter_map(|(id, m)| {
                let role = m.last.as_ref()?.role;
                m.drawn = Some(role);
                Some(vehicle_marker(stamp, *id, role))
            });
            let update = SceneUpdate { deletions: [], entities: entities.collect() };
            self.push_json(
                channels::VEHICLES_TOPIC,
                &schema,
                BTreeMap::new(),
                log_ns,
                publish_ns,
                &update,
                out,
            );
        }
        if due(t_s, &mut self.ticks.targets_s, self.config.targets_period_s) {
            let leader = self.leader.and_then(|l| self.members.get(&l)?.last.clone());
            let entities: Vec<SceneEntity> = match leader {
                Some(l) => self
                    .members
                    .iter()
                    .filter_map(|(id, m)| {
                        let (_, of, geometry) = m.assigned?;
                        (of == l.agent && *id != l.agent).then_some(())?;
                        Some(target_marker(stamp, *id, follower_target(&geometry?, &l)))
                    })
                    .collect(),
                None => Vec::new(),
            };
            if !entities.is_empty() {
                let update = SceneUpdate { deletions: [], entities };
                self.push_json(
                    channels::TARGETS_TOPIC,
                    &schema,
                    BTreeMap::new(),
                    log_ns,
                    publish_ns,
                    &update,
                    out,
                );
            }
        }
        if self.reference.is_some() && due(t_s, &mut self.ticks.reference_s, self.config.reference_period_s) {
            if let Some((_, path)) = &self.reference {
                let update = SceneUpdate { deletions: [], entities: vec![reference_line(stamp, path)] };
                self.push_json(
                    channels::REFERENCE_TOPIC,
                    &schema,
                    BTreeMap::new(),
                    log_ns,
                    publish_ns,
                    &update,
                    out,
                );
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn push_json<T: Serialize>(
        &mut self,
        topic: &str,
        schema: &Arc<Schema>,
        metadata: BTreeMap<String, String>,
        log_ns: u64,
        publish_ns: u64,
        value: &T,
        out: &mut Vec<Message>,
    ) {
        // Serialising these plain structs of finite numbers cannot fail; a non-finite float
        // (bounds keep them out of wire states) would be written as `null`.
        // Room for a telemetry message (about 600 bytes) at once: serde_json's own start of
        // 128 bytes grows three times on the way.
        let mut data = Vec::with_capacity(1024);
        if serde_json::to_writer(&mut data, value).is_err() {
            data.clear();
        }
        self.push(topic, schema, channels::JSON, metadata, None, log_ns, publish_ns, data, out);
    }

    /// A message on `topic`; a new channel gets `schema`, `encoding`, `metadata` and, for a
    /// raw one, its key's `route`.
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        topic: &str,
        schema: &Arc<Schema>,
        encoding: &str,
        metadata: BTreeMap<String, String>,
        route: Option<Route>,
        log_ns: u64,
        publish_ns: u64,
        data: Vec<u8>,
        out: &mut Vec<Message>,
    ) {
        // One lookup for a channel that exists (nearly every message).
        if let Some(open) = self.channels.get_mut(topic) {
            append(open, log_ns, publish_ns, data, out);
            return;
        }
        // At most MAX_AGENTS agents with four channels each plus the global ones: far below
        // u16::MAX, so ids never run out.
        let id = self.next_channel_id;
        self.next_channel_id = self.next_channel_id.saturating_add(1);
        let channel = Channel {
            id,
            topic: topic.to_owned(),
            message_encoding: encoding.to_owned(),
            schema: schema.clone(),
            metadata,
        };
        let open = self.channels.entry(topic.to_owned()).or_insert(Open {
            channel: Arc::new(channel),
            next_sequence: 0,
            raw: route,
        });
        append(open, log_ns, publish_ns, data, out);
    }
}

/// Whether `agent` is known or there is room for it (else counted in `refused`). A free
/// function over the fields it reads, so that it runs while a channel is borrowed.
fn admitted(refused: &mut Refused, members: &BTreeMap<AgentId, Member>, agent: AgentId) -> bool {
    let ok = members.contains_key(&agent) || members.len() < wire::bounds::MAX_AGENTS;
    if !ok {
        refused.agents_over_bound += 1;
    }
    ok
}

/// Whether a sample is not recorded: an oversized payload, or an agent beyond the bound
/// (counted in `refused`).
fn refuses(
    refused: &mut Refused,
    members: &BTreeMap<AgentId, Member>,
    payload: &[u8],
    agent: Option<AgentId>,
) -> bool {
    if payload.len() > MAX_PAYLOAD_BYTES {
        refused.oversized += 1;
        return true;
    }
    agent.is_some_and(|agent| !admitted(refused, members, agent))
}

/// The next message on `open`'s channel, appended to `out`.
fn append(open: &mut Open, log_ns: u64, publish_ns: u64, data: Vec<u8>, out: &mut Vec<Message>) {
    let sequence = open.next_sequence;
    open.next_sequence = open.next_sequence.wrapping_add(1);
    out.push(Message {
        channel: open.channel.clone(),
        sequence,
        log_time_ns: log_ns,
        publish_time_ns: publish_ns,
        data,
    });
}

#[cfg(test)]
mod tests;
