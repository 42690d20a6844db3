//! One input layer for every file the package reads (run files, configs,
//! checkpoints, parameters, experiment CSVs), on both command lines and
//! from Python: regular files only (a device, a pipe or a directory would
//! read forever or fail late), a size cap read as a bound rather than
//! trusted from the metadata, UTF-8 with a leading byte-order mark dropped,
//! and errors that name the field and the file (whole: a path is short)
//! and cut long values read from it.
//! Line endings need nothing here: TOML, JSON and the CSV reader all take
//! CRLF as they take LF.

use crate::error::{Error, Result};
use std::fs;
use std::io::Read;
use std::path::Path;

/// Largest config, run file, checkpoint or parameters file read (bytes):
/// the largest the project writes is a checkpoint of a few hundred kB.
pub const MAX_CONFIG_BYTES: u64 = 64 << 20;

/// Largest experiment CSV read (bytes): 1e7 samples (the identification's
/// cap) of three columns take up to about 0.7 GB as text.
pub const MAX_DATA_BYTES: u64 = 1 << 30;

/// At most this many characters of a value read from a file are echoed in
/// an error.
pub const ECHO_CHARS: usize = 60;

/// `s` cut to [`ECHO_CHARS`] characters, saying how long it was when cut.
pub fn cut(s: &str) -> String {
    let n = s.chars().count();
    if n <= ECHO_CHARS {
        return s.to_string();
    }
    let head: String = s.chars().take(ECHO_CHARS).collect();
    format!("{head}... ({n} characters)")
}

/// The text of the regular file `path`, at most `cap` bytes, as UTF-8 with
/// a leading byte-order mark dropped. `field` names what the file is for
/// in errors (`--config`, `data`, `checkpoint.json`); every refusal is a
/// config error (exit 2 on the command lines, `ConfigError` in Python).
pub fn read_text_capped(path: &Path, field: &str, cap: u64) -> Result<String> {
    let shown = path.display();
    let fail = |why: String| Error::config(field, format!("cannot read {shown}: {why}"));
    let meta = fs::metadata(path).map_err(|e| fail(e.to_string()))?;
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a directory"
        } else {
            "a device, pipe or socket"
        };
        return Err(fail(format!("it is {what}, not a regular file")));
    }
    if meta.len() > cap {
        return Err(fail(format!(
            "{} bytes, more than the {cap} this reads",
            meta.len()
        )));
    }
    let f = fs::File::open(path).map_err(|e| fail(e.to_string()))?;
    // The metadata's length bounds nothing for files that grow while read:
    // read at most one byte past the cap.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(cap + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| fail(e.to_string()))?;
    if bytes.len() as u64 > cap {
        return Err(fail(format!("more than the {cap} bytes this reads")));
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        fail(format!(
            "not UTF-8 text (byte {})",
            e.utf8_error().valid_up_to()
        ))
    })?;
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => text,
    })
}

/// A config, run file, checkpoint or parameters file ([`MAX_CONFIG_BYTES`]).
pub fn read_text(path: &Path, field: &str) -> Result<String> {
    read_text_capped(path, field, MAX_CONFIG_BYTES)
}

/// An experiment's CSV ([`MAX_DATA_BYTES`]).
pub fn read_data(path: &Path, field: &str) -> Result<String> {
    read_text_capped(path, field, MAX_DATA_BYTES)
}

