//! Synchronizers and dog clutches — spec §4.4 (slip, cone torque, index torque, blocking,
//! phase machine P0–P4 and disengagement, parameters), with the fork reactions of §6.3.
//!
//! Symbols and units (SI):
//! * slip of gear j at its idler `Δω_j = ω_s(j)/i_j − i_f,o(j)·ω_d` [rad/s];
//! * cone torque `T_cone = n_c·μ_c·F_ax·R_c/sin α_c` [N·m], synchronizer torque on the idler
//!   `T_syn = T_cone·tanh(Δω/Δω_ε)` (positive = drives the output forward; it acts as
//!   `−T_syn/i_j` on the input shaft and `+i_f·T_syn` on the carrier, see [`syn_loads`]);
//! * index (chamfer) torque `T_idx = F_ax·R_ch·(1 − μ_ch·tan φ_ch)/(μ_ch + tan φ_ch)`;
//! * blocking holds while `T_cone ≥ T_idx` and `|Δω| > Δω_ok`. Both torques are linear in
//!   F_ax, so `T_cone ≥ T_idx` is a property of the gear ([`chamfer_blocks`], ratio
//!   [`blocking_ratio`] ≈ 1.75·n_c with the defaults), not of the instantaneous force;
//! * dog-flank friction force `F_dog = μ_dog·|T_syn,j|/R_dog` [N] with T_syn,j the dog torque
//!   (the constraint torque of the engaged gear, supplied by the integrator).
//!
//! **Phase machine per fork side** (pure functions; the fork-level composition with both
//! sides and the end stops is in `fork.rs`). Side coordinates: travel toward the gear
//! `s = σ·x_f`, `v = σ·ẋ_f`, net force toward the gear `f = σ·F_free` (σ = +1 for the `+`
//! gear, −1 for the `−` gear; F_free = every fork force except the synchronizer and stop
//! reactions). Thresholds `s1 < s2 < s3 < s4 − ε_s`.
//!
//! | [`Phase`] | spec | region / fork | torque on the gear |
//! |---|---|---|---|
//! | `Neutral` | P0 | free, s < s1 | 0 |
//! | `Synchronising` | P1 | **held** at s1 while f > 0; F_ax = f | T_syn (cone) |
//! | `Indexing` | P2 | s1 ≤ s < s2, resistance F_idx·tanh(max(v,0)/v_ε) | 0 |
//! | `FreeFlight` | P2 | s2 ≤ s < s3, free | 0 |
//! | `DogContact` | P3 | s3 ≤ s < s4 − ε_s, dogs sliding in (|Δω| ≤ Δω_dog at s3) | 0 |
//! | `DogClash` | P3 | **held** at s3 while f > 0 (|Δω| > Δω_dog at s3): dog clash | T_clash (dog chamfers) |
//! | `Engaged` | P4 | dog locked from s4 − ε_s down to s3; flank friction F_dog | dog constraint |
//! | `EngagedStuck` | P4 | **held** by flank stiction (|f| ≤ F_dog) | dog constraint |
//!
//! Transitions ([`side_step`], one at a time; `fork.rs` cascades them to a fixed point).
//! "Arrives at b" means `s ≥ b` and moving in (`v > 0`, or `v = 0` and `f > 0`); "leaves
//! below b" means `s < b`, or `s ≤ b` and moving out (`v < 0`, or `v = 0` and `f < 0`).
//! * P0 arrives at s1: |Δω| ≤ Δω_ok → P2 `Indexing` (passes P1 in zero time, no impact);
//!   else chamfer cannot block (T_idx > T_cone) → `Indexing` with *clash*; else f > 0 →
//!   P1, reset s = s1, v = 0 (plastic impact on the ring); else (coasting, f ≤ 0) stays P0,
//!   reset s = s1, v = 0.
//! * P1: f ≤ 0 → P0 (ring released, fork free at s1); |Δω| ≤ Δω_ok → `Indexing`.
//! * `Indexing`: leaves below s1 → P0; arrives at s2 → `FreeFlight`.
//! * `FreeFlight`: leaves below s2 → `Indexing`; arrives at s3: |Δω| ≤ Δω_dog →
//!   `DogContact`; else f > 0 → `DogClash`, reset s = s3, v = 0; else reset s = s3, v = 0.
//! * `DogContact`: leaves below s3 → `FreeFlight`; arrives at s4 − ε_s → `Engaged`
//!   (**dog lock**: the integrator adds the constraint and applies the impulsive projection).
//! * `DogClash`: f ≤ 0 → `FreeFlight`; |Δω| ≤ Δω_dog → `DogContact`.
//! * `Engaged`: leaves below s3 → `FreeFlight` (**dog unlock**, lock removed, g_s → N);
//!   |v| < v_stick and |f| ≤ F_dog − f_stick → `EngagedStuck`, reset v = 0.
//! * `EngagedStuck`: |f| > F_dog → `Engaged`.
//!
//! Switching functions ([`side_switching`], 3 per side; unused slots are 1.0): every phase
//! change is preceded by a sign change of one of them, so the integrator locates it as a
//! zero crossing and then calls the transition function.
//!
//! Assumptions added to the spec:
//! * The index resistance F_idx acts only while moving toward the gear in s1 ≤ s < s2,
//!   smoothed like the fork's Coulomb friction: `F_idx·tanh(max(v, 0)/v_ε)` (free when the
//!   fork moves out, e.g. after a disengagement, which passes P2 → P0).
//! * Disengagement keeps the dog locked (phase P4) from s4 − ε_s down to s3 (hysteresis
//!   with the engagement at s4 − ε_s); below s3 the fork is in `FreeFlight` (P2, cone not
//!   applied) and returns to P0 below s1. Re-approaching from P2 meets the dog check at s3.
//! * Dog-flank friction is Karnopp-like (stiction band `v_stick`, hard sign while sliding):
//!   a loaded dog is not pulled out by a force below F_dog (no creep), as the spec's
//!   "resisted by F_dog" requires. It also acts when pushing further in (flanks slide).
//!   The stick and release thresholds differ by a small numerical band `f_stick` (re-stick
//!   at |f| ≤ F_dog − f_stick, release at |f| > F_dog), and the transition decides both at
//!   the middle of the band (|f| against F_dog − f_stick/2, |v| against 2·v_stick), so that
//!   the decision at a located crossing cannot fall on the wrong side by the locator's
//!   tolerance. Without the band an engaged fork resting at |f| ≈ F_dog (a preselected,
//!   nearly unloaded dog whose torque drifts through μ_dog·|T_dog|/R_dog = |f|) fired the
//!   stick event without sticking, thousands of times per step.
//! * A clash (T_idx > T_cone) lets the sleeve pass the ring without synchronising; the
//!   dog check at s3 then decides. With the default parameters it never occurs.
//! * All forces/torques are saturated to ±f64::MAX so that finite inputs give finite results.

use super::gears::{ConeGeometry, Gear, GearTable, InputShaft};
use super::plant_support::{
    clamp, is_positive, require_in_range, require_non_negative, require_positive, saturate,
    smooth_sign, ParamError,
};
use std::f64::consts::FRAC_PI_2;

