//! FMU state capture, restore and serialization (STATE-01..11).
//!
//! A state is a heap box ([`FmuState`]) registered in the live-state registry and owned by
//! the instance that created it (freed with it, SM-03). It may be set into any live
//! instance of the same model (same GUID). The serialized form is documented in
//! [`LAYOUT_DOC`] (copied into `documentation/index.html` by `fmu-pack`).

use super::instance::{CallResult, Fail, Instance, Sim, MAX_TRACKED_WARNINGS};
use super::model::{ModelInfo, StateReader, StateWriter, VarStore};
use super::registry;
use super::state_machine::State;
use super::types::{fmi2FMUstate, Status};
use std::collections::BTreeMap;

pub const MAGIC: [u8; 8] = *b"FMUSTATE";
pub const FORMAT_VERSION: u32 = 1;
/// Longest GUID accepted in a serialized state header.
const MAX_GUID_LEN: usize = 256;
/// magic + version + guid length + payload length + crc.
pub const MIN_SERIALIZED_LEN: usize = 8 + 4 + 4 + 8 + 4;

/// Human-readable description of the serialized layout (documentation/index.html).
pub const LAYOUT_DOC: &str = "\
Serialized FMU state, format version 1. All integers and floats little-endian; f64 is IEEE 754 binary64.
offset        size  field
0             8     magic, ASCII \"FMUSTATE\"
8             4     u32 format version (1)
12            4     u32 GUID length g
16            g     GUID (ASCII, with braces), must equal this FMU's guid
16+g          8     u64 payload length p
24+g          p     payload (below)
24+g+p        4     u32 CRC-32 (IEEE 802.3, reflected, init and final xor 0xFFFFFFFF) of bytes [0, 24+g+p)
Payload:
u8   mode: 0 Instantiated, 1 InitializationMode, 2 StepComplete, 3 StepFailed, 4 Terminated, 5 Error
u8   flags: bit0 setupExperiment done, bit1 terminate requested by the model, bit2 stopTime defined, bit3 tolerance defined
f64  time, f64 startTime, f64 stopTime (0 if undefined), f64 tolerance (0 if undefined)
u64  number of completed steps
u32  nReal, then nReal x f64 (all Real variables in table order of their type)
u32  nInteger, then nInteger x i32
u32  nBoolean, then nBoolean x u8 (0 or 1)
u32  nVariables, then nVariables x u32 (clamp counts per variable, warning rate limiting)
u32  nWarnings, then nWarnings x (u32 length, UTF-8 text, u32 count) (rate-limited model warnings, sorted by text)
u64  model state length m, then m bytes written by the model (Model::save_state)
The deserializer checks magic, version, lengths, CRC, GUID, every count against the model and every
field's range, and rejects anything else (the instance and *FMUstate stay unchanged).";

// ------------------------------------------------------------------------------ CRC-32

#[allow(clippy::indexing_slicing)] // const evaluation: an out-of-bounds index fails the build
const CRC_TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// CRC-32 (IEEE 802.3, as in zip and PNG).
pub fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for b in data {
        let idx = ((c ^ u32::from(*b)) & 0xff) as usize;
        c = CRC_TABLE.get(idx).copied().unwrap_or(0) ^ (c >> 8);
    }
    !c
}

// ------------------------------------------------------------------------------ state object

/// One captured FMU state.
#[derive(Clone, Debug, PartialEq)]
pub struct FmuState {
    pub guid: &'static str,
    pub sim: Sim,
    /// Bytes written by `Model::save_state`.
    pub model: Vec<u8>,
}

