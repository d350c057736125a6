//! Dead time of the on/off solenoid valves N88–N92 — plant-model §6.0 (H7):
//! `τ_y·ẏ = u(t − t_d) − y`.
//!
//! Inputs are held over a communication step, so `u(t − t_d)` changes only at the
//! communication points shifted by `t_d`. [`ValveDelay`] keeps the pending command changes
//! (time due, the five valve states); `do_step` ends integration intervals at the due
//! times and latches the delayed commands into the modes there. Fixed capacity, no
//! allocation: if more changes are pending than it holds (communication steps much shorter
//! than `t_d` with a command toggling every step), the newest command replaces the last
//! pending one — the valve then skips a pulse shorter than a step.

/// Largest number of pending command changes.
pub const CAPACITY: usize = 16;

/// Pending delayed commands of N88, N89, N90, N91, N92.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveDelay {
    due: [f64; CAPACITY],
    cmd: [[bool; 5]; CAPACITY],
    len: usize,
}

impl Default for ValveDelay {
    fn default() -> Self {
        Self {
            due: [0.0; CAPACITY],
            cmd: [[false; 5]; CAPACITY],
            len: 0,
        }
    }
}

fn encode(c: [bool; 5]) -> f64 {
    c.iter()
        .enumerate()
        .map(|(k, &on)| if on { f64::from(1u8 << k) } else { 0.0 })
        .sum()
}

fn decode(v: f64) -> Option<[bool; 5]> {
    if !(0.0..32.0).contains(&v) || v.fract() != 0.0 {
        return None;
    }
    // exact small integer by the check above
    let bits = v as u8;
    Some(std::array::from_fn(|k| bits & (1 << k) != 0))
}

impl ValveDelay {
    /// The command that will be in force once every pending change is due.
    #[must_use]
    pub fn latest(&self, current: [bool; 5]) -> [bool; 5] {
        if self.len == 0 {
            current
        } else {
            self.cmd[self.len - 1]
        }
    }

    /// Schedules `cmd` (read at time `t`) to take effect at `t + t_d`, if it differs from the
    /// latest scheduled command. With `t_d = 0` it takes effect at once (in `current`).
    pub fn schedule(&mut self, t: f64, t_d: f64, cmd: [bool; 5], current: &mut [bool; 5]) {
        if cmd == self.latest(*current) {
            return;
        }
        if t_d <= 0.0 {
            self.len = 0;
            *current = cmd;
            return;
        }
        if self.len == CAPACITY {
            self.cmd[CAPACITY - 1] = cmd;
            return;
        }
        self.due[self.len] = t + t_d;
        self.cmd[self.len] = cmd;
        self.len += 1;
    }

    /// Time of the next pending change.
    #[must_use]
    pub fn next_due(&self) -> Option<f64> {
        (self.len > 0).then(|| self.due[0])
    }

    /// Latches every change due at or before `t` into `current`; returns whether any was.
    pub fn apply_due(&mut self, t: f64, current: &mut [bool; 5]) -> bool {
        let mut n = 0;
        while n < self.len && self.due[n] <= t {
            *current = self.cmd[n];
            n += 1;
        }
        if n > 0 {
            self.due.copy_within(n..self.len, 0);
            self.cmd.copy_within(n..self.len, 0);
            self.len -= n;
        }
        n > 0
    }

    /// Serialised form: `[len, (due, code) × len]`.
    #[must_use]
    pub fn to_f64s(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(1 + 2 * self.len);
        out.push(self.len as f64);
        for k in 0..self.len {
            out.push(self.due[k]);
            out.push(encode(self.cmd[k]));
        }
        out
    }

    /// Inverse of [`Self::to_f64s`]; refuses anything it could not have written.
    pub fn from_f64s(v: &[f64]) -> Result<Self, String> {
        let bad = || "invalid pending valve commands in the FMU state".to_string();
        let (&n, rest) = v.split_first().ok_or_else(bad)?;
        if !(0.0..=CAPACITY as f64).contains(&n) || n.fract() != 0.0 {
            return Err(bad());
        }
        let len = n as usize;
        if rest.len() != 2 * len {
            return Err(bad());
        }
        let mut d = Self::default();
        for k in 0..len {
            let due = rest[2 * k];
            if !due.is_finite() || (k > 0 && due < d.due[k - 1]) {
                return Err(bad());
            }
            d.due[k] = due;
            d.cmd[k] = decode(rest[2 * k + 1]).ok_or_else(bad)?;
        }
        d.len = len;
        Ok(d)
    }

    /// Lengths [`Self::to_f64s`] can produce.
    #[must_use]
    pub fn saved_lengths() -> [usize; CAPACITY + 1] {
        std::array::from_fn(|n| 1 + 2 * n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ON: [bool; 5] = [true, false, false, false, false];
    const OFF: [bool; 5] = [false; 5];

    #[test]
    fn changes_take_effect_after_the_dead_time() {
        let mut d = ValveDelay::default();
        let mut cur = OFF;
        d.schedule(0.010, 0.003, ON, &mut cur);
        assert_eq!(cur, OFF);
        assert!((d.next_due().unwrap_or(0.0) - 0.013).abs() < 1e-15);
        // the same command again schedules nothing
        d.schedule(0.011, 0.003, ON, &mut cur);
        assert!(!d.apply_due(0.0129, &mut cur));
        assert!(d.apply_due(0.0131, &mut cur));
        assert_eq!(cur, ON);
        assert_eq!(d.next_due(), None);
    }

    #[test]
    fn a_short_pulse_survives_in_order() {
        let mut d = ValveDelay::default();
        let mut cur = OFF;
        d.schedule(0.000, 0.003, ON, &mut cur);
        d.schedule(0.001, 0.003, OFF, &mut cur);
        assert!(d.apply_due(0.003, &mut cur));
        assert_eq!(cur, ON);
        assert!(d.apply_due(0.004, &mut cur));
        assert_eq!(cur, OFF);
    }

    #[test]
    fn zero_dead_time_is_immediate_and_overflow_keeps_the_newest() {
        let mut d = ValveDelay::default();
        let mut cur = OFF;
        d.schedule(0.0, 0.0, ON, &mut cur);
        assert_eq!(cur, ON);
        let mut cur = OFF;
        for k in 0..40 {
            let c = if k % 2 == 0 { ON } else { OFF };
            d.schedule(f64::from(k) * 1e-4, 0.003, c, &mut cur);
        }
        assert_eq!(d.latest(cur), OFF);
    }

    #[test]
    fn state_round_trip_and_refusal() {
        let mut d = ValveDelay::default();
        let mut cur = OFF;
        d.schedule(0.5, 0.003, [true, false, true, false, true], &mut cur);
        d.schedule(0.501, 0.003, OFF, &mut cur);
        let v = d.to_f64s();
        assert!(ValveDelay::saved_lengths().contains(&v.len()));
        assert_eq!(ValveDelay::from_f64s(&v), Ok(d));
        let mut bad = v.clone();
        bad[2] = 32.0;
        assert!(ValveDelay::from_f64s(&bad).is_err());
        let mut bad = v.clone();
        bad[0] = 3.0;
        assert!(ValveDelay::from_f64s(&bad).is_err());
        let mut bad = v;
        bad[3] = 0.1;
        assert!(ValveDelay::from_f64s(&bad).is_err());
    }
}
