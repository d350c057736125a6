//! The structural sparsity of the plant's right-hand side: for every derivative the states
//! [`PlantSystem::evaluate_with`] reads to compute it, at the system's parameters, held
//! inputs and latched modes — composed from the components' declarations
//! (`engine::evaluate_deps`, `clutch::evaluate_deps`, …) the way `evaluate_with` composes
//! their equations. Keep the two in step: the solver differences the Jacobian by the column
//! groups of this pattern, and an entry left out makes the Jacobian wrong (the plant's tests
//! check the pattern against dense finite differences along launches, shifts and coasts of
//! both hydraulic levels).

use super::*;
use crate::plant::deps::{all, Deps};

fn st(j: usize) -> Deps {
    Deps::state(j)
}

impl PlantSystem<'_> {
    /// Row `i`: the states `dx_i` reads (see the module documentation).
    #[must_use]
    pub fn structure(&self) -> [Deps; sx::N] {
        let p = self.p;
        let u = self.u;
        let modes = self.modes;
        let mut d = [Deps::NONE; sx::N];

        // ---- engine ----
        let w_e = st(sx::W_E).when(!p.prescribe_speeds);
        let spark = (w_e | st(sx::P_MAN)).when(p.spark_from_mbt);
        let eng = engine::evaluate_deps(
            &p.engine,
            [sx::THROTTLE, sx::P_MAN, sx::FUEL_FILM, sx::T_IG_LAG].map(st),
            w_e,
            spark,
        );
        d[sx::THROTTLE] = eng.d_throttle_angle;
        d[sx::P_MAN] = eng.d_p_man;
        d[sx::FUEL_FILM] = eng.d_m_fuel_film;
        d[sx::T_IG_LAG] = eng.d_t_ig_lag;

        // ---- pump, line pressure, pilot, cooling flow ----
        let t_oil = st(sx::T_OIL);
        let rho = t_oil;
        let (p_line, q_dump, t_pump) = if p.hyd_full {
            let p_l = st(sx::P_L);
            (p_l, st(sx::X_R) | p_l | rho, w_e | p_l)
        } else {
            // the quasi-static solution of (ω_e, p_pil, ρ)
            let line = w_e | st(sx::P_PIL) | rho;
            let pilot =
                line_pressure::pilot_deps([sx::I_N217, sx::P_PIL, sx::DP_PIL].map(st), line);
            d[sx::I_N217] = pilot[0];
            d[sx::P_PIL] = pilot[1];
            d[sx::DP_PIL] = pilot[2];
            (line, line, line)
        };
        let q_cool = st(sx::Q_COOL);
        d[sx::Q_COOL] = q_dump | q_cool;
        let mut q_consumers = Deps::NONE;

        // ---- clutch actuation and clutches ----
        let w_s = sx::W_S.map(|j| st(j).when(!p.prescribe_speeds));
        let mut slip = [Deps::NONE; 2];
        let mut t_kinetic = [Deps::NONE; 2];
        for c in 0..2 {
            let x_p = st(sx::XP[c]);
            let reduced = (!p.hyd_full).then(|| {
                actuator::evaluate_deps(
                    self.level(),
                    modes.actuator[c],
                    x_p,
                    [st(sx::PC[c]), st(sx::VC[c])],
                    p_line,
                    t_oil,
                    w_e | rho,
                )
            });
            let p_c = reduced.map_or(st(sx::PC[c]), |r| r.p_c);
            let cd = clutch::evaluate_deps(
                self.level(),
                [x_p, st(sx::TS[c])],
                p_c,
                w_e,
                w_s[c],
                t_oil,
                q_cool,
            );
            if p.hyd_full {
                let open = u.safety_open[c];
                let (r, q_in) = hydraulics::clutch_valve_deps(
                    [st(sx::I_V[c]), st(sx::X_S[c]), st(sx::V_S[c]), p_c],
                    p_line.when(open),
                    rho,
                    x_p,
                    cd.d_x_p,
                );
                d[sx::XP[c]] = cd.d_x_p;
                d[sx::I_V[c]] = r[0];
                d[sx::X_S[c]] = r[1];
                d[sx::V_S[c]] = r[2];
                d[sx::PC[c]] = r[3];
                if open {
                    q_consumers |= q_in;
                }
            } else if let Some(r) = reduced {
                d[sx::XP[c]] = r.d_x_p.unwrap_or(cd.d_x_p);
                d[sx::PC[c]] = r.d_p_c;
                d[sx::VC[c]] = r.d_v_c;
            }
            slip[c] = cd.slip;
            // the kinetic torque, or the break-away torque inside the band (a test on the slip)
            t_kinetic[c] = cd.torque | cd.slip;
        }

        // ---- rotating bodies ----
        let gb = &p.gearbox;
        let engaged = modes.engaged(&gb.gears);
        let t_mesh_s: [Deps; 2] =
            std::array::from_fn(|s| w_s[s].when(engaged.per_shaft[s].is_some()));
        let (w_d, theta, w_w, v, kappa) = (
            st(sx::W_D),
            st(sx::THETA_HS),
            st(sx::W_W),
            st(sx::V),
            st(sx::KAPPA),
        );
        // spin losses of each body read its speed; aerodynamic and rolling drag the speed v
        let t_hs_compliant = theta | w_d | w_w;
        let mut f = [
            eng.t_e | t_pump,
            w_s[0] | t_mesh_s[0],
            w_s[1] | t_mesh_s[1],
            if p.rigid_vehicle {
                w_d | v
            } else {
                t_hs_compliant | w_d
            },
        ];
        if p.prescribe_speeds {
            f[constraints::E] = Deps::NONE;
            f[constraints::S1] = Deps::NONE;
            f[constraints::S2] = Deps::NONE;
        }
        let body_u = [w_e, w_s[0], w_s[1], w_d];
        let mut t_clutch = [Deps::NONE; 2];
        for c in 0..2 {
            if !modes.clutch[c].stuck {
                t_clutch[c] = t_kinetic[c];
                if !p.prescribe_speeds {
                    f[constraints::E] |= t_kinetic[c];
                    f[constraints::S1 + c] |= t_kinetic[c];
                }
            }
        }
        // ---- synchronizers and forks, first pass ----
        let syn_dw: [Deps; 7] =
            std::array::from_fn(|k| w_s[Gear::ALL[k].layout().input_shaft.index()] | w_d);
        // the valve force commands read the line pressure (the direct ones nothing)
        let f_cmd_raw = p_line;
        let f_act: [Deps; 4] = std::array::from_fn(|k| {
            if p.syn_full {
                st(sx::P_A[k]) | st(sx::P_B[k])
            } else {
                st(sx::F_F[k])
            }
        });
        let mut reaction = [Deps::NONE; 4];
        let mut syn_t = [Deps::NONE; 7];
        let mut p_cone = Deps::NONE;
        for (k, fk) in Fork::ALL.into_iter().enumerate() {
            let fg = gb.gears.fork_gears(fk);
            let dw_of = |side: Option<super::super::gears::GearCone>| {
                side.map_or(Deps::NONE, |c| syn_dw[c.gear.index()])
            };
            // every field of the reaction reads every input (x, v, F_act, Δω±)
            reaction[k] = all([
                st(sx::X_F[k]),
                st(sx::V_F[k]),
                f_act[k],
                dw_of(fg.plus),
                dw_of(fg.minus),
            ]);
            if let Some(g) = fork::cone_gear(&fg, &modes.forks[k]) {
                f[constraints::S1 + g.layout().input_shaft.index()] |= reaction[k];
                f[constraints::D] |= reaction[k];
                syn_t[g.index()] = reaction[k];
                p_cone |= reaction[k] | syn_dw[g.index()];
            }
        }
        let mut lambda_brake = Deps::NONE;
        if p.rigid_vehicle && modes.front_brake != Mode::Stuck {
            f[constraints::D] |= w_d;
            lambda_brake = w_d;
        }
        // ---- lock constraints: the bodies a row joins form a group; the accelerations
        // and reactions of a group read the torques and speeds of all its bodies ----
        let zero = MechanicsBase {
            m: [0.0; NB],
            f: [0.0; NB],
            u: [0.0; NB],
            t_kinetic: [0.0; 2],
            cap: [0.0; 2],
            brake_cap: 0.0,
        };
        let mut rows = RowSet::default();
        let slots = self.clutch_rows(&modes, &zero, &mut rows);
        let mut group = [0usize, 1, 2, 3];
        let mut constrained = [false; NB];
        for row in rows.as_slice() {
            let bodies = || (0..NB).filter(|&b| row.g[b] != 0.0);
            let Some(first) = bodies().next() else {
                continue;
            };
            for b in bodies() {
                constrained[b] = true;
                let (gb_, gf) = (group[b], group[first]);
                for k in &mut group {
                    if *k == gb_ {
                        *k = gf;
                    }
                }
            }
        }
        let group_deps = |b: usize| {
            (0..NB)
                .filter(|&k| group[k] == group[b])
                .fold(Deps::NONE, |a, k| a | f[k] | body_u[k])
        };
        let accel: [Deps; NB] =
            std::array::from_fn(|b| if constrained[b] { group_deps(b) } else { f[b] });
        let lam = |k: Option<usize>| {
            k.and_then(|k| rows.as_slice().get(k))
                .and_then(|row| (0..NB).find(|&b| row.g[b] != 0.0))
                .map_or(Deps::NONE, group_deps)
        };
        for c in 0..2 {
            if modes.clutch[c].stuck {
                t_clutch[c] = lam(slots.slot[c]);
            }
        }
        let lambda_engine = lam(slots.slot[2]);
        if p.rigid_vehicle && modes.front_brake == Mode::Stuck {
            lambda_brake = lam(slots.slot[3]);
        }
        let mut p_dog_residual = Deps::NONE;
        for (k, g) in engaged.per_fork.iter().enumerate() {
            let (Some(g), Some(kr)) = (g, slots.dog[k]) else {
                continue;
            };
            syn_t[g.index()] = lam(Some(kr));
            p_dog_residual |= lam(Some(kr));
        }
        // ---- fork dynamics, with the dog torques ----
        for (k, fk) in Fork::ALL.into_iter().enumerate() {
            let fg = gb.gears.fork_gears(fk);
            let rc = match modes.forks[k].locked_gear(&fg) {
                Some(g) => reaction[k] | syn_t[g.index()],
                None => reaction[k],
            };
            let f_cmd = f_cmd_raw.when(u.safety_open[fk.input_shaft_index()]);
            let [dxf, dvf, dff] = fork::derivatives_deps(st(sx::V_F[k]), f_act[k], f_cmd, rc);
            d[sx::X_F[k]] = dxf;
            d[sx::V_F[k]] = dvf;
            d[sx::F_F[k]] = dff.when(!p.syn_full);
        }
        // ---- gear actuation hydraulics ----
        if p.syn_full {
            let s = hydraulics::SynHydDepsState {
                p_92: st(sx::P_92),
                x_m: st(sx::X_M),
                v_m: st(sx::V_M),
                y: sx::Y.map(st),
                p_a: sx::P_A.map(st),
                p_b: sx::P_B.map(st),
            };
            let supply_open = Fork::ALL.map(|fk| u.safety_open[fk.input_shaft_index()]);
            let sd = hydraulics::syn_deps(
                &p.hyd_routing,
                &s,
                p_line,
                rho,
                supply_open,
                sx::X_F.map(st),
                sx::V_F.map(st),
            );
            let r = sd.rates;
            d[sx::P_92] = r.p_92;
            d[sx::X_M] = r.x_m;
            d[sx::V_M] = r.v_m;
            for k in 0..5 {
                d[sx::Y[k]] = r.y[k];
            }
            for k in 0..4 {
                d[sx::P_A[k]] = r.p_a[k];
                d[sx::P_B[k]] = r.p_b[k];
            }
            q_consumers |= sd.q_line;
        }
        // ---- line node, regulator spool, N217 ----
        if p.hyd_full {
            // the LineState fields, in their order
            const LINE: [usize; 8] = [
                sx::P_L,
                sx::X_R,
                sx::V_R,
                sx::I_N217,
                sx::P_PIL,
                sx::DP_PIL,
                sx::X_217,
                sx::V_217,
            ];
            let ld = hydraulics::line_deps(&p.hyd, LINE.map(st), w_e, rho, q_consumers);
            for (k, j) in LINE.into_iter().enumerate() {
                d[j] = ld.rates[k];
            }
            q_consumers |= ld.q_pilot;
            d[sx::V_PUMP] = ld.pump;
            d[sx::V_DUMP] = ld.q_dump;
            d[sx::V_CONS] = q_consumers;
            d[sx::V_LEAK] = ld.q_leak;
        }
        if !p.prescribe_speeds {
            d[sx::W_E] = accel[constraints::E];
            d[sx::W_S[0]] = accel[constraints::S1];
            d[sx::W_S[1]] = accel[constraints::S2];
        }
        let dw_d_mech = accel[constraints::D];
        let t_e = eng.t_e | lambda_engine;

        // ---- clutch thermal nodes ----
        let mut heat_to_oil = Deps::NONE;
        for c in 0..2 {
            let [ts, tpk, heat] = clutch::thermal_deps(
                st(sx::TS[c]),
                st(sx::TPK[c]),
                t_oil,
                q_cool,
                t_clutch[c],
                slip[c],
            );
            d[sx::TS[c]] = ts;
            d[sx::TPK[c]] = tpk;
            heat_to_oil |= heat;
            d[sx::E_CLUTCH[c]] = t_clutch[c] | slip[c];
        }

        // ---- half-shafts, wheels, body ----
        let (dv, f_x, t_bf, f_br);
        if p.rigid_vehicle {
            d[sx::W_D] = dw_d_mech;
            d[sx::W_W] = dw_d_mech;
            d[sx::V] = dw_d_mech;
            dv = dw_d_mech;
            (f_x, t_bf, f_br) = (Deps::NONE, Deps::NONE, Deps::NONE);
        } else {
            // Magic Formula (F_z(a_x,lag), κ) + the low-speed damper (ω_w, v)
            f_x = st(sx::A_X_LAG) | kappa | w_w | v;
            let wheel_other = t_hs_compliant | f_x;
            t_bf = w_w | wheel_other;
            let body_other = f_x | v;
            f_br = v | body_other;
            dv = body_other | f_br;
            d[sx::W_D] = dw_d_mech;
            d[sx::THETA_HS] = w_d | w_w;
            d[sx::W_W] = wheel_other | t_bf;
            d[sx::V] = dv;
            d[sx::KAPPA] = w_w | v | kappa;
        }
        d[sx::X_V] = v;
        d[sx::A_X_LAG] = dv | st(sx::A_X_LAG);

        // ---- sump temperature and the energy integrals ----
        let p_spin = w_d | all([w_s[0], w_s[1], t_mesh_s[0], t_mesh_s[1]]);
        let p_pump = t_pump | w_e;
        d[sx::T_OIL] = p_spin | p_pump | heat_to_oil | t_oil;
        d[sx::E_FUEL] = eng.mdot_f_cyl;
        d[sx::E_ENG_OUT] = t_e | w_e;
        d[sx::E_PUMP] = p_pump;
        d[sx::E_MESH_SPIN] = p_spin;
        d[sx::E_HS_DAMP] = (w_d | w_w).when(!p.rigid_vehicle);
        d[sx::E_TYRE_SLIP] = (f_x | w_w | v).when(!p.rigid_vehicle);
        d[sx::E_BRAKE] = if p.rigid_vehicle {
            lambda_brake | w_d
        } else {
            t_bf | w_w | f_br | v
        };
        d[sx::E_AERO] = v;
        d[sx::E_ROLL] = v;
        d[sx::E_GRADE] = v;
        d[sx::E_SYNC] = p_dog_residual | p_cone;
        d
    }
}
