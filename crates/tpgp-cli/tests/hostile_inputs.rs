//! Hostile recordings (issue 20, items 1, 4 and 9): small files that decode to huge amounts,
//! flipped bits under a chunk CRC, bag metadata that points outside the bag, a stamp from
//! another clock. Each must end in one clear error naming the limit or the problem, quickly
//! and within bounded memory. The files are made here with the mcap crate.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use tpgp_core::mcap::{POSE_STAMPED_SCHEMA, TF_MESSAGE_SCHEMA, encode_pose_stamped};

fn tpgp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tpgp")).arg("-q").args(args).output().expect("run tpgp")
}

/// `tpgp inspect FILE` fails with one line naming `want`.
fn refused(file: &Path, want: &[&str]) {
    let out = tpgp(&["inspect", file.to_str().unwrap()]);
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success(), "{}: accepted:\n{text}", file.display());
    for w in want {
        assert!(text.contains(w), "{}: no '{w}' in:\n{text}", file.display());
    }
}

/// Where the bombs go: `TPGP_KEEP_BOMBS` keeps them (for memory measurements), else a
/// temporary directory.
fn out_dir() -> (Option<tempfile::TempDir>, PathBuf) {
    match std::env::var("TPGP_KEEP_BOMBS") {
        Ok(d) => {
            std::fs::create_dir_all(&d).unwrap();
            (None, PathBuf::from(d))
        }
        Err(_) => {
            let t = tempfile::tempdir().unwrap();
            let p = t.path().to_path_buf();
            (Some(t), p)
        }
    }
}

const T0: i64 = 1_700_000_000_000_000_000;

/// A file with a valid 10-sample trajectory and one extra channel whose single message is
/// `payload`, chunks compressed with zstd.
fn with_message(
    path: &Path,
    schema: (&str, &str, &[u8]),
    topic: &str,
    encoding: &str,
    payload: &[u8],
) {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(1 << 16))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let none = BTreeMap::new();
    let ps = w
        .add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", POSE_STAMPED_SCHEMA.as_bytes())
        .unwrap();
    let pose = w.add_channel(ps, "/pose", "cdr", &none).unwrap();
    let s = w.add_schema(schema.0, schema.1, schema.2).unwrap();
    let bomb = w.add_channel(s, topic, encoding, &none).unwrap();
    let h = mcap::records::MessageHeader {
        channel_id: bomb,
        sequence: 0,
        log_time: T0 as u64,
        publish_time: T0 as u64,
    };
    w.write_to_known_channel(&h, payload).unwrap();
    write_poses(&mut w, pose, |i| [i as f64, 0.0, 0.0]);
    w.finish().unwrap();
    std::fs::write(path, w.into_inner().into_inner()).unwrap();
}

#[test]
fn protobuf_transforms_bomb_hits_the_entry_limit() {
    let (_keep, dir) = out_dir();
    // 8 MB of empty FrameTransform entries (two bytes each): four million transforms.
    let payload: Vec<u8> = [0x0a, 0x00].repeat(4 << 20);
    let file = dir.join("protobuf_transforms.mcap");
    with_message(&file, ("foxglove.FrameTransforms", "protobuf", b""), "/tf", "protobuf", &payload);
    assert!(std::fs::metadata(&file).unwrap().len() < 100_000);
    refused(&file, &["limit of 100000 values", "--max-message-entries"]);
}

#[test]
fn json_number_array_bomb_hits_the_entry_limit() {
    let (_keep, dir) = out_dir();
    // A gripper message of four million numbers: parsed whole it is over 100 MB of values.
    let mut payload = b"{\"value\": 1, \"junk\": [".to_vec();
    payload.extend("0,".repeat(4 << 20).as_bytes());
    payload.extend(b"0]}");
    let file = dir.join("json_array.mcap");
    with_message(&file, ("gripper", "jsonschema", b"{}"), "/gripper", "json", &payload);
    refused(&file, &["/gripper", "--max-message-entries"]);
}

#[test]
fn cdr_tf_whose_count_fills_the_payload_is_refused() {
    let (_keep, dir) = out_dir();
    // A TFMessage claiming len/8 transforms: each needs far more than 8 bytes.
    let len = 8 << 20;
    let mut payload = vec![0u8; len];
    payload[..4].copy_from_slice(&[0, 1, 0, 0]);
    payload[4..8].copy_from_slice(&((len / 8) as u32).to_le_bytes());
    let file = dir.join("cdr_tf_count.mcap");
    with_message(
        &file,
        ("tf2_msgs/msg/TFMessage", "ros2msg", TF_MESSAGE_SCHEMA.as_bytes()),
        "/tf",
        "cdr",
        &payload,
    );
    refused(&file, &["transforms (sequence length)", "a count that fits"]);
}