impl FmuState {
    /// Serializes per [`LAYOUT_DOC`].
    pub fn serialize(&self) -> Vec<u8> {
        let s = &self.sim;
        let mut p = StateWriter::default();
        p.u8(s.mode.to_u8());
        let flags = u8::from(s.setup_done)
            | (u8::from(s.terminated) << 1)
            | (u8::from(s.stop_time.is_some()) << 2)
            | (u8::from(s.tolerance.is_some()) << 3);
        p.u8(flags);
        p.f64(s.time);
        p.f64(s.start_time);
        p.f64(s.stop_time.unwrap_or(0.0));
        p.f64(s.tolerance.unwrap_or(0.0));
        p.u64(s.steps);
        p.u32(len32(s.store.real.len()));
        for x in &s.store.real {
            p.f64(*x);
        }
        p.u32(len32(s.store.int.len()));
        for x in &s.store.int {
            p.i32(*x);
        }
        p.u32(len32(s.store.boolean.len()));
        for x in &s.store.boolean {
            p.bool(*x);
        }
        p.u32(len32(s.clamp_counts.len()));
        for x in &s.clamp_counts {
            p.u32(*x);
        }
        p.u32(len32(s.warn_counts.len()));
        for (text, n) in &s.warn_counts {
            p.u32(len32(text.len()));
            p.bytes(text.as_bytes());
            p.u32(*n);
        }
        p.u64(self.model.len() as u64);
        p.bytes(&self.model);

        let mut w = StateWriter::default();
        w.bytes(&MAGIC);
        w.u32(FORMAT_VERSION);
        w.u32(len32(self.guid.len()));
        w.bytes(self.guid.as_bytes());
        w.u64(p.buf.len() as u64);
        w.bytes(&p.buf);
        let crc = crc32(&w.buf);
        w.u32(crc);
        w.buf
    }

    /// Parses and validates a serialized state for `info`'s model. Never panics; allocates
    /// at most O(buffer size).
    pub fn deserialize(info: &'static ModelInfo, buf: &[u8]) -> Result<FmuState, String> {
        if buf.len() < MIN_SERIALIZED_LEN {
            return Err(format!(
                "serialized state truncated: {} bytes, at least {MIN_SERIALIZED_LEN} needed",
                buf.len()
            ));
        }
        let mut r = StateReader::new(buf);
        if r.bytes(8)? != MAGIC {
            return Err("not a serialized FMU state of this library (bad magic)".into());
        }
        let version = r.u32()?;
        if version != FORMAT_VERSION {
            return Err(format!(
                "serialized state has format version {version}, this FMU reads version {FORMAT_VERSION}"
            ));
        }
        let g = r.u32()? as usize;
        if g > MAX_GUID_LEN || g > r.remaining() {
            return Err(format!("serialized state header corrupt (GUID length {g})"));
        }
        let guid = r.bytes(g)?;
        let plen = r.u64()?;
        let expected = (r.remaining() as u64).saturating_sub(4);
        if r.remaining() < 4 || plen != expected {
            return Err(format!(
                "serialized state length mismatch: payload length field {plen}, buffer holds {expected} payload bytes (truncated or extended buffer)"
            ));
        }
        let payload = r.bytes(usize::try_from(plen).map_err(|_| "payload too long")?)?;
        let stored_crc = r.u32()?;
        let body = buf
            .get(..buf.len().saturating_sub(4))
            .ok_or("serialized state truncated")?;
        let crc = crc32(body);
        if crc != stored_crc {
            return Err(format!(
                "serialized state checksum mismatch (stored {stored_crc:#010x}, computed {crc:#010x}): corrupted data"
            ));
        }
        if guid != info.guid.as_bytes() {
            return Err(format!(
                "serialized state belongs to GUID {}, this instance is {} ({})",
                String::from_utf8_lossy(guid),
                info.guid,
                info.model_identifier
            ));
        }
        let sim = parse_payload(info, &mut StateReader::new(payload))?;
        Ok(FmuState {
            guid: info.guid,
            sim: sim.0,
            model: sim.1,
        })
    }
}

fn len32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

fn finite(x: f64, what: &str) -> Result<f64, String> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(format!("serialized state: {what} is not finite"))
    }
}

