//! dct-run: the native closed-loop runner of DctPlant.fmu and DctController.fmu.
//!
//! ```text
//! dct-run [--plant FMU] [--controller FMU] --scenario FILE --out LOG.npy
//!         [--step S] [--record NAME,...] [--no-op-steps]
//! dct-run --serve [--plant FMU] [--controller FMU]
//! dct-run --soak [--plant FMU] [--controller FMU] --scenario FILE [--restore-every S]
//!         [--cycle S] [--step S] [--record NAME,...]
//! ```
//!
//! One run: plays FILE (a `scenarios/*.csv` file, or a `.json` scenario of
//! closed_loop.run_closed_loop's dict: duration, brake_torque_max, plant_start,
//! controller_start, [[t, v], ...] series of drv_* and veh_grade, sensor_faults: a list of
//! {name, t, kind: stuck | offset | noise | zero, value, seed} that the master applies to the
//! plant → controller signal of that name from t on), writes the log as `.npy`
//! (runner/src/npy.rs) and prints one JSON line: {"ok", "error", "steps", "loop_s",
//! "per_step_us", "plant_guid", "controller_guid"}. Exit status 0 = ran to the end, 1 = an FMU
//! call failed (the log ends there), 2 = bad arguments or input.
//!
//! `--serve`: extracts both FMUs once, then reads one JSON request a line on stdin
//! ({"scenario": {...}, "out": "LOG.npy", "step"?, "record"?, "no_op_steps"?}) and answers each
//! with the JSON line above, until end of input (the sweep's workers keep one such process).
//! `--restore-every S`: both FMUs continue in fresh instances restored from their serialized
//! states at every multiple of S seconds (also a request's "restore_every").
//!
//! `--soak` (runner/src/soak.rs): plays FILE with both FMUs restored into fresh instances
//! every `--restore-every` seconds (default 60), in lockstep with the same loop uninterrupted,
//! and prints one JSON line per `--cycle` seconds (default: the scenario's whole duration)
//! ({"cycle": {...}}: wall time, RSS, the values that differ from the uninterrupted run, the
//! energy balance, the log messages per instance and category), then {"summary": {...}}.
//! No log is written. Exit status 0 = ran to the end (the figures are the caller's to judge),
//! 1 = an FMU call failed, 2 = bad arguments or input.
//!
//! Defaults: --plant dist/DctPlant.fmu, --controller dist/DctController.fmu, --step 0.001.

use dct_runner::soak::{soak, SoakOptions};
use dct_runner::{
    import, keep_loaded, npy, run_closed_loop, LoadedLibrary, Options, RunError, Scenario,
};
use fmi::fmi2::import::Fmi2Import;
use fmi::traits::FmiImport;
use serde_json::{json, Value};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const USAGE: &str = "usage: dct-run [--plant FMU] [--controller FMU] --scenario FILE --out LOG.npy \
[--step S] [--record NAME,...] [--no-op-steps] [--restore-every S]\n       dct-run --serve [--plant FMU] [--controller FMU]\n       dct-run --soak [--plant FMU] [--controller FMU] --scenario FILE [--restore-every S] \
[--cycle S] [--step S] [--record NAME,...]";

struct Args {
    plant: PathBuf,
    controller: PathBuf,
    scenario: Option<PathBuf>,
    out: Option<PathBuf>,
    opts: Options,
    serve: bool,
    soak: bool,
    cycle: Option<f64>,
}

fn positive(what: &str, s: &str) -> Result<f64, RunError> {
    match s.parse::<f64>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(x),
        _ => Err(RunError(format!("{what}: {s:?} is not a number > 0"))),
    }
}

fn parse_args() -> Result<Args, RunError> {
    let mut a = Args {
        plant: PathBuf::from("dist/DctPlant.fmu"),
        controller: PathBuf::from("dist/DctController.fmu"),
        scenario: None,
        out: None,
        opts: Options::default(),
        serve: false,
        soak: false,
        cycle: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = |what: &str| {
            it.next()
                .ok_or_else(|| RunError(format!("{what} needs a value")))
        };
        match arg.as_str() {
            "--plant" => a.plant = value("--plant")?.into(),
            "--controller" => a.controller = value("--controller")?.into(),
            "--scenario" => a.scenario = Some(value("--scenario")?.into()),
            "--out" => a.out = Some(value("--out")?.into()),
            "--step" => a.opts.step = positive("--step", &value("--step")?)?,
            "--restore-every" => {
                a.opts.restore_every =
                    Some(positive("--restore-every", &value("--restore-every")?)?)
            }
            "--cycle" => a.cycle = Some(positive("--cycle", &value("--cycle")?)?),
            "--soak" => a.soak = true,
            "--record" => {
                a.opts.record = value("--record")?
                    .split(',')
                    .filter(|s| !s.is_empty())
                    .map(str::to_owned)
                    .collect()
            }
            "--no-op-steps" => a.opts.no_op_steps = true,
            "--serve" => a.serve = true,
            "-h" | "--help" => return Err(RunError(String::new())),
            other => return Err(RunError(format!("unknown argument {other:?}"))),
        }
    }
    if a.soak && (a.serve || a.scenario.is_none()) {
        return Err(RunError("--soak needs --scenario (and no --serve)".into()));
    }
    if !a.serve && !a.soak && (a.scenario.is_none() || a.out.is_none()) {
        return Err(RunError("--scenario and --out are required".into()));
    }
    Ok(a)
}

struct Fmus {
    // the libraries are held before the imports drop (field order): see LoadedLibrary
    _loaded: [LoadedLibrary; 2],
    plant: Fmi2Import,
    controller: Fmi2Import,
}

