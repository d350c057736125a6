//! Gear table of the DQ250/02E-like gearbox — spec §4.1 (layout and gear table), §1 (ratio
//! conventions), cone data of §4.4.
//!
//! Symbols and units:
//! * `i_k = ω_input shaft / ω_idler k` [-] (reverse negative: the reverse idler turns backwards);
//! * `i_f,o(k)` [-]: final-drive ratio of the output shaft carrying gear k (A: gears 1–4,
//!   B: 5, 6, R);
//! * overall ratio `R_k = i_k·i_f,o(k) = ω_s(k)/ω_d` [-] (input-shaft over carrier speed);
//! * `n_c` cone count, `R_c` mean cone radius [m] of the synchronizer of gear k.
//!
//! Structure (fixed, not parameters): which input shaft, output shaft, fork and fork side
//! each gear has ([`LAYOUT`]). Fork side `+` is the chamber-A direction (positive fork
//! travel x_f > 0), `−` the chamber-B direction (§6.3). SF5N has no gear on its `−` side
//! (neutral-only position). Numbers (ratios, final drives, cones, radii) are parameters in
//! [`GearTable`] with `Default` = spec values.
//!
//! Assumptions: ratios are exact products of the table entries; the spec's R_k column is
//! these products rounded to 3 decimals (tests check within 5e-4). Engine speed at road
//! speed v assumes no tyre slip: `ω_e = R_k·v/r_w`.

use super::plant_support::{is_positive, require_finite, require_positive, ParamError};

/// A gear of the 6-speed DCT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Gear {
    First,
    Second,
    Third,
    Fourth,
    Fifth,
    Sixth,
    Reverse,
}

impl Gear {
    /// All gears in table order (1…6, R); `Gear::ALL[g.index()] == g`.
    pub const ALL: [Gear; 7] = [
        Gear::First,
        Gear::Second,
        Gear::Third,
        Gear::Fourth,
        Gear::Fifth,
        Gear::Sixth,
        Gear::Reverse,
    ];

    /// Row index into the gear table (0 = 1st … 5 = 6th, 6 = R).
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            Gear::First => 0,
            Gear::Second => 1,
            Gear::Third => 2,
            Gear::Fourth => 3,
            Gear::Fifth => 4,
            Gear::Sixth => 5,
            Gear::Reverse => 6,
        }
    }

    /// Gear number as in the FMU outputs `dct_gear_*` (1…6, −1 = R).
    #[must_use]
    pub fn number(self) -> i32 {
        match self {
            Gear::Reverse => -1,
            g => g.index() as i32 + 1,
        }
    }

    /// Inverse of [`Gear::number`] (`None` for 0 = neutral and invalid numbers).
    #[must_use]
    pub fn from_number(number: i32) -> Option<Gear> {
        match number {
            -1 => Some(Gear::Reverse),
            1..=6 => Gear::ALL.get((number - 1) as usize).copied(),
            _ => None,
        }
    }

    /// Structural data of this gear.
    #[must_use]
    pub fn layout(self) -> GearLayout {
        LAYOUT[self.index()]
    }
}

/// Input shaft (1: inner shaft on K1; 2: hollow shaft on K2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InputShaft {
    One,
    Two,
}

impl InputShaft {
    /// 0 for shaft 1, 1 for shaft 2.
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            InputShaft::One => 0,
            InputShaft::Two => 1,
        }
    }
}

/// Output shaft (A: final drive i_fA, gears 1–4; B: i_fB, gears 5, 6, R).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OutputShaft {
    A,
    B,
}

/// Shift fork / gear actuator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Fork {
    /// 1st (+) / 3rd (−).
    SF13,
    /// 2nd (+) / 4th (−).
    SF24,
    /// 5th (+) / neutral-only position (−).
    SF5N,
    /// 6th (+) / reverse (−).
    SF6R,
}

