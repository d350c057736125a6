//! The soak (issue 18 item 4): a long closed loop whose FMUs continue in fresh instances
//! restored from their serialized states every `restore_every` seconds, stepped in lockstep
//! with the same loop uninterrupted (the reference), in one process.
//!
//! At every communication point every output of both FMUs of the soaked loop is compared bit
//! for bit with the reference's (`f64::to_bits`; the largest |Δ| and the first difference are
//! reported). At every restore the fresh instance's state, serialized again right after
//! fmi2SetFMUstate, must equal the bytes it was restored from (the round trip of the
//! serialization); the reference's instances are never touched by a state call. Per cycle
//! (the drive's length, `cycle`) it reports the wall time, the process's RSS (both loops'
//! instances live in it) and its heap in live allocations, the serialized states' sizes, the
//! plant's energy balance (below) and the FMU log messages of the cycle, counted per instance
//! and category and per message text with its numbers masked. Cycles are reported as they
//! end and not kept, so the soak's own memory does not grow with the run.
//!
//! The energy balance is the plant's own bookkeeping (plant-model §10 check #22, as
//! tests_py/test_plant_dct.py checks it): the engine's brake work less the oil pump's work,
//! `E_eng_out − E_pump`, equals the change of the mechanical energy stored in the bodies,
//! `E_mech_stored − E_mech_stored(0)`, plus every loss integral ([`LOSSES`]). The residual
//! `supplied − ΔE_stored − losses` is evaluated at every communication point of the soaked
//! loop.

use crate::{err, import_names, Loop, LoopNames, Options, RunError, Scenario};
use fmi::fmi2::import::Fmi2Import;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::Instant;

/// The loss integrals of the plant's energy balance (tests_py/test_plant_dct.py LOSSES).
pub const LOSSES: &[&str] = &[
    "E_clutch1",
    "E_clutch2",
    "E_sync",
    "E_mesh_spin",
    "E_hs_damp",
    "E_tyre_slip",
    "E_brake",
    "E_aero",
    "E_roll",
    "E_grade",
];

/// The soak's settings: the restore period and the reporting period [s].
#[derive(Clone, Debug)]
pub struct SoakOptions {
    pub restore_every: f64,
    pub cycle: f64,
}

// ------------------------------------------------------------------------ log message counts

/// Counts the FMUs' log messages. The `fmi` crate's logger callback hands each FMU message
/// to the `log` crate with the instance name as the target, the FMI status as the level and
/// `module_path` "logger" (it drops the category; the FMUs log every status message under the
/// category of its status, fmi2-conformance LOG-04, and their OK messages under logEvents,
/// logFmiCalls being off here), so a message's category is read back from its level.
pub struct LogCounter {
    counts: Mutex<Counts>,
}

/// (instance, category, message template) -> messages.
pub type Counts = BTreeMap<(String, &'static str, String), u64>;

pub static LOG_COUNTER: LogCounter = LogCounter {
    counts: Mutex::new(BTreeMap::new()),
};

fn category(level: log::Level) -> &'static str {
    match level {
        log::Level::Error => "logStatusError/Fatal",
        log::Level::Warn => "logStatusWarning",
        log::Level::Info => "logEvents",
        log::Level::Debug => "logDebug",
        log::Level::Trace => "logStatusDiscard",
    }
}

/// A message (its first 160 characters) with its numbers masked: each number (a run of
/// digits, `.`, and an exponent, not part of a name such as "fmi2DoStep" or "K1") is `#`, so
/// "t = 12.5" and "t = 6.1e1" count as one message.
pub fn template(msg: &str) -> String {
    let mut out = String::with_capacity(msg.len().min(160));
    let mut prev: Option<char> = None;
    let mut in_number = false;
    for c in msg.chars().take(160) {
        let starts = c.is_ascii_digit() && !prev.is_some_and(|p| p.is_alphanumeric() || p == '_');
        let continues = in_number
            && (c.is_ascii_digit()
                || c == '.'
                || c == 'e'
                || ((c == '-' || c == '+') && prev == Some('e')));
        if starts && !continues {
            out.push('#');
            in_number = true;
        } else if !continues {
            in_number = false;
            out.push(c);
        }
        prev = Some(c);
    }
    out
}

