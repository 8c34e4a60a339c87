//! The MCAP file itself, written here rather than by the `mcap` crate's writer (issue #8).
//!
//! `mcap::Writer` fed every message to a streaming zstd encoder as seven small writes (opcode,
//! length, four header fields, data) and compressed with an unknown source size; that was
//! half of a recorded tick's cost. Here a chunk's records are assembled uncompressed in one
//! buffer (the calling thread writes each message record whole, header included:
//! `begin_message` / `end_message`), and closing the chunk compresses that buffer with one
//! zstd call. The file is the same MCAP: a header, zstd chunks (the first one holds the
//! schemas and channels), message indexes after each chunk, metadata records, and on
//! `finish` the data end record, the summary (schemas, channels, statistics, chunk and
//! metadata indexes, summary offsets) and the footer, with every CRC the format has (data
//! section, each chunk's uncompressed records, summary section). Nothing is written out
//! between chunks, so a file cut short by a kill is readable up to its last closed chunk.
//!
//! Format: <https://mcap.dev/spec>. `tests/record.rs` reads the files back with the `mcap`
//! crate (CRCs checked, every message index entry followed) and `tests/record_check.py` with
//! Python's official `mcap` package.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, Write};

/// The first and last 8 bytes of an MCAP file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Record opcodes.
mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// The zstd level of the chunks: a negative ("fast") level, still plain zstd to every reader.
/// When the other core is busy a recorded run pays for the compression in full, and there
/// level -3 took 10-15% off the recorder's CPU time against level 1 (one-world `tamp sim`,
/// 255 ticks), for files about 18% larger (JSON still compresses about 20:1).
pub const ZSTD_LEVEL: i32 = -3;

/// A chunk is closed before it grows past this many uncompressed bytes (chunks are normally
/// closed every `FLUSH_TICKS` ticks, about 130 KB; this bounds one full of search trees).
const CHUNK_LIMIT: usize = 4 << 20;

/// Bytes of a message record before its data: opcode, length, channel id, sequence, log time,
/// publish time.
pub const MESSAGE_HEAD: usize = 1 + 8 + 2 + 4 + 8 + 8;

fn put_u16(out: &mut Vec<u8>, v: u16) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_u64(out: &mut Vec<u8>, v: u64) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn len_u32(n: usize) -> u32 {
    u32::try_from(n).expect("an MCAP string, map or array under 4 GiB")
}

/// A string or byte array with its `u32` length.
fn put_bytes(out: &mut Vec<u8>, s: &[u8]) {
    put_u32(out, len_u32(s.len()));
    out.extend_from_slice(s);
}

/// Starts a record; returns where its length goes (`end_record` writes it).
fn begin_record(out: &mut Vec<u8>, opcode: u8) -> usize {
    out.push(opcode);
    let at = out.len();
    out.extend_from_slice(&[0; 8]);
    at
}

fn end_record(out: &mut [u8], at: usize) {
    let len = (out.len() - at - 8) as u64;
    out[at..at + 8].copy_from_slice(&len.to_le_bytes());
}

/// Starts a map or array with a `u32` byte length; returns where the length goes.
fn begin_u32_len(out: &mut Vec<u8>) -> usize {
    let at = out.len();
    out.extend_from_slice(&[0; 4]);
    at
}

fn end_u32_len(out: &mut [u8], at: usize) {
    let len = len_u32(out.len() - at - 4);
    out[at..at + 4].copy_from_slice(&len.to_le_bytes());
}

/// Starts a message record at the end of `out`: room for its head, which `end_message` fills
/// once the data (the JSON) has been appended. Returns the record's start.
#[inline]
pub fn begin_message(out: &mut Vec<u8>) -> usize {
    let start = out.len();
    out.extend_from_slice(&[0; MESSAGE_HEAD]);
    start
}

/// Fills the head of the message record at `start` (the data runs to the end of `out`);
/// publish time = log time.
#[inline]
pub fn end_message(out: &mut [u8], start: usize, channel_id: u16, sequence: u32, log_time: u64) {
    let len = (out.len() - start - 9) as u64;
    let head = &mut out[start..start + MESSAGE_HEAD];
    head[0] = op::MESSAGE;
    head[1..9].copy_from_slice(&len.to_le_bytes());
    head[9..11].copy_from_slice(&channel_id.to_le_bytes());
    head[11..15].copy_from_slice(&sequence.to_le_bytes());
    head[15..23].copy_from_slice(&log_time.to_le_bytes());
    head[23..31].copy_from_slice(&log_time.to_le_bytes());
}