impl Fork {
    /// All forks in index order.
    pub const ALL: [Fork; 4] = [Fork::SF13, Fork::SF24, Fork::SF5N, Fork::SF6R];

    /// 0 = SF13, 1 = SF24, 2 = SF5N, 3 = SF6R.
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            Fork::SF13 => 0,
            Fork::SF24 => 1,
            Fork::SF5N => 2,
            Fork::SF6R => 3,
        }
    }

    /// Index of the input shaft carrying this fork's gears (§4.1: SF13 and SF5N on input
    /// shaft 1 → 0; SF24 and SF6R on input shaft 2 → 1).
    #[must_use]
    pub fn input_shaft_index(self) -> usize {
        match self {
            Fork::SF13 | Fork::SF5N => 0,
            Fork::SF24 | Fork::SF6R => 1,
        }
    }
}

/// Side of a fork: `Plus` = positive travel x_f > 0 (chamber A), `Minus` = x_f < 0 (chamber B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Side {
    #[default]
    Plus,
    Minus,
}

impl Side {
    /// +1.0 or −1.0: the travel toward this side's gear is `s_f = sign·x_f`.
    #[must_use]
    pub fn sign(self) -> f64 {
        match self {
            Side::Plus => 1.0,
            Side::Minus => -1.0,
        }
    }

    /// 0 for `Plus`, 1 for `Minus` (index into per-side arrays).
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            Side::Plus => 0,
            Side::Minus => 1,
        }
    }
}

/// Structural data of one gear (spec §4.1 table; not a parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GearLayout {
    pub gear: Gear,
    pub input_shaft: InputShaft,
    pub output_shaft: OutputShaft,
    pub fork: Fork,
    pub side: Side,
}

/// Layout of gears 1…6, R in table order.
pub const LAYOUT: [GearLayout; 7] = [
    GearLayout {
        gear: Gear::First,
        input_shaft: InputShaft::One,
        output_shaft: OutputShaft::A,
        fork: Fork::SF13,
        side: Side::Plus,
    },
    GearLayout {
        gear: Gear::Second,
        input_shaft: InputShaft::Two,
        output_shaft: OutputShaft::A,
        fork: Fork::SF24,
        side: Side::Plus,
    },
    GearLayout {
        gear: Gear::Third,
        input_shaft: InputShaft::One,
        output_shaft: OutputShaft::A,
        fork: Fork::SF13,
        side: Side::Minus,
    },
    GearLayout {
        gear: Gear::Fourth,
        input_shaft: InputShaft::Two,
        output_shaft: OutputShaft::A,
        fork: Fork::SF24,
        side: Side::Minus,
    },
    GearLayout {
        gear: Gear::Fifth,
        input_shaft: InputShaft::One,
        output_shaft: OutputShaft::B,
        fork: Fork::SF5N,
        side: Side::Plus,
    },
    GearLayout {
        gear: Gear::Sixth,
        input_shaft: InputShaft::Two,
        output_shaft: OutputShaft::B,
        fork: Fork::SF6R,
        side: Side::Plus,
    },
    GearLayout {
        gear: Gear::Reverse,
        input_shaft: InputShaft::One,
        output_shaft: OutputShaft::B,
        fork: Fork::SF6R,
        side: Side::Minus,
    },
];

/// Inverse map (fork, side) → gear; `None` for SF5N `−` (neutral-only position).
#[must_use]
pub fn gear_at(fork: Fork, side: Side) -> Option<Gear> {
    LAYOUT
        .iter()
        .find(|l| l.fork == fork && l.side == side)
        .map(|l| l.gear)
}

/// Cone geometry of one synchronizer: cone count n_c [-] and mean cone radius R_c [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeGeometry {
    pub n_c: f64,
    pub r_c: f64,
}

/// A gear together with its synchronizer cone (what a fork side acts on).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GearCone {
    pub gear: Gear,
    pub cone: ConeGeometry,
}