/// Synchronizer and dog parameters; `Default` = spec §4.4 ([E]) plus two numerical
/// parameters of this implementation (`v_eps`, `v_stick`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyncParams {
    /// Cone half-angle α_c [rad].
    pub alpha_c: f64,
    /// Cone friction coefficient μ_c [-].
    pub mu_c: f64,
    /// Chamfer pitch radius as a multiple of the cone radius, R_ch = r_ch_factor·R_c (spec:
    /// R_ch = R_c) [-].
    pub r_ch_factor: f64,
    /// Chamfer half-angle from the shaft axis φ_ch [rad].
    pub phi_ch: f64,
    /// Chamfer friction coefficient μ_ch [-].
    pub mu_ch: f64,
    /// Sync-complete slip Δω_ok [rad/s].
    pub dw_ok: f64,
    /// Dog-pass slip Δω_dog [rad/s].
    pub dw_dog: f64,
    /// Cone-torque smoothing slip Δω_ε [rad/s] (≤ 0: hard sign).
    pub dw_eps: f64,
    /// Blocking position s1 [m].
    pub s1: f64,
    /// Ring-indexed position s2 [m].
    pub s2: f64,
    /// Dog-contact position s3 [m].
    pub s3: f64,
    /// Fully engaged travel s4 [m] (also the detent well, §6.3).
    pub s4: f64,
    /// Resistance while indexing F_idx [N].
    pub f_idx: f64,
    /// Dog pitch radius R_dog [m].
    pub r_dog: f64,
    /// Dog flank friction μ_dog [-].
    pub mu_dog: f64,
    /// Engagement tolerance ε_s [m] (P4 entered at s4 − ε_s).
    pub eps_s: f64,
    /// Smoothing speed of the index resistance [m/s] (= the fork's v_ε of §6.3).
    pub v_eps: f64,
    /// Stiction band of the dog-flank friction [m/s] (numerical, not in the spec).
    pub v_stick: f64,
    /// Force band between re-stick and release of the dog-flank friction [N] (numerical,
    /// not in the spec; module doc).
    pub f_stick: f64,
}

impl Default for SyncParams {
    fn default() -> Self {
        Self {
            alpha_c: 6.5_f64.to_radians(),
            mu_c: 0.10,
            r_ch_factor: 1.0,
            phi_ch: 57.5_f64.to_radians(),
            mu_ch: 0.10,
            dw_ok: 0.5,
            dw_dog: 3.0,
            dw_eps: 0.05,
            s1: 3.0e-3,
            s2: 4.5e-3,
            s3: 6.0e-3,
            s4: 8.0e-3,
            f_idx: 40.0,
            r_dog: 0.045,
            mu_dog: 0.10,
            eps_s: 0.2e-3,
            v_eps: 1.0e-3,
            v_stick: 1.0e-4,
            f_stick: 0.02,
        }
    }
}

impl SyncParams {
    /// Parameter checks: angles in (0, π/2), coefficients ≥ 0, speeds and radii > 0,
    /// `0 < s1 < s2 < s3 < s4 − ε_s`, `ε_s ≥ 0`.
    pub fn validate(&self) -> Result<(), ParamError> {
        let open_angle = "must be in (0, π/2)";
        require_in_range("alpha_c", self.alpha_c, 1e-6, FRAC_PI_2 - 1e-6, open_angle)?;
        require_non_negative("mu_c", self.mu_c)?;
        require_positive("r_ch_factor", self.r_ch_factor)?;
        require_in_range("phi_ch", self.phi_ch, 1e-6, FRAC_PI_2 - 1e-6, open_angle)?;
        require_non_negative("mu_ch", self.mu_ch)?;
        require_positive("dw_ok", self.dw_ok)?;
        require_positive("dw_dog", self.dw_dog)?;
        require_non_negative("dw_eps", self.dw_eps)?;
        require_positive("s1", self.s1)?;
        let order = "must satisfy 0 < s1 < s2 < s3 < s4 - eps_s";
        require_in_range("s2", self.s2, self.s1, f64::MAX, order)?;
        require_in_range("s3", self.s3, self.s2, f64::MAX, order)?;
        require_non_negative("eps_s", self.eps_s)?;
        require_in_range("s4", self.s4 - self.eps_s, self.s3, f64::MAX, order)?;
        if !(self.s2 > self.s1 && self.s3 > self.s2 && self.s4 - self.eps_s > self.s3) {
            return Err(ParamError {
                parameter: "s1..s4",
                requirement: order,
            });
        }
        require_non_negative("f_idx", self.f_idx)?;
        require_positive("r_dog", self.r_dog)?;
        require_non_negative("mu_dog", self.mu_dog)?;
        require_positive("v_eps", self.v_eps)?;
        require_positive("v_stick", self.v_stick)?;
        require_positive("f_stick", self.f_stick)
    }

    /// Travel at which the dog locks (P4 entry) s4 − ε_s [m].
    #[must_use]
    pub fn s_engage(&self) -> f64 {
        self.s4 - self.eps_s
    }
}

// ---------------------------------------------------------------------------------------
// Torque laws
// ---------------------------------------------------------------------------------------

/// Cone torque per unit axial force `n_c·μ_c·R_c/sin α_c` [N·m/N].
#[must_use]
pub fn cone_torque_per_force(p: &SyncParams, cone: &ConeGeometry) -> f64 {
    let s = p.alpha_c.sin();
    if !is_positive(s) {
        return 0.0;
    }
    saturate(cone.n_c * p.mu_c * cone.r_c / s)
}

/// Index (chamfer) torque per unit axial force `R_ch·(1 − μ_ch tan φ)/(μ_ch + tan φ)`
/// [N·m/N] (≤ 0 means a self-locking chamfer that always blocks).
#[must_use]
pub fn index_torque_per_force(p: &SyncParams, cone: &ConeGeometry) -> f64 {
    let t = p.phi_ch.tan();
    let den = p.mu_ch + t;
    if !is_positive(den) {
        return 0.0;
    }
    saturate(p.r_ch_factor * cone.r_c * (1.0 - p.mu_ch * t) / den)
}

/// Cone torque `T_cone = n_c·μ_c·F_ax·R_c/sin α_c` [N·m] (F_ax clamped ≥ 0).
#[must_use]
pub fn cone_torque(p: &SyncParams, cone: &ConeGeometry, f_ax: f64) -> f64 {
    saturate(cone_torque_per_force(p, cone) * saturate(f_ax).max(0.0))
}

/// Synchronizer torque on the idler `T_syn = T_cone·tanh(Δω/Δω_ε)` [N·m].
#[must_use]
pub fn syn_torque(p: &SyncParams, cone: &ConeGeometry, f_ax: f64, dw: f64) -> f64 {
    saturate(cone_torque(p, cone, f_ax) * smooth_sign(saturate(dw), p.dw_eps))
}

/// Index torque `T_idx = F_ax·R_ch·(1 − μ_ch tan φ)/(μ_ch + tan φ)` [N·m] (F_ax ≥ 0).
#[must_use]
pub fn index_torque(p: &SyncParams, cone: &ConeGeometry, f_ax: f64) -> f64 {
    saturate(index_torque_per_force(p, cone) * saturate(f_ax).max(0.0))
}