/// A schema: name, encoding, data.
pub struct SchemaDef<'a> {
    pub name: &'a str,
    pub encoding: &'a str,
    pub data: &'a [u8],
}

/// A channel: topic, message encoding, and its schema as an index into the schemas.
pub struct ChannelDef<'a> {
    pub topic: &'a str,
    pub message_encoding: &'a str,
    pub schema: usize,
}

/// Schema ids are 1, 2, ... in the order given (0 means "no schema" in MCAP).
fn schema_id(index: usize) -> u16 {
    u16::try_from(index + 1).expect("under 65535 schemas")
}

/// Channel ids are 1, 2, ... in the order given (`channel_id`).
pub fn channel_id(index: usize) -> u16 {
    u16::try_from(index + 1).expect("under 65535 channels")
}

/// Where the message of a batch starts and what the indexes need of it.
#[derive(Clone, Copy, Debug)]
pub struct MessageAt {
    /// Index of the channel (as given to `Mcap::create`).
    pub channel: u8,
    pub log_time: u64,
    /// The record's offset in its batch.
    pub at: u32,
}

/// What a finished file leaves for the next one: its zstd context (with its memory, which a
/// fresh context first touches page by page).
pub struct Leftovers {
    zstd: zstd::bulk::Compressor<'static>,
}

/// An MCAP file being written.
pub struct Mcap {
    /// `None` once finished (closed).
    file: Option<File>,
    /// Bytes not yet in the file (records of closed chunks, metadata; at first the header).
    pending: Vec<u8>,
    /// Bytes already in the file.
    written: u64,
    /// CRC of the data section so far (every byte once it leaves `pending`).
    data_crc: crc32fast::Hasher,
    /// The schema and channel records (the first chunk holds them; the summary repeats them).
    schema_records: Vec<u8>,
    channel_records: Vec<u8>,
    schemas: usize,
    channels: usize,

    /// The open chunk's records, uncompressed, and their CRC so far.
    chunk: Vec<u8>,
    chunk_crc: crc32fast::Hasher,
    /// Per channel: the open chunk's (log time, offset) of each message.
    index: Vec<Vec<(u64, u64)>>,
    /// (first, last) log time in the open chunk.
    chunk_bounds: Option<(u64, u64)>,
    /// Made when the first chunk closes, unless given (`set_compressor`).
    zstd: Option<zstd::bulk::Compressor<'static>>,
    /// (channel id, offset) of each message index after the chunk being closed.
    index_offsets: Vec<(u16, u64)>,

    /// Summary material: the chunk and metadata index records.
    chunk_indexes: Vec<u8>,
    chunk_count: u32,
    metadata_indexes: Vec<u8>,
    metadata_count: u32,
    /// Metadata records waiting for the open chunk to close, and their names.
    deferred: Vec<u8>,
    deferred_names: Vec<String>,
    /// Per channel: messages written.
    counts: Vec<u64>,
    bounds: Option<(u64, u64)>,
}

fn finished() -> io::Error {
    io::Error::other("the MCAP file is finished")
}

fn widen(bounds: Option<(u64, u64)>, t: u64) -> Option<(u64, u64)> {
    Some(bounds.map_or((t, t), |(a, b)| (a.min(t), b.max(t))))
}