/// The gears on the two sides of one fork (`None` = no gear on that side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForkGears {
    pub plus: Option<GearCone>,
    pub minus: Option<GearCone>,
}

impl ForkGears {
    /// The gear on `side`.
    #[must_use]
    pub fn on(&self, side: Side) -> Option<GearCone> {
        match side {
            Side::Plus => self.plus,
            Side::Minus => self.minus,
        }
    }
}

/// One full row of the gear table (structure + numbers) — the "gear table as data".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GearRow {
    pub gear: Gear,
    pub input_shaft: InputShaft,
    pub output_shaft: OutputShaft,
    /// Gear ratio i_k [-].
    pub i_k: f64,
    /// Final drive of the output shaft i_f,o(k) [-].
    pub i_f: f64,
    /// Overall ratio R_k = i_k·i_f [-].
    pub r_k: f64,
    /// Cone count n_c [-].
    pub n_c: u32,
    /// Mean cone radius R_c [m].
    pub r_c: f64,
    pub fork: Fork,
    pub side: Side,
}

/// Gear-table numbers; `Default` = spec §4.1 / §4.4 values. Arrays are in [`Gear::index`]
/// order (1st … 6th, R).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GearTable {
    /// Gear ratios i_k [-] (reverse negative).
    pub i_k: [f64; 7],
    /// Final drive of output shaft A, i_fA [-].
    pub i_f_a: f64,
    /// Final drive of output shaft B, i_fB [-].
    pub i_f_b: f64,
    /// Cone count n_c per gear [-].
    pub n_c: [u32; 7],
    /// Mean cone radius R_c per gear [m].
    pub r_c: [f64; 7],
}

impl Default for GearTable {
    fn default() -> Self {
        Self {
            i_k: [3.462, 2.050, 1.300, 0.902, 0.914, 0.756, -3.987],
            i_f_a: 4.058,
            i_f_b: 3.136,
            n_c: [3, 3, 3, 2, 1, 1, 1],
            r_c: [0.045, 0.045, 0.040, 0.040, 0.040, 0.038, 0.040],
        }
    }
}