/// Dog-clash torque on the idler [N·m]: the sleeve held on the dog chamfers at s3 with the
/// axial force F_ax turns the gear against the sleeve through the chamfers,
/// `F_ax·R_dog·(1 − μ_ch tan φ)/(μ_ch + tan φ)·tanh(Δω/Δω_ε)` (the index-torque law with the
/// dog pitch radius), reducing the slip until the dogs pass (|Δω| ≤ Δω_dog). An assumption
/// added to the spec, whose clash holds without a torque: with a drag torque keeping the
/// slip open (an open clutch on the input shaft) such a clash would never resolve.
#[must_use]
pub fn dog_clash_torque(p: &SyncParams, f_ax: f64, dw: f64) -> f64 {
    let t = p.phi_ch.tan();
    let den = p.mu_ch + t;
    if !is_positive(den) {
        return 0.0;
    }
    let per_force = (p.r_dog * (1.0 - p.mu_ch * t) / den).max(0.0);
    saturate(per_force * saturate(f_ax).max(0.0) * smooth_sign(saturate(dw), p.dw_eps))
}

/// `T_cone/T_idx` (independent of F_ax); f64::MAX for a self-locking chamfer.
#[must_use]
pub fn blocking_ratio(p: &SyncParams, cone: &ConeGeometry) -> f64 {
    let idx = index_torque_per_force(p, cone);
    if is_positive(idx) {
        saturate(cone_torque_per_force(p, cone) / idx)
    } else {
        f64::MAX
    }
}

/// `T_cone ≥ T_idx` for every F_ax ≥ 0: the blocker ring can hold the sleeve at s1.
#[must_use]
pub fn chamfer_blocks(p: &SyncParams, cone: &ConeGeometry) -> bool {
    cone_torque_per_force(p, cone) >= index_torque_per_force(p, cone)
}

/// Blocking condition of §4.4: `T_cone(F_ax) ≥ T_idx(F_ax)` and `|Δω| > Δω_ok`.
#[must_use]
pub fn is_blocking(p: &SyncParams, cone: &ConeGeometry, f_ax: f64, dw: f64) -> bool {
    cone_torque(p, cone, f_ax) >= index_torque(p, cone, f_ax) && dw.abs() > p.dw_ok
}

/// Dog-flank friction force `F_dog = μ_dog·|T_dog|/R_dog` [N].
#[must_use]
pub fn dog_release_force(p: &SyncParams, t_dog: f64) -> f64 {
    if !is_positive(p.r_dog) {
        return 0.0;
    }
    saturate(p.mu_dog * saturate(t_dog).abs() / p.r_dog)
}

// ---------------------------------------------------------------------------------------
// Kinematics and loads
// ---------------------------------------------------------------------------------------

/// Synchronizer slip `Δω = ω_s/i_k − i_f·ω_d` [rad/s]; 0 if `i_k = 0`.
#[must_use]
pub fn synchronizer_slip(i_k: f64, i_f: f64, w_s: f64, w_d: f64) -> f64 {
    if i_k == 0.0 || !i_k.is_finite() {
        return 0.0;
    }
    saturate(saturate(w_s) / i_k - saturate(i_f * w_d))
}

/// Slip of `gear` from the input-shaft speeds `[ω_1, ω_2]` and the carrier speed ω_d.
#[must_use]
pub fn gear_slip(table: &GearTable, gear: Gear, w_shafts: [f64; 2], w_d: f64) -> f64 {
    let w_s = w_shafts[gear.layout().input_shaft.index()];
    synchronizer_slip(table.ratio(gear), table.final_drive(gear), w_s, w_d)
}

/// Where a synchronizer torque acts (spec §4.3 free-body equations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynLoads {
    /// Input shaft of the gear.
    pub shaft: InputShaft,
    /// Torque on that input shaft `−T_syn/i_k` [N·m].
    pub t_shaft: f64,
    /// Torque on the differential carrier `+i_f·T_syn` [N·m].
    pub t_diff: f64,
}

/// Loads of a synchronizer torque `t_syn` of `gear` on its input shaft and the carrier.
/// Their power sum is `−T_syn·Δω` (the cone dissipation, [`cone_power`]).
#[must_use]
pub fn syn_loads(table: &GearTable, gear: Gear, t_syn: f64) -> SynLoads {
    let i_k = table.ratio(gear);
    let t_shaft = if i_k == 0.0 {
        0.0
    } else {
        -saturate(t_syn) / i_k
    };
    SynLoads {
        shaft: gear.layout().input_shaft,
        t_shaft: saturate(t_shaft),
        t_diff: saturate(table.final_drive(gear) * t_syn),
    }
}

/// Power dissipated in the cone `T_syn·Δω` [W] (≥ 0 for the cone law).
#[must_use]
pub fn cone_power(t_syn: f64, dw: f64) -> f64 {
    saturate(saturate(t_syn) * saturate(dw))
}

// ---------------------------------------------------------------------------------------
// Phase machine (one fork side)
// ---------------------------------------------------------------------------------------

/// Discrete phase of one fork side (see the module table). The spec's phase number is
/// [`Phase::number`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Phase {
    /// P0: free.
    #[default]
    Neutral,
    /// P1: held at s1 by the blocker ring, cone torque acting.
    Synchronising,
    /// P2: s1 ≤ s < s2, ring being indexed (F_idx).
    Indexing,
    /// P2: s2 ≤ s < s3, free flight.
    FreeFlight,
    /// P3: s3 ≤ s < s4 − ε_s, dogs sliding in.
    DogContact,
    /// P3: held at s3, dog clash.
    DogClash,
    /// P4: dog locked, sliding or at rest under the flank friction.
    Engaged,
    /// P4: dog locked, held by flank stiction.
    EngagedStuck,
}

impl Phase {
    /// Spec phase number 0…4.
    #[must_use]
    pub fn number(self) -> i32 {
        match self {
            Phase::Neutral => 0,
            Phase::Synchronising => 1,
            Phase::Indexing | Phase::FreeFlight => 2,
            Phase::DogContact | Phase::DogClash => 3,
            Phase::Engaged | Phase::EngagedStuck => 4,
        }
    }

    /// The fork is held (ẋ = 0, v̇ = 0; reaction = net force) in this phase.
    #[must_use]
    pub fn is_held(self) -> bool {
        matches!(
            self,
            Phase::Synchronising | Phase::DogClash | Phase::EngagedStuck
        )
    }

    /// The dog constraint of this side's gear is active.
    #[must_use]
    pub fn dog_locked(self) -> bool {
        matches!(self, Phase::Engaged | Phase::EngagedStuck)
    }

    /// Bit `number()` (for the `visited` masks).
    #[must_use]
    pub fn bit(self) -> u8 {
        1u8 << self.number()
    }