impl Mcap {
    /// Starts the file: magic, header, and the schema and channel records (written out with the
    /// first chunk). They stand outside the chunks, uncompressed: they are constant text (most
    /// of it the official Foxglove schemas), which compressed cold made the first chunk of a
    /// recording its slowest; the summary repeats them, as the format wants.
    pub fn create(
        file: File,
        library: &str,
        schemas: &[SchemaDef],
        channels: &[ChannelDef],
        leftovers: Option<Leftovers>,
    ) -> io::Result<Mcap> {
        let zstd = leftovers.map(|l| l.zstd);
        assert!(channels.len() <= usize::from(u8::MAX), "channel indexes are u8");
        let mut pending = Vec::with_capacity(64 * 1024);
        pending.extend_from_slice(MAGIC);
        let at = begin_record(&mut pending, op::HEADER);
        put_bytes(&mut pending, b""); // profile
        put_bytes(&mut pending, library.as_bytes());
        end_record(&mut pending, at);

        let mut schema_records = Vec::with_capacity(schemas.iter().map(|s| s.data.len() + 64).sum());
        for (i, s) in schemas.iter().enumerate() {
            let at = begin_record(&mut schema_records, op::SCHEMA);
            put_u16(&mut schema_records, schema_id(i));
            put_bytes(&mut schema_records, s.name.as_bytes());
            put_bytes(&mut schema_records, s.encoding.as_bytes());
            put_bytes(&mut schema_records, s.data);
            end_record(&mut schema_records, at);
        }
        let mut channel_records = Vec::with_capacity(64 * channels.len());
        for (i, c) in channels.iter().enumerate() {
            assert!(c.schema < schemas.len(), "channel {} has no schema", c.topic);
            let at = begin_record(&mut channel_records, op::CHANNEL);
            put_u16(&mut channel_records, channel_id(i));
            put_u16(&mut channel_records, schema_id(c.schema));
            put_bytes(&mut channel_records, c.topic.as_bytes());
            put_bytes(&mut channel_records, c.message_encoding.as_bytes());
            put_u32(&mut channel_records, 0); // metadata: an empty map
            end_record(&mut channel_records, at);
        }
        pending.extend_from_slice(&schema_records);
        pending.extend_from_slice(&channel_records);
        Ok(Mcap {
            file: Some(file),
            pending,
            written: 0,
            data_crc: crc32fast::Hasher::new(),
            schema_records,
            channel_records,
            schemas: schemas.len(),
            channels: channels.len(),
            chunk: Vec::new(),
            chunk_crc: crc32fast::Hasher::new(),
            index: vec![Vec::new(); channels.len()],
            chunk_bounds: None,
            zstd,
            index_offsets: Vec::with_capacity(channels.len()),
            chunk_indexes: Vec::new(),
            chunk_count: 0,
            metadata_indexes: Vec::new(),
            metadata_count: 0,
            deferred: Vec::new(),
            deferred_names: Vec::new(),
            counts: vec![0; channels.len()],
            bounds: None,
        })
    }

    /// The file position of the next byte.
    fn pos(&self) -> u64 {
        self.written + self.pending.len() as u64
    }

    /// Ends the writer (after `finish`, or after a failure), keeping what the next file can use.
    pub fn into_leftovers(self) -> Option<Leftovers> {
        self.zstd.map(|zstd| Leftovers { zstd })
    }

    /// A zstd context at level `ZSTD_LEVEL`, to make ahead of the first chunk (its making and
    /// first use touch code and memory that nothing else does).
    pub fn compressor(leftovers: Option<Leftovers>) -> io::Result<Leftovers> {
        match leftovers {
            Some(l) => Ok(l),
            None => Ok(Leftovers {
                zstd: zstd::bulk::Compressor::new(ZSTD_LEVEL)?,
            }),
        }
    }

    /// Uses `l`'s zstd context for the chunks.
    pub fn set_compressor(&mut self, l: Leftovers) {
        self.zstd = Some(l.zstd);
    }

    /// Adds a batch of message records (written with `begin_message` / `end_message`, back to
    /// back) to the open chunk;
    /// `messages` says where each message starts; `crc`, the batch's CRC-32 where the caller
    /// computed it (it still has the bytes in its cache). A batch that opens a chunk becomes
    /// the chunk (no copy). Returns an empty buffer for the next batch (the chunk's old one, or
    /// the batch).
    pub fn messages(
        &mut self,
        mut data: Vec<u8>,
        messages: &[MessageAt],
        crc: Option<u32>,
    ) -> io::Result<Vec<u8>> {
        if !self.chunk.is_empty() && self.chunk.len() + data.len() > CHUNK_LIMIT {
            self.close_chunk()?;
        }
        let base = self.chunk.len() as u64;
        match crc {
            Some(crc) => self
                .chunk_crc
                .combine(&crc32fast::Hasher::new_with_initial_len(crc, data.len() as u64)),
            None => self.chunk_crc.update(&data),
        }
        if self.chunk.is_empty() {
            std::mem::swap(&mut self.chunk, &mut data);
        } else {
            self.chunk.extend_from_slice(&data);
        }
        for m in messages {
            let c = usize::from(m.channel);
            self.index[c].push((m.log_time, base + u64::from(m.at)));
            self.counts[c] += 1;
            self.chunk_bounds = widen(self.chunk_bounds, m.log_time);
        }
        data.clear();
        Ok(data)
    }

