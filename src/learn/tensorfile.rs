//! Named f32/f64 arrays plus string metadata in one safetensors file, written atomically
//! (temporary file in the same directory, then rename), so a killed run never leaves a torn file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{Error, Result};

enum Data {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// A set of arrays to write.
#[derive(Default)]
pub struct TensorFileWriter {
    arrays: Vec<(String, Vec<usize>, Data)>,
    metadata: HashMap<String, String>,
}

impl TensorFileWriter {
    /// Adds an F32 array `name` of `shape` (row-major; `data.len()` must be the shape's product).
    pub fn f32(&mut self, name: impl Into<String>, shape: &[usize], data: Vec<f32>) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        self.arrays
            .push((name.into(), shape.to_vec(), Data::F32(data)));
    }
    /// Adds an F64 array `name` of `shape` (row-major; `data.len()` must be the shape's product).
    pub fn f64(&mut self, name: impl Into<String>, shape: &[usize], data: Vec<f64>) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        self.arrays
            .push((name.into(), shape.to_vec(), Data::F64(data)));
    }
    /// Sets metadata `key` (a later value for the same key replaces the earlier one).
    pub fn meta(&mut self, key: &str, value: impl Into<String>) {
        self.metadata.insert(key.into(), value.into());
    }

    /// Writes the file to `path` through a temporary file beside it and a rename, creating the
    /// parent directory if needed.
    pub fn write_atomic(&self, path: &Path) -> Result<()> {
        let io = |e: std::io::Error| Error::Io {
            path: path.to_path_buf(),
            source: e,
        };
        let bytes: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = self
            .arrays
            .iter()
            .map(|(n, s, d)| match d {
                Data::F32(v) => (
                    n.clone(),
                    Dtype::F32,
                    s.clone(),
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                ),
                Data::F64(v) => (
                    n.clone(),
                    Dtype::F64,
                    s.clone(),
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                ),
            })
            .collect();
        let views = bytes
            .iter()
            .map(|(n, dt, s, b)| {
                TensorView::new(*dt, s.clone(), b)
                    .map(|v| (n.clone(), v))
                    .map_err(|e| checkpoint_error(path, format!("{n}: {e:?}")))
            })
            .collect::<Result<Vec<_>>>()?;
        let buf = safetensors::serialize(views, &Some(self.metadata.clone()))
            .map_err(|e| checkpoint_error(path, format!("{e:?}")))?;
        let buf = sorted_header(buf);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let tmp = temp_path(path);
        std::fs::write(&tmp, &buf).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }
}

/// The file with its JSON header's keys in sorted order. The safetensors crate writes the
/// metadata in its `HashMap`'s order, which changes from one map to the next, so the same
/// arrays and metadata gave files that differ byte for byte; sorted, a seed's files are the same
/// bytes every time. The entries are the same, so the header keeps its length (and with it the
/// data offsets and the padding); a header that would not is left as written.
fn sorted_header(mut buf: Vec<u8>) -> Vec<u8> {
    let Some(n) = buf
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize)
        .filter(|&n| buf.len() >= 8 + n)
    else {
        return buf;
    };
    let header = &buf[8..8 + n];
    let content = header.len() - header.iter().rev().take_while(|&&c| c == b' ').count();
    // serde_json's maps are ordered by key (no `preserve_order`): writing the parsed header
    // back sorts every object's keys.
    let sorted = serde_json::from_slice::<serde_json::Value>(header)
        .and_then(|v| serde_json::to_vec(&v))
        .ok()
        .filter(|s| s.len() == content);
    if let Some(sorted) = sorted {
        buf[8..8 + content].copy_from_slice(&sorted);
    }
    buf
}

fn temp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}

/// An [`Error::Checkpoint`] about the file at `path`.
pub fn checkpoint_error(path: &Path, message: impl Into<String>) -> Error {
    Error::Checkpoint {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// A file read back into memory.
pub struct TensorFile {
    path: PathBuf,
    bytes: Vec<u8>,
    metadata: HashMap<String, String>,
}

impl TensorFile {
    /// Reads the whole file and its metadata; the tensors are decoded on access.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        let (_, meta) = SafeTensors::read_metadata(&bytes)
            .map_err(|e| checkpoint_error(path, format!("not a safetensors file: {e:?}")))?;
        let metadata = meta.metadata().clone().unwrap_or_default();
        Ok(Self {
            path: path.to_path_buf(),
            bytes,
            metadata,
        })
    }

    /// The file it was read from (named in its errors).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The tensor names, sorted.
    pub fn names(&self) -> Result<Vec<String>> {
        let st = SafeTensors::deserialize(&self.bytes)
            .map_err(|e| checkpoint_error(&self.path, format!("{e:?}")))?;
        let mut names: Vec<String> = st.names().into_iter().cloned().collect();
        names.sort();
        Ok(names)
    }

    /// A metadata entry; a missing key is an [`Error::Checkpoint`].
    pub fn meta(&self, key: &str) -> Result<&str> {
        self.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| checkpoint_error(&self.path, format!("metadata key '{key}' missing")))
    }

    /// A metadata entry that older files may lack.
    pub fn meta_opt(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    fn view(&self, name: &str, dtype: Dtype, len: usize) -> Result<Vec<u8>> {
        let st = SafeTensors::deserialize(&self.bytes)
            .map_err(|e| checkpoint_error(&self.path, format!("{e:?}")))?;
        let t = st
            .tensor(name)
            .map_err(|_| checkpoint_error(&self.path, format!("tensor '{name}' missing")))?;
        let n: usize = t.shape().iter().product();
        if t.dtype() != dtype || n != len {
            return Err(checkpoint_error(
                &self.path,
                format!(
                    "tensor '{name}' is {:?} × {n}, expected {dtype:?} × {len} (another task or network size?)",
                    t.dtype()
                ),
            ));
        }
        Ok(t.data().to_vec())
    }

    /// The array `name`, checked to hold `len` f32 values.
    pub fn f32(&self, name: &str, len: usize) -> Result<Vec<f32>> {
        let b = self.view(name, Dtype::F32, len)?;
        let v: Vec<f32> = b
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        finite(&self.path, name, v.iter().map(|x| *x as f64))?;
        Ok(v)
    }

    /// The array `name`, checked to hold `len` f64 values.
    pub fn f64(&self, name: &str, len: usize) -> Result<Vec<f64>> {
        let b = self.view(name, Dtype::F64, len)?;
        let v: Vec<f64> = b
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        finite(&self.path, name, v.iter().copied())?;
        Ok(v)
    }

    /// Shape of `name` (for arrays whose length is not known in advance).
    pub fn shape(&self, name: &str) -> Result<Vec<usize>> {
        let st = SafeTensors::deserialize(&self.bytes)
            .map_err(|e| checkpoint_error(&self.path, format!("{e:?}")))?;
        st.tensor(name)
            .map(|t| t.shape().to_vec())
            .map_err(|_| checkpoint_error(&self.path, format!("tensor '{name}' missing")))
    }
}

fn finite(path: &Path, name: &str, mut v: impl Iterator<Item = f64>) -> Result<()> {
    match v.position(|x| !x.is_finite()) {
        Some(i) => Err(checkpoint_error(
            path,
            format!("tensor '{name}' holds a non-finite value at index {i}"),
        )),
        None => Ok(()),
    }
}