    /// Phase implied by the travel `s` alone, for initialisation (no holds): P0 below s1,
    /// `Indexing`, `FreeFlight`, `DogContact`, `Engaged` from s4 − ε_s.
    #[must_use]
    pub fn from_travel(p: &SyncParams, s: f64) -> Phase {
        if s >= p.s_engage() {
            Phase::Engaged
        } else if s >= p.s3 {
            Phase::DogContact
        } else if s >= p.s2 {
            Phase::FreeFlight
        } else if s >= p.s1 {
            Phase::Indexing
        } else {
            Phase::Neutral
        }
    }
}

/// State of one fork side in side coordinates (σ = +1 for the `+` gear, −1 for `−`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SideKinematics {
    /// Travel toward the gear s = σ·x_f [m].
    pub s: f64,
    /// Velocity toward the gear σ·ẋ_f [m/s].
    pub v: f64,
    /// Net fork force toward the gear without synchronizer/stop reactions σ·F_free [N].
    pub f: f64,
    /// Slip Δω of this side's gear [rad/s].
    pub dw: f64,
    /// Dog torque T_syn,j of this side's gear when locked (constraint torque) [N·m].
    pub t_dog: f64,
}

/// Position/velocity to write into the fork state after a transition (side coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideReset {
    pub s: f64,
    pub v: f64,
}

/// One transition of the side phase machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideStep {
    /// New phase (may equal the old one when only a reset happens).
    pub phase: Phase,
    /// State jump: the fork is stopped (and placed exactly at the stop).
    pub reset: Option<SideReset>,
    /// The sleeve passed the ring without synchronising because T_idx > T_cone.
    pub clash: bool,
    /// The dogs clashed at s3 (entered `DogClash`).
    pub dog_clash: bool,
    /// P1 was passed in zero time (synchronous at s1, or clash).
    pub passed_p1: bool,
}

impl SideStep {
    fn to(phase: Phase) -> Self {
        Self {
            phase,
            reset: None,
            clash: false,
            dog_clash: false,
            passed_p1: false,
        }
    }

    fn stop_at(mut self, s: f64) -> Self {
        self.reset = Some(SideReset { s, v: 0.0 });
        self
    }
}

/// `s ≥ b` and moving toward the gear (`v > 0`, or at rest pushed in).
#[inline]
fn arrives(k: &SideKinematics, b: f64) -> bool {
    k.s >= b && (k.v > 0.0 || (k.v == 0.0 && k.f > 0.0))
}

/// `s < b`, or at `b` moving out (`v < 0`, or at rest pulled out).
#[inline]
fn leaves_below(k: &SideKinematics, b: f64) -> bool {
    k.s < b || (k.s <= b && (k.v < 0.0 || (k.v == 0.0 && k.f < 0.0)))
}

/// One transition of the phase machine of a fork side with gear cone `cone` (`None` = no
/// gear on this side: always `Neutral`, no transition). Returns `None` if the phase stays
/// and no reset is needed. Pure; see the module documentation for the rules.
#[must_use]
pub fn side_step(
    p: &SyncParams,
    cone: Option<&ConeGeometry>,
    phase: Phase,
    k: &SideKinematics,
) -> Option<SideStep> {
    let Some(cone) = cone else {
        return (phase != Phase::Neutral).then(|| SideStep::to(Phase::Neutral));
    };
    let dw = k.dw.abs();
    match phase {
        Phase::Neutral => {
            if !arrives(k, p.s1) {
                None
            } else if dw <= p.dw_ok {
                Some(SideStep {
                    passed_p1: true,
                    ..SideStep::to(Phase::Indexing)
                })
            } else if !chamfer_blocks(p, cone) {
                Some(SideStep {
                    passed_p1: true,
                    clash: true,
                    ..SideStep::to(Phase::Indexing)
                })
            } else if k.f > 0.0 {
                Some(SideStep::to(Phase::Synchronising).stop_at(p.s1))
            } else {
                Some(SideStep::to(Phase::Neutral).stop_at(p.s1))
            }
        }
        Phase::Synchronising => {
            if k.f <= 0.0 {
                Some(SideStep::to(Phase::Neutral))
            } else if dw <= p.dw_ok {
                Some(SideStep::to(Phase::Indexing))
            } else if !chamfer_blocks(p, cone) {
                Some(SideStep {
                    clash: true,
                    ..SideStep::to(Phase::Indexing)
                })
            } else {
                None
            }
        }
        Phase::Indexing => {
            if leaves_below(k, p.s1) {
                Some(SideStep::to(Phase::Neutral))
            } else if arrives(k, p.s2) {
                Some(SideStep::to(Phase::FreeFlight))
            } else {
                None
            }
        }
        Phase::FreeFlight => {
            if leaves_below(k, p.s2) {
                Some(SideStep::to(Phase::Indexing))
            } else if !arrives(k, p.s3) {
                None
            } else if dw <= p.dw_dog {
                Some(SideStep::to(Phase::DogContact))
            } else if k.f > 0.0 {
                Some(SideStep {
                    dog_clash: true,
                    ..SideStep::to(Phase::DogClash).stop_at(p.s3)
                })
            } else {
                Some(SideStep::to(Phase::FreeFlight).stop_at(p.s3))
            }
        }
        Phase::DogContact => {
            if leaves_below(k, p.s3) {
                Some(SideStep::to(Phase::FreeFlight))
            } else if arrives(k, p.s_engage()) {
                Some(SideStep::to(Phase::Engaged))
            } else {
                None
            }
        }
        Phase::DogClash => {
            if k.f <= 0.0 {
                Some(SideStep::to(Phase::FreeFlight))
            } else if dw <= p.dw_dog {
                Some(SideStep::to(Phase::DogContact))
            } else {
                None
            }
        }
        Phase::Engaged => {
            let f_dog = dog_release_force(p, k.t_dog);
            if leaves_below(k, p.s3) {
                Some(SideStep::to(Phase::FreeFlight))
            } else if k.v.abs() < 2.0 * p.v_stick && k.f.abs() <= f_dog - 0.5 * p.f_stick {
                Some(SideStep::to(Phase::EngagedStuck).stop_at(k.s))
            } else {
                None
            }
        }
        Phase::EngagedStuck => (k.f.abs() > dog_release_force(p, k.t_dog) - 0.5 * p.f_stick)
            .then(|| SideStep::to(Phase::Engaged)),
    }
}

/// Number of switching functions per side.
pub const N_SIDE_SWITCHING: usize = 3;

/// Weight of the force term in the position switching functions [m/N] (1 nm per N).
pub const SWITCH_GAP_PER_FORCE: f64 = 1e-9;

/// Approach function `(b − s) + w·max(0, −f)`: positive before reaching b, ≤ 0 once at b
/// and pushed in.
#[must_use]
pub fn approach_gap(s: f64, b: f64, f: f64) -> f64 {
    saturate(b - saturate(s) + SWITCH_GAP_PER_FORCE * saturate(-f).max(0.0))
}

/// Leave function `(s − b) + w·max(0, f)`: positive above b, ≤ 0 once at b and pulled out.
#[must_use]
pub fn leave_gap(s: f64, b: f64, f: f64) -> f64 {
    saturate(saturate(s) - b + SWITCH_GAP_PER_FORCE * saturate(f).max(0.0))
}