fn count(r: &mut StateReader<'_>, expected: usize, what: &str) -> Result<usize, String> {
    let n = r.u32()? as usize;
    if n != expected {
        return Err(format!(
            "serialized state: {n} {what} values, this model has {expected}"
        ));
    }
    Ok(n)
}

fn parse_payload(info: &ModelInfo, r: &mut StateReader<'_>) -> Result<(Sim, Vec<u8>), String> {
    let mode_code = r.u8()?;
    let mode = State::from_u8(mode_code)
        .ok_or_else(|| format!("serialized state: invalid mode {mode_code}"))?;
    let flags = r.u8()?;
    if flags & !0x0f != 0 {
        return Err(format!("serialized state: invalid flags {flags:#04x}"));
    }
    let time = finite(r.f64()?, "time")?;
    let start_time = finite(r.f64()?, "startTime")?;
    let stop = finite(r.f64()?, "stopTime")?;
    let tol = finite(r.f64()?, "tolerance")?;
    let steps = r.u64()?;
    let fresh = Sim::fresh(info);
    let nr = count(r, fresh.store.real.len(), "Real")?;
    let mut real = Vec::with_capacity(nr);
    for _ in 0..nr {
        real.push(r.f64()?);
    }
    let ni = count(r, fresh.store.int.len(), "Integer")?;
    let mut int = Vec::with_capacity(ni);
    for _ in 0..ni {
        int.push(r.i32()?);
    }
    let nb = count(r, fresh.store.boolean.len(), "Boolean")?;
    let mut boolean = Vec::with_capacity(nb);
    for _ in 0..nb {
        boolean.push(r.bool()?);
    }
    let nv = count(r, fresh.clamp_counts.len(), "clamp-count")?;
    let mut clamp_counts = Vec::with_capacity(nv);
    for _ in 0..nv {
        clamp_counts.push(r.u32()?);
    }
    let nw = r.u32()? as usize;
    if nw > MAX_TRACKED_WARNINGS {
        return Err(format!(
            "serialized state: {nw} warning entries (at most {MAX_TRACKED_WARNINGS})"
        ));
    }
    let mut warn_counts = BTreeMap::new();
    for _ in 0..nw {
        let len = r.u32()? as usize;
        let text = std::str::from_utf8(r.bytes(len)?)
            .map_err(|_| "serialized state: warning text is not UTF-8".to_owned())?;
        let n = r.u32()?;
        if warn_counts.insert(text.to_owned(), n).is_some() {
            return Err("serialized state: duplicate warning entry".into());
        }
    }
    let m = r.u64()?;
    if m > r.remaining() as u64 {
        return Err(format!(
            "serialized state: model state length {m} exceeds the {} remaining bytes",
            r.remaining()
        ));
    }
    let model = r
        .bytes(usize::try_from(m).map_err(|_| "model state too long")?)?
        .to_vec();
    if r.remaining() != 0 {
        return Err(format!(
            "serialized state: {} unexpected trailing payload bytes",
            r.remaining()
        ));
    }
    let sim = Sim {
        mode,
        store: VarStore { real, int, boolean },
        time,
        start_time,
        stop_time: (flags & 4 != 0).then_some(stop),
        tolerance: (flags & 8 != 0).then_some(tol),
        setup_done: flags & 1 != 0,
        terminated: flags & 2 != 0,
        steps,
        clamp_counts,
        warn_counts,
    };
    Ok((sim, model))
}

// ------------------------------------------------------------------------------ API bodies

impl Instance {
    /// A full snapshot of this instance.
    pub fn capture(&self) -> FmuState {
        let mut w = StateWriter::default();
        self.model.save_state(&mut w);
        FmuState {
            guid: self.info.guid,
            sim: self.sim.clone(),
            model: w.buf,
        }
    }

