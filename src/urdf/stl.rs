//! Binary STL files told by their size. A binary STL is an 80-byte header, a triangle count
//! `n` and `n` records of 50 bytes: `84 + 50 n` bytes whatever its header says. Some exporters
//! (SolidWorks among them) begin that header with `solid`, the word that opens an ASCII STL,
//! and the mesh loader then reads the file as text and fails. Such a file is handed to the
//! loader as a copy whose header is blank.

use std::borrow::Cow;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Bytes before the first triangle: the header and the triangle count.
const TRIANGLES_START: usize = 84;
/// Bytes of one triangle record: normal, three vertices (12 f32) and a 2-byte attribute.
const TRIANGLE_BYTES: usize = 50;

/// Whether `bytes` are a binary STL whose header would be taken for an ASCII one's: the size
/// is that of its triangle count, the header begins with `solid`, and the bytes are not all
/// text (an ASCII STL is).
pub fn is_binary_with_solid_header(bytes: &[u8]) -> bool {
    if bytes.len() < TRIANGLES_START {
        return false;
    }
    let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    let sized = count
        .checked_mul(TRIANGLE_BYTES)
        .and_then(|b| b.checked_add(TRIANGLES_START))
        == Some(bytes.len());
    sized && bytes[..80].trim_ascii_start().starts_with(b"solid") && !bytes.is_ascii()
}

/// The path to give the mesh loader for the file at `path`: itself, or for a binary STL
/// whose header begins with `solid`, a copy with a blank header in the temporary directory
/// (named by its contents, so that every load of the same file shares one copy).
pub fn readable(path: &Path) -> std::io::Result<Cow<'_, Path>> {
    let is_stl = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("stl"));
    if !is_stl {
        return Ok(Cow::Borrowed(path));
    }
    let bytes = std::fs::read(path)?;
    if !is_binary_with_solid_header(&bytes) {
        return Ok(Cow::Borrowed(path));
    }
    let copy = copy_path(&bytes);
    if !copy.is_file() {
        let mut fixed = bytes;
        fixed[..80].copy_from_slice(&[b' '; 80]);
        let dir = copy.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir)?;
        // Written whole under a name of this process's, then renamed: a concurrent load of
        // the same file never reads a partial copy.
        let partial = dir.join(format!(".{}.{}", std::process::id(), unique()));
        std::fs::File::create(&partial)?.write_all(&fixed)?;
        std::fs::rename(&partial, &copy)?;
    }
    Ok(Cow::Owned(copy))
}

/// Where the blank-header copy of a file with these bytes lives.
fn copy_path(bytes: &[u8]) -> PathBuf {
    use std::hash::{Hash, Hasher};
    // SipHash with fixed keys: the same bytes give the same name in every process.
    let mut h = std::collections::hash_map::DefaultHasher::new();
    bytes.hash(&mut h);
    std::env::temp_dir().join("pathint-stl").join(format!(
        "{:016x}-{}.stl",
        h.finish(),
        bytes.len()
    ))
}

/// A number no other call of this process returns.
fn unique() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A binary STL of `n` triangles with the given header start.
    fn binary(header: &[u8], n: u32) -> Vec<u8> {
        let mut b = vec![0u8; 80];
        b[..header.len()].copy_from_slice(header);
        b.extend_from_slice(&n.to_le_bytes());
        for t in 0..n {
            for k in 0..12 {
                b.extend_from_slice(&(0.5 * (t + k) as f32 + 0.25).to_le_bytes());
            }
            b.extend_from_slice(&[0, 0]);
        }
        b
    }

    #[test]
    fn a_binary_file_is_told_by_its_size_not_its_header() {
        assert!(is_binary_with_solid_header(&binary(b"solid part1", 2)));
        assert!(is_binary_with_solid_header(&binary(b"  solid", 1)));
        assert!(!is_binary_with_solid_header(&binary(b"binary", 2)));
        // One byte more or less than its triangle count says: not a binary STL.
        let mut long = binary(b"solid x", 2);
        long.push(0);
        assert!(!is_binary_with_solid_header(&long));
        let ascii = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n\
                      vertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        assert!(!is_binary_with_solid_header(ascii));
    }
}
