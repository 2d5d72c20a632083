//! Bags written, read back, split, truncated and reindexed, on disk and in memory.

use convoy_bag::{reader, reindex, Bag, BagWriter, QosProfile, Reliability, TopicSpec, WriterOptions};

fn spec(name: &str, type_name: &str) -> TopicSpec {
    TopicSpec {
        name: name.into(),
        type_name: type_name.into(),
        offered_qos_profiles: vec![QosProfile::keep_last(10, Reliability::Reliable)],
    }
}

/// A fake CDR payload carrying its index, so that order and identity can be checked.
fn payload(i: u64) -> Vec<u8> {
    let mut v = vec![0, 1, 0, 0];
    v.extend_from_slice(&i.to_le_bytes());
    v
}

fn index_of(data: &[u8]) -> u64 {
    u64::from_le_bytes(data[4..12].try_into().expect("12 bytes"))
}

const MS: u64 = 1_000_000;
const T0: u64 = 1_765_000_000_000_000_000;

#[test]
fn a_bag_reads_back_with_its_counts_times_and_metadata() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("run");
    let options = WriterOptions { ros_distro: "jazzy".into(), ..WriterOptions::default() };
    let mut bag = BagWriter::create(&path, options).expect("create");
    let odom = bag.add_topic(&spec("/robot0/odom", "nav_msgs/msg/Odometry")).expect("odom");
    let cmd = bag.add_topic(&spec("/robot1/cmd_vel", "geometry_msgs/Twist")).expect("cmd");
    for i in 0..100 {
        bag.write(odom, T0 + i * 10 * MS, T0 + i * 10 * MS - 1, &payload(i)).expect("write");
        if i % 2 == 0 {
            bag.write(cmd, T0 + i * 10 * MS + 1, T0 + i * 10 * MS, &payload(i)).expect("write");
        }
    }
    let written = bag.finish().expect("finish");
    assert_eq!(written.message_count, 150);
    assert_eq!(written.relative_file_paths, ["run_0.mcap"]);

    let bag = Bag::open(&path).expect("open");
    let m = bag.metadata();
    assert_eq!(m, &written);
    assert_eq!(m.starting_time_ns, T0);
    assert_eq!(m.duration_ns, 99 * 10 * MS);
    assert_eq!(m.topic("/robot1/cmd_vel").expect("topic").topic_metadata.type_name, "geometry_msgs/msg/Twist");
    let messages = bag.read_messages(|_, _| {}).expect("read");
    let odom: Vec<u64> =
        messages.iter().filter(|m| m.topic.name == "/robot0/odom").map(|m| index_of(&m.data)).collect();
    assert_eq!(odom, (0..100).collect::<Vec<_>>());
    assert!(messages.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns));
    assert_eq!(messages[0].publish_time_ns, T0 - 1);
    let record = bag.metadata_record("rosbag2").expect("scan").expect("rosbag2 record");
    assert!(record["serialized_metadata"].contains("message_count: 150"));
}

#[test]
fn a_bag_splits_by_duration_and_by_size() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("split");
    let options = WriterOptions { max_bag_duration_ns: Some(1_000 * MS), ..WriterOptions::default() };
    let mut bag = BagWriter::create(&path, options).expect("create");
    let t = bag.add_topic(&spec("/clock", "rosgraph_msgs/msg/Clock")).expect("topic");
    for i in 0..350 {
        bag.write(t, T0 + i * 10 * MS, T0 + i * 10 * MS, &payload(i)).expect("write");
    }
    let m = bag.finish().expect("finish");
    assert_eq!(m.relative_file_paths, ["split_0.mcap", "split_1.mcap", "split_2.mcap", "split_3.mcap"]);
    assert_eq!(m.files.iter().map(|f| f.message_count).collect::<Vec<_>>(), [100, 100, 100, 50]);
    let all = Bag::open(&path).expect("open").read_messages(|_, _| {}).expect("read");
    assert_eq!(all.iter().map(|m| index_of(&m.data)).collect::<Vec<_>>(), (0..350).collect::<Vec<_>>());

    let path = dir.path().join("by_size");
    let options = WriterOptions { max_bag_size_bytes: Some(20_000), ..WriterOptions::default() };
    let mut bag = BagWriter::create(&path, options).expect("create");
    let t = bag.add_topic(&spec("/clock", "rosgraph_msgs/msg/Clock")).expect("topic");
    for i in 0..2_000 {
        bag.write(t, T0 + i * MS, T0 + i * MS, &payload(i)).expect("write");
    }
    let m = bag.finish().expect("finish");
    assert!(m.files.len() >= 3, "{} files", m.files.len());
    for f in &m.relative_file_paths {
        let size = std::fs::metadata(path.join(f)).expect("file").len();
        assert!(size < 40_000, "{f}: {size} bytes");
    }
}