impl Fmus {
    fn load(plant: &Path, controller: &Path) -> Result<Fmus, RunError> {
        let (plant, controller) = (import(plant)?, import(controller)?);
        Ok(Fmus {
            _loaded: [keep_loaded(&plant)?, keep_loaded(&controller)?],
            plant,
            controller,
        })
    }

    /// Runs one scenario and writes its log; the JSON answer (ok = ran to the end).
    fn run(&self, sc: &Scenario, opts: &Options, out: &Path) -> Value {
        let guids = (
            self.plant.model_description().guid.clone(),
            self.controller.model_description().guid.clone(),
        );
        match run_closed_loop(&self.plant, &self.controller, sc, opts) {
            Err(e) => answer(Some(e.0), 0, 0.0, guids),
            Ok(run) => {
                let mut error = run.error;
                if let Err(e) = npy::write(&run.log, out) {
                    error.get_or_insert(format!("{}: {e}", out.display()));
                }
                answer(error, run.steps, run.loop_seconds, guids)
            }
        }
    }
}

fn answer(error: Option<String>, steps: usize, loop_s: f64, guids: (String, String)) -> Value {
    json!({
        "ok": error.is_none(),
        "error": error,
        "steps": steps,
        "loop_s": loop_s,
        "per_step_us": if steps > 0 { 1e6 * loop_s / steps as f64 } else { f64::NAN },
        "plant_guid": guids.0,
        "controller_guid": guids.1,
    })
}

/// One request of --serve: (scenario, options, log path).
fn request(line: &str) -> Result<(Scenario, Options, PathBuf), RunError> {
    let v: Value =
        serde_json::from_str(line).map_err(|e| RunError(format!("request: not JSON: {e}")))?;
    let sc = Scenario::from_json(v.get("scenario").unwrap_or(&Value::Null))?;
    let out = v
        .get("out")
        .and_then(Value::as_str)
        .ok_or_else(|| RunError("request: no \"out\" path".into()))?;
    let mut opts = Options::default();
    if let Some(s) = v.get("step") {
        opts.step = s
            .as_f64()
            .filter(|x| *x > 0.0)
            .ok_or_else(|| RunError(format!("request: step {s} is not a number > 0")))?;
    }
    if let Some(r) = v.get("record").and_then(Value::as_array) {
        opts.record = r
            .iter()
            .map(|x| x.as_str().map(str::to_owned))
            .collect::<Option<_>>()
            .ok_or_else(|| RunError("request: record is not a list of names".into()))?;
    }
    opts.no_op_steps = v
        .get("no_op_steps")
        .and_then(Value::as_bool)
        .unwrap_or(false);
    if let Some(s) = v.get("restore_every").filter(|x| !x.is_null()) {
        opts.restore_every =
            Some(s.as_f64().filter(|x| *x > 0.0).ok_or_else(|| {
                RunError(format!("request: restore_every {s} is not a number > 0"))
            })?);
    }
    Ok((sc, opts, PathBuf::from(out)))
}

fn serve(fmus: &Fmus) -> ExitCode {
    let stdin = std::io::stdin();
    let mut stdout = std::io::stdout();
    for line in stdin.lock().lines() {
        let Ok(line) = line else {
            return ExitCode::from(2);
        };
        if line.trim().is_empty() {
            continue;
        }
        let reply = match request(&line) {
            Ok((sc, opts, out)) => fmus.run(&sc, &opts, &out),
            Err(e) => json!({"ok": false, "error": e.0}),
        };
        if writeln!(stdout, "{reply}")
            .and_then(|_| stdout.flush())
            .is_err()
        {
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}

/// --soak: one JSON line per cycle as it ends, then the summary.
fn run_soak(fmus: &Fmus, sc: &Scenario, args: &Args) -> ExitCode {
    let so = SoakOptions {
        restore_every: args.opts.restore_every.unwrap_or(60.0),
        cycle: args.cycle.unwrap_or(sc.duration),
    };
    let mut stdout = std::io::stdout();
    let mut print = |v: &Value| {
        let _ = writeln!(stdout, "{v}").and_then(|_| stdout.flush());
    };
    match soak(
        &fmus.plant,
        &fmus.controller,
        sc,
        &args.opts,
        &so,
        &mut print,
    ) {
        Err(e) => {
            eprintln!("dct-run: {e}");
            ExitCode::from(2)
        }
        Ok(summary) => {
            print(&summary);
            if summary["summary"]["ok"] == Value::Bool(true) {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            if !e.0.is_empty() {
                eprintln!("dct-run: {e}");
            }
            eprintln!("{USAGE}");
            return ExitCode::from(2);
        }
    };
    let fmus = match Fmus::load(&args.plant, &args.controller) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("dct-run: {e}");
            return ExitCode::from(2);
        }
    };
    if args.serve {
        return serve(&fmus);
    }
    let Some(scenario) = &args.scenario else {
        return ExitCode::from(2);
    };
    let sc = match Scenario::load(scenario) {
        Ok(sc) => sc,
        Err(e) => {
            eprintln!("dct-run: {e}");
            return ExitCode::from(2);
        }
    };
    if args.soak {
        return run_soak(&fmus, &sc, &args);
    }
    let Some(out) = &args.out else {
        return ExitCode::from(2);
    };
    let reply = fmus.run(&sc, &args.opts, out);
    println!("{reply}");
    match reply.get("error") {
        Some(Value::String(e)) => {
            eprintln!("dct-run: {e}");
            ExitCode::from(1)
        }
        _ => ExitCode::SUCCESS,
    }
}
