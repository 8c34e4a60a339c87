//! Helpers of the recording integration tests (tests/record.rs, tests/record_interrupted.rs).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use tamp_engine::{AutoReset, EngineConfig, ScenarioSet, TrafficScenario, WorldBatch};

pub fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tamp-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

pub fn batch(scenario: &str, seed: u64, worlds: usize) -> WorldBatch {
    let cfg = EngineConfig::default();
    let sc = ScenarioSet::default().get(scenario).expect("scenario").clone();
    WorldBatch::new(
        &cfg,
        Arc::new(TrafficScenario::new(sc)),
        worlds,
        seed,
        AutoReset::Disabled,
    )
    .expect("batch")
}

/// Checks a finished recording against its summary: chunk CRCs (every message read with them
/// checked), zstd chunks whose index entries match the chunks, and every message index entry
/// (`seek_message` finds a message of that channel and log time), one entry per message.
pub fn check_indexes(bytes: &[u8], summary: &mcap::Summary) {
    let stats = summary.stats.as_ref().expect("statistics");
    let mut read = 0u64;
    for m in mcap::MessageStream::new_with_options(bytes, mcap::read::Options::ValidateChunkCrcs.into())
        .expect("stream")
    {
        m.expect("message, chunk CRC checked");
        read += 1;
    }
    assert_eq!(read, stats.message_count);
    assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
    let mut indexed = 0u64;
    let mut per_channel = BTreeMap::new();
    for ci in &summary.chunk_indexes {
        assert_eq!(ci.compression, "zstd");
        assert!(ci.compressed_size < ci.uncompressed_size);
        let in_chunk = summary
            .stream_chunk(bytes, ci)
            .expect("chunk")
            .map(|m| m.expect("message").log_time)
            .collect::<Vec<_>>();
        assert_eq!(in_chunk.iter().min().copied().unwrap_or(0), ci.message_start_time);
        assert_eq!(in_chunk.iter().max().copied().unwrap_or(0), ci.message_end_time);
        let indexes = summary.read_message_indexes(bytes, ci).expect("message indexes");
        for (channel, entries) in &indexes {
            for e in entries {
                let m = summary.seek_message(bytes, ci, e).expect("indexed message");
                assert_eq!(m.channel.id, channel.id);
                assert_eq!(m.log_time, e.log_time);
                indexed += 1;
                *per_channel.entry(channel.id).or_insert(0u64) += 1;
            }
        }
        assert_eq!(indexes.values().map(Vec::len).sum::<usize>(), in_chunk.len());
    }
    assert_eq!(indexed, stats.message_count);
    let counted: BTreeMap<u16, u64> = stats.channel_message_counts.clone().into_iter().collect();
    assert_eq!(per_channel, counted);
}