impl log::Log for LogCounter {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }

    fn log(&self, record: &log::Record) {
        // the fmi crate's own trace lines name their module; the FMUs' messages "logger"
        if record.module_path() != Some("logger") {
            return;
        }
        let key = (
            record.target().to_owned(),
            category(record.level()),
            template(&record.args().to_string()),
        );
        if let Ok(mut m) = self.counts.lock() {
            *m.entry(key).or_insert(0) += 1;
        }
    }

    fn flush(&self) {}
}

impl LogCounter {
    /// Installs the counter as the process's logger (once; later calls do nothing).
    pub fn install() {
        if log::set_logger(&LOG_COUNTER).is_ok() {
            log::set_max_level(log::LevelFilter::Trace);
        }
    }

    /// The counts so far: (instance, category, message template) -> messages.
    pub fn snapshot(&self) -> Counts {
        self.counts.lock().map(|m| m.clone()).unwrap_or_default()
    }
}

// ------------------------------------------------------------------------ RSS

/// The process's resident set size [kB] (VmRSS of /proc/self/status; 0 where there is none).
pub fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        })
        .unwrap_or(0)
}

/// The bytes the C heap (glibc malloc, which Rust's allocator and both FMUs use) holds in live
/// allocations [kB]: unlike the RSS, it does not count freed memory malloc keeps or pages
/// first touched, so it tells a leak from the allocator settling. 0 where there is no glibc.
pub fn heap_kb() -> u64 {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallinfo2 takes no arguments and returns a struct by value
        let m = unsafe { libc::mallinfo2() };
        ((m.uordblks + m.hblkhd) / 1024) as u64
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        0
    }
}

// ------------------------------------------------------------------------ the soak

/// The plant's energy balance at one communication point: (supplied, residual) [J].
struct Energy {
    supplied: usize,
    pump: usize,
    stored: usize,
    losses: Vec<usize>,
    stored0: f64,
}

impl Energy {
    fn new(lp: &Loop) -> Result<Energy, RunError> {
        let at = |n: &str| {
            lp.plant_index(n)
                .ok_or_else(|| RunError(format!("soak: the plant has no output {n:?}")))
        };
        let stored = at("E_mech_stored")?;
        Ok(Energy {
            supplied: at("E_eng_out")?,
            pump: at("E_pump")?,
            losses: LOSSES.iter().map(|n| at(n)).collect::<Result<_, _>>()?,
            stored0: lp.pv[stored],
            stored,
        })
    }

    fn balance(&self, pv: &[f64]) -> (f64, f64) {
        let supplied = pv[self.supplied] - pv[self.pump];
        let losses: f64 = self.losses.iter().map(|k| pv[*k]).sum();
        (
            supplied,
            supplied - (pv[self.stored] - self.stored0) - losses,
        )
    }
}

/// Bit-for-bit comparison of the soaked loop's values with the reference's.
#[derive(Default)]
struct Diff {
    n_values: u64,
    max_abs: f64,
    first: Option<(f64, String)>,
}

impl Diff {
    fn compare(&mut self, t: f64, names: &[String], a: &[f64], b: &[f64]) {
        for (k, (x, y)) in a.iter().zip(b).enumerate() {
            if x.to_bits() != y.to_bits() {
                self.n_values += 1;
                let d = (x - y).abs();
                self.max_abs = self.max_abs.max(if d.is_nan() { f64::INFINITY } else { d });
                if self.first.is_none() {
                    self.first = Some((t, names[k].clone()));
                }
            }
        }
    }
}

/// What one cycle saw, reported when it ends.
struct Cycle {
    diff: Diff,
    restores: u64,
    roundtrip_bad: u64,
    /// the serialized states' sizes (plant, controller) at the cycle's last restore
    state_bytes: [usize; 2],
    residual_max_abs: f64,
    /// (supplied, residual) at the cycle's start
    start: (f64, f64),
    wall: Instant,
}