    /// A live state of this instance's model, or an illegal-call reason.
    fn live_state(&self, s: fmi2FMUstate) -> Result<*mut FmuState, Fail> {
        let p = registry::state(s).ok_or_else(|| {
            Fail::Error(format!(
                "FMU state pointer {s:p} is not a live state of this FMU (never created, or already freed)"
            ))
        })?;
        // SAFETY: registered pointers are live boxes created by this library.
        let st = unsafe { &*p };
        if st.guid != self.info.guid {
            return Err(Fail::Error(format!(
                "FMU state {s:p} belongs to another model (GUID {}), this instance is {}",
                st.guid, self.info.guid
            )));
        }
        Ok(p)
    }

    /// STATE-01/02.
    pub fn get_fmu_state(&mut self, slot: &mut fmi2FMUstate) -> CallResult {
        if slot.is_null() {
            let b = Box::into_raw(Box::new(self.capture()));
            registry::add_state(b, self as *const Instance);
            *slot = b.cast();
        } else {
            let p = self.live_state(*slot)?;
            let snap = self.capture();
            // SAFETY: live, registered state; overwritten in place (same pointer returned).
            unsafe { *p = snap };
        }
        Ok(Status::Ok)
    }

    /// STATE-04/05: restores everything, atomically (the model first, rolled back if the
    /// model data does not fit exactly).
    pub fn set_fmu_state(&mut self, s: fmi2FMUstate) -> CallResult {
        let p = self.live_state(s)?;
        // SAFETY: live, registered state.
        let st = unsafe { &*p };
        let (nr, ni, nb) = (
            self.sim.store.real.len(),
            self.sim.store.int.len(),
            self.sim.store.boolean.len(),
        );
        if st.sim.store.real.len() != nr
            || st.sim.store.int.len() != ni
            || st.sim.store.boolean.len() != nb
        {
            return Err(Fail::error("FMU state does not match the variable table"));
        }
        let mut backup = StateWriter::default();
        self.model.save_state(&mut backup);
        let mut r = StateReader::new(&st.model);
        if let Err(e) = self.model.load_state(&mut r) {
            return Err(Fail::Error(format!(
                "the model rejected the FMU state: {e}"
            )));
        }
        if r.remaining() != 0 {
            let left = r.remaining();
            let mut rb = StateReader::new(&backup.buf);
            if let Err(e) = self.model.load_state(&mut rb) {
                return Err(Fail::Error(format!(
                    "the model left {left} bytes of its state unread, and restoring its previous state failed: {e}"
                )));
            }
            return Err(Fail::Error(format!(
                "the model left {left} bytes of its state unread (model state layout mismatch)"
            )));
        }
        self.sim = st.sim.clone();
        Ok(Status::Ok)
    }

    /// STATE-06.
    pub fn free_fmu_state(&mut self, slot: &mut fmi2FMUstate) -> CallResult {
        if slot.is_null() {
            return Ok(Status::Ok);
        }
        self.live_state(*slot)?;
        if let Some(p) = registry::remove_state(*slot) {
            // SAFETY: it was registered (live) and is now unregistered: we own the box.
            drop(unsafe { Box::from_raw(p) });
        }
        *slot = std::ptr::null_mut();
        Ok(Status::Ok)
    }

    /// STATE-07: exact byte count of the serialized state.
    pub fn serialized_size(&self, s: fmi2FMUstate) -> Result<usize, Fail> {
        let p = self.live_state(s)?;
        // SAFETY: live, registered state.
        Ok(unsafe { &*p }.serialize().len())
    }

    /// STATE-07: the serialized bytes of a live state.
    pub fn serialized(&self, s: fmi2FMUstate) -> Result<Vec<u8>, Fail> {
        let p = self.live_state(s)?;
        // SAFETY: live, registered state.
        Ok(unsafe { &*p }.serialize())
    }