#[test]
fn tf_messages_that_grow_the_recording_hit_the_recording_limit() {
    // Issue 20 item 1: TF messages of many transforms each, every one under the per-message
    // limit, grew memory with every message. The recording's total is bounded too.
    let (_keep, dir) = out_dir();
    let frames: Vec<(String, tpgp_core::Pose)> = (0..1000)
        .map(|i| (format!("f{i}"), tpgp_core::Pose::planar(i as f64, 0.0, 0.0).unwrap()))
        .collect();
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let ts =
        w.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", TF_MESSAGE_SCHEMA.as_bytes()).unwrap();
    let tf = w.add_channel(ts, "/tf", "cdr", &BTreeMap::new()).unwrap();
    for i in 0..30u32 {
        let ns = T0 + i as i64 * 50_000_000;
        let h = mcap::records::MessageHeader {
            channel_id: tf,
            sequence: i,
            log_time: ns as u64,
            publish_time: ns as u64,
        };
        w.write_to_known_channel(&h, &tpgp_core::mcap::encode_tf_message(ns, "world", &frames))
            .unwrap();
    }
    w.finish().unwrap();
    let file = dir.join("tf_growth.mcap");
    std::fs::write(&file, w.into_inner().into_inner()).unwrap();
    let out = tpgp(&["inspect", file.to_str().unwrap(), "--max-entries", "20000"]);
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success(), "{text}");
    for want in ["limit of 20000 values", "--max-entries", "topic /tf"] {
        assert!(text.contains(want), "no '{want}' in {text}");
    }
}

#[test]
fn huge_record_in_a_small_chunk_hits_the_record_limit() {
    let (_keep, dir) = out_dir();
    // 80 MB of zeros on an unused topic compresses to a few KB.
    let payload = vec![0u8; 80 << 20];
    let file = dir.join("zstd_record.mcap");
    with_message(&file, ("blob", "", b""), "/camera", "raw", &payload);
    assert!(std::fs::metadata(&file).unwrap().len() < 200_000);
    refused(&file, &["--max-record-bytes"]);
}

/// Ten PoseStamped messages at 20 Hz on `channel`, message `i` at `position(i)`.
fn write_poses(
    w: &mut mcap::Writer<Cursor<Vec<u8>>>,
    channel: u16,
    position: impl Fn(i64) -> [f64; 3],
) {
    for i in 0..10 {
        let ns = T0 + i * 50_000_000;
        let data = encode_pose_stamped(ns, "world", position(i), [0.0, 0.0, 0.0, 1.0]);
        let h = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: i as u32,
            log_time: ns as u64,
            publish_time: ns as u64,
        };
        w.write_to_known_channel(&h, &data).unwrap();
    }
}

#[test]
fn flipped_bit_under_a_chunk_crc_is_refused() {
    let (_keep, dir) = out_dir();
    let mut w =
        mcap::WriteOptions::new().compression(None).create(Cursor::new(Vec::new())).unwrap();
    let none = BTreeMap::new();
    let ps = w
        .add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", POSE_STAMPED_SCHEMA.as_bytes())
        .unwrap();
    let pose = w.add_channel(ps, "/pose", "cdr", &none).unwrap();
    write_poses(&mut w, pose, |i| [i as f64, 0.0, 0.0]);
    w.finish().unwrap();
    let mut bytes = w.into_inner().into_inner();
    // Flip the top bit of the exponent of the last x coordinate (9.0): in an uncompressed
    // chunk it reads as a huge number unless the CRC is checked.
    let nine = 9.0f64.to_le_bytes();
    let at = bytes.windows(8).rposition(|w| w == nine).expect("the value 9.0");
    bytes[at + 7] ^= 0x20;
    let file = dir.join("chunk_crc.mcap");
    std::fs::write(&file, &bytes).unwrap();
    refused(&file, &["CRC"]);
    // Asked not to check, the same file reads (the damage is then the user's call).
    let out = tpgp(&["inspect", file.to_str().unwrap(), "--no-crc-check", "--frame", "x"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains("CRC"), "{text}");
}

#[test]
fn flipped_bit_in_a_compressed_chunk_is_refused() {
    // Issue 20 item 4, "bad chunk, zstd and lz4 CRCs alike": a coordinate flipped inside the
    // compressed bytes still unpacks (lz4 and zstd store such literals as they are), so only
    // the chunk's CRC of the unpacked records catches it.
    let (_keep, dir) = out_dir();
    for (name, compression) in [("lz4", mcap::Compression::Lz4), ("zstd", mcap::Compression::Zstd)]
    {
        let mut w = mcap::WriteOptions::new()
            .compression(Some(compression))
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let ps = w
            .add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", POSE_STAMPED_SCHEMA.as_bytes())
            .unwrap();
        let pose = w.add_channel(ps, "/pose", "cdr", &BTreeMap::new()).unwrap();
        // Noise on another topic in the same chunk: with literals that no Huffman table
        // shrinks, zstd stores them raw too.
        let blob = w.add_schema("blob", "", b"").unwrap();
        let noise = w.add_channel(blob, "/noise", "raw", &BTreeMap::new()).unwrap();
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let bytes: Vec<u8> = (0..8192)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect();
        let h = mcap::records::MessageHeader {
            channel_id: noise,
            sequence: 0,
            log_time: T0 as u64,
            publish_time: T0 as u64,
        };
        w.write_to_known_channel(&h, &bytes).unwrap();
        // Coordinates with distinct bytes, so that the compressor keeps them as literals.
        let x = |i: i64| 1.0 + i as f64 * 0.123_456_789_1;
        write_poses(&mut w, pose, |i| [x(i), 0.5, 0.0]);
        w.finish().unwrap();
        let mut bytes = w.into_inner().into_inner();
        let last = x(9).to_le_bytes();
        let at = bytes
            .windows(8)
            .rposition(|w| w == last)
            .unwrap_or_else(|| panic!("{name}: the last x is no literal"));
        bytes[at + 7] ^= 0x20;
        let file = dir.join(format!("chunk_crc_{name}.mcap"));
        std::fs::write(&file, &bytes).unwrap();
        refused(&file, &["CRC"]);
        // Unchecked, the chunk unpacks and every message decodes (the read ends only at the
        // missing task frames): only the CRC saw the damage.
        let out = tpgp(&["inspect", file.to_str().unwrap(), "--no-crc-check"]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("no task frames") && !text.contains("CRC"), "{name}: {text}");
    }
}

#[test]
fn bag_metadata_paths_must_stay_inside_the_bag() {
    let dir = tempfile::tempdir().unwrap();
    let outside = dir.path().join("outside.mcap");
    std::fs::write(&outside, b"not read").unwrap();
    for (name, listed) in [
        ("dotdot", "../outside.mcap"),
        ("absolute", outside.to_str().unwrap()),
        ("stdin", "/dev/stdin"),
    ] {
        let bag = dir.path().join(name);
        std::fs::create_dir(&bag).unwrap();
        std::fs::write(
            bag.join("metadata.yaml"),
            format!("rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths:\n    - {listed}\n"),
        )
        .unwrap();
        refused(&bag, &["relative_file_paths", "not a plain path inside the bag directory"]);
    }
    #[cfg(unix)]
    {
        // A FIFO inside the bag would block a reader forever: refused as not a regular file.
        let bag = dir.path().join("fifo");
        std::fs::create_dir(&bag).unwrap();
        let fifo = bag.join("data.mcap");
        let made = Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success());
        if made {
            std::fs::write(
                bag.join("metadata.yaml"),
                "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths:\n    - data.mcap\n",
            )
            .unwrap();
            refused(&bag, &["is not a regular file"]);
        }
    }
}

