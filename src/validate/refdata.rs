//! Where the MuJoCo reference data lives and how it is read.
//!
//! The part the tests, `fidelity` and `crosscheck` need ships in `assets/refdata`, each file
//! gzip-compressed (`tools/pack_refdata.sh` writes it; provenance in the book's Hardening chapter). Any other
//! folder with the same layout, compressed or not, can be named by `$DEEPSAFEMPC_REFDATA`
//! (for example the full reference set, uncompressed).

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// `$DEEPSAFEMPC_REFDATA` when set, else the copy shipped in `assets/refdata`.
pub fn default_refdata_dir() -> PathBuf {
    match std::env::var_os("DEEPSAFEMPC_REFDATA") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/refdata"),
    }
}

/// The file at `path`, or its gzip-compressed sibling `path.gz`, whichever exists (the plain
/// file first).
pub fn resolve(path: &Path) -> Option<PathBuf> {
    if path.is_file() {
        return Some(path.to_path_buf());
    }
    let mut gz = path.as_os_str().to_owned();
    gz.push(".gz");
    let gz = PathBuf::from(gz);
    gz.is_file().then_some(gz)
}

/// Reads `path` as UTF-8 text, decompressing it when it (or only `path.gz`) is gzip.
pub fn read_text(path: &Path) -> Result<String> {
    let found = resolve(path).unwrap_or_else(|| path.to_path_buf());
    let io = |source| Error::Io {
        path: found.clone(),
        source,
    };
    let bytes = std::fs::read(&found).map_err(io)?;
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return String::from_utf8(bytes).map_err(|e| Error::Reference {
            path: found.clone(),
            message: format!("not UTF-8 text: {e}"),
        });
    }
    let mut text = String::new();
    flate2::read::GzDecoder::new(&bytes[..])
        .read_to_string(&mut text)
        .map_err(|e| Error::Reference {
            path: found.clone(),
            message: format!("damaged gzip stream: {e}"),
        })?;
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_plain_and_gzip_and_refuses_a_torn_stream() {
        use std::io::Write;
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        std::fs::write(dir.join("plain.json"), "{\"a\": 1}").unwrap();
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        enc.write_all(b"{\"b\": 2}").unwrap();
        let gz = enc.finish().unwrap();
        std::fs::write(dir.join("packed.json.gz"), &gz).unwrap();
        std::fs::write(dir.join("torn.json.gz"), &gz[..gz.len() / 2]).unwrap();
        assert_eq!(read_text(&dir.join("plain.json")).unwrap(), "{\"a\": 1}");
        assert_eq!(read_text(&dir.join("packed.json")).unwrap(), "{\"b\": 2}");
        assert!(matches!(
            read_text(&dir.join("torn.json")),
            Err(Error::Reference { .. })
        ));
        assert!(matches!(
            read_text(&dir.join("absent.json")),
            Err(Error::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
