//! Reading the entries of a ZIP archive (an FMU): stored and deflated entries, no ZIP64, no
//! encryption. Names are checked before anything is written: nothing lands outside the folder.

use std::io::Read;
use std::path::{Component, Path, PathBuf};

/// The most an FMU may unpack to, bytes (all entries together).
pub const MAX_UNPACKED_BYTES: u64 = 4 << 30;

fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

/// One file of the archive.
#[derive(Debug)]
pub struct Entry {
    /// Its name inside the archive (`/`-separated).
    pub name: String,
    /// 0: stored, 8: deflated.
    method: u16,
    compressed: u64,
    size: u64,
    /// Offset of its local header.
    local: u64,
}

/// The entries of the archive `bytes` (its central directory), or why it is not a ZIP this
/// reader takes.
pub fn entries(bytes: &[u8]) -> Result<Vec<Entry>, String> {
    let not_zip =
        || "not a ZIP archive (an FMU is one): no end-of-central-directory record".to_string();
    // the end record is the last 22 bytes, or further back by a comment of ≤ 65535 bytes
    let lowest = bytes.len().saturating_sub(22 + 65535);
    let end = (lowest..=bytes.len().saturating_sub(22))
        .rev()
        .find(|&i| u32_at(bytes, i) == Some(0x0605_4b50))
        .ok_or_else(not_zip)?;
    let count = u16_at(bytes, end + 10).ok_or_else(not_zip)? as usize;
    let mut at = u32_at(bytes, end + 16).ok_or_else(not_zip)? as usize;
    if count == 0xFFFF || at == 0xFFFF_FFFF {
        return Err("a ZIP64 archive: not supported (re-pack the FMU without ZIP64)".into());
    }
    let short =
        || "a truncated or damaged ZIP archive (its central directory is cut off)".to_string();
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        if u32_at(bytes, at) != Some(0x0201_4b50) {
            return Err(short());
        }
        let flags = u16_at(bytes, at + 8).ok_or_else(short)?;
        let method = u16_at(bytes, at + 10).ok_or_else(short)?;
        let compressed = u32_at(bytes, at + 20).ok_or_else(short)? as u64;
        let size = u32_at(bytes, at + 24).ok_or_else(short)? as u64;
        let n = u16_at(bytes, at + 28).ok_or_else(short)? as usize;
        let extra = u16_at(bytes, at + 30).ok_or_else(short)? as usize;
        let comment = u16_at(bytes, at + 32).ok_or_else(short)? as usize;
        let local = u32_at(bytes, at + 42).ok_or_else(short)? as u64;
        let name = bytes.get(at + 46..at + 46 + n).ok_or_else(short)?;
        let name = String::from_utf8_lossy(name).into_owned();
        if flags & 1 != 0 {
            return Err(format!("{name}: an encrypted entry"));
        }
        out.push(Entry {
            name,
            method,
            compressed,
            size,
            local,
        });
        at += 46 + n + extra + comment;
    }
    Ok(out)
}

/// The bytes of `e`.
pub fn read(bytes: &[u8], e: &Entry) -> Result<Vec<u8>, String> {
    let bad = || format!("{}: its local header is damaged", e.name);
    let at = usize::try_from(e.local).map_err(|_| bad())?;
    if u32_at(bytes, at) != Some(0x0403_4b50) {
        return Err(bad());
    }
    let n = u16_at(bytes, at + 26).ok_or_else(bad)? as usize;
    let extra = u16_at(bytes, at + 28).ok_or_else(bad)? as usize;
    let start = at + 30 + n + extra;
    let data = usize::try_from(e.compressed)
        .ok()
        .and_then(|c| bytes.get(start..start.checked_add(c)?))
        .ok_or_else(|| format!("{}: cut off", e.name))?;
    let out = match e.method {
        0 => data.to_vec(),
        8 => {
            let mut out = Vec::with_capacity(e.size.min(1 << 28) as usize);
            flate2::read::DeflateDecoder::new(data)
                .take(e.size + 1)
                .read_to_end(&mut out)
                .map_err(|err| format!("{}: cannot inflate: {err}", e.name))?;
            out
        }
        m => {
            return Err(format!(
                "{}: compression method {m} (only stored and deflated are read)",
                e.name
            ))
        }
    };
    if out.len() as u64 != e.size {
        return Err(format!(
            "{}: {} bytes unpacked where the archive says {}",
            e.name,
            out.len(),
            e.size
        ));
    }
    Ok(out)
}