/// A 12-sample trajectory whose stamps are `stamps` (ns).
fn trajectory_file(path: &Path, stamps: &[i64]) {
    let mut w = mcap::WriteOptions::new().create(Cursor::new(Vec::new())).unwrap();
    let none = BTreeMap::new();
    let ps = w
        .add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", POSE_STAMPED_SCHEMA.as_bytes())
        .unwrap();
    let pose = w.add_channel(ps, "/pose", "cdr", &none).unwrap();
    let ts =
        w.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", TF_MESSAGE_SCHEMA.as_bytes()).unwrap();
    let tf = w.add_channel(ts, "/tf_static", "cdr", &none).unwrap();
    let frames = vec![("goal".to_string(), tpgp_core::Pose::planar(5.0, 0.0, 0.0).unwrap())];
    // A zero stamp falls back to the log time: make that the latest time MCAP can hold.
    let h = |ch, seq, ns: i64| mcap::records::MessageHeader {
        channel_id: ch,
        sequence: seq,
        log_time: if ns == 0 { u64::MAX } else { ns.max(0) as u64 },
        publish_time: ns.max(0) as u64,
    };
    w.write_to_known_channel(
        &h(tf, 0, T0),
        &tpgp_core::mcap::encode_tf_message(T0, "world", &frames),
    )
    .unwrap();
    for (i, ns) in stamps.iter().enumerate() {
        let data = encode_pose_stamped(
            *ns,
            "world",
            [i as f64 * 0.4, 0.1 * i as f64, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        );
        w.write_to_known_channel(&h(pose, i as u32 + 1, *ns), &data).unwrap();
    }
    w.finish().unwrap();
    std::fs::write(path, w.into_inner().into_inner()).unwrap();
}

#[test]
fn a_stamp_from_another_clock_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // The first sample stamped 1970 + 1 s, the rest now: 54 years between two samples.
    let mut stamps: Vec<i64> = (0..12).map(|i| T0 + i * 50_000_000).collect();
    stamps[0] = 1_000_000_000;
    let file = dir.path().join("clock.mcap");
    trajectory_file(&file, &stamps);
    refused(&file, &["another clock", "samples 0 and 1"]);
}

#[test]
fn extreme_stamps_give_a_clear_error_not_an_overflow() {
    let dir = tempfile::tempdir().unwrap();
    // The first sample 63 years before 1970, the last at the latest log time: (t - t0) does
    // not fit in 64 bits.
    let mut stamps: Vec<i64> = (0..12).map(|i| T0 + i * 50_000_000).collect();
    stamps[0] = -2_000_000_000_000_000_000;
    stamps[11] = 0;
    let file = dir.path().join("extreme.mcap");
    trajectory_file(&file, &stamps);
    refused(&file, &["topic /pose"]);
}