    /// STATE-09: validate fully, then allocate (`*slot == NULL`) or overwrite a live state.
    pub fn deserialize_fmu_state(&mut self, buf: &[u8], slot: &mut fmi2FMUstate) -> CallResult {
        let target = if slot.is_null() {
            None
        } else {
            Some(self.live_state(*slot)?)
        };
        let st = FmuState::deserialize(self.info, buf).map_err(Fail::Error)?;
        match target {
            None => {
                let b = Box::into_raw(Box::new(st));
                registry::add_state(b, self as *const Instance);
                *slot = b.cast();
            }
            // SAFETY: live, registered state.
            Some(p) => unsafe { *p = st },
        }
        Ok(Status::Ok)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::fmi2::test_support::{probe_info, Rng};

    #[test]
    fn crc32_known_vectors() {
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
    }

    fn sample_state() -> FmuState {
        let info = probe_info();
        let mut sim = Sim::fresh(info);
        sim.mode = State::StepComplete;
        sim.time = 0.125;
        sim.start_time = 0.0;
        sim.stop_time = Some(10.0);
        sim.tolerance = None;
        sim.setup_done = true;
        sim.steps = 125;
        sim.store.real[1] = -0.75;
        sim.store.int[0] = -7;
        sim.store.boolean[0] = true;
        sim.clamp_counts[1] = 3;
        sim.warn_counts.insert("hot 100% #1".into(), 4);
        FmuState {
            guid: info.guid,
            sim,
            model: vec![1, 2, 3, 4, 5, 6, 7, 8, 9],
        }
    }

    #[test]
    fn round_trip() {
        let st = sample_state();
        let bytes = st.serialize();
        let back = FmuState::deserialize(probe_info(), &bytes).unwrap();
        assert_eq!(back, st);
        assert_eq!(back.serialize(), bytes);
        assert_eq!(&bytes[..8], b"FMUSTATE");
    }

    #[test]
    fn every_truncation_is_rejected() {
        let bytes = sample_state().serialize();
        for n in 0..bytes.len() {
            assert!(
                FmuState::deserialize(probe_info(), &bytes[..n]).is_err(),
                "len {n}"
            );
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(FmuState::deserialize(probe_info(), &longer).is_err());
    }

    #[test]
    fn every_single_bit_flip_is_rejected() {
        let bytes = sample_state().serialize();
        for i in 0..bytes.len() {
            for bit in 0..8 {
                let mut b = bytes.clone();
                b[i] ^= 1 << bit;
                assert!(
                    FmuState::deserialize(probe_info(), &b).is_err(),
                    "byte {i} bit {bit}"
                );
            }
        }
    }

    /// Property-style: random buffers, random mutations of a valid buffer, and valid
    /// framing with random payloads (correct CRC) never panic and never succeed wrongly.
    #[test]
    fn hostile_buffers_never_panic() {
        let info = probe_info();
        let good = sample_state().serialize();
        let mut rng = Rng::new(0x5eed);
        for case in 0..10_000u32 {
            let buf: Vec<u8> = match case % 4 {
                0 => (0..rng.below(200)).map(|_| rng.byte()).collect(),
                1 => {
                    let mut b = good.clone();
                    for _ in 0..=rng.below(4) {
                        let i = rng.below(b.len());
                        b[i] = rng.byte();
                    }
                    b
                }
                2 => {
                    let mut b = good.clone();
                    b.truncate(rng.below(good.len()));
                    b
                }
                _ => {
                    // Valid header, CRC recomputed over a random payload: exercises the
                    // payload parser itself.
                    let payload: Vec<u8> = (0..rng.below(400)).map(|_| rng.byte()).collect();
                    let mut w = StateWriter::default();
                    w.bytes(&MAGIC);
                    w.u32(FORMAT_VERSION);
                    w.u32(info.guid.len() as u32);
                    w.bytes(info.guid.as_bytes());
                    w.u64(payload.len() as u64);
                    w.bytes(&payload);
                    let c = crc32(&w.buf);
                    w.u32(c);
                    w.buf
                }
            };
            let r = std::panic::catch_unwind(|| FmuState::deserialize(info, &buf));
            let r = r.expect("deserializer panicked");
            if let Ok(st) = r {
                // Only a buffer that re-serializes to itself may be accepted.
                assert_eq!(st.serialize(), buf);
            }
        }
    }
}