    /// Closes the open chunk (if it holds anything): compresses its records with one zstd
    /// call and appends the chunk record and its message indexes to `pending`.
    fn close_chunk(&mut self) -> io::Result<()> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let (start, end) = match self.chunk_bounds.take() {
            Some((a, b)) => {
                self.bounds = widen(widen(self.bounds, a), b);
                (a, b)
            }
            None => (0, 0),
        };
        let uncompressed = self.chunk.len() as u64;
        let crc = std::mem::take(&mut self.chunk_crc).finalize();
        let chunk_start = self.pos();

        let p = &mut self.pending;
        let at = begin_record(p, op::CHUNK);
        put_u64(p, start);
        put_u64(p, end);
        put_u64(p, uncompressed);
        put_u32(p, crc);
        put_bytes(p, b"zstd");
        let records_len_at = p.len();
        put_u64(p, 0);
        let data_at = p.len();
        p.reserve(zstd::zstd_safe::compress_bound(self.chunk.len()));
        let mut cursor = io::Cursor::new(&mut *p);
        cursor.set_position(data_at as u64);
        let zstd = match &mut self.zstd {
            Some(z) => z,
            None => self.zstd.insert(zstd::bulk::Compressor::new(ZSTD_LEVEL)?),
        };
        let compressed = zstd.compress_to_buffer(&self.chunk, &mut cursor)?;
        debug_assert_eq!(p.len(), data_at + compressed);
        p[records_len_at..data_at].copy_from_slice(&(compressed as u64).to_le_bytes());
        end_record(p, at);
        let chunk_len = self.pos() - chunk_start;

        let index_start = self.pos();
        self.index_offsets.clear();
        for (c, entries) in self.index.iter_mut().enumerate() {
            if entries.is_empty() {
                continue;
            }
            let offset = self.written + self.pending.len() as u64;
            self.index_offsets.push((channel_id(c), offset));
            let p = &mut self.pending;
            let at = begin_record(p, op::MESSAGE_INDEX);
            put_u16(p, channel_id(c));
            put_u32(p, len_u32(16 * entries.len()));
            for &(t, o) in entries.iter() {
                put_u64(p, t);
                put_u64(p, o);
            }
            end_record(p, at);
            entries.clear();
        }
        let index_len = self.pos() - index_start;