impl Cycle {
    fn new(start: (f64, f64)) -> Cycle {
        Cycle {
            diff: Diff::default(),
            restores: 0,
            roundtrip_bad: 0,
            state_bytes: [0, 0],
            residual_max_abs: 0.0,
            start,
            wall: Instant::now(),
        }
    }

    /// The cycle's JSON: `end` is (supplied, residual) at its end `t_end`.
    fn report(
        &self,
        index: usize,
        t_end: f64,
        full: bool,
        end: (f64, f64),
        logs: &Counts,
        logs_before: &Counts,
    ) -> Value {
        let d = &self.diff;
        json!({
            "cycle": index,
            "t_end": t_end,
            "full": full,
            "wall_s": self.wall.elapsed().as_secs_f64(),
            "rss_kb": rss_kb(),
            "heap_kb": heap_kb(),
            "restores": self.restores,
            "roundtrip_mismatches": self.roundtrip_bad,
            "state_bytes": self.state_bytes,
            "n_diff_values": d.n_values,
            "max_abs_diff": d.max_abs,
            "first_diff": d.first.as_ref().map(|(t, n)| json!({"t": t, "name": n})),
            "supplied_J": end.0,
            "residual_J": end.1,
            "residual_max_abs_J": self.residual_max_abs,
            "cycle_supplied_J": end.0 - self.start.0,
            "cycle_residual_J": end.1 - self.start.1,
            "logs": counts_json(logs, logs_before),
        })
    }
}

/// Messages since `before` per "instance/category".
fn counts_json(now: &Counts, before: &Counts) -> Value {
    let mut per: BTreeMap<String, u64> = BTreeMap::new();
    for (k, n) in now {
        let d = n - before.get(k).copied().unwrap_or(0);
        *per.entry(format!("{}/{}", k.0, k.1)).or_insert(0) += d;
    }
    json!(per)
}