/// Switching functions of a side in `phase` (unused slots 1.0). Each is positive while the
/// phase holds and changes sign where [`side_step`] has to be called:
///
/// | phase | slot 0 | slot 1 | slot 2 |
/// |---|---|---|---|
/// | `Neutral` | A(s1) | – | – |
/// | `Synchronising` | f (push on the ring = F_ax) | \|Δω\| − Δω_ok | – |
/// | `Indexing` | L(s1) | A(s2) | – |
/// | `FreeFlight` | L(s2) | A(s3) | – |
/// | `DogContact` | L(s3) | A(s4 − ε_s) | – |
/// | `DogClash` | f | \|Δω\| − Δω_dog | – |
/// | `Engaged` | L(s3) | \|v\| − v_stick | F_dog − f_stick − \|f\| |
/// | `EngagedStuck` | F_dog − \|f\| | – | – |
///
/// with the approach function `A(b) = (b − s) + w·max(0, −f)` and the leave function
/// `L(b) = (s − b) + w·max(0, f)`, `w` = [`SWITCH_GAP_PER_FORCE`]. The force term only
/// matters when the fork rests exactly on the boundary b (after a stop or a release): it
/// keeps the function non-zero there (an exactly-zero start value has no reference sign in
/// the integrator) and lets it cross zero when the force turns toward the boundary. Away
/// from b it shifts the crossing by at most w·|f| (0.45 µm at 450 N); the transition then
/// resets the fork onto b.
///
/// (`Engaged` slots 1–2 are a Karnopp pair: they change sign on entering the stiction band
/// and when the flank capacity passes the force; both directions matter.) The chamfer
/// condition T_idx − T_cone = F_ax·(k_idx − k_cone) has a fixed sign for F_ax > 0, so it is
/// evaluated in the transition, not as a switching function.
#[must_use]
pub fn side_switching(
    p: &SyncParams,
    cone: Option<&ConeGeometry>,
    phase: Phase,
    k: &SideKinematics,
) -> [f64; N_SIDE_SWITCHING] {
    let mut g = [1.0; N_SIDE_SWITCHING];
    if cone.is_none() {
        return g;
    }
    let dw = saturate(k.dw).abs();
    let (s, f) = (saturate(k.s), saturate(k.f));
    match phase {
        Phase::Neutral => g[0] = approach_gap(s, p.s1, f),
        Phase::Synchronising => {
            g[0] = f;
            g[1] = dw - p.dw_ok;
        }
        Phase::Indexing => {
            g[0] = leave_gap(s, p.s1, f);
            g[1] = approach_gap(s, p.s2, f);
        }
        Phase::FreeFlight => {
            g[0] = leave_gap(s, p.s2, f);
            g[1] = approach_gap(s, p.s3, f);
        }
        Phase::DogContact => {
            g[0] = leave_gap(s, p.s3, f);
            g[1] = approach_gap(s, p.s_engage(), f);
        }
        Phase::DogClash => {
            g[0] = f;
            g[1] = dw - p.dw_dog;
        }
        Phase::Engaged => {
            g[0] = leave_gap(s, p.s3, f);
            g[1] = saturate(k.v).abs() - p.v_stick;
            g[2] = dog_release_force(p, k.t_dog) - p.f_stick - f.abs();
        }
        Phase::EngagedStuck => g[0] = dog_release_force(p, k.t_dog) - f.abs(),
    }
    g.map(saturate)
}

/// Synchronizer reaction on one side at one evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SideReaction {
    /// Reaction on the fork, positive = toward neutral (opposing s) [N]; the fork equation
    /// has `− F_syn` with `F_syn = σ·f_res`. In held phases it equals `f` (cancels it).
    pub f_res: f64,
    /// Axial cone force F_ax (P1 only) [N].
    pub f_ax: f64,
    /// Cone torque T_syn on the idler (P1 only) [N·m].
    pub t_syn: f64,
    /// Fork held (ẋ = 0, v̇ = 0).
    pub held: bool,
    /// Dog constraint active.
    pub dog_locked: bool,
}