/// `~/split_bagfile` and snapshots split on demand; a split of an empty file
/// does nothing, and a bag that ends right after a split lists no empty file.
#[test]
fn a_bag_splits_on_demand_and_never_ends_in_an_empty_file() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("asked");
    let mut bag = BagWriter::create(&path, WriterOptions::default()).expect("create");
    let t = bag.add_topic(&spec("/clock", "rosgraph_msgs/msg/Clock")).expect("topic");
    assert!(!bag.split().expect("split"), "nothing written yet: no split");
    for i in 0..30 {
        bag.write(t, T0 + i * MS, T0 + i * MS, &payload(i)).expect("write");
        if i % 10 == 9 {
            assert!(bag.split().expect("split"));
        }
    }
    assert_eq!(bag.files().len(), 4, "three full files and the open one");
    let m = bag.finish().expect("finish");
    assert_eq!(m.relative_file_paths, ["asked_0.mcap", "asked_1.mcap", "asked_2.mcap"]);
    assert_eq!(m.files.iter().map(|f| f.message_count).collect::<Vec<_>>(), [10, 10, 10]);
    assert!(!path.join("asked_3.mcap").exists());
    let all = Bag::open(&path).expect("open").read_messages(|_, _| {}).expect("read");
    assert_eq!(all.iter().map(|m| index_of(&m.data)).collect::<Vec<_>>(), (0..30).collect::<Vec<_>>());
}

#[test]
fn a_killed_recording_is_reindexed_to_a_prefix_of_what_was_written() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("killed");
    let mut bag = BagWriter::create(&path, WriterOptions::default()).expect("create");
    let t = bag.add_topic(&spec("/robot2/odom", "nav_msgs/msg/Odometry")).expect("topic");
    for i in 0..500 {
        bag.write(t, T0 + i * 10 * MS, T0 + i * 10 * MS, &payload(i)).expect("write");
    }
    // As a SIGKILL would: no finish, no metadata.yaml; cut the file mid-record too.
    std::mem::forget(bag);
    let file = path.join("killed_0.mcap");
    let bytes = std::fs::read(&file).expect("file");
    std::fs::write(&file, &bytes[..bytes.len() - 7]).expect("truncate");

    let err = Bag::open(&path).expect_err("no metadata");
    assert!(err.to_string().contains("reindex"), "{err}");
    let (m, report) = reindex(&path).expect("reindex");
    assert!(report[0].repaired.is_some());
    // Chunks close every second of log time: at most one second (100 messages) is lost.
    assert!(m.message_count >= 400, "{} messages recovered", m.message_count);
    let bag = Bag::open(&path).expect("open after reindex");
    let got: Vec<u64> = bag.read_messages(|_, _| {}).expect("read").iter().map(|m| index_of(&m.data)).collect();
    assert_eq!(got, (0..m.message_count).collect::<Vec<_>>());
    let again = reader::scan_file(&file).expect("scan");
    assert!(again.finished && again.damage.is_none());
}

#[test]
fn bad_input_gives_errors_that_name_the_path() {
    let dir = tempfile::tempdir().expect("tmp");
    let missing = dir.path().join("nope");
    assert!(Bag::open(&missing).expect_err("missing").to_string().contains("no such bag directory"));
    let garbage = dir.path().join("garbage");
    std::fs::create_dir(&garbage).expect("dir");
    std::fs::write(garbage.join("garbage_0.mcap"), b"not an mcap file at all").expect("write");
    let err = reader::scan_file(&garbage.join("garbage_0.mcap")).expect_err("garbage");
    assert!(err.to_string().contains("garbage_0.mcap"), "{err}");
    std::fs::write(garbage.join("metadata.yaml"), "rosbag2_bagfile_information: {version: 9}").expect("write");
    let err = Bag::open(&garbage).expect_err("bad metadata");
    assert!(err.to_string().contains("metadata.yaml"), "{err}");
    let exists = BagWriter::create(&garbage, WriterOptions::default()).expect_err("exists");
    assert!(exists.to_string().contains("exists already"), "{exists}");
    let unknown = TopicSpec { type_name: "sensor_msgs/msg/Imu".into(), ..spec("/imu", "x") };
    let mut bag = BagWriter::create(dir.path().join("fresh"), WriterOptions::default()).expect("create");
    assert!(bag.add_topic(&unknown).expect_err("unknown").to_string().contains("sensor_msgs/msg/Imu"));
}

/// A record updated as the recording goes (`update_metadata`): written into
/// the open file at once and again at the start of every file after a split,
/// so the last one of the last file is the last update, and a file split
/// off before an update keeps what was known then.
#[test]
fn a_record_updated_while_recording_reaches_every_later_file_and_the_last_update_wins() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("run");
    let options = WriterOptions { max_bag_duration_ns: Some(100 * MS), ..WriterOptions::default() };
    let mut bag = BagWriter::create(&path, options).expect("create");
    let odom = bag.add_topic(&spec("/robot0/odom", "nav_msgs/msg/Odometry")).expect("odom");
    let record = |writers: &str| [("/robot0/odom".to_string(), writers.to_string())].into_iter().collect();
    bag.update_metadata("writers", record("a")).expect("update");
    for i in 0..30 {
        if i == 25 {
            bag.update_metadata("writers", record("a,b")).expect("update");
        }
        bag.write(odom, T0 + i * 10 * MS, T0 + i * 10 * MS, &payload(i)).expect("write");
    }
    let written = bag.finish().expect("finish");
    assert_eq!(written.relative_file_paths.len(), 3, "split every 100 ms");
    let bag = Bag::open(&path).expect("open");
    assert_eq!(bag.last_metadata_record("writers").expect("scan"), Some(record("a,b")));
    // The first file has only the first value; the first file that has the record gives it.
    assert_eq!(bag.metadata_record("writers").expect("scan"), Some(record("a")));
    assert_eq!(bag.last_metadata_record("no such record").expect("scan"), None);
}
