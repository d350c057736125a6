//! 100,000 hostile call sequences per FMU, in process (issue 18 item 3; the generator and the
//! oracle are in `tests/hostile_calls/mod.rs`). Seeded and reproducible: the seed is printed, a
//! failure prints the sequence's index and the sequence shortened to the calls that still
//! fail. Environment: `HOSTILE_SEED` (default 18), `HOSTILE_SEQUENCES` (default 100000 per
//! FMU), `HOSTILE_FROM` (first sequence index, default 0), `HOSTILE_MODEL` (run only that
//! model in this process). `tools/hostile` runs longer campaigns with fresh seeds.
//!
//! The test runs each model's campaign in a child process of this test binary: the two run in
//! parallel (they cannot share a process: a freed address one holds as a "stale" handle may
//! become a live instance of the other), and a crash, which no in-process check can report,
//! is reported with the child's signal, its seed and the last 10,000-sequence window passed.

mod hostile_calls;

use dct::fmus::{CONTROLLER, PLANT};
use std::process::Command;
use std::time::Instant;

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(default)
}

fn campaign(model: &str) {
    let (info, other) = if model == CONTROLLER.model_identifier {
        (&CONTROLLER, &PLANT)
    } else {
        (&PLANT, &CONTROLLER)
    };
    let seed = env_u64("HOSTILE_SEED", 18);
    let n = env_u64("HOSTILE_SEQUENCES", 100_000);
    let from = env_u64("HOSTILE_FROM", 0);
    eprintln!(
        "hostile {model}: seed {seed}, sequences {from}..{}",
        from + n
    );
    let t = Instant::now();
    let (calls, st) = hostile_calls::campaign(info, other, seed, from, n);
    eprintln!(
        "hostile {model}: {n} sequences, {calls} calls (OK {}, Warning {}, Discard {}, Error {}, Fatal {}, Pending {}), every property held, {:.1} s",
        st[0], st[1], st[2], st[3], st[4], st[5],
        t.elapsed().as_secs_f64()
    );
    assert!(
        calls >= n && st[0] > 0 && st[3] > 0,
        "the campaign did not exercise the FMU"
    );
}

#[test]
fn hostile_sequences() {
    if let Ok(model) = std::env::var("HOSTILE_MODEL") {
        campaign(&model);
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let children: Vec<_> = [PLANT.model_identifier, CONTROLLER.model_identifier]
        .iter()
        .map(|m| {
            let child = Command::new(&exe)
                .args([
                    "--exact",
                    "hostile_sequences",
                    "--nocapture",
                    "--test-threads=1",
                ])
                .env("HOSTILE_MODEL", m)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            (*m, child)
        })
        .collect();
    let mut failed = Vec::new();
    for (m, child) in children {
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        eprint!("{err}");
        if !out.status.success() {
            failed.push(format!("{m}: {} (a signal is a crash)", out.status));
        }
    }
    assert!(failed.is_empty(), "hostile campaigns failed: {failed:?}");
}
