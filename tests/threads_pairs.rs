//! THR-01 / MI-01 in the closed loop (issue 18 item 5): 8 plant-controller pairs, each with
//! its own drive (launch at 15 ... 50 % pedal), stepped on 8 threads at once through the `fmi`
//! crate's importer (one import of each packed FMU, shared by the threads), give trajectories
//! bit-identical to the same 8 pairs run one after another, and the 8 trajectories differ
//! from each other (each instance kept its own inputs). `THREAD_PAIRS_SECONDS` sets the
//! simulated time: 10 s in CI (launch and upshifts; about 12 s of CPU for the 16 runs),
//! `THREAD_PAIRS_SECONDS=60 cargo test --release --test threads_pairs` for the full minute.

mod fmi_host;

use fmi_host::{Log, Scenario};

fn scenario(k: usize, duration: f64) -> Scenario {
    let pedal = 0.15 + 0.05 * k as f64;
    let mut sc = fmi_host::drive_cycle_10s();
    sc.duration = duration;
    sc.series = vec![
        ("drv_selector".into(), vec![(0.0, 1.0)]),
        ("drv_brake".into(), vec![(0.0, 1.0), (0.9, 1.0), (1.0, 0.0)]),
        (
            "drv_pedal".into(),
            vec![
                (0.0, 0.0),
                (1.0, 0.0),
                (1.001, pedal),
                (40.0, pedal),
                (40.001, 0.0),
            ],
        ),
    ];
    sc
}

fn bits(log: &Log) -> Vec<u64> {
    log.rows.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn eight_pairs_on_eight_threads_equal_the_sequential_runs() {
    let duration: f64 = std::env::var("THREAD_PAIRS_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let plant = fmi_host::import("DctPlant");
    let ctl = fmi_host::import("DctController");
    let t0 = std::time::Instant::now();
    let sequential: Vec<Vec<u64>> = (0..8)
        .map(|k| {
            bits(&fmi_host::run_closed_loop(
                &plant,
                &ctl,
                &scenario(k, duration),
                1e-3,
            ))
        })
        .collect();
    let t1 = std::time::Instant::now();
    let threaded: Vec<Vec<u64>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..8)
            .map(|k| {
                let (p, c) = (&plant, &ctl);
                s.spawn(move || {
                    bits(&fmi_host::run_closed_loop(
                        p,
                        c,
                        &scenario(k, duration),
                        1e-3,
                    ))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    eprintln!(
        "8 pairs x {duration} s: sequential {:.1} s, 8 threads {:.1} s",
        (t1 - t0).as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    for k in 0..8 {
        assert_eq!(sequential[k].len(), threaded[k].len(), "pair {k}: length");
        let first = sequential[k]
            .iter()
            .zip(&threaded[k])
            .position(|(a, b)| a != b);
        assert!(
            first.is_none(),
            "pair {k}: threaded run differs at value {first:?}"
        );
        for j in 0..k {
            assert_ne!(
                sequential[j], sequential[k],
                "pairs {j} and {k} ran the same trajectory"
            );
        }
    }
}
