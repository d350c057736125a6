//! The log file: NumPy's `.npy` format version 1.0 (numpy.org/neps/nep-0001-npy-format) holding
//! a one-dimensional array of structured records, one per communication point, one little-endian
//! float64 field per logged signal in the log's column order:
//!
//! ```text
//! b"\x93NUMPY" 0x01 0x00  <u16 LE header length>
//! {'descr': [('time', '<f8'), ('drv_pedal', '<f8'), ...], 'fortran_order': False, 'shape': (n,), }
//! <space padding and '\n' to a multiple of 64 bytes>   n × (8 × columns) bytes of data
//! ```
//!
//! Python reads it without parsing text: `numpy.load(path)` gives the record array
//! (`log["veh_v"]`, `log.dtype.names`). Version 2.0 (a u32 header length) is written when the
//! header does not fit 65535 bytes.

use crate::Log;
use std::io::Write;
use std::path::Path;

fn header(log: &Log) -> String {
    let fields: Vec<String> = log
        .names
        .iter()
        .map(|n| {
            format!(
                "('{}', '<f8')",
                n.replace('\\', "\\\\").replace('\'', "\\'")
            )
        })
        .collect();
    format!(
        "{{'descr': [{}], 'fortran_order': False, 'shape': ({},), }}",
        fields.join(", "),
        log.rows.len()
    )
}

/// The complete file as bytes.
pub fn to_bytes(log: &Log) -> Vec<u8> {
    let mut h = header(log);
    let v2 = h.len() + 1 + 10 > 65535;
    let prefix = if v2 { 12 } else { 10 };
    let pad = (64 - (prefix + h.len() + 1) % 64) % 64;
    h.push_str(&" ".repeat(pad));
    h.push('\n');
    let ncol = log.names.len();
    let mut out = Vec::with_capacity(prefix + h.len() + 8 * ncol * log.rows.len());
    out.extend_from_slice(b"\x93NUMPY");
    if v2 {
        out.extend_from_slice(&[2, 0]);
        out.extend_from_slice(&(h.len() as u32).to_le_bytes());
    } else {
        out.extend_from_slice(&[1, 0]);
        out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    }
    out.extend_from_slice(h.as_bytes());
    for r in &log.rows {
        for x in &r[..ncol] {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    out
}

/// Writes the log to `path` (through a temporary file renamed into place, so a reader never sees
/// half a file).
pub fn write(log: &Log, path: &Path) -> std::io::Result<()> {
    let tmp = path.with_extension("npy.part");
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(&to_bytes(log))?;
    }
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_data_follows() {
        let log = Log {
            names: vec!["time".into(), "it's".into()],
            rows: vec![vec![0.0, 1.5], vec![1e-3, -2.0]],
        };
        let b = to_bytes(&log);
        assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        assert_eq!(b[10 + hlen - 1], b'\n');
        let h = std::str::from_utf8(&b[10..10 + hlen]).unwrap();
        assert!(h.contains("('it\\'s', '<f8')") && h.contains("'shape': (2,)"));
        assert_eq!(b.len(), 10 + hlen + 4 * 8);
        let x = f64::from_le_bytes(b[10 + hlen + 24..10 + hlen + 32].try_into().unwrap());
        assert_eq!(x, -2.0);
    }
}