impl GearTable {
    /// Parameter checks: every i_k finite and non-zero (reverse < 0, forward > 0), final
    /// drives > 0, at least one cone per gear, R_c > 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        const I_K: [&str; 7] = ["i_1", "i_2", "i_3", "i_4", "i_5", "i_6", "i_R"];
        const R_C: [&str; 7] = ["R_c1", "R_c2", "R_c3", "R_c4", "R_c5", "R_c6", "R_cR"];
        const N_C: [&str; 7] = ["n_c1", "n_c2", "n_c3", "n_c4", "n_c5", "n_c6", "n_cR"];
        for g in Gear::ALL {
            let k = g.index();
            let i = self.i_k[k];
            require_finite(I_K[k], i)?;
            let sign_ok = match g {
                Gear::Reverse => i < 0.0,
                _ => i > 0.0,
            };
            if !sign_ok {
                return Err(ParamError {
                    parameter: I_K[k],
                    requirement: "must be > 0 for forward gears and < 0 for reverse",
                });
            }
            require_positive(R_C[k], self.r_c[k])?;
            if self.n_c[k] == 0 {
                return Err(ParamError {
                    parameter: N_C[k],
                    requirement: "must be >= 1",
                });
            }
        }
        require_positive("i_f_A", self.i_f_a)?;
        require_positive("i_f_B", self.i_f_b)
    }

    /// Gear ratio i_k [-].
    #[must_use]
    pub fn ratio(&self, gear: Gear) -> f64 {
        self.i_k[gear.index()]
    }

    /// Final drive of the output shaft carrying `gear` [-].
    #[must_use]
    pub fn final_drive(&self, gear: Gear) -> f64 {
        match gear.layout().output_shaft {
            OutputShaft::A => self.i_f_a,
            OutputShaft::B => self.i_f_b,
        }
    }

    /// Overall ratio R_k = i_k·i_f,o(k) = ω_s(k)/ω_d [-] (reverse negative).
    #[must_use]
    pub fn overall_ratio(&self, gear: Gear) -> f64 {
        self.ratio(gear) * self.final_drive(gear)
    }

    /// Cone geometry of the synchronizer of `gear`.
    #[must_use]
    pub fn cone(&self, gear: Gear) -> ConeGeometry {
        let k = gear.index();
        ConeGeometry {
            n_c: f64::from(self.n_c[k]),
            r_c: self.r_c[k],
        }
    }

    /// Full table row of `gear`.
    #[must_use]
    pub fn row(&self, gear: Gear) -> GearRow {
        let l = gear.layout();
        let k = gear.index();
        GearRow {
            gear,
            input_shaft: l.input_shaft,
            output_shaft: l.output_shaft,
            i_k: self.i_k[k],
            i_f: self.final_drive(gear),
            r_k: self.overall_ratio(gear),
            n_c: self.n_c[k],
            r_c: self.r_c[k],
            fork: l.fork,
            side: l.side,
        }
    }

    /// The gears (with cones) on both sides of `fork`.
    #[must_use]
    pub fn fork_gears(&self, fork: Fork) -> ForkGears {
        let on = |side| {
            gear_at(fork, side).map(|gear| GearCone {
                gear,
                cone: self.cone(gear),
            })
        };
        ForkGears {
            plus: on(Side::Plus),
            minus: on(Side::Minus),
        }
    }

    /// Step ratio R_k/R_{k+1} between forward gear `k` and the next one (`k` = 1…5), `None`
    /// otherwise.
    #[must_use]
    pub fn step_ratio(&self, k: i32) -> Option<f64> {
        if !(1..=5).contains(&k) {
            return None;
        }
        let lo = Gear::from_number(k)?;
        let hi = Gear::from_number(k + 1)?;
        let r_hi = self.overall_ratio(hi);
        if r_hi == 0.0 {
            return None;
        }
        Some(self.overall_ratio(lo) / r_hi)
    }

    /// Input-shaft (= engine, clutch closed) speed ω = R_k·v/r_w [rad/s] at road speed `v`
    /// [m/s] without tyre slip; 0 for r_w ≤ 0.
    #[must_use]
    pub fn input_speed_at(&self, gear: Gear, v: f64, r_w: f64) -> f64 {
        if !is_positive(r_w) {
            return 0.0;
        }
        self.overall_ratio(gear) * v / r_w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn overall_ratios_match_the_spec_table() {
        let t = GearTable::default();
        assert_eq!(t.validate(), Ok(()));
        let expected = [14.049, 8.319, 5.275, 3.660, 2.866, 2.371, -12.503];
        for (g, r) in Gear::ALL.iter().zip(expected) {
            let rk = t.overall_ratio(*g);
            assert!((rk - r).abs() <= 5e-4, "{g:?}: {rk} vs {r}");
            assert_eq!(t.row(*g).r_k, rk);
        }
        assert!(t.overall_ratio(Gear::Reverse) < 0.0);
    }

    #[test]
    fn step_ratios_match_the_spec() {
        let t = GearTable::default();
        let expected = [1.69, 1.58, 1.44, 1.28, 1.21];
        for (k, s) in (1..=5).zip(expected) {
            let r = t.step_ratio(k).unwrap_or(f64::NAN);
            assert!((r - s).abs() <= 0.005, "step {k}: {r} vs {s}");
        }
        assert_eq!(t.step_ratio(0), None);
        assert_eq!(t.step_ratio(6), None);
    }

    #[test]
    fn engine_speed_at_100_kmh() {
        let t = GearTable::default();
        let v = 100.0 / 3.6;
        let expected = [
            (Gear::Third, 4514.0),
            (Gear::Fourth, 3132.0),
            (Gear::Fifth, 2453.0),
            (Gear::Sixth, 2029.0),
        ];
        for (g, rpm) in expected {
            let n = t.input_speed_at(g, v, 0.31) * 30.0 / PI;
            assert_eq!(n.round(), rpm, "{g:?}: {n}");
        }
        assert_eq!(t.input_speed_at(Gear::Third, v, 0.0), 0.0);
    }

    #[test]
    fn layout_rows_and_inverse_map() {
        let t = GearTable::default();
        let rows: Vec<_> = Gear::ALL.iter().map(|g| t.row(*g)).collect();
        let expect = [
            (
                InputShaft::One,
                OutputShaft::A,
                Fork::SF13,
                Side::Plus,
                3,
                0.045,
            ),
            (
                InputShaft::Two,
                OutputShaft::A,
                Fork::SF24,
                Side::Plus,
                3,
                0.045,
            ),
            (
                InputShaft::One,
                OutputShaft::A,
                Fork::SF13,
                Side::Minus,
                3,
                0.040,
            ),
            (
                InputShaft::Two,
                OutputShaft::A,
                Fork::SF24,
                Side::Minus,
                2,
                0.040,
            ),
            (
                InputShaft::One,
                OutputShaft::B,
                Fork::SF5N,
                Side::Plus,
                1,
                0.040,
            ),
            (
                InputShaft::Two,
                OutputShaft::B,
                Fork::SF6R,
                Side::Plus,
                1,
                0.038,
            ),
            (
                InputShaft::One,
                OutputShaft::B,
                Fork::SF6R,
                Side::Minus,
                1,
                0.040,
            ),
        ];
        for (r, e) in rows.iter().zip(expect) {
            assert_eq!(
                (r.input_shaft, r.output_shaft, r.fork, r.side, r.n_c, r.r_c),
                e,
                "{:?}",
                r.gear
            );
            assert_eq!(gear_at(r.fork, r.side), Some(r.gear));
            assert_eq!(Gear::from_number(r.gear.number()), Some(r.gear));
            let fg = t.fork_gears(r.fork).on(r.side);
            assert_eq!(fg.map(|c| c.gear), Some(r.gear));
            assert_eq!(fg.map(|c| c.cone.r_c), Some(r.r_c));
        }
        assert_eq!(rows[0].i_f, 4.058);
        assert_eq!(rows[6].i_f, 3.136);
        assert_eq!(gear_at(Fork::SF5N, Side::Minus), None);
        assert_eq!(t.fork_gears(Fork::SF5N).minus, None);
        assert_eq!(Gear::from_number(0), None);
        assert_eq!(Gear::from_number(7), None);
        assert_eq!(Gear::Reverse.number(), -1);
        // every (fork, side) pair except SF5N − has exactly one gear
        let mut n = 0;
        for f in Fork::ALL {
            for s in [Side::Plus, Side::Minus] {
                n += usize::from(gear_at(f, s).is_some());
            }
        }
        assert_eq!(n, 7);
    }

    #[test]
    fn validation_rejects_bad_tables() {
        let mut t = GearTable::default();
        t.i_k[6] = 3.987;
        assert_eq!(t.validate().map_err(|e| e.parameter), Err("i_R"));
        let mut t = GearTable::default();
        t.i_k[1] = 0.0;
        assert_eq!(t.validate().map_err(|e| e.parameter), Err("i_2"));
        let mut t = GearTable::default();
        t.n_c[3] = 0;
        assert_eq!(t.validate().map_err(|e| e.parameter), Err("n_c4"));
        let mut t = GearTable::default();
        t.r_c[5] = f64::NAN;
        assert_eq!(t.validate().map_err(|e| e.parameter), Err("R_c6"));
        let t = GearTable {
            i_f_b: -1.0,
            ..GearTable::default()
        };
        assert_eq!(t.validate().map_err(|e| e.parameter), Err("i_f_B"));
    }
}