/// `name` as a relative path inside the folder, or `None` for one that would leave it
/// (absolute, `..`) or name a folder.
fn inside(name: &str) -> Option<PathBuf> {
    if name.ends_with('/') || name.contains('\\') {
        return None;
    }
    let p = Path::new(name);
    p.components()
        .all(|c| matches!(c, Component::Normal(_)))
        .then(|| p.to_owned())
}

/// Unpacks every file of the archive `bytes` into `dir` (which exists).
pub fn unpack(bytes: &[u8], dir: &Path) -> Result<(), String> {
    let all = entries(bytes)?;
    let total: u64 = all.iter().map(|e| e.size).sum();
    if total > MAX_UNPACKED_BYTES {
        return Err(format!(
            "it would unpack to {total} bytes (at most {MAX_UNPACKED_BYTES})"
        ));
    }
    for e in &all {
        if e.name.ends_with('/') {
            continue;
        }
        let rel = inside(&e.name)
            .ok_or_else(|| format!("{}: an entry name that leaves the archive's folder", e.name))?;
        let to = dir.join(rel);
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|err| format!("cannot create {}: {err}", parent.display()))?;
        }
        std::fs::write(&to, read(bytes, e)?)
            .map_err(|err| format!("cannot write {}: {err}", to.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// A ZIP of `files`, each deflated or stored, as the usual tools write it.
    pub(crate) fn zip_of(files: &[(&str, &[u8], bool)]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut central = Vec::new();
        for (name, data, deflate) in files {
            let packed = match deflate {
                true => {
                    let mut z =
                        flate2::write::DeflateEncoder::new(vec![], flate2::Compression::default());
                    z.write_all(data).unwrap();
                    z.finish().unwrap()
                }
                false => data.to_vec(),
            };
            let method: u16 = if *deflate { 8 } else { 0 };
            let offset = out.len() as u32;
            let head = |v: &mut Vec<u8>| {
                v.extend_from_slice(&20u16.to_le_bytes());
                v.extend_from_slice(&0u16.to_le_bytes());
                v.extend_from_slice(&method.to_le_bytes());
                v.extend_from_slice(&[0; 8]); // time, date, crc (unchecked)
                v.extend_from_slice(&(packed.len() as u32).to_le_bytes());
                v.extend_from_slice(&(data.len() as u32).to_le_bytes());
                v.extend_from_slice(&(name.len() as u16).to_le_bytes());
                v.extend_from_slice(&0u16.to_le_bytes());
            };
            out.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
            head(&mut out);
            out.extend_from_slice(name.as_bytes());
            out.extend_from_slice(&packed);
            central.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
            central.extend_from_slice(&20u16.to_le_bytes());
            head(&mut central);
            central.extend_from_slice(&[0; 10]); // comment, disk, attributes
            central.extend_from_slice(&offset.to_le_bytes());
            central.extend_from_slice(name.as_bytes());
        }
        let at = out.len() as u32;
        out.extend_from_slice(&central);
        out.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
        out.extend_from_slice(&[0; 4]);
        out.extend_from_slice(&(files.len() as u16).to_le_bytes());
        out.extend_from_slice(&(files.len() as u16).to_le_bytes());
        out.extend_from_slice(&(central.len() as u32).to_le_bytes());
        out.extend_from_slice(&at.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out
    }

    #[test]
    fn stored_and_deflated_entries_unpack_to_their_bytes() {
        let text = b"<fmiModelDescription/> ".repeat(100);
        let z = zip_of(&[
            ("modelDescription.xml", &text, true),
            ("resources/a.txt", b"abc", false),
        ]);
        let dir = std::env::temp_dir().join(format!("ehatune-zip-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        unpack(&z, &dir).unwrap();
        assert_eq!(
            std::fs::read(dir.join("modelDescription.xml")).unwrap(),
            text
        );
        assert_eq!(std::fs::read(dir.join("resources/a.txt")).unwrap(), b"abc");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn archives_that_are_not_zips_or_leave_the_folder_are_refused() {
        assert!(entries(b"not a zip at all")
            .unwrap_err()
            .contains("not a ZIP"));
        let z = zip_of(&[("../evil.so", b"x", false)]);
        let dir = std::env::temp_dir();
        assert!(unpack(&z, &dir).unwrap_err().contains("leaves the archive"));
        let z = zip_of(&[("/etc/evil", b"x", false)]);
        assert!(unpack(&z, &dir).unwrap_err().contains("leaves the archive"));
        let mut z = zip_of(&[("a", b"abc", false)]);
        z.truncate(z.len() - 30);
        assert!(entries(&z).is_err());
    }
}
