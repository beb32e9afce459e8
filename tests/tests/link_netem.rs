//! The link impairments of issue 12 measured on a real lab link, as root in network
//! namespaces (skipped with a message otherwise, a failure under CI): numbered UDP datagrams
//! (`udp-probe`) from host `a` to the hub through loss, Gilbert-Elliott loss, duplication,
//! delay with jitter and reordering, and loss on what a host receives. On this kernel (no
//! `sch_netem`) that exercises `link-netem` behind NFQUEUE; where the kernel has netem, the same
//! figures hold for it.

use std::time::Duration;

use integration_tests::deploy::faults::{backend, Direction, Loss, Netem};
use integration_tests::deploy::netns::{self, snapshot, Lab};
use integration_tests::deploy::{binary, strings};

/// 2000 datagrams, one every 0.5 ms.
const COUNT: u64 = 2000;

#[derive(Debug)]
struct Summary {
    received: u64,
    distinct: u64,
    duplicates: u64,
    overtaken: u64,
    lost_runs: u64,
    delay_p50_us: u64,
    delay_min_us: u64,
}

/// Sends [`COUNT`] datagrams from `from` to `to` (a receiver on `to`), returns what arrived.
fn probe(lab: &mut Lab, n: usize, from: &str, to: &str) -> Summary {
    let addr = format!("{}:{}", lab.host(to).addr, 9100 + n);
    let name = format!("recv{n}");
    let lines = lab.spawn(
        &name,
        to,
        &binary("udp-probe"),
        &strings(&["recv", "--bind", &addr, "--for-ms", "2500"]),
        &[],
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while !snapshot(&lines).iter().any(|l| l.starts_with("udp-probe listening")) {
        assert!(std::time::Instant::now() < deadline, "the receiver did not start");
        std::thread::sleep(Duration::from_millis(10));
    }
    let send = ["send", "--to", &addr, "--count", &COUNT.to_string(), "--gap-us", "500"];
    let out = lab.run(from, &binary("udp-probe"), &strings(&send), Duration::from_secs(10));
    assert!(out.status.success(), "send: {}", String::from_utf8_lossy(&out.stderr));
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(line) = snapshot(&lines).iter().find(|l| l.starts_with("received")) {
            eprintln!("probe {n} ({from} -> {to}): {line}");
            let w: Vec<u64> =
                line.split_whitespace().skip(1).step_by(2).map(|x| x.parse().expect("number")).collect();
            return Summary {
                received: w[0],
                distinct: w[1],
                duplicates: w[2],
                overtaken: w[3],
                lost_runs: w[4],
                delay_p50_us: w[5],
                delay_min_us: w[6],
            };
        }
        assert!(std::time::Instant::now() < deadline, "no summary from the receiver");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn within(what: &str, value: f64, expected: f64, tolerance: f64) {
    assert!((value - expected).abs() <= tolerance, "{what}: {value}, expected {expected} +- {tolerance}");
}

#[test]
fn impairments_do_to_packets_what_they_say() {
    if let Some(why) = netns::unavailable() {
        integration_tests::skip(&format!("the link impairment test: {why}"));
        return;
    }
    let backend = match backend() {
        Ok(b) => b,
        Err(why) => return integration_tests::skip(&format!("the link impairment test: {why}")),
    };
    eprintln!("impairments through {backend:?}");
    let _serial = integration_tests::serial();
    let mut lab = Lab::new(&["a"]);
    let n = COUNT as f64;

    let clean = probe(&mut lab, 0, "a", "hub");
    assert_eq!((clean.distinct, clean.duplicates), (COUNT, 0), "{clean:?}");

    // Random loss: 20 % (binomial sd 0.9 %: 4 sd of tolerance).
    lab.impair("a", Direction::FromHost, &Netem::loss(20.0)).expect("loss");
    let lossy = probe(&mut lab, 1, "a", "hub");
    within("delivered under 20 % loss", lossy.distinct as f64 / n, 0.80, 0.036);

    // Bursty loss at the sweeps' level: 10 % in bursts of 5 packets on average.
    let ge = Loss::GilbertElliott {
        p_pct: 100.0 * 0.1 * 0.2 / 0.9,
        r_pct: 20.0,
        bad_loss_pct: 100.0,
        good_loss_pct: 0.0,
    };
    lab.impair("a", Direction::FromHost, &Netem { loss: Some(ge), ..Netem::default() }).expect("gemodel");
    let bursty = probe(&mut lab, 2, "a", "hub");
    let lost = n - bursty.distinct as f64;
    within("lost in bursts", lost / n, 0.10, 0.05);
    let mean_burst = lost / bursty.lost_runs.max(1) as f64;
    assert!((2.5..=10.0).contains(&mean_burst), "mean burst {mean_burst} packets, expected 5: {bursty:?}");

    // Duplication: 25 % of the datagrams arrive twice, none is lost.
    lab.impair("a", Direction::FromHost, &Netem { duplicate_pct: 25.0, ..Netem::default() })
        .expect("duplicate");
    let doubled = probe(&mut lab, 3, "a", "hub");
    assert_eq!(doubled.distinct, COUNT, "{doubled:?}");
    within("duplicated", doubled.duplicates as f64 / n, 0.25, 0.04);

    // Delay with jitter, in order; then a quarter reordered ahead of the delayed ones.
    lab.impair("a", Direction::FromHost, &Netem::delay(30.0, 5.0)).expect("delay");
    let delayed = probe(&mut lab, 4, "a", "hub");
    assert_eq!((delayed.distinct, delayed.overtaken), (COUNT, 0), "{delayed:?}");
    assert!(delayed.delay_min_us >= 24_000, "{delayed:?}");
    within("median delay (ms)", delayed.delay_p50_us as f64 / 1e3, 30.0, 5.0);
    let reordered = Netem { reorder_pct: 25.0, ..Netem::delay(30.0, 0.0) };
    lab.impair("a", Direction::FromHost, &reordered).expect("reorder");
    let shuffled = probe(&mut lab, 5, "a", "hub");
    assert_eq!(shuffled.distinct, COUNT, "{shuffled:?}");
    assert!(shuffled.overtaken as f64 >= 0.6 * n, "most delayed datagrams are overtaken: {shuffled:?}");
    assert!(shuffled.delay_min_us < 5_000, "reordered ones leave at once: {shuffled:?}");

    // What a host receives: 20 % loss on the hub -> a direction.
    lab.clear("a");
    lab.impair("a", Direction::ToHost, &Netem::loss(20.0)).expect("loss towards the host");
    let inbound = probe(&mut lab, 6, "hub", "a");
    within("delivered to the host under 20 % loss", inbound.distinct as f64 / n, 0.80, 0.036);

    lab.clear("a");
    let again = probe(&mut lab, 7, "a", "hub");
    assert_eq!(again.distinct, COUNT, "cleared: {again:?}");
    let _ = again.received;
}
