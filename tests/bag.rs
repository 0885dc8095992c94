//! ROS 1 bags: a bag written by the project reads back to the same numbers (every compression); the
//! message sums are ROS's; the bad inputs (truncated bag, missing topic, unknown joint, stamps going
//! back, a topic of another type) give errors that name the file, the topic and the time; CSV
//! recordings as spreadsheets export them (byte-order mark, quoted cells, CRLF) read to the same numbers.

use simtwin::io::bag::{Bag, BagError, BagWriter, Compression, Time};
use simtwin::io::recording::{topics, Channels, Recording, Series};
use simtwin::io::rosmsg::baxter_core_msgs::{EndpointState, JointCommand};
use simtwin::io::rosmsg::sensor_msgs::JointState;
use simtwin::io::rosmsg::{std_msgs, RosMessage};
use std::path::PathBuf;

const ARM: [&str; 7] = ["right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"];

fn channels() -> Channels {
    Channels {
        arm_joints: ARM.iter().map(|s| s.to_string()).collect(),
        gripper_joint: "right_gripper_l_finger_joint".into(),
        drawer_joint: "drawer_top_joint".into(),
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("simtwin-bag-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// A small recording with irregular numbers.
fn recording(n: usize) -> Recording {
    let ch = channels();
    let mut joints: Vec<&str> = ARM.to_vec();
    joints.push(&ch.gripper_joint);
    let mut r = Recording {
        command: Series::new(&ARM),
        gripper_command: Series::new(&["percent"]),
        position: Series::new(&joints),
        velocity: Series::new(&joints),
        effort: Series::new(&joints),
        wrench: Series::new(&["fx", "fy", "fz", "tx", "ty", "tz"]),
        drawer: Series::new(&["opening"]),
        pose: Series::new(&["px", "py", "pz", "qx", "qy", "qz", "qw"]),
        ..Default::default()
    };
    for i in 0..n {
        let t = 1000.0 + i as f64 * 0.01;
        let f = |k: usize| ((i * 7 + k * 13) as f64 * 0.37).sin() * (k as f64 + 1.0);
        r.command.push(t, (0..7).map(f).collect());
        r.position.push(t, (0..8).map(|k| f(k + 1)).collect());
        r.velocity.push(t, (0..8).map(|k| f(k + 2)).collect());
        r.effort.push(t, (0..8).map(|k| f(k + 3)).collect());
        r.wrench.push(t, (0..6).map(|k| f(k + 4)).collect());
        r.drawer.push(t, vec![f(9)]);
        r.pose.push(t, vec![0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0]);
    }
    r.gripper_command.push(1000.0, vec![100.0]);
    r.gripper_command.push(1000.0 + 0.01 * (n / 2) as f64, vec![0.0]);
    r
}

#[test]
fn message_sums_are_the_ones_ros_computes() {
    assert_eq!(JointCommand::md5sum(), "19bfec8434dd568ab3c633d187c36f2e");
    assert_eq!(EndpointState::md5sum(), "44bea01d596ff699fa1447bec34167ac");
    assert_eq!(JointState::md5sum(), "3066dcd76a6cfaef579bd0f34173e9fd");
    assert!(EndpointState::definition().contains("MSG: geometry_msgs/Wrench"));
}

#[test]
fn written_bags_read_back_to_the_same_numbers() {
    let r = recording(250);
    for c in [Compression::None, Compression::Bz2, Compression::Lz4] {
        let path = tmp(&format!("roundtrip-{c:?}.bag"));
        r.write_bag(&path, c, "drawer_top_joint").unwrap();
        let back = Recording::read(&path, &channels()).unwrap();
        assert_eq!(back.command, r.command, "{c:?}");
        assert_eq!(back.position, r.position, "{c:?}");
        assert_eq!(back.velocity, r.velocity, "{c:?}");
        assert_eq!(back.effort, r.effort, "{c:?}");
        assert_eq!(back.wrench, r.wrench, "{c:?}");
        assert_eq!(back.drawer.values, r.drawer.values, "{c:?}");
        assert_eq!(back.gripper_command, r.gripper_command, "{c:?}");
        assert!(back.warnings.is_empty(), "{:?}", back.warnings);
        let bag = Bag::read(&path).unwrap();
        assert_eq!(bag.connection(topics::JOINT_COMMAND).unwrap().md5sum, JointCommand::md5sum());
    }
}

#[test]
fn several_chunks_and_joints_out_of_order() {
    // Joint states list the joints in another order and carry the left arm too; small chunks.
    let path = tmp("order.bag");
    let mut w = BagWriter::new(&path, Compression::Lz4).with_chunk_bytes(2000);
    let js = w.add_topic::<JointState>(topics::JOINT_STATES);
    let jc = w.add_topic::<JointCommand>(topics::JOINT_COMMAND);
    let ep = w.add_topic::<EndpointState>(topics::ENDPOINT_STATE);
    let mut names: Vec<String> = ARM.iter().rev().map(|s| s.to_string()).collect();
    names.insert(3, "left_s0".into());
    for i in 0..100u32 {
        let t = Time { sec: 50, nsec: i * 10_000_000 };
        let pos: Vec<f64> = names.iter().map(|n| n.len() as f64 + i as f64 * 0.001).collect();
        let m = JointState {
            header: std_msgs::Header { seq: i, stamp: t.into(), frame_id: String::new() },
            name: names.clone(),
            position: pos.clone(),
            velocity: pos.clone(),
            effort: vec![],
        };
        w.write(js, t, m.encode());
        let c = JointCommand { mode: 1, command: vec![0.5; 7], names: ARM.iter().rev().map(|s| s.to_string()).collect() };
        w.write(jc, t, c.encode());
        let e =
            EndpointState { header: std_msgs::Header { seq: i, stamp: t.into(), frame_id: String::new() }, ..Default::default() };
        w.write(ep, t, e.encode());
    }
    w.finish().unwrap();
    let r = Recording::read(&path, &channels()).unwrap();
    assert_eq!(r.position.len(), 100);
    // right_s0 has 8 letters wherever it sits in the message.
    assert!((r.position.values[10][0] - (8.0 + 0.010)).abs() < 1e-12);
    assert!(r.effort.values[0].iter().all(|x| x.is_nan()), "no effort recorded");
}

fn error_of(bytes: &[u8], name: &str) -> String {
    let path = tmp(name);
    std::fs::write(&path, bytes).unwrap();
    match Recording::read(&path, &channels()) {
        Ok(_) => panic!("{name} read without error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn truncated_bag_names_file_offset_and_time() {
    let path = tmp("full.bag");
    recording(300).write_bag(&path, Compression::None, "drawer_top_joint").unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cut = bytes.len() * 2 / 3;
    let e = error_of(&bytes[..cut], "cut.bag");
    assert!(e.contains("cut.bag") && e.contains("truncated at byte") && e.contains("t = "), "{e}");
    let direct = Bag::parse(&path, &bytes[..cut]).unwrap_err();
    assert!(matches!(direct, BagError::Truncated { .. }), "{direct}");
    // Cut exactly between records: the index is missing.
    let e = error_of(&bytes[..bytes.len() - 1], "cut_end.bag");
    assert!(e.contains("truncated"), "{e}");
}

#[test]
fn missing_topic_unknown_joint_and_stamps_going_back() {
    let mut r = recording(50);
    // A bag without the endpoint state reads, with the wrench absent (never zero) and a warning
    // that names the file and the topic.
    r.wrench = Series::new(&["fx", "fy", "fz", "tx", "ty", "tz"]);
    let path = tmp("no_endpoint.bag");
    r.write_bag(&path, Compression::None, "drawer_top_joint").unwrap();
    let read = Recording::read(&path, &channels()).unwrap();
    assert!(read.wrench.is_empty());
    let w = read.warnings.join("\n");
    assert!(w.contains("no_endpoint.bag") && w.contains(topics::ENDPOINT_STATE) && w.contains("absent"), "{w}");

    let mut r = recording(50);
    r.command.names[2] = "left_e0".into();
    let path = tmp("unknown_joint.bag");
    r.write_bag(&path, Compression::None, "drawer_top_joint").unwrap();
    let e = Recording::read(&path, &channels()).unwrap_err().to_string();
    assert!(e.contains("unknown joint `left_e0`") && e.contains(topics::JOINT_COMMAND) && e.contains("t = 1000.000"), "{e}");

    let mut r = recording(50);
    r.position.t[20] = r.position.t[10];
    let path = tmp("backwards.bag");
    r.write_bag(&path, Compression::None, "drawer_top_joint").unwrap();
    let e = Recording::read(&path, &channels()).unwrap_err().to_string();
    assert!(e.contains("backwards.bag") && e.contains(topics::JOINT_STATES) && e.contains("go back"), "{e}");

    // A gap is a warning, not an error.
    let mut r = recording(50);
    for t in r.position.t.iter_mut().skip(30) {
        *t += 0.5;
    }
    let path = tmp("gap.bag");
    r.write_bag(&path, Compression::None, "drawer_top_joint").unwrap();
    let rec = Recording::read(&path, &channels()).unwrap();
    assert!(rec.warnings.iter().any(|w| w.contains("gap") && w.contains(topics::JOINT_STATES)), "{:?}", rec.warnings);

    let e = error_of(b"not a bag at all\n", "text.csv");
    assert!(e.contains("text.csv") && e.contains("column"), "{e}");
}

#[test]
fn a_topic_of_another_type_or_definition_is_named() {
    let commands = |w: &mut BagWriter, conn: u32| {
        for i in 0..10u32 {
            let c = JointCommand { mode: 1, command: vec![0.5; 7], names: ARM.iter().map(|s| s.to_string()).collect() };
            w.write(conn, Time { sec: 50, nsec: i * 10_000_000 }, c.encode());
        }
    };
    // Joint commands on the joint-state topic, its connection claiming JointState with JointCommand's
    // definition: the sums differ, and the reader says so before it decodes anything.
    let path = tmp("other_definition.bag");
    let mut w = BagWriter::new(&path, Compression::None);
    let js = w.add_connection(topics::JOINT_STATES, JointState::TYPE, &JointCommand::md5sum(), &JointCommand::definition());
    let jc = w.add_topic::<JointCommand>(topics::JOINT_COMMAND);
    let ep = w.add_topic::<EndpointState>(topics::ENDPOINT_STATE);
    commands(&mut w, js);
    commands(&mut w, jc);
    w.write(ep, Time { sec: 50, nsec: 0 }, EndpointState::default().encode());
    w.finish().unwrap();
    let e = Recording::read(&path, &channels()).unwrap_err().to_string();
    assert!(e.contains("other_definition.bag") && e.contains(topics::JOINT_STATES) && e.contains("MD5"), "{e}");

    // The right sum but another message's bytes: decoding fails and names the topic.
    let path = tmp("other_payload.bag");
    let mut w = BagWriter::new(&path, Compression::None);
    let js = w.add_topic::<JointState>(topics::JOINT_STATES);
    let jc = w.add_topic::<JointCommand>(topics::JOINT_COMMAND);
    let ep = w.add_topic::<EndpointState>(topics::ENDPOINT_STATE);
    w.write(js, Time { sec: 50, nsec: 0 }, std_msgs::Float64 { data: 1.0 }.encode());
    commands(&mut w, jc);
    w.write(ep, Time { sec: 50, nsec: 0 }, EndpointState::default().encode());
    w.finish().unwrap();
    let e = Recording::read(&path, &channels()).unwrap_err().to_string();
    assert!(e.contains("other_payload.bag") && e.contains(topics::JOINT_STATES) && e.contains("sensor_msgs/JointState"), "{e}");
}

#[test]
fn csv_with_documented_columns() {
    let mut text = String::from("t");
    for j in ARM {
        text += &format!(",cmd.{j}");
    }
    for p in ["q", "qd", "tau"] {
        for j in ARM {
            text += &format!(",{p}.{j}");
        }
    }
    text += ",fx,fy,fz,drawer\n";
    for i in 0..20 {
        let mut row = format!("{}", i as f64 * 0.01);
        for k in 0..28 {
            row += &format!(",{}", (i + k) as f64 * 0.01);
        }
        row += ",1,2,3,0.001\n";
        text += &row;
    }
    let path = tmp("rec.csv");
    std::fs::write(&path, &text).unwrap();
    let r = Recording::read(&path, &channels()).unwrap();
    assert_eq!(r.position.len(), 20);
    assert_eq!(r.command.values[3][1], (3 + 1) as f64 * 0.01);
    assert_eq!(r.wrench.values[0][..3], [1.0, 2.0, 3.0]);
    let bad = text.replace("q.right_e1", "q.left_e1");
    let e = error_of(bad.as_bytes(), "bad.csv");
    assert!(e.contains("bad.csv") && e.contains("q.right_e1"), "{e}");

    // The same table as a spreadsheet exports it: a byte-order mark, every header cell and some
    // numbers quoted, CRLF line ends, a trailing empty row of delimiters.
    let quote_every_other = |line: &str| -> String {
        let cells: Vec<String> =
            line.split(',').enumerate().map(|(k, c)| if k % 2 == 0 { format!("\"{c}\"") } else { c.to_string() }).collect();
        cells.join(",")
    };
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(|c| format!("\"{c}\"")).collect();
    let mut exported = format!("\u{feff}{}\r\n", header.join(","));
    for line in lines {
        exported += &format!("{}\r\n", quote_every_other(line));
    }
    exported += &",".repeat(header.len() - 1);
    exported += "\r\n";
    let path = tmp("exported.csv");
    std::fs::write(&path, &exported).unwrap();
    let x = Recording::read(&path, &channels()).unwrap();
    // Compared as text: the gripper's columns are absent, NaN, and NaN equals nothing.
    let series = |r: &Recording| format!("{:?}", (&r.command, &r.position, &r.velocity, &r.wrench, &r.drawer));
    assert_eq!(series(&x), series(&r));

    // A quoted cell holds the delimiter as text: here the time of the second row, named by its line.
    let broken = exported.replacen("\r\n\"0.01\",", "\r\n\"0.01,x\",", 1);
    assert_ne!(broken, exported);
    let e = error_of(broken.as_bytes(), "quoted.csv");
    assert!(e.contains("quoted.csv") && e.contains("line 3") && e.contains("`0.01,x`"), "{e}");
    let e = error_of("t;cmd.right_s0\n0;1\n".as_bytes(), "semicolons.csv");
    assert!(e.contains("semicolons.csv") && e.contains("commas"), "{e}");
}

/// Bags written by another implementation (the Python `rosbags` package, from a half-second recording
/// of this project), one with bz2 and one with lz4 chunks: both read, to the same numbers.
#[test]
fn bags_from_an_independent_writer() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let a = Recording::read(&dir.join("rosbags-bz2.bag"), &channels()).unwrap();
    let b = Recording::read(&dir.join("rosbags-lz4.bag"), &channels()).unwrap();
    assert_eq!(a.position, b.position);
    assert_eq!(a.command, b.command);
    assert_eq!(a.wrench, b.wrench);
    assert_eq!(a.position.len(), 51);
    assert_eq!(a.position.t[0], 1000.0);
    assert!((a.position.t[50] - 1000.5).abs() < 1e-9);
    assert_eq!(a.position.values[0][0], 1.0, "right_s0 starts at the reset pose");
    assert_eq!(a.drawer.len(), 51);
    assert_eq!(a.gripper_command.values[0], vec![100.0]);
    let bag = Bag::read(&dir.join("rosbags-lz4.bag")).unwrap();
    assert_eq!(bag.connection(topics::ENDPOINT_STATE).unwrap().md5sum, EndpointState::md5sum());
}
