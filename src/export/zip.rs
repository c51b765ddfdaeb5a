//! A zip archive of stored (uncompressed) entries, all an FMU needs: local headers, the data,
//! the central directory and its end record (PKWARE APPNOTE, no ZIP64).

use flate2::Crc;

/// One entry of the archive.
struct Entry {
    name: String,
    crc: u32,
    size: u32,
    offset: u32,
}

fn u16le(out: &mut Vec<u8>, v: u16) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn u32le(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

/// The archive of `files` (name, content), in that order; `None` beyond 4 GiB or 65535 entries.
pub fn stored(files: &[(String, Vec<u8>)]) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    let mut entries = Vec::new();
    // 1980-01-01 00:00, the earliest DOS time: the archive does not depend on when it was made
    let (time, date) = (0u16, (1 << 5) | 1);
    for (name, data) in files {
        let mut crc = Crc::new();
        crc.update(data);
        let entry = Entry {
            name: name.clone(),
            crc: crc.sum(),
            size: u32::try_from(data.len()).ok()?,
            offset: u32::try_from(out.len()).ok()?,
        };
        let name_len = u16::try_from(name.len()).ok()?;
        u32le(&mut out, 0x0403_4b50);
        u16le(&mut out, 20); // version needed: 2.0
        u16le(&mut out, 0); // flags
        u16le(&mut out, 0); // stored
        u16le(&mut out, time);
        u16le(&mut out, date);
        u32le(&mut out, entry.crc);
        u32le(&mut out, entry.size);
        u32le(&mut out, entry.size);
        u16le(&mut out, name_len);
        u16le(&mut out, 0); // extra field
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(data);
        entries.push(entry);
    }
    let directory = u32::try_from(out.len()).ok()?;
    for e in &entries {
        u32le(&mut out, 0x0201_4b50);
        u16le(&mut out, 20); // made by
        u16le(&mut out, 20); // needed
        u16le(&mut out, 0);
        u16le(&mut out, 0);
        u16le(&mut out, time);
        u16le(&mut out, date);
        u32le(&mut out, e.crc);
        u32le(&mut out, e.size);
        u32le(&mut out, e.size);
        u16le(&mut out, u16::try_from(e.name.len()).ok()?);
        u16le(&mut out, 0); // extra
        u16le(&mut out, 0); // comment
        u16le(&mut out, 0); // disk
        u16le(&mut out, 0); // internal attributes
        u32le(&mut out, 0); // external attributes
        u32le(&mut out, e.offset);
        out.extend_from_slice(e.name.as_bytes());
    }
    let size = u32::try_from(out.len()).ok()? - directory;
    let count = u16::try_from(entries.len()).ok()?;
    u32le(&mut out, 0x0605_4b50);
    u16le(&mut out, 0);
    u16le(&mut out, 0);
    u16le(&mut out, count);
    u16le(&mut out, count);
    u32le(&mut out, size);
    u32le(&mut out, directory);
    u16le(&mut out, 0); // comment
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_of_the_check_string_and_record_layout() {
        // CRC-32 of "123456789" is 0xCBF43926 (the standard check value)
        let zip = stored(&[("a.txt".into(), b"123456789".to_vec())]).unwrap();
        assert_eq!(&zip[..4], &[0x50, 0x4b, 0x03, 0x04]);
        assert_eq!(&zip[14..18], &0xCBF4_3926u32.to_le_bytes());
        // local header 30 + name 5 + data 9; central 46 + 5; end 22
        assert_eq!(zip.len(), 30 + 5 + 9 + 46 + 5 + 22);
        let end = &zip[zip.len() - 22..];
        assert_eq!(&end[..4], &[0x50, 0x4b, 0x05, 0x06]);
        assert_eq!(u32::from_le_bytes(end[16..20].try_into().unwrap()), 44);
    }
}
