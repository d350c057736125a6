//! Reader for simulation logs in the interface format (`interface.md` "Logs and the offline
//! estimator"): CSV, first column `time`, other columns named by interface variables, as
//! `fmpy.simulate_fmu` / `fmpy.util.write_csv` write it (header names may be double-quoted;
//! Boolean cells `True`/`False`). Extra columns are kept as text and only parsed on request,
//! so garbage in a column nobody uses does not fail the run.

use super::EstimError;

/// A parsed CSV log (cells kept as text until a column is requested).
#[derive(Debug, Clone)]
pub struct Log {
    names: Vec<String>,
    /// row-major cells (data rows only)
    cells: Vec<Vec<String>>,
}

fn unquote(s: &str) -> String {
    let t = s.trim();
    let t = t
        .strip_prefix('"')
        .and_then(|u| u.strip_suffix('"'))
        .unwrap_or(t);
    t.trim().to_string()
}

fn parse_cell(s: &str) -> Option<f64> {
    let t = s.trim();
    match t {
        "True" | "true" => Some(1.0),
        "False" | "false" => Some(0.0),
        _ => t.parse::<f64>().ok(),
    }
}

impl Log {
    /// Parses CSV text. Errors: empty text, a row with a different number of fields
    /// than the header, no `time` column first.
    pub fn parse(text: &str) -> Result<Self, EstimError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or(EstimError::Parse {
            line: 1,
            message: "empty file (no header)".into(),
        })?;
        let names: Vec<String> = header.split(',').map(unquote).collect();
        if names.first().map(String::as_str) != Some("time") {
            return Err(EstimError::MissingColumn(
                "time (must be the first column)".into(),
            ));
        }
        let mut cells = Vec::new();
        for (i, l) in lines {
            let f: Vec<String> = l.split(',').map(|c| c.trim().to_string()).collect();
            if f.len() != names.len() {
                return Err(EstimError::Parse {
                    line: i + 1,
                    message: format!("{} fields, header has {}", f.len(), names.len()),
                });
            }
            cells.push(f);
        }
        Ok(Log { names, cells })
    }

    /// Reads and parses a file.
    pub fn read(path: &std::path::Path) -> Result<Self, EstimError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| EstimError::Io(format!("cannot read {}: {e}", path.display())))?;
        Self::parse(&text)
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }
    pub fn rows(&self) -> usize {
        self.cells.len()
    }
    pub fn has(&self, name: &str) -> bool {
        self.names.iter().any(|n| n == name)
    }

    /// A numeric column; every cell must be a finite number (error names column and row).
    pub fn column(&self, name: &str) -> Result<Vec<f64>, EstimError> {
        let j = self
            .names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| EstimError::MissingColumn(name.to_string()))?;
        self.cells
            .iter()
            .enumerate()
            .map(|(i, r)| match parse_cell(&r[j]) {
                Some(v) if v.is_finite() => Ok(v),
                _ => Err(EstimError::NonFinite {
                    column: name.to_string(),
                    row: i + 1,
                }),
            })
            .collect()
    }

    /// An optional numeric column (`Ok(None)` when absent).
    pub fn optional_column(&self, name: &str) -> Result<Option<Vec<f64>>, EstimError> {
        if self.has(name) {
            self.column(name).map(Some)
        } else {
            Ok(None)
        }
    }

    /// The `time` column, checked strictly increasing; returns it with the uniform period `h`.
    /// Logs must be sampled at a fixed period (within 1 %, as written by fixed-step masters).
    pub fn time(&self) -> Result<(Vec<f64>, f64), EstimError> {
        let t = self.column("time")?;
        if t.len() < 2 {
            return Err(EstimError::TooFewSamples {
                needed: 2,
                got: t.len(),
                what: "time column".into(),
            });
        }
        for i in 1..t.len() {
            if t[i] <= t[i - 1] {
                return Err(EstimError::NonMonotonicTime { row: i + 1 });
            }
        }
        let h = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
        for i in 1..t.len() {
            let d = t[i] - t[i - 1];
            if (d - h).abs() > 0.01 * h {
                return Err(EstimError::Config(format!(
                    "non-uniform time step at data row {} ({d:e} s vs mean {h:e} s); resample the log to a fixed step",
                    i + 1
                )));
            }
        }
        Ok((t, h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_fmpy_style_header_and_booleans() {
        let log = Log::parse("\"time\",\"a\",\"flag\",\"junk\"\n0,1.5,True,x\n0.001,2.5,False,y\n")
            .unwrap();
        assert_eq!(log.rows(), 2);
        assert_eq!(log.column("a").unwrap(), vec![1.5, 2.5]);
        assert_eq!(log.column("flag").unwrap(), vec![1.0, 0.0]);
        assert_eq!(log.time().unwrap().1, 0.001);
        assert!(matches!(
            log.column("junk"),
            Err(EstimError::NonFinite { row: 1, .. })
        ));
        assert!(matches!(log.column("b"), Err(EstimError::MissingColumn(_))));
        assert_eq!(log.optional_column("b").unwrap(), None);
    }

    #[test]
    fn errors_name_the_row() {
        let log = Log::parse("time,a\n0,1\n0.001,nan\n0.002,3\n").unwrap();
        assert_eq!(
            log.column("a"),
            Err(EstimError::NonFinite {
                column: "a".into(),
                row: 2
            })
        );
        let log = Log::parse("time,a\n0,1\n0.002,2\n0.001,3\n").unwrap();
        assert_eq!(
            log.time().unwrap_err(),
            EstimError::NonMonotonicTime { row: 3 }
        );
        assert!(matches!(
            Log::parse("time,a\n0,1,2\n"),
            Err(EstimError::Parse { line: 2, .. })
        ));
        assert!(matches!(
            Log::parse("a,time\n0,1\n"),
            Err(EstimError::MissingColumn(_))
        ));
        assert!(Log::parse("").is_err());
    }
}