/// Runs the soak of `sc` with `opts` (the communication step, extra recorded outputs; its
/// `restore_every` is ignored: `so.restore_every` is the soak's). Calls `report` with one
/// JSON object per cycle ({"cycle": {...}}) as it ends and returns the summary ({"summary":
/// {...}}, "cycles" the number of cycles reported). An
/// FMU call that fails ends the soak with the summary so far and its "error".
pub fn soak(
    plant_imp: &Fmi2Import,
    ctl_imp: &Fmi2Import,
    sc: &Scenario,
    opts: &Options,
    so: &SoakOptions,
    mut report: impl FnMut(&Value),
) -> Result<Value, RunError> {
    if !(so.cycle > 0.0 && so.cycle.is_finite()) {
        return err(format!("soak: cycle {} is not > 0", so.cycle));
    }
    LogCounter::install();
    let mut opts = Options {
        restore_every: Some(so.restore_every),
        ..opts.clone()
    };
    // every output of both FMUs: the plant's are recorded, the controller's are all logged
    for n in import_names(plant_imp, fmi::schema::fmi2::Causality::Output) {
        if !opts.record.contains(&n) {
            opts.record.push(n);
        }
    }
    let started = Instant::now();
    // messages of the instantiation and initialization count in the first cycle
    let logs0 = LOG_COUNTER.snapshot();
    let soaked = LoopNames {
        plant: "plant",
        controller: "controller",
        logging: true,
    };
    let reference = LoopNames {
        plant: "plant-ref",
        controller: "controller-ref",
        logging: true,
    };
    let mut lp = Loop::new(plant_imp, ctl_imp, sc, &opts, soaked)?;
    let mut rf = Loop::new(plant_imp, ctl_imp, sc, &opts, reference)?;
    let energy = Energy::new(&lp)?;
    let n_steps = lp.n_steps();
    let restore = lp.restore_period().unwrap_or(usize::MAX);
    let per_cycle = ((so.cycle / opts.step).round() as usize).max(1);

    // cycles are reported, not kept: the soak's own memory must not grow with the run
    let mut n_cycles = 0;
    let mut error = None;
    let mut acc = Cycle::new(energy.balance(&lp.pv));
    let mut logs_before = logs0.clone();
    let mut total = (Diff::default(), 0u64, 0u64, 0.0f64);
    let mut t_end = 0.0;
    let mut last = energy.balance(&lp.pv);
    let rss_start = rss_kb();
    for k in 1..=n_steps {
        let mut step_once = || -> Result<(), RunError> {
            if (k - 1) % restore == 0 && k > 1 {
                let (p, c) = lp.reincarnate(plant_imp, ctl_imp)?;
                acc.restores += 1;
                acc.state_bytes = [p.len(), c.len()];
                // the round trip: the fresh instance serializes to the bytes it came from
                let (p2, c2) = lp.serialize()?;
                if p2 != p || c2 != c {
                    acc.roundtrip_bad += 1;
                }
            }
            rf.step(k)?;
            lp.step(k)
        };
        let failed = step_once().err();
        if let Some(e) = failed {
            error = Some(format!("t = {:.3}: {e}", lp.time(k - 1)));
        } else {
            t_end = lp.time(k);
            let (p_names, c_names) = lp.value_names();
            acc.diff.compare(t_end, p_names, &lp.pv, &rf.pv);
            acc.diff.compare(t_end, c_names, &lp.cv, &rf.cv);
            last = energy.balance(&lp.pv);
            acc.residual_max_abs = acc.residual_max_abs.max(last.1.abs());
        }
        let full = k % per_cycle == 0;
        if full || k == n_steps || error.is_some() {
            let now = LOG_COUNTER.snapshot();
            n_cycles += 1;
            let c = acc.report(n_cycles, t_end, full, last, &now, &logs_before);
            report(&json!({ "cycle": c }));
            let d = &acc.diff;
            total.0.n_values += d.n_values;
            total.0.max_abs = total.0.max_abs.max(d.max_abs);
            if total.0.first.is_none() {
                total.0.first.clone_from(&d.first);
            }
            total.1 += acc.restores;
            total.2 += acc.roundtrip_bad;
            total.3 = total.3.max(acc.residual_max_abs);
            logs_before = now;
            acc = Cycle::new(last);
        }
        if error.is_some() {
            break;
        }
    }
    let (supplied_end, residual_end) = last;
    let rel = |x: f64| {
        if supplied_end > 0.0 {
            x / supplied_end
        } else {
            f64::NAN
        }
    };
    if error.is_none() {
        lp.terminate();
        rf.terminate();
    }
    // the messages of the whole soak per instance, category and text
    let logs = LOG_COUNTER.snapshot();
    let mut messages: Vec<Value> = logs
        .iter()
        .map(|(k, n)| (k, n - logs0.get(k).copied().unwrap_or(0)))
        .filter(|(_, n)| *n > 0)
        .map(|((who, cat, text), n)| json!({"instance": who, "category": cat, "text": text, "count": n}))
        .collect();
    messages.sort_by_key(|m| std::cmp::Reverse(m["count"].as_u64().unwrap_or(0)));
    Ok(json!({"summary": {
        "ok": error.is_none(),
        "error": error,
        "steps": n_steps,
        "t_end": t_end,
        "wall_s": started.elapsed().as_secs_f64(),
        "restores": total.1,
        "roundtrip_mismatches": total.2,
        "n_diff_values": total.0.n_values,
        "max_abs_diff": total.0.max_abs,
        "first_diff": total.0.first.as_ref().map(|(t, n)| json!({"t": t, "name": n})),
        "compared_per_step": lp.pv.len() + lp.cv.len(),
        "rss_start_kb": rss_start,
        "supplied_J": supplied_end,
        "residual_end_rel": rel(residual_end),
        "residual_max_rel": rel(total.3),
        "residual_max_abs_J": total.3,
        "messages": messages,
        "cycles": n_cycles,
    }}))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn templates_mask_numbers_not_names() {
        assert_eq!(
            template("fmi2DoStep: t = 61.25: K1 held at 1e-5 N.m, -3.5e+2"),
            "fmi2DoStep: t = #: K1 held at # N.m, -#"
        );
        assert_eq!(template("t = 12.5"), template("t = 6.1e1"));
    }
}
