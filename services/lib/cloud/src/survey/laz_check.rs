//! A LAZ file's sizes checked against the file before the decoder reads
//! them (the decoder reserves memory for what the file claims).

use std::io::{Read, Seek};
use std::path::Path;

use super::invalid;
use super::las_stream::las_err;
use crate::cloud::ReadError;

/// Most bytes of points one LAZ chunk may decompress to (256 MiB: 5·10⁶
/// points of 50 bytes; LASzip writes 50 000 a chunk).
const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// A LAZ file's chunks are what the file can hold, checked before the
/// decoder reads them: it reserves memory for the sizes the file gives
/// before it reads the bytes (a corrupt chunk count asked for 11-64 GB,
/// a layer size for 4 GB; no error path survives that). The chunk table
/// (its count first) lies within the file and its chunks between the
/// points' start and it; a chunk holds at most [`MAX_CHUNK_BYTES`] of
/// points; and a layered chunk's (LAS 1.4 formats) layers fit in its
/// bytes. Leaves `r` at the start; a plain LAS passes.
pub(super) fn laz_chunks_fit<R: Read + Seek>(path: &Path, r: &mut R) -> Result<(), ReadError> {
    use std::io::SeekFrom;
    let io = |cause: std::io::Error| match cause.kind() {
        std::io::ErrorKind::UnexpectedEof => {
            invalid(path, format!("the file ends early (truncated?): {cause}"))
        }
        _ => ReadError::Io {
            path: path.to_path_buf(),
            cause,
        },
    };
    let corrupt = |what: String| invalid(path, format!("{what} (a corrupt LAZ file?)"));
    let len = r.seek(SeekFrom::End(0)).map_err(io)?;
    r.seek(SeekFrom::Start(0)).map_err(io)?;
    // The header and LASzip VLR as the reader itself parses them (a
    // corrupt file's raw fields can point elsewhere than the reader reads).
    let h = las::Header::new(&mut *r).map_err(|e| las_err(path, e))?;
    let start = r.stream_position().map_err(io)?;
    if !h.point_format().is_compressed {
        return r.seek(SeekFrom::Start(0)).map(|_| ()).map_err(io);
    }
    // No LASzip VLR, or an unreadable one: the reader says so itself.
    let Ok(vlr) = h.laz_vlr() else {
        return r.seek(SeekFrom::Start(0)).map(|_| ()).map_err(io);
    };
    // The items (the record's parts) make up the record.
    let items: u64 = vlr.items().iter().map(|i| u64::from(i.size())).sum();
    let record = u64::from(h.point_format().len());
    if items == 0 || items != record {
        return Err(corrupt(format!(
            "its LASzip items make records of {items} bytes, its header of {record}"
        )));
    }
    let mut word = [0u8; 8];
    let mut read = |r: &mut R, pos: SeekFrom, n: usize| -> Result<u64, ReadError> {
        r.seek(pos).map_err(io)?;
        r.read_exact(&mut word[..n]).map_err(io)?;
        let mut v = [0u8; 8];
        v[..n].copy_from_slice(&word[..n]);
        Ok(u64::from_le_bytes(v))
    };
    if start.saturating_add(8) > len {
        return r.seek(SeekFrom::Start(0)).map(|_| ()).map_err(io);
    }
    // Where the table is: after the offset to it at the start of the
    // points, or (a writer that could not go back) in the last 8 bytes.
    let mut table = read(r, SeekFrom::Start(start), 8)? as i64;
    if table <= start as i64 {
        table = read(r, SeekFrom::End(-8), 8)? as i64;
    }
    if table <= start as i64 || (table as u64).saturating_add(8) > len {
        // No table: the reader says so itself.
        return r.seek(SeekFrom::Start(0)).map(|_| ()).map_err(io);
    }
    let table = table as u64;
    let chunks = read(r, SeekFrom::Start(table + 4), 4)?;
    let points = h.number_of_points();
    if chunks > points.max(1) || chunks.saturating_mul(record) > len {
        return Err(corrupt(format!(
            "the LAZ chunk table lists {chunks} chunks: more than {points} points in {len} bytes \
             can fill"
        )));
    }
    r.seek(SeekFrom::Start(start)).map_err(io)?;
    let entries = laz::laszip::ChunkTable::read_from(&mut *r, &vlr)
        .map_err(|e| corrupt(format!("its chunk table is unreadable: {e}")))?;
    if !vlr.uses_variable_size_chunks()
        && u64::from(vlr.chunk_size()).saturating_mul(record) > MAX_CHUNK_BYTES
    {
        return Err(corrupt(format!(
            "chunks of {} points of {record} bytes: more than {MAX_CHUNK_BYTES} bytes",
            vlr.chunk_size()
        )));
    }
    // A layered chunk: the first point raw, a count, then a size a layer.
    let layered = vlr.items().first().is_some_and(|i| i.version() >= 3);
    let first_point = items;
    let layers: u64 = vlr
        .items()
        .iter()
        .map(|i| match i.item_type() {
            laz::LazItemType::Point14 => 9,
            laz::LazItemType::RGBNIR14 => 2,
            laz::LazItemType::Byte14(n) => u64::from(n),
            _ => 1,
        })
        .sum();
    let mut at = start + 8;
    for (k, e) in entries.as_ref().iter().enumerate() {
        let end = at.saturating_add(e.byte_count);
        if end > table {
            return Err(corrupt(format!(
                "chunk {k} of {chunks} ends at byte {end}, past the chunk table at {table}"
            )));
        }
        if vlr.uses_variable_size_chunks() && e.point_count.saturating_mul(record) > MAX_CHUNK_BYTES
        {
            return Err(corrupt(format!(
                "chunk {k} holds {} points of {record} bytes: more than {MAX_CHUNK_BYTES} bytes",
                e.point_count
            )));
        }
        let head = first_point + 4 + 4 * layers;
        if layered && e.byte_count >= head {
            r.seek(SeekFrom::Start(at + first_point + 4)).map_err(io)?;
            let mut sizes = 0u64;
            for _ in 0..layers {
                let mut b = [0u8; 4];
                r.read_exact(&mut b).map_err(io)?;
                sizes += u64::from(u32::from_le_bytes(b));
            }
            if sizes > e.byte_count - head {
                return Err(corrupt(format!(
                    "chunk {k}'s layers hold {sizes} bytes, its {} bytes fewer",
                    e.byte_count
                )));
            }
        }
        at = end;
    }
    r.seek(SeekFrom::Start(0)).map_err(io)?;
    Ok(())
}
