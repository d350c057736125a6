//! Initial continuous state and latched modes of the plant (plant-model §8 `init_mode`):
//! standstill idle in neutral, or moving in a gear with the road load carried.

use super::asperity::AsperityTables;
use super::clutch::{self, ClutchLevel};
use super::clutch_actuator_reduced::{self as actuator, ReducedInputs};
use super::line_pressure::{self, LinePressureInputs};
use super::params::PlantParams;
use super::system::{clutch_command, sx, Modes, PlantInputs, PlantSystem};
use super::{engine, fluid, fork, hydraulics, plant_support, vehicle};

/// Steady tyre slip carrying `force` on the driven axle (bisection on the Magic Formula).
fn steady_slip(p: &PlantParams, force: f64, f_z: f64, mu: f64) -> f64 {
    let mf = p.vehicle.magic_formula();
    let r = plant_support::solve_bracketed(
        |k| vehicle::magic_formula_force(&mf, mu, f_z, k) - force,
        -0.1,
        0.1,
        1e-14,
        200,
    );
    if r.converged {
        r.x
    } else {
        0.0
    }
}

/// Initial continuous state and modes for `init_mode` 0 (standstill idle, neutral) and
/// 1 (moving at `init_speed` in `init_gear`, `init_preselect` on the other shaft) of
/// plant-model §8.
pub fn initial_state(
    p: &PlantParams,
    u: &PlantInputs,
    tables: &AsperityTables,
) -> Result<(Vec<f64>, Modes), String> {
    let mut x = vec![0.0; sx::N];
    let mut modes = Modes::INITIAL;
    let gear = if p.init_mode == 1 { p.init_gear } else { None };
    let preselect = if p.init_mode == 1 {
        p.init_preselect
    } else {
        None
    };
    // forks of the engaged gears at full engagement (s4) on their side
    let mut x_fork = [0.0; 4];
    for g in [gear, preselect].into_iter().flatten() {
        let lay = g.layout();
        let k = lay.fork.index();
        x_fork[k] = lay.side.sign() * p.sync.s4;
        modes.forks[k] = fork::ForkMode::from_position(
            &p.sync,
            &p.gearbox.gears.fork_gears(lay.fork),
            x_fork[k],
        );
    }
    let vp = &p.vehicle;
    let gears = &p.gearbox.gears;
    let alpha = plant_support::clamp(u.throttle_cmd, 0.0, p.engine.alpha_max());
    x[sx::THROTTLE] = alpha;
    for k in 0..4 {
        x[sx::X_F[k]] = x_fork[k];
    }
    x[sx::T_OIL] = p.init_t_oil;
    for c in 0..2 {
        x[sx::TS[c]] = p.init_t_oil;
        x[sx::TPK[c]] = p.init_t_oil;
    }

    // vehicle and driveline
    let mut w_e = if p.prescribe_speeds {
        u.tst_w_e
    } else {
        p.init_w_idle
    };
    if p.init_mode == 1 {
        let v0 = p.init_speed;
        let road = vehicle::aero_drag(vp, vp.rho_air, v0, u.wind_speed)
            + vehicle::rolling_resistance(vp, u.grade, v0)
            + vehicle::grade_force(vp, u.grade);
        let f_z = vehicle::axle_loads(vp, u.grade, 0.0).front;
        // in gear the tyre carries the road load; in neutral only the wheel inertia's drag
        let f_x = if gear.is_some() { road } else { 0.0 };
        let kappa = if p.rigid_vehicle {
            0.0
        } else {
            steady_slip(p, f_x, f_z, u.mu_scale)
        };
        let w_w = v0 * (1.0 + kappa) / vp.r_w;
        x[sx::V] = v0;
        x[sx::KAPPA] = kappa;
        x[sx::W_W] = w_w;
        x[sx::W_D] = w_w;
        let t_spin_d = if p.verification {
            0.0
        } else {
            p.driveline.c_d0 * w_w.tanh() + p.driveline.c_d1 * w_w
        };
        if !p.rigid_vehicle {
            x[sx::THETA_HS] = vp.r_w * f_x / p.driveline.k_hs;
            if gear.is_none() {
                x[sx::THETA_HS] = -t_spin_d / p.driveline.k_hs;
            }
        }
        for g in [gear, preselect].into_iter().flatten() {
            x[sx::W_S[g.layout().input_shaft.index()]] = gears.overall_ratio(g) * w_w;
        }
        // the engine turns with the gear's shaft when its clutch is commanded closed
        // (cruise in gear); otherwise it idles against the open clutch (launch from rest)
        if let Some(g) = gear {
            let c = g.layout().input_shaft.index();
            if clutch_command(p, u, c) > p.clutches[c].kiss_pressure() {
                w_e = gears.overall_ratio(g) * w_w;
            }
        }
    }
    x[sx::W_E] = w_e;
    x[sx::P_MAN] = engine::steady_manifold_pressure(&p.engine, alpha, w_e, u.p_amb, u.t_amb);

    // N217 current and pilot at their static equilibria; the pilot is limited by p_L
    let i_n217 = plant_support::clamp(u.i_n217, 0.0, p.line.pilot.i_max);
    x[sx::I_N217] = i_n217;
    let mut p_pil = line_pressure::pilot_pressure_setpoint(&p.line.pilot, i_n217);
    let rho = fluid::density(&p.fluid, p.init_t_oil);
    let mut p_line = 0.0;
    let mut q_dump = 0.0;
    for _ in 0..3 {
        let line = line_pressure::solve_line_pressure(
            &p.line,
            &LinePressureInputs {
                w_e,
                p_pil,
                consumer_flow: 0.0,
                rho,
            },
        );
        p_line = line.p_line;
        q_dump = line.q_dump;
        p_pil = p_pil.min(line.p_line.max(0.0));
    }
    x[sx::P_PIL] = p_pil;
    // N218's cooling flow at its lag's equilibrium (the open packs' drag depends on it)
    x[sx::Q_COOL] = p.valves.cooling_flow_command(u.i_n218).min(q_dump.max(0.0));
    if p.hyd_full {
        // line node and regulator spool at the quasi-static solution (equal to the
        // physical circuit's steady state without consumers)
        let line = line_pressure::solve_line_pressure(
            &p.line,
            &LinePressureInputs {
                w_e,
                p_pil,
                consumer_flow: 0.0,
                rho,
            },
        );
        x[sx::P_L] = line.p_line;
        x[sx::X_R] = line.x_r;
        if p.hyd.n217_physical {
            x[sx::P_PIL] = hydraulics::n217_static_pressure(&p.hyd.n217, i_n217).min(p_line);
        }
    }
    if p.syn_full {
        let v = &u.valves;
        modes.onoff = [v.n88, v.n89, v.n90, v.n91, v.n92];
        for k in 0..5 {
            x[sx::Y[k]] = if modes.onoff[k] { 1.0 } else { 0.0 };
        }
        if v.n92 {
            let sp = &p.hyd.syn;
            x[sx::P_92] = p_line.max(0.0);
            x[sx::X_M] =
                plant_support::clamp((x[sx::P_92] * sp.a_m - sp.f_m0) / sp.k_m, 0.0, sp.x_m_max);
        }
    }

    // clutches: the clutch of the engaged gear at its film equilibrium for the start
    // pressure (stuck if it holds), the other released; pressure states at rest
    for c in 0..2 {
        let cp = &p.clutches[c];
        let p_cmd = clutch_command(p, u, c);
        let p_c0 = p_cmd.min(p_line.max(0.0));
        let engaged = gear.is_some_and(|g| g.layout().input_shaft.index() == c);
        let x_p = if engaged && p_c0 > cp.kiss_pressure() {
            match p.clutch_level {
                ClutchLevel::Film => {
                    clutch::initial_state_at_equilibrium(
                        cp,
                        tables,
                        &p.fluid,
                        p_c0,
                        w_e,
                        p.init_t_oil,
                    )
                    .x_p
                }
                ClutchLevel::Simplified => cp.x_kiss,
            }
        } else {
            0.0
        };
        x[sx::XP[c]] = x_p;
        let ain = ReducedInputs {
            p_cmd,
            p_l: p_line,
            t_oil: p.init_t_oil,
            f_cf: clutch::centrifugal_force(cp, w_e, rho),
        };
        let st = actuator::initial_state(&p.valves.actuator, cp, &p.fluid, x_p, p_c0, &ain);
        x[sx::PC[c]] = st.p_c;
        x[sx::VC[c]] = st.v_c;
        modes.actuator[c] = st.phase;
        if p.hyd_full {
            // valve current at its command, chamber at the fill pressure (or the static
            // pressure once filled), spool at its force balance
            let vp = &p.hyd.valve;
            let i = plant_support::clamp(u.i_clutch[c], 0.0, vp.i_max);
            x[sx::I_V[c]] = i;
            let p_c = if x_p > 0.0 { p_c0 } else { p_c0.min(st.p_c) };
            x[sx::PC[c]] = p_c;
            x[sx::VC[c]] = 0.0;
            x[sx::X_S[c]] = plant_support::clamp(
                (vp.k_f * (i - vp.i_0).max(0.0) - vp.f_s0 - vp.a_fb * p_c) / vp.k_s,
                -vp.x_max,
                vp.x_max,
            );
        }
    }

    modes.running = p.prescribe_speeds || w_e >= p.engine.w_stall;
    // fuel film and lagged torque at their equilibria for the start conditions, and the
    // acceleration lag at the start acceleration (passes settle each other)
    let mut dx = [0.0; sx::N];
    let mut sys = PlantSystem::new(p, u, tables, modes);
    for _ in 0..3 {
        sys.transition(&mut x);
        let e = sys.evaluate(&x, &mut dx);
        x[sx::FUEL_FILM] = p.engine.x_wall * e.eng.mdot_fi * e.eng.tau_f;
        x[sx::T_IG_LAG] = e.eng.t_ig_target;
        x[sx::A_X_LAG] = e.dv;
    }
    sys.transition(&mut x);
    if x.iter().any(|v| !v.is_finite()) {
        return Err("the initial state is not finite for these parameters".into());
    }
    Ok((x, sys.modes))
}