        let s = &mut self.chunk_indexes;
        let at = begin_record(s, op::CHUNK_INDEX);
        put_u64(s, start);
        put_u64(s, end);
        put_u64(s, chunk_start);
        put_u64(s, chunk_len);
        let map = begin_u32_len(s);
        for &(id, offset) in &self.index_offsets {
            put_u16(s, id);
            put_u64(s, offset);
        }
        end_u32_len(s, map);
        put_u64(s, index_len);
        put_bytes(s, b"zstd");
        put_u64(s, compressed as u64);
        put_u64(s, uncompressed);
        end_record(s, at);
        self.chunk_count += 1;
        self.chunk.clear();
        self.write_deferred();
        Ok(())
    }

    /// A metadata record. Metadata lives outside chunks; rather than close the open chunk
    /// (the run info comes right after the schemas: that made a small first chunk, one more
    /// zstd call), the record follows the open chunk when it closes.
    pub fn metadata(&mut self, name: &str, map: &BTreeMap<String, String>) {
        let p = &mut self.deferred;
        let at = begin_record(p, op::METADATA);
        put_bytes(p, name.as_bytes());
        let m = begin_u32_len(p);
        for (k, v) in map {
            put_bytes(p, k.as_bytes());
            put_bytes(p, v.as_bytes());
        }
        end_u32_len(p, m);
        end_record(p, at);
        self.deferred_names.push(name.to_string());
    }

    /// Appends the metadata records held back by `metadata`, and their indexes.
    fn write_deferred(&mut self) {
        let mut at = 0;
        for name in std::mem::take(&mut self.deferred_names) {
            let len = 9 + u64::from_le_bytes(self.deferred[at + 1..at + 9].try_into().expect("8 bytes"));
            let offset = self.pos();
            let record = &self.deferred[at..at + len as usize];
            self.pending.extend_from_slice(record);
            at += len as usize;
            let s = &mut self.metadata_indexes;
            let i = begin_record(s, op::METADATA_INDEX);
            put_u64(s, offset);
            put_u64(s, len);
            put_bytes(s, name.as_bytes());
            end_record(s, i);
            self.metadata_count += 1;
        }
        self.deferred.clear();
    }

    /// Writes `pending` to the file (one write), adding it to the data section's CRC.
    fn write_pending(&mut self) -> io::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        self.data_crc.update(&self.pending);
        self.file
            .as_mut()
            .ok_or_else(finished)?
            .write_all(&self.pending)?;
        self.written += self.pending.len() as u64;
        self.pending.clear();
        Ok(())
    }

    /// Closes the open chunk and writes everything so far to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        self.write_deferred();
        self.write_pending()
    }

    /// Closes the open chunk, writes the data end, the summary and the footer, and closes the
    /// file. The buffers and the zstd context go when the `Mcap` is dropped.
    pub fn finish(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        self.write_deferred();
        self.data_crc.update(&self.pending);
        let data_crc = std::mem::take(&mut self.data_crc).finalize();
        let p = &mut self.pending;
        let at = begin_record(p, op::DATA_END);
        put_u32(p, data_crc);
        end_record(p, at);

        let summary_from = self.pending.len();
        let summary_start = self.pos();
        let mut groups: Vec<(u8, u64, u64)> = Vec::with_capacity(5);
        let mut group = |m: &mut Mcap, opcode: u8, bytes: &[u8]| {
            if !bytes.is_empty() {
                groups.push((opcode, m.pos(), bytes.len() as u64));
                m.pending.extend_from_slice(bytes);
            }
        };
        let schemas = std::mem::take(&mut self.schema_records);
        group(self, op::SCHEMA, &schemas);
        let channels = std::mem::take(&mut self.channel_records);
        group(self, op::CHANNEL, &channels);

        let mut stats = Vec::with_capacity(64 + 10 * self.channels);
        let at = begin_record(&mut stats, op::STATISTICS);
        put_u64(&mut stats, self.counts.iter().sum());
        put_u16(
            &mut stats,
            u16::try_from(self.schemas).expect("under 65535 schemas"),
        );
        put_u32(&mut stats, len_u32(self.channels));
        put_u32(&mut stats, 0); // attachments
        put_u32(&mut stats, self.metadata_count);
        put_u32(&mut stats, self.chunk_count);
        let (first, last) = self.bounds.unwrap_or((0, 0));
        put_u64(&mut stats, first);
        put_u64(&mut stats, last);
        let map = begin_u32_len(&mut stats);
        for (c, &n) in self.counts.iter().enumerate() {
            if n > 0 {
                put_u16(&mut stats, channel_id(c));
                put_u64(&mut stats, n);
            }
        }
        end_u32_len(&mut stats, map);
        end_record(&mut stats, at);
        group(self, op::STATISTICS, &stats);
        let chunk_indexes = std::mem::take(&mut self.chunk_indexes);
        group(self, op::CHUNK_INDEX, &chunk_indexes);
        let metadata_indexes = std::mem::take(&mut self.metadata_indexes);
        group(self, op::METADATA_INDEX, &metadata_indexes);

        let summary_offset_start = self.pos();
        let p = &mut self.pending;
        for (opcode, start, len) in groups {
            let at = begin_record(p, op::SUMMARY_OFFSET);
            p.push(opcode);
            put_u64(p, start);
            put_u64(p, len);
            end_record(p, at);
        }
        // The footer; its CRC covers the summary section and the footer up to the CRC.
        p.push(op::FOOTER);
        put_u64(p, 8 + 8 + 4);
        put_u64(p, summary_start);
        put_u64(p, summary_offset_start);
        let summary_crc = crc32fast::hash(&p[summary_from..]);
        put_u32(p, summary_crc);
        p.extend_from_slice(MAGIC);
        let mut file = self.file.take().ok_or_else(finished)?;
        file.write_all(&self.pending)?;
        self.pending.clear();
        file.flush()
    }
}

#[cfg(test)]
mod tests;
