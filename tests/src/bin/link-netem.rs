//! `link-netem`: netem's loss, duplication, reordering and delay in user space, for kernels
//! without `sch_netem` (this one). iptables hands a host's packets to NFQUEUE queue `--queue`
//! (`integration_tests::deploy::queue_netem` puts the rule in); this program gives each a
//! verdict as `integration_tests::deploy::impair` decides: dropped, accepted now, or held and
//! accepted later. A duplicate is the same IP packet written again through a raw socket with
//! the mark [`MARK`], which the iptables rule lets pass untouched.
//!
//! ```text
//! link-netem --queue 0 --control /tmp/spec [--hook out|in] [--seed 1]
//! ```
//!
//! The control file holds the spec in tc's netem syntax (`loss 10%`, `delay 20ms 4ms reorder
//! 5%`...); it is read every 10 ms, and each change is answered on stdout with `applied SPEC`
//! or `refused SPEC: WHY`, which is what a test waits for. On the `in` hook (packets a host
//! receives) duplication is refused: a raw socket can only send.

use std::collections::VecDeque;
use std::io::ErrorKind;
use std::net::{Ipv4Addr, SocketAddrV4};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use integration_tests::deploy::impair::{Fate, Impairment, Spec};
use nfq::{Message, Queue, Verdict};
use socket2::{Domain, Protocol, Socket, Type};

/// The packet mark of duplicates, excluded from the queue by the iptables rule.
const MARK: u32 = 0x5157;

/// A raw IPv4 socket that sends whole IP packets (header included), marked [`MARK`].
struct RawSender(Socket);

impl RawSender {
    fn open() -> Result<Self> {
        // IPPROTO_RAW: the packet brings its own header (IP_HDRINCL).
        let socket = Socket::new(Domain::IPV4, Type::RAW, Some(Protocol::from(255)))
            .context("raw socket (needs CAP_NET_RAW)")?;
        socket.set_mark(MARK).context("SO_MARK (needs CAP_NET_ADMIN)")?;
        Ok(Self(socket))
    }

    /// Sends `packet` (an IPv4 packet) again; a packet that is not IPv4 is left alone. A lost
    /// duplicate is only a duplicate less, so the result is not checked.
    fn send(&self, packet: &[u8]) {
        if packet.len() < 20 || packet[0] >> 4 != 4 {
            return;
        }
        let to = Ipv4Addr::new(packet[16], packet[17], packet[18], packet[19]);
        let _ = self.0.send_to(packet, &SocketAddrV4::new(to, 0).into());
    }
}

struct Args {
    queue: u16,
    control: PathBuf,
    ingress: bool,
    seed: u64,
}

fn args() -> Result<Args> {
    let mut it = std::env::args().skip(1);
    let (mut queue, mut control, mut ingress, mut seed) = (None, None, false, 1);
    while let Some(flag) = it.next() {
        let value = it.next().with_context(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--queue" => queue = Some(value.parse().context("--queue 0..65535")?),
            "--control" => control = Some(PathBuf::from(value)),
            "--hook" => {
                ingress = match value.as_str() {
                    "in" => true,
                    "out" => false,
                    _ => bail!("--hook in|out, not {value}"),
                }
            }
            "--seed" => seed = value.parse().context("--seed N")?,
            _ => bail!("unknown flag {flag}"),
        }
    }
    Ok(Args {
        queue: queue.context("--queue N")?,
        control: control.context("--control FILE")?,
        ingress,
        seed,
    })
}

fn accept(queue: &mut Queue, mut msg: Message, twice: bool, raw: &RawSender) -> Result<()> {
    let copy = twice.then(|| msg.get_payload().to_vec());
    msg.set_verdict(Verdict::Accept);
    queue.verdict(msg).context("verdict")?;
    if let Some(packet) = copy {
        raw.send(&packet);
    }
    Ok(())
}

fn main() -> Result<()> {
    let args = args()?;
    let mut queue = Queue::open().context("netfilter queue socket")?;
    queue.bind(args.queue).with_context(|| format!("bind queue {}", args.queue))?;
    queue.set_nonblocking(true);
    let raw = RawSender::open()?;
    let mut impairment = Impairment::new(Spec::default(), args.seed);
    let mut text = String::new();
    let mut held: VecDeque<(u64, Message, bool)> = VecDeque::new();
    let start = Instant::now();
    let now_us = || u64::try_from(start.elapsed().as_micros()).unwrap_or(u64::MAX);
    let mut next_read = Instant::now();
    println!("link-netem queue {} ready", args.queue);
    loop {
        if Instant::now() >= next_read {
            next_read = Instant::now() + Duration::from_millis(10);
            let now = std::fs::read_to_string(&args.control).unwrap_or_default().trim().to_string();
            if now != text {
                match now.parse::<Spec>() {
                    Ok(spec) if args.ingress && spec.duplicate > 0.0 => {
                        println!("refused {now}: duplication of what a host receives is not emulated");
                    }
                    Ok(spec) => {
                        impairment.set(spec);
                        println!("applied {now}");
                    }
                    Err(e) => println!("refused {now}: {e}"),
                }
                text = now;
            }
        }
        let mut idle = true;
        loop {
            match queue.recv() {
                Ok(mut msg) => {
                    idle = false;
                    match impairment.fate(now_us()) {
                        Fate::Drop => {
                            msg.set_verdict(Verdict::Drop);
                            queue.verdict(msg).context("verdict")?;
                        }
                        Fate::Send { at_us, twice } if at_us <= now_us() => {
                            accept(&mut queue, msg, twice, &raw)?
                        }
                        // Reordered packets leave at once; every other one is held in order.
                        Fate::Send { at_us, twice } => held.push_back((at_us, msg, twice)),
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e).context("receiving from the queue"),
            }
        }
        while held.front().is_some_and(|(at, _, _)| *at <= now_us()) {
            if let Some((_, msg, twice)) = held.pop_front() {
                accept(&mut queue, msg, twice, &raw)?;
            }
        }
        if idle {
            // The queue has no descriptor to wait on (nfq keeps it private): a short nap, which
            // adds at most 0.3 ms to a packet's passage.
            std::thread::sleep(Duration::from_micros(300));
        }
    }
}