/// Synchronizer reaction of a side in `phase` (see the module table).
#[must_use]
pub fn side_reaction(
    p: &SyncParams,
    cone: Option<&ConeGeometry>,
    phase: Phase,
    k: &SideKinematics,
) -> SideReaction {
    let mut r = SideReaction::default();
    let Some(cone) = cone else {
        return r;
    };
    let f = saturate(k.f);
    r.held = phase.is_held();
    r.dog_locked = phase.dog_locked();
    match phase {
        Phase::Neutral | Phase::FreeFlight | Phase::DogContact => {}
        Phase::Synchronising => {
            r.f_res = f;
            r.f_ax = f.max(0.0);
            r.t_syn = syn_torque(p, cone, r.f_ax, k.dw);
        }
        Phase::Indexing => {
            r.f_res = p.f_idx * smooth_sign(saturate(k.v).max(0.0), p.v_eps);
        }
        Phase::DogClash => {
            r.f_res = f;
            r.f_ax = f.max(0.0);
            r.t_syn = dog_clash_torque(p, r.f_ax, k.dw);
        }
        Phase::EngagedStuck => r.f_res = f,
        Phase::Engaged => {
            let f_dog = dog_release_force(p, k.t_dog);
            r.f_res = if k.v > 0.0 {
                f_dog
            } else if k.v < 0.0 {
                -f_dog
            } else {
                clamp(f, -f_dog, f_dog)
            };
        }
    }
    r.f_res = saturate(r.f_res);
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> GearTable {
        GearTable::default()
    }

    fn cone(g: Gear) -> ConeGeometry {
        table().cone(g)
    }

    fn kin(s: f64, v: f64, f: f64, dw: f64) -> SideKinematics {
        SideKinematics {
            s,
            v,
            f,
            dw,
            t_dog: 0.0,
        }
    }

    #[test]
    fn default_parameters_are_valid_and_bad_ones_rejected() {
        let p = SyncParams::default();
        assert_eq!(p.validate(), Ok(()));
        let mut q = p;
        q.s3 = q.s2;
        assert!(q.validate().is_err());
        let mut q = p;
        q.eps_s = 2.5e-3;
        assert!(q.validate().is_err());
        let mut q = p;
        q.alpha_c = 0.0;
        assert_eq!(q.validate().map_err(|e| e.parameter), Err("alpha_c"));
        let mut q = p;
        q.r_dog = 0.0;
        assert_eq!(q.validate().map_err(|e| e.parameter), Err("r_dog"));
    }

    #[test]
    fn cone_torque_at_450_n_per_gear() {
        // closed form n_c μ_c F R_c / sin α_c; spec §6.3: ≈54 (gears 1/2), ≈48 (gear 3),
        // ≈16 (single cone) N·m at 450 N.
        let p = SyncParams::default();
        let s = 6.5_f64.to_radians().sin();
        let expect = |n: f64, r: f64| n * 0.10 * 450.0 * r / s;
        for g in Gear::ALL {
            let c = cone(g);
            let t = cone_torque(&p, &c, 450.0);
            assert!((t - expect(c.n_c, c.r_c)).abs() < 1e-12, "{g:?}");
        }
        let t = |g| cone_torque(&p, &cone(g), 450.0);
        assert!((t(Gear::First) - 53.67).abs() < 0.01, "{}", t(Gear::First));
        assert!((t(Gear::Second) - 53.67).abs() < 0.01);
        assert!((t(Gear::Third) - 47.70).abs() < 0.01, "{}", t(Gear::Third));
        assert!(
            (t(Gear::Fourth) - 31.80).abs() < 0.01,
            "{}",
            t(Gear::Fourth)
        );
        assert!((t(Gear::Fifth) - 15.90).abs() < 0.01, "{}", t(Gear::Fifth));
        assert!((t(Gear::Reverse) - 15.90).abs() < 0.01);
        assert!((t(Gear::Sixth) - 15.11).abs() < 0.01, "{}", t(Gear::Sixth));
        // rounded as in the spec
        assert_eq!(t(Gear::First).round(), 54.0);
        assert_eq!(t(Gear::Third).round(), 48.0);
        assert_eq!(t(Gear::Fifth).round(), 16.0);
        // T_cone/F of the triple cone with R_c = 0.045 m (check #20): 0.119 N·m/N
        let k = cone_torque_per_force(&p, &cone(Gear::Second));
        assert!((k - 0.119).abs() < 5e-4, "{k}");
        // no negative axial force
        assert_eq!(cone_torque(&p, &cone(Gear::First), -100.0), 0.0);
    }

    #[test]
    fn synchronizer_torque_sign_and_smoothing() {
        let p = SyncParams::default();
        let c = cone(Gear::Second);
        let t_cone = cone_torque(&p, &c, 400.0);
        assert!((syn_torque(&p, &c, 400.0, 10.0) - t_cone).abs() < 1e-9);
        assert!((syn_torque(&p, &c, 400.0, -10.0) + t_cone).abs() < 1e-9);
        assert_eq!(syn_torque(&p, &c, 400.0, 0.0), 0.0);
        let half = syn_torque(&p, &c, 400.0, p.dw_eps);
        assert!((half - t_cone * 1f64.tanh()).abs() < 1e-9);
        // at the sync-complete slip the cone torque is still full (tanh(10))
        assert!(syn_torque(&p, &c, 400.0, p.dw_ok) > 0.9999 * t_cone);
    }

    #[test]
    fn index_torque_and_blocking_ratio() {
        let p = SyncParams::default();
        let c = cone(Gear::Fifth); // single cone, R_c = 0.040
        let tan = 57.5_f64.to_radians().tan();
        let k_idx = 0.040 * (1.0 - 0.1 * tan) / (0.1 + tan);
        assert!((index_torque(&p, &c, 450.0) - 450.0 * k_idx).abs() < 1e-9);
        // spec: T_cone/T_idx ≈ 1.75 for a single cone
        let r = blocking_ratio(&p, &c);
        assert!((r - 1.75).abs() < 0.005, "{r}");
        // every gear: ratio = 1.75 n_c (R_ch = R_c cancels), blocking holds
        for g in Gear::ALL {
            let c = cone(g);
            let r = blocking_ratio(&p, &c);
            assert!((r / c.n_c - 1.7497).abs() < 1e-3, "{g:?}: {r}");
            assert!(chamfer_blocks(&p, &c));
            assert!(is_blocking(&p, &c, 400.0, 1.0));
            assert!(!is_blocking(&p, &c, 400.0, 0.4));
        }
        // a steep chamfer (φ = 20°) cannot block a single cone: clash
        let q = SyncParams {
            phi_ch: 20_f64.to_radians(),
            ..p
        };
        assert!(!chamfer_blocks(&q, &c));
        assert!(blocking_ratio(&q, &c) < 1.0);
        // self-locking chamfer: always blocks
        let q = SyncParams {
            phi_ch: 85_f64.to_radians(),
            ..p
        };
        assert_eq!(blocking_ratio(&q, &c), f64::MAX);
        assert!(chamfer_blocks(&q, &c));
    }

    #[test]
    fn check_20_closed_form_sync_time_and_energies() {
        // §10 #20: driving in 1st at 3000 rpm, shaft 2 at engine speed, preselect 2nd.
        let t = table();
        let p = SyncParams::default();
        let w_e = 3000.0 * std::f64::consts::PI / 30.0;
        let w_d = w_e / t.overall_ratio(Gear::First);
        let dw = gear_slip(&t, Gear::Second, [w_e, w_e], w_d);
        assert!((dw - 62.5).abs() < 0.01, "Δω_g = {dw}");
        let j2 = 0.008;
        let i2 = t.ratio(Gear::Second);
        let j_ref = j2 * i2 * i2;
        assert!((j_ref - 0.0336).abs() < 5e-5, "J2 i2² = {j_ref}");
        let k = cone_torque_per_force(&p, &cone(Gear::Second));
        let t_sync = j_ref * dw / (k * 400.0);
        assert!((t_sync - 0.044).abs() < 0.0005, "t_sync = {t_sync}");
        let e_cone = 0.5 * j_ref * dw * dw;
        assert!((e_cone - 66.0).abs() < 0.5, "E_cone = {e_cone}");
        // shaft 2 kinetic energy loss and the part passed to the output
        let w2_end = i2 * t.final_drive(Gear::Second) * w_d;
        let e_shaft = 0.5 * j2 * (w_e * w_e - w2_end * w2_end);
        assert!((e_shaft - 256.0).abs() < 1.0, "{e_shaft}");
        assert!((e_shaft - e_cone - 191.0).abs() < 1.0);
    }

    #[test]
    fn slip_loads_and_cone_power_balance() {
        let t = table();
        for g in Gear::ALL {
            let (w1, w2, w_d) = (250.0, 180.0, 20.0);
            let dw = gear_slip(&t, g, [w1, w2], w_d);
            let w_s = if g.layout().input_shaft == InputShaft::One {
                w1
            } else {
                w2
            };
            let expect = w_s / t.ratio(g) - t.final_drive(g) * w_d;
            assert!((dw - expect).abs() < 1e-12, "{g:?}");
            let t_syn = 37.0 * dw.signum();
            let l = syn_loads(&t, g, t_syn);
            // shaft power + carrier power = −T_syn Δω (dissipation)
            let p_in = l.t_shaft * w_s + l.t_diff * w_d;
            assert!((p_in + cone_power(t_syn, dw)).abs() < 1e-9, "{g:?}");
            assert!(cone_power(t_syn, dw) >= 0.0);
        }
        // dog locked: zero slip exactly at ω_s = R_k ω_d
        let w_d = 15.0;
        let w1 = t.overall_ratio(Gear::Reverse) * w_d;
        assert!(gear_slip(&t, Gear::Reverse, [w1, 0.0], w_d).abs() < 1e-12);
        assert_eq!(synchronizer_slip(0.0, 4.0, 100.0, 1.0), 0.0);
    }

    #[test]
    fn dog_release_force_closed_form() {
        let p = SyncParams::default();
        assert!((dog_release_force(&p, -300.0) - 0.1 * 300.0 / 0.045).abs() < 1e-9);
        assert_eq!(dog_release_force(&p, 0.0), 0.0);
    }

    #[test]
    fn phase_numbers_and_travel_map() {
        let p = SyncParams::default();
        let expect = [
            (0.0, Phase::Neutral),
            (2.9e-3, Phase::Neutral),
            (3.0e-3, Phase::Indexing),
            (4.6e-3, Phase::FreeFlight),
            (6.1e-3, Phase::DogContact),
            (7.81e-3, Phase::Engaged),
            (8.5e-3, Phase::Engaged),
        ];
        for (s, ph) in expect {
            assert_eq!(Phase::from_travel(&p, s), ph, "{s}");
        }
        let numbers: Vec<i32> = [
            Phase::Neutral,
            Phase::Synchronising,
            Phase::Indexing,
            Phase::FreeFlight,
            Phase::DogContact,
            Phase::DogClash,
            Phase::Engaged,
            Phase::EngagedStuck,
        ]
        .iter()
        .map(|ph| ph.number())
        .collect();
        assert_eq!(numbers, [0, 1, 2, 2, 3, 3, 4, 4]);
    }

    #[test]
    fn blocking_ring_holds_then_releases_on_sync() {
        let p = SyncParams::default();
        let c = cone(Gear::Second);
        // arriving at s1 with slip and push: P1, stopped at s1
        let k = kin(3.0001e-3, 0.5, 400.0, 60.0);
        let st = side_step(&p, Some(&c), Phase::Neutral, &k);
        assert_eq!(
            st.map(|s| (s.phase, s.reset)),
            Some((Phase::Synchronising, Some(SideReset { s: p.s1, v: 0.0 })))
        );
        let held = kin(p.s1, 0.0, 400.0, 60.0);
        assert_eq!(side_step(&p, Some(&c), Phase::Synchronising, &held), None);
        let r = side_reaction(&p, Some(&c), Phase::Synchronising, &held);
        assert!(r.held && (r.f_res - 400.0).abs() < 1e-12 && r.f_ax == 400.0);
        assert!((r.t_syn - cone_torque(&p, &c, 400.0)).abs() < 1e-9);
        let g = side_switching(&p, Some(&c), Phase::Synchronising, &held);
        assert!(g.iter().all(|v| *v > 0.0));
        // sync complete: |Δω| − Δω_ok crosses zero → Indexing, no reset
        let done = kin(p.s1, 0.0, 400.0, 0.49);
        let g = side_switching(&p, Some(&c), Phase::Synchronising, &done);
        assert!(g[1] < 0.0);
        let st = side_step(&p, Some(&c), Phase::Synchronising, &done);
        assert_eq!(
            st.map(|s| (s.phase, s.reset)),
            Some((Phase::Indexing, None))
        );
        // Indexing at s1, at rest and pushed: stays (does not fall back to P0)
        assert_eq!(side_step(&p, Some(&c), Phase::Indexing, &done), None);
        // force reversal while blocked: ring released, P0 at s1, and P0 does not re-enter
        let pull = kin(p.s1, 0.0, -10.0, 60.0);
        let st = side_step(&p, Some(&c), Phase::Synchronising, &pull);
        assert_eq!(st.map(|s| s.phase), Some(Phase::Neutral));
        assert_eq!(side_step(&p, Some(&c), Phase::Neutral, &pull), None);
    }

    #[test]
    fn synchronous_or_clashing_arrival_passes_p1_without_stopping() {
        let p = SyncParams::default();
        let c = cone(Gear::First);
        let k = kin(3.0001e-3, 0.3, 430.0, 0.0);
        let st = side_step(&p, Some(&c), Phase::Neutral, &k);
        assert_eq!(
            st.map(|s| (s.phase, s.reset, s.passed_p1, s.clash)),
            Some((Phase::Indexing, None, true, false))
        );
        let q = SyncParams {
            phi_ch: 20_f64.to_radians(),
            ..p
        };
        let c5 = cone(Gear::Fifth);
        let k = kin(3.0001e-3, 0.3, 430.0, 50.0);
        let st = side_step(&q, Some(&c5), Phase::Neutral, &k);
        assert_eq!(
            st.map(|s| (s.phase, s.clash)),
            Some((Phase::Indexing, true))
        );
        // coasting into the ring without push: stopped at s1, stays neutral
        let k = kin(3.0001e-3, 0.3, -5.0, 50.0);
        let st = side_step(&p, Some(&c), Phase::Neutral, &k);
        assert_eq!(
            st.map(|s| (s.phase, s.reset)),
            Some((Phase::Neutral, Some(SideReset { s: p.s1, v: 0.0 })))
        );
    }

    #[test]
    fn dog_clash_holds_at_s3_until_slip_falls() {
        let p = SyncParams::default();
        let c = cone(Gear::Third);
        let k = kin(6.0001e-3, 0.8, 400.0, 10.0);
        let st = side_step(&p, Some(&c), Phase::FreeFlight, &k);
        assert_eq!(
            st.map(|s| (s.phase, s.reset, s.dog_clash)),
            Some((Phase::DogClash, Some(SideReset { s: p.s3, v: 0.0 }), true))
        );
        let held = kin(p.s3, 0.0, 400.0, 10.0);
        assert_eq!(side_step(&p, Some(&c), Phase::DogClash, &held), None);
        let r = side_reaction(&p, Some(&c), Phase::DogClash, &held);
        assert!(r.held && r.f_res == 400.0);
        // the dog chamfers turn the gear toward the sleeve's speed: the index-torque law
        // with R_dog, 400 N·0.045 m·(1 − 0.1 tan φ)/(0.1 + tan φ), the sign of the slip
        let t = p.phi_ch.tan();
        let expect =
            400.0 * p.r_dog * (1.0 - p.mu_ch * t) / (p.mu_ch + t) * (10.0f64 / p.dw_eps).tanh();
        assert!((r.t_syn - expect).abs() < 1e-12 * expect && r.t_syn > 0.0);
        assert_eq!(r.f_ax, 400.0);
        let ok = kin(p.s3, 0.0, 400.0, 2.9);
        assert!(side_switching(&p, Some(&c), Phase::DogClash, &ok)[1] < 0.0);
        assert_eq!(
            side_step(&p, Some(&c), Phase::DogClash, &ok).map(|s| s.phase),
            Some(Phase::DogContact)
        );
        // retract while clashing
        let back = kin(p.s3, 0.0, -400.0, 10.0);
        assert_eq!(
            side_step(&p, Some(&c), Phase::DogClash, &back).map(|s| s.phase),
            Some(Phase::FreeFlight)
        );
        assert_eq!(side_step(&p, Some(&c), Phase::FreeFlight, &back), None);
        // passing dog contact when the slip is small
        let pass = kin(6.0001e-3, 0.8, 400.0, 2.0);
        assert_eq!(
            side_step(&p, Some(&c), Phase::FreeFlight, &pass).map(|s| s.phase),
            Some(Phase::DogContact)
        );
        let eng = kin(7.8001e-3, 0.8, 400.0, 2.0);
        assert_eq!(
            side_step(&p, Some(&c), Phase::DogContact, &eng).map(|s| s.phase),
            Some(Phase::Engaged)
        );
    }

    #[test]
    fn loaded_dog_is_held_by_flank_friction_and_released_above_f_dog() {
        let p = SyncParams::default();
        let c = cone(Gear::First);
        let f_dog = dog_release_force(&p, 300.0); // 667 N
        let mut k = kin(8.5e-3, 0.0, -450.0, 0.0);
        k.t_dog = 300.0;
        let st = side_step(&p, Some(&c), Phase::Engaged, &k);
        assert_eq!(st.map(|s| s.phase), Some(Phase::EngagedStuck));
        assert_eq!(side_step(&p, Some(&c), Phase::EngagedStuck, &k), None);
        let r = side_reaction(&p, Some(&c), Phase::EngagedStuck, &k);
        assert!(r.held && r.dog_locked && r.f_res == -450.0);
        // torque drops: F_dog − |f| crosses zero, released
        k.t_dog = 100.0;
        assert!(side_switching(&p, Some(&c), Phase::EngagedStuck, &k)[0] < 0.0);
        assert_eq!(
            side_step(&p, Some(&c), Phase::EngagedStuck, &k).map(|s| s.phase),
            Some(Phase::Engaged)
        );
        // sliding out: friction opposes the motion
        let mut out = kin(7.0e-3, -0.2, -450.0, 0.0);
        out.t_dog = 100.0;
        let r = side_reaction(&p, Some(&c), Phase::Engaged, &out);
        assert!((r.f_res + dog_release_force(&p, 100.0)).abs() < 1e-9);
        assert!(f_dog > 450.0);
        // leaving below s3: unlock
        let below = kin(5.9999e-3, -0.2, -450.0, 0.0);
        assert_eq!(
            side_step(&p, Some(&c), Phase::Engaged, &below).map(|s| s.phase),
            Some(Phase::FreeFlight)
        );
        // unloaded dog at rest: no stiction mode
        let rest = kin(8.0e-3, 0.0, 0.0, 0.0);
        assert_eq!(side_step(&p, Some(&c), Phase::Engaged, &rest), None);
    }

    #[test]
    fn dog_stick_and_release_are_separated_by_the_force_band() {
        // A preselected, nearly unloaded dog: T_dog = 0.12 N·m gives F_dog = 0.27 N, the
        // size of the residual fork force. At the located crossing of either threshold the
        // transition decides the way the crossing asked for, whatever the locator's error,
        // and the new phase's own switching function starts well away from zero.
        let p = SyncParams::default();
        let c = cone(Gear::Sixth);
        let t_dog = 0.12;
        let f_dog = dog_release_force(&p, t_dog);
        let at = |f: f64| SideKinematics {
            t_dog,
            ..kin(7.994e-3, 0.0, f, 0.0)
        };
        for err in [-1e-7, 0.0, 1e-7] {
            // sliding at rest, the force falls to the re-stick threshold: stuck
            let k = at(f_dog - p.f_stick + err);
            assert!(side_switching(&p, Some(&c), Phase::Engaged, &k)[2].abs() < 2e-7);
            let st = side_step(&p, Some(&c), Phase::Engaged, &k);
            assert_eq!(st.map(|s| s.phase), Some(Phase::EngagedStuck));
            let g = side_switching(&p, Some(&c), Phase::EngagedStuck, &k)[0];
            assert!(g > 0.9 * p.f_stick);
            assert_eq!(side_step(&p, Some(&c), Phase::EngagedStuck, &k), None);
            // stuck, the force rises to F_dog: released, and the re-stick function of
            // `Engaged` is a full band below zero (no event at the same point again)
            let k = at(f_dog + err);
            let st = side_step(&p, Some(&c), Phase::EngagedStuck, &k);
            assert_eq!(st.map(|s| s.phase), Some(Phase::Engaged));
            assert_eq!(side_step(&p, Some(&c), Phase::Engaged, &k), None);
            let g = side_switching(&p, Some(&c), Phase::Engaged, &k)[2];
            assert!(g < -0.9 * p.f_stick);
        }
        // the band is far below the loaded dog's holding force (F_dog = 667 N at 300 N·m)
        assert!(p.f_stick < 1e-4 * dog_release_force(&p, 300.0));
    }

    #[test]
    fn index_resistance_only_toward_the_gear() {
        let p = SyncParams::default();
        let c = cone(Gear::Second);
        let r_in = side_reaction(&p, Some(&c), Phase::Indexing, &kin(3.5e-3, 0.1, 400.0, 0.0));
        assert!((r_in.f_res - 40.0).abs() < 1e-6);
        let r_out = side_reaction(&p, Some(&c), Phase::Indexing, &kin(3.5e-3, -0.1, 0.0, 0.0));
        assert_eq!(r_out.f_res, 0.0);
        for ph in [Phase::Neutral, Phase::FreeFlight, Phase::DogContact] {
            let r = side_reaction(&p, Some(&c), ph, &kin(5.0e-3, 0.1, 400.0, 10.0));
            assert_eq!((r.f_res, r.t_syn, r.held), (0.0, 0.0, false));
        }
    }

    #[test]
    fn side_without_gear_stays_neutral() {
        let p = SyncParams::default();
        let k = kin(8.0e-3, 1.0, 450.0, 100.0);
        assert_eq!(side_step(&p, None, Phase::Neutral, &k), None);
        assert_eq!(
            side_step(&p, None, Phase::Engaged, &k).map(|s| s.phase),
            Some(Phase::Neutral)
        );
        assert_eq!(side_switching(&p, None, Phase::Neutral, &k), [1.0; 3]);
        assert_eq!(
            side_reaction(&p, None, Phase::Neutral, &k),
            SideReaction::default()
        );
    }

    #[test]
    fn extreme_finite_inputs_give_finite_results() {
        let p = SyncParams::default();
        let c = cone(Gear::First);
        let big = [0.0, 1e-300, -1e-300, 1e300, -1e300, f64::MAX, -f64::MAX];
        let phases = [
            Phase::Neutral,
            Phase::Synchronising,
            Phase::Indexing,
            Phase::FreeFlight,
            Phase::DogContact,
            Phase::DogClash,
            Phase::Engaged,
            Phase::EngagedStuck,
        ];
        for &a in &big {
            for &b in &big {
                assert!(syn_torque(&p, &c, a, b).is_finite());
                assert!(cone_power(a, b).is_finite());
                assert!(synchronizer_slip(3.4, 4.0, a, b).is_finite());
                assert!(dog_release_force(&p, a).is_finite());
                for ph in phases {
                    let k = SideKinematics {
                        s: a,
                        v: b,
                        f: a,
                        dw: b,
                        t_dog: a,
                    };
                    let r = side_reaction(&p, Some(&c), ph, &k);
                    assert!(r.f_res.is_finite() && r.t_syn.is_finite() && r.f_ax.is_finite());
                    assert!(side_switching(&p, Some(&c), ph, &k)
                        .iter()
                        .all(|g| g.is_finite()));
                    if let Some(st) = side_step(&p, Some(&c), ph, &k) {
                        if let Some(rs) = st.reset {
                            assert!(rs.s.is_finite() && rs.v.is_finite());
                        }
                    }
                }
            }
        }
    }
}
