//! Prints what the library carries for a model, so that `fmu-pack` writes exactly the text
//! compiled into the binary (XML and `.so` from one build, PKG-08 / MD-14).
//!
//! ```text
//! fmu-md <modelIdentifier>           modelDescription.xml
//! fmu-md --guid <modelIdentifier>    the GUID
//! fmu-md --list                      registered modelIdentifiers, one per line
//! fmu-md --state-format              layout of serialized FMU states
//! ```

use dct::fmus;
use std::io::Write;
use std::process::ExitCode;

const USAGE: &str =
    "usage: fmu-md <modelIdentifier> | --guid <modelIdentifier> | --list | --state-format";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let lookup = |id: &str| {
        fmus::find_by_identifier(id).ok_or_else(|| {
            let known: Vec<&str> = fmus::MODELS.iter().map(|m| m.model_identifier).collect();
            format!(
                "fmu-md: no model with modelIdentifier {id:?} is registered in src/fmus/mod.rs (known: {})",
                known.join(", ")
            )
        })
    };
    let out: Result<String, String> = match args.iter().map(String::as_str).collect::<Vec<_>>()[..]
    {
        ["--list"] => Ok(fmus::MODELS
            .iter()
            .map(|m| format!("{}\n", m.model_identifier))
            .collect()),
        ["--guid", id] => lookup(id).map(|m| format!("{}\n", m.guid)),
        ["--state-format"] => Ok(format!("{}\n", dct::fmi2::fmustate::LAYOUT_DOC)),
        [id] if !id.starts_with('-') => lookup(id).map(|m| m.model_description_xml.to_owned()),
        _ => Err(USAGE.to_owned()),
    };
    match out {
        Ok(text) => {
            let mut stdout = std::io::stdout().lock();
            if stdout
                .write_all(text.as_bytes())
                .and_then(|()| stdout.flush())
                .is_err()
            {
                return ExitCode::FAILURE;
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(2)
        }
    }
}