/// The columns `names` of the CSV file `path` (a header line, then one
/// sample per line, comma-separated; blank lines skipped; cells may be
/// quoted), as numbers: the one CSV reader of both command lines and of
/// Python. `keys[i]` is what `names[i]` is for in messages (`t`, `u`, `y`)
/// and `field` the option that named them; `file` names the file's
/// argument in errors about the file itself. A name the header lacks is an
/// error, or, when it starts with `?`, an absent column (`None`). Every
/// refusal names the file; a cell that is not a number, its line and column.
pub fn read_csv_columns(
    path: &Path,
    file: &str,
    names: &[&str],
    keys: &[&str],
    field: &str,
) -> Result<Vec<Option<Vec<f64>>>> {
    let text = read_data(path, file)?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(Error::config(file, format!("{} is empty", path.display())));
    };
    let head: Vec<String> = header
        .split(',')
        .map(|h| h.trim().trim_matches('"').to_string())
        .collect();
    let mut idx: Vec<Option<usize>> = Vec::with_capacity(names.len());
    for (k, raw) in names.iter().enumerate() {
        let (optional, n) = match raw.strip_prefix('?') {
            Some(rest) => (true, rest),
            None => (false, *raw),
        };
        let key = keys.get(k).copied().unwrap_or(n);
        if let Some(j) = names[..k]
            .iter()
            .position(|m| m.trim_start_matches('?') == n)
        {
            let other = keys.get(j).copied().unwrap_or(n);
            return Err(Error::config(
                field,
                format!("{key} and {other} both name the column {:?}", cut(n)),
            ));
        }
        match head.iter().position(|h| h == n) {
            Some(i) => idx.push(Some(i)),
            None if optional => idx.push(None),
            None => {
                let shown: Vec<String> = head.iter().take(8).map(|h| cut(h)).collect();
                let more = if head.len() > 8 { ", ..." } else { "" };
                return Err(Error::config(
                    field,
                    format!(
                        "{key}: no column {:?} in {}; the data has {shown:?}{more}",
                        cut(n),
                        path.display()
                    ),
                ));
            }
        }
    }
    let mut cols: Vec<Option<Vec<f64>>> = idx.iter().map(|i| i.map(|_| Vec::new())).collect();
    let mut rows = 0usize;
    for (k, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        for (c, i) in idx.iter().enumerate() {
            let Some(i) = *i else { continue };
            let cell = cells.get(i).copied().unwrap_or("");
            let v: f64 = cell.trim_matches('"').parse().map_err(|_| {
                Error::config(
                    file,
                    format!(
                        "{} line {}: column {:?}: cannot read {:?} as a number",
                        path.display(),
                        k + 1,
                        cut(names[c].trim_start_matches('?')),
                        cut(cell)
                    ),
                )
            })?;
            if let Some(col) = cols[c].as_mut() {
                col.push(v);
            }
        }
        rows += 1;
    }
    if rows == 0 {
        return Err(Error::config(
            file,
            format!("{} has a header and no rows of data", path.display()),
        ));
    }
    Ok(cols)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("gantry_input_{}_{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn regular_files_only_and_within_the_cap() {
        let d = tmp("caps");
        let e = read_text(&d, "--config").unwrap_err();
        assert_eq!(e.field, "--config");
        assert!(e.message.contains("a directory"), "{}", e.message);
        if Path::new("/dev/zero").exists() {
            let e = read_data(Path::new("/dev/zero"), "data").unwrap_err();
            assert!(e.message.contains("not a regular file"), "{}", e.message);
        }
        let f = d.join("big.toml");
        fs::write(&f, vec![b'#'; 2000]).unwrap();
        let e = read_text_capped(&f, "--config", 1000).unwrap_err();
        assert!(e.message.contains("2000 bytes"), "{}", e.message);
        assert_eq!(read_text_capped(&f, "--config", 2000).unwrap().len(), 2000);
        let e = read_text(&d.join("missing.toml"), "--config").unwrap_err();
        assert!(e.message.contains("missing.toml"), "{}", e.message);
    }

    #[test]
    fn a_byte_order_mark_is_dropped_and_bad_bytes_are_named() {
        let d = tmp("bom");
        let f = d.join("x.csv");
        fs::write(&f, b"\xef\xbb\xbft,u,y\r\n0,1,2\r\n").unwrap();
        let text = read_data(&f, "data").unwrap();
        assert!(text.starts_with("t,u,y"));
        fs::write(&f, b"t,u,y\n0,\xff,2\n").unwrap();
        let e = read_data(&f, "data").unwrap_err();
        assert!(
            e.message.contains("not UTF-8 text (byte 8)"),
            "{}",
            e.message
        );
    }

    #[test]
    fn csv_columns_by_name_with_their_refusals() {
        let d = tmp("csv");
        let f = d.join("x.csv");
        fs::write(&f, "t,u,y_m\n0,1,2\n\n0.001,\"-1\",3\n").unwrap();
        let c = read_csv_columns(
            &f,
            "data",
            &["t", "u", "?y_s", "y_m"],
            &["t", "u", "y_s", "y_m"],
            "c",
        )
        .unwrap();
        assert_eq!(c[0], Some(vec![0.0, 0.001]));
        assert_eq!(c[1], Some(vec![1.0, -1.0]));
        assert_eq!(c[2], None);
        assert_eq!(c[3], Some(vec![2.0, 3.0]));
        let e = read_csv_columns(&f, "data", &["t", "t", "u"], &["t", "u", "y"], "--columns")
            .unwrap_err();
        assert_eq!(e.field, "--columns");
        assert!(
            e.message.contains("both name the column \"t\""),
            "{}",
            e.message
        );
        let e = read_csv_columns(&f, "data", &["t", "u", "y"], &["t", "u", "y"], "c").unwrap_err();
        assert!(e.message.contains("no column \"y\""), "{}", e.message);
        fs::write(&f, "t,u,y\n0,1,2\n0,abc,3\n").unwrap();
        let e = read_csv_columns(&f, "data", &["t", "u", "y"], &["t", "u", "y"], "c").unwrap_err();
        assert!(e.message.contains("line 3: column \"u\""), "{}", e.message);
        fs::write(&f, "t,u,y\n").unwrap();
        let e = read_csv_columns(&f, "data", &["t", "u", "y"], &["t", "u", "y"], "c").unwrap_err();
        assert!(e.message.contains("no rows"), "{}", e.message);
    }

    #[test]
    fn long_values_are_cut() {
        let long = "a".repeat(10_000);
        let c = cut(&long);
        assert!(c.len() < 100 && c.ends_with("(10000 characters)"), "{c}");
        assert_eq!(cut("short"), "short");
    }
}
