//! The MCAP writer's tests: files the `mcap` crate reads back, record by record.

//! The writer on its own, read back with the `mcap` crate (the recordings' tests are in
//! `tests/record.rs`).

use super::*;

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("tamp-writer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn open(path: &std::path::Path) -> Mcap {
    let schemas = [
        SchemaDef {
            name: "a",
            encoding: "jsonschema",
            data: br#"{"type":"object"}"#,
        },
        SchemaDef {
            name: "b",
            encoding: "jsonschema",
            data: br#"{"type":"number"}"#,
        },
    ];
    let channels = [
        ChannelDef {
            topic: "/a",
            message_encoding: "json",
            schema: 0,
        },
        ChannelDef {
            topic: "/b",
            message_encoding: "json",
            schema: 1,
        },
        ChannelDef {
            topic: "/a2",
            message_encoding: "json",
            schema: 0,
        },
    ];
    Mcap::create(File::create(path).unwrap(), "test", &schemas, &channels, None).unwrap()
}

/// A batch of messages: (channel, log time, JSON), after `prefix`.
fn batch(messages: &[(u8, u64, &str)], sequence: &mut u32) -> (Vec<u8>, Vec<MessageAt>) {
    let (mut data, mut heads) = (Vec::new(), Vec::new());
    for &(channel, log_time, json) in messages {
        let start = begin_message(&mut data);
        data.extend_from_slice(json.as_bytes());
        end_message(&mut data, start, channel_id(channel.into()), *sequence, log_time);
        *sequence += 1;
        heads.push(MessageAt {
            channel,
            log_time,
            at: start as u32,
        });
    }
    (data, heads)
}

#[test]
fn chunks_indexes_and_summary_read_back() {
    let path = temp("w.mcap");
    let mut w = open(&path);
    let mut seq = 0;
    let (d, h) = batch(&[(0, 0, "{}"), (1, 0, "1.5")], &mut seq);
    w.messages(d, &h, None).unwrap();
    let mut map = BTreeMap::new();
    map.insert("k".to_string(), "v".to_string());
    w.metadata("info", &map);
    // A second batch in the same chunk (appended), then a third that opens a new one.
    let (d, h) = batch(
        &[(0, 100, r#"{"x":1}"#), (2, 100, "{}"), (0, 200, "{}")],
        &mut seq,
    );
    w.messages(d, &h, None).unwrap();
    w.flush().unwrap();
    // Flushed: the file so far reads (no summary yet).
    let cut = std::fs::read(&path).unwrap();
    let n = mcap::MessageStream::new_with_options(&cut, mcap::read::Options::IgnoreEndMagic.into())
        .unwrap()
        .take_while(Result::is_ok)
        .count();
    assert_eq!(n, 5);
    let (d, h) = batch(&[(1, 300, "2")], &mut seq);
    w.messages(d, &h, None).unwrap();
    w.finish().unwrap();

    let bytes = std::fs::read(&path).unwrap();
    let msgs: Vec<_> =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::ValidateChunkCrcs.into())
            .unwrap()
            .map(Result::unwrap)
            .map(|m| {
                (
                    m.channel.topic.clone(),
                    m.sequence,
                    m.log_time,
                    m.publish_time,
                    m.data.to_vec(),
                )
            })
            .collect();
    let want: Vec<(String, u32, u64, u64, Vec<u8>)> = [
        ("/a", 0, 0, "{}"),
        ("/b", 1, 0, "1.5"),
        ("/a", 2, 100, r#"{"x":1}"#),
        ("/a2", 3, 100, "{}"),
        ("/a", 4, 200, "{}"),
        ("/b", 5, 300, "2"),
    ]
    .into_iter()
    .map(|(t, s, l, d)| (t.to_string(), s, l, l, d.as_bytes().to_vec()))
    .collect();
    assert_eq!(msgs, want);

    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, 6);
    assert_eq!((stats.schema_count, stats.channel_count), (2, 3));
    // The metadata did not close the first chunk.
    assert_eq!((stats.chunk_count, stats.metadata_count), (2, 1));
    assert_eq!((stats.message_start_time, stats.message_end_time), (0, 300));
    assert_eq!(stats.channel_message_counts.get(&channel_id(0)), Some(&3));
    assert_eq!(
        summary.channels[&channel_id(2)].schema.as_ref().unwrap().name,
        "a"
    );
    assert_eq!(summary.chunk_indexes.len(), 2);
    let mut found = 0;
    for ci in &summary.chunk_indexes {
        for entries in summary.read_message_indexes(&bytes, ci).unwrap().values() {
            for e in entries {
                assert_eq!(summary.seek_message(&bytes, ci, e).unwrap().log_time, e.log_time);
                found += 1;
            }
        }
    }
    assert_eq!(found, 6);
    let md = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!((md.name.as_str(), md.metadata), ("info", map));
}

#[test]
fn a_file_without_messages_is_valid() {
    let path = temp("empty.mcap");
    let mut w = open(&path);
    let (d, h) = batch(&[], &mut 0);
    w.messages(d, &h, None).unwrap();
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 0);
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    assert_eq!(summary.channels.len(), 3);
    assert_eq!(summary.stats.unwrap().message_count, 0);
}
