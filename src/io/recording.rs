//! Measured robot data as time series, read from a ROS 1 bag with Baxter's topics or from a CSV file.
//! Joints are matched by name (a JointState may list them in any order, and list others, such as the
//! left arm or the head, which are ignored); samples are dated by their header stamp, commands (which
//! have no header) by the time the recorder received them.
//!
//! CSV columns (one row per sample, a header line naming them, empty cells where a channel has no value;
//! quoted cells and a byte-order mark, as spreadsheets export them, are read as [`super::table`] says):
//!
//! | column | meaning |
//! |---|---|
//! | `t` | time (s), strictly increasing |
//! | `cmd.<joint>` | position command of each arm joint (rad), as sent in position mode |
//! | `gripper_cmd` | gripper command, percent of travel (0 closed, 100 open); optional |
//! | `q.<joint>`, `qd.<joint>`, `tau.<joint>` | measured joint position (rad), velocity (rad/s), effort (N m) |
//! | `fx fy fz tx ty tz` | end-effector wrench (N, N m), robot base frame |
//! | `drawer` | drawer opening (m); optional |
//!
//! `<joint>` is each arm joint's name (`right_s0` .. `right_w2`) and the gripper joint's; all arm joints
//! must have `cmd.`, `q.` and `qd.` columns.

use super::bag::{Bag, BagError, BagWriter, Compression, Time};
use super::rosmsg::baxter_core_msgs::{EndEffectorCommand, EndpointState, JointCommand};
use super::rosmsg::sensor_msgs::JointState;
use super::rosmsg::{decode, geometry_msgs, pose, std_msgs, vector3, RosMessage};
use std::path::{Path, PathBuf};

/// Baxter's topics for the right arm, and the rig's drawer.
pub mod topics {
    pub const JOINT_COMMAND: &str = "/robot/limb/right/joint_command";
    pub const JOINT_STATES: &str = "/robot/joint_states";
    pub const ENDPOINT_STATE: &str = "/robot/limb/right/endpoint_state";
    pub const GRIPPER_COMMAND: &str = "/robot/end_effector/right_gripper/command";
    pub const GRIPPER_STATE: &str = "/robot/end_effector/right_gripper/state";
    pub const CABINET_JOINT_STATES: &str = "/cabinet/joint_states";
}

/// Samples of named channels: `values[i][k]` is channel `names[k]` at `t[i]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    pub t: Vec<f64>,
    pub names: Vec<String>,
    pub values: Vec<Vec<f64>>,
}

impl Series {
    pub fn new(names: &[&str]) -> Series {
        Series { t: Vec::new(), names: names.iter().map(|s| s.to_string()).collect(), values: Vec::new() }
    }
    pub fn len(&self) -> usize {
        self.t.len()
    }
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    pub fn push(&mut self, t: f64, v: Vec<f64>) {
        self.t.push(t);
        self.values.push(v);
    }
    /// The last sample at or before `t` (the first one before the start).
    pub fn hold(&self, t: f64) -> Option<&[f64]> {
        if self.t.is_empty() {
            return None;
        }
        let i = self.t.partition_point(|&x| x <= t + 1e-9);
        Some(&self.values[i.saturating_sub(1)])
    }
    /// [`Series::at`] where the series covers `t`: within `gap` of a sample at each end, and between
    /// samples no more than `gap` apart. A channel that stopped (a topic that went quiet, a sensor
    /// unplugged) is absent there, not held at its last value.
    pub fn at_within(&self, t: f64, gap: f64) -> Option<Vec<f64>> {
        let i = self.t.partition_point(|&x| x <= t);
        let before = i.checked_sub(1).map(|k| self.t[k]);
        let after = self.t.get(i).copied();
        let covered = match (before, after) {
            (Some(b), Some(a)) => a - b <= gap,
            (Some(b), None) => t - b <= gap,
            (None, Some(a)) => a - t <= gap,
            (None, None) => false,
        };
        if covered {
            self.at(t)
        } else {
            None
        }
    }

    /// Linear interpolation of every channel at `t`, held at the ends.
    pub fn at(&self, t: f64) -> Option<Vec<f64>> {
        if self.t.is_empty() {
            return None;
        }
        let i = self.t.partition_point(|&x| x <= t);
        if i == 0 {
            return Some(self.values[0].clone());
        }
        if i == self.t.len() {
            return Some(self.values[i - 1].clone());
        }
        let (t0, t1) = (self.t[i - 1], self.t[i]);
        let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        Some(self.values[i - 1].iter().zip(&self.values[i]).map(|(a, b)| a + w * (b - a)).collect())
    }
}

/// What a recording must hold, by the model's names.
#[derive(Clone, Debug)]
pub struct Channels {
    pub arm_joints: Vec<String>,
    pub gripper_joint: String,
    pub drawer_joint: String,
}

/// A measured recording of the right arm (and the drawer where the rig measures it).
#[derive(Clone, Debug, Default)]
pub struct Recording {
    pub file: PathBuf,
    /// Arm position commands, by arm joint.
    pub command: Series,
    /// Gripper command in percent (0 closed, 100 open); empty where none was recorded.
    pub gripper_command: Series,
    /// Measured positions, velocities and efforts: the arm joints, then the gripper joint where measured
    /// (NaN where a sample lacks it).
    pub position: Series,
    pub velocity: Series,
    pub effort: Series,
    /// End-effector wrench `fx fy fz tx ty tz`, robot base frame.
    pub wrench: Series,
    /// Drawer opening (m), empty where not measured.
    pub drawer: Series,
    /// End-effector pose `px py pz qx qy qz qw`, robot base frame; empty where not recorded.
    pub pose: Series,
    /// Gaps and other things worth knowing that do not stop the reading.
    pub warnings: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error("{file}: topic {topic} is missing (the bag has: {have}); record it, or use a CSV with the columns documented in `simtwin diagnose --help`")]
    MissingTopic { file: PathBuf, topic: String, have: String },
    #[error("{file}: topic {topic}, t = {time:.3} s: {what}")]
    Bad { file: PathBuf, topic: String, time: f64, what: String },
    #[error("{file}: {what}")]
    Csv { file: PathBuf, what: String },
    #[error("{file}: cannot read: {source}")]
    Io { file: PathBuf, source: std::io::Error },
}

const WRENCH: [&str; 6] = ["fx", "fy", "fz", "tx", "ty", "tz"];
const POSE: [&str; 7] = ["px", "py", "pz", "qx", "qy", "qz", "qw"];

impl Recording {
    /// No samples yet: commands for the `arm` joints, states for `joints` (the arm and the gripper).
    fn empty(file: PathBuf, arm: &[&str], joints: &[&str]) -> Recording {
        Recording {
            file,
            command: Series::new(arm),
            gripper_command: Series::new(&["percent"]),
            position: Series::new(joints),
            velocity: Series::new(joints),
            effort: Series::new(joints),
            wrench: Series::new(&WRENCH),
            drawer: Series::new(&["opening"]),
            pose: Series::new(&POSE),
            warnings: Vec::new(),
        }
    }
}

impl Recording {
    /// A bag or a CSV file, by its first bytes.
    pub fn read(path: &Path, ch: &Channels) -> Result<Recording, RecordingError> {
        let bytes = std::fs::read(path).map_err(|source| RecordingError::Io { file: path.into(), source })?;
        if bytes.starts_with(b"#ROSBAG") {
            let bag = Bag::parse(path, &bytes)?;
            Recording::from_bag(&bag, ch)
        } else {
            Recording::from_csv(path, &bytes, ch)
        }
    }

    pub fn from_bag(bag: &Bag, ch: &Channels) -> Result<Recording, RecordingError> {
        let file = bag.path.clone();
        let have = bag.topics().join(", ");
        let need = |topic: &str| -> Result<(), RecordingError> {
            if bag.connection(topic).is_none() {
                return Err(RecordingError::MissingTopic { file: file.clone(), topic: topic.into(), have: have.clone() });
            }
            Ok(())
        };
        need(topics::JOINT_COMMAND)?;
        need(topics::JOINT_STATES)?;
        need(topics::ENDPOINT_STATE)?;
        let bad =
            |topic: &str, time: f64, what: String| RecordingError::Bad { file: file.clone(), topic: topic.into(), time, what };
        // The same type under another definition has another layout: ROS refuses to connect such a
        // publisher, and decoding it would read garbage.
        fn check_type<M: RosMessage>(bag: &Bag, topic: &str) -> Result<(), String> {
            let Some(c) = bag.connection(topic) else { return Ok(()) };
            if c.msg_type != M::TYPE {
                return Err(format!("carries {}, expected {}", c.msg_type, M::TYPE));
            }
            let ours = M::md5sum();
            if c.md5sum != ours {
                return Err(format!(
                    "{} with MD5 {}, but the definition in this project's msg/ has {ours}: the recorder had another \
                     version of the message; record with the definitions in msg/ (Baxter's own)",
                    M::TYPE,
                    c.md5sum
                ));
            }
            Ok(())
        }
        for (topic, check) in [
            (topics::JOINT_COMMAND, check_type::<JointCommand> as fn(&Bag, &str) -> Result<(), String>),
            (topics::JOINT_STATES, check_type::<JointState>),
            (topics::ENDPOINT_STATE, check_type::<EndpointState>),
            (topics::GRIPPER_COMMAND, check_type::<EndEffectorCommand>),
            (topics::CABINET_JOINT_STATES, check_type::<JointState>),
        ] {
            check(bag, topic).map_err(|what| bad(topic, 0.0, what))?;
        }

        let arm: Vec<&str> = ch.arm_joints.iter().map(String::as_str).collect();
        let mut joints = arm.clone();
        joints.push(&ch.gripper_joint);
        let mut rec = Recording::empty(file.clone(), &arm, &joints);

        for m in bag.on_topic(topics::JOINT_COMMAND) {
            let t = m.time.as_secs();
            let c: JointCommand = decode(&m.data).map_err(|e| bad(topics::JOINT_COMMAND, t, e))?;
            if c.mode != JointCommand::POSITION_MODE {
                return Err(bad(
                    topics::JOINT_COMMAND,
                    t,
                    format!("mode {} is not position mode (1); only position-mode recordings can be replayed", c.mode),
                ));
            }
            if c.names.len() != c.command.len() {
                return Err(bad(topics::JOINT_COMMAND, t, format!("{} names but {} commands", c.names.len(), c.command.len())));
            }
            if let Some(u) = c.names.iter().find(|n| !arm.contains(&n.as_str())) {
                return Err(bad(
                    topics::JOINT_COMMAND,
                    t,
                    format!(
                        "unknown joint `{u}`; the model's arm joints are {}; check the limb (right) and the model (--config)",
                        arm.join(", ")
                    ),
                ));
            }
            // A command may name only some joints; the others keep their last command.
            let mut v = rec.command.values.last().cloned().unwrap_or_else(|| vec![f64::NAN; arm.len()]);
            for (n, x) in c.names.iter().zip(&c.command) {
                v[arm.iter().position(|a| a == n).unwrap()] = *x;
            }
            rec.command.push(t, v);
        }
        if let Some(k) = rec.command.values.first().and_then(|v| v.iter().position(|x| x.is_nan())) {
            return Err(bad(
                topics::JOINT_COMMAND,
                rec.command.t[0],
                format!("the first command lacks joint {}; send all arm joints", arm[k]),
            ));
        }

        for m in bag.on_topic(topics::GRIPPER_COMMAND) {
            let t = m.time.as_secs();
            let c: EndEffectorCommand = decode(&m.data).map_err(|e| bad(topics::GRIPPER_COMMAND, t, e))?;
            if let Some(p) = c.go_position() {
                rec.gripper_command.push(t, vec![p]);
            }
        }

        for m in bag.on_topic(topics::JOINT_STATES) {
            let s: JointState = decode(&m.data).map_err(|e| bad(topics::JOINT_STATES, m.time.as_secs(), e))?;
            let t = Time::from(s.header.stamp).as_secs();
            let topic = topics::JOINT_STATES;
            let n = s.name.len();
            for (what, arr) in [("position", &s.position), ("velocity", &s.velocity), ("effort", &s.effort)] {
                if !arr.is_empty() && arr.len() != n {
                    return Err(bad(topic, t, format!("{n} names but {} {what} values", arr.len())));
                }
            }
            // Baxter publishes the left arm, head and grippers on the same topic, sometimes in separate
            // messages: keep only messages that carry the right arm.
            if !s.name.iter().any(|x| arm.contains(&x.as_str())) {
                continue;
            }
            let mut row = [vec![f64::NAN; joints.len()], vec![f64::NAN; joints.len()], vec![f64::NAN; joints.len()]];
            for (k, j) in joints.iter().enumerate() {
                match s.name.iter().position(|x| x == j) {
                    Some(i) => {
                        for (r, arr) in row.iter_mut().zip([&s.position, &s.velocity, &s.effort]) {
                            r[k] = arr.get(i).copied().unwrap_or(f64::NAN);
                        }
                    }
                    None if k < arm.len() => {
                        return Err(bad(
                            topic,
                            t,
                            format!("joint {j} is missing (the message names {}); record the right arm", s.name.join(", ")),
                        ))
                    }
                    None => {}
                }
            }
            if row[0][..arm.len()].iter().chain(&row[1][..arm.len()]).any(|x| !x.is_finite()) {
                return Err(bad(topic, t, "an arm joint's position or velocity is missing or not finite".into()));
            }
            let [p, v, e] = row;
            rec.position.push(t, p);
            rec.velocity.push(t, v);
            rec.effort.push(t, e);
        }

        for m in bag.on_topic(topics::ENDPOINT_STATE) {
            let s: EndpointState = decode(&m.data).map_err(|e| bad(topics::ENDPOINT_STATE, m.time.as_secs(), e))?;
            let t = Time::from(s.header.stamp).as_secs();
            let (f, tq, p, q) = (&s.wrench.force, &s.wrench.torque, &s.pose.position, &s.pose.orientation);
            rec.wrench.push(t, vec![f.x, f.y, f.z, tq.x, tq.y, tq.z]);
            rec.pose.push(t, vec![p.x, p.y, p.z, q.x, q.y, q.z, q.w]);
        }

        for m in bag.on_topic(topics::CABINET_JOINT_STATES) {
            let s: JointState = decode(&m.data).map_err(|e| bad(topics::CABINET_JOINT_STATES, m.time.as_secs(), e))?;
            let t = Time::from(s.header.stamp).as_secs();
            let i = s.name.iter().position(|x| *x == ch.drawer_joint).ok_or_else(|| {
                bad(
                    topics::CABINET_JOINT_STATES,
                    t,
                    format!("no joint {} (the message names {})", ch.drawer_joint, s.name.join(", ")),
                )
            })?;
            let x = *s.position.get(i).ok_or_else(|| bad(topics::CABINET_JOINT_STATES, t, "no position".into()))?;
            rec.drawer.push(t, vec![x]);
        }

        // The wrench is optional: a robot without a force estimate is diagnosed from its joints.
        if rec.wrench.is_empty() {
            rec.warnings.push(format!(
                "{}: no usable message on {}: the wrench is absent, and only the joints are scored",
                file.display(),
                topics::ENDPOINT_STATE
            ));
        }
        for (topic, series) in [(topics::JOINT_COMMAND, &rec.command), (topics::JOINT_STATES, &rec.position)] {
            if series.is_empty() {
                return Err(RecordingError::MissingTopic {
                    file: file.clone(),
                    topic: format!("{topic} (no usable message)"),
                    have: have.clone(),
                });
            }
        }
        let w = check_times(
            &rec.file,
            &[
                (topics::JOINT_STATES, &rec.position.t),
                (topics::ENDPOINT_STATE, &rec.wrench.t),
                (topics::CABINET_JOINT_STATES, &rec.drawer.t),
                (topics::JOINT_COMMAND, &rec.command.t),
            ],
        )?;
        rec.warnings.extend(w);
        Ok(rec)
    }
}

/// Stamps must increase; a gap of more than five typical periods is a warning.
fn check_times(file: &Path, series: &[(&str, &Vec<f64>)]) -> Result<Vec<String>, RecordingError> {
    let mut warnings = Vec::new();
    for (topic, t) in series {
        for w in t.windows(2) {
            if w[1] < w[0] {
                return Err(RecordingError::Bad {
                    file: file.to_path_buf(),
                    topic: topic.to_string(),
                    time: w[1],
                    what: format!(
                        "header stamps go back by {:.4} s (from {:.3} s); samples are aligned by stamp: fix the clock \
                             of the recording machine, or drop the out-of-order messages",
                        w[0] - w[1],
                        w[0]
                    ),
                });
            }
        }
        if t.len() > 2 {
            let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            d.sort_by(f64::total_cmp);
            let typical = d[d.len() / 2];
            for w in t.windows(2) {
                if typical > 0.0 && w[1] - w[0] > 5.0 * typical {
                    warnings.push(format!(
                        "{}: topic {topic}: a gap of {:.3} s at t = {:.3} s (typical period {:.4} s); values are held across it",
                        file.display(),
                        w[1] - w[0],
                        w[0],
                        typical
                    ));
                }
            }
        }
    }
    Ok(warnings)
}

impl Recording {
    /// A recording from CSV `bytes` (columns in the module's documentation), as spreadsheets export it:
    /// see [`super::table`].
    pub fn from_csv(path: &Path, bytes: &[u8], ch: &Channels) -> Result<Recording, RecordingError> {
        let err = |what: String| RecordingError::Csv { file: path.into(), what };
        let table = super::table::parse(bytes).map_err(|e| err(format!("{e}; see the columns in `simtwin diagnose --help`")))?;
        let header = table.header_line();
        let cols = &table.header;
        let col = |name: &str| table.column(name);
        let arm: Vec<&str> = ch.arm_joints.iter().map(String::as_str).collect();
        let mut joints = arm.clone();
        joints.push(&ch.gripper_joint);
        let need = |name: String| col(&name).ok_or_else(|| err(format!("no column `{name}` (columns: {header})")));
        let t_col = need("t".into())?;
        let cmd: Vec<usize> = arm.iter().map(|j| need(format!("cmd.{j}"))).collect::<Result<_, _>>()?;
        let pos: Vec<Option<usize>> = joints.iter().map(|j| col(&format!("q.{j}"))).collect();
        let vel: Vec<Option<usize>> = joints.iter().map(|j| col(&format!("qd.{j}"))).collect();
        let eff: Vec<Option<usize>> = joints.iter().map(|j| col(&format!("tau.{j}"))).collect();
        for (k, j) in arm.iter().enumerate() {
            if pos[k].is_none() || vel[k].is_none() {
                return Err(err(format!("no column `q.{j}` or `qd.{j}`: every arm joint needs its position and velocity")));
            }
        }
        if let Some(unknown) = cols.iter().find(|c| {
            let joint = c.split_once('.').map(|(_, j)| j);
            joint.is_some_and(|j| !joints.contains(&j))
        }) {
            return Err(err(format!("column `{unknown}` names a joint the model does not have (joints: {})", joints.join(", "))));
        }
        let wrench: Vec<Option<usize>> = WRENCH.iter().map(|w| col(w)).collect();
        let (grip, drawer) = (col("gripper_cmd"), col("drawer"));
        let mut rec = Recording::empty(path.into(), &arm, &joints);
        for row in &table.rows {
            let f = &row.cells;
            let lerr = |what: String| err(format!("line {}: {what}", row.line));
            let num = |c: Option<usize>| -> Result<f64, RecordingError> {
                match c {
                    None => Ok(f64::NAN),
                    Some(c) if f[c].is_empty() => Ok(f64::NAN),
                    Some(c) => f[c].parse::<f64>().map_err(|e| lerr(format!("column {} `{}`: {e}", cols[c], f[c]))),
                }
            };
            let t = num(Some(t_col))?;
            let cv: Vec<f64> = cmd.iter().map(|&c| num(Some(c))).collect::<Result<_, _>>()?;
            rec.command.push(t, cv);
            if grip.is_some() {
                let g = num(grip)?;
                if g.is_finite() {
                    rec.gripper_command.push(t, vec![g]);
                }
            }
            rec.position.push(t, pos.iter().map(|&c| num(c)).collect::<Result<_, _>>()?);
            rec.velocity.push(t, vel.iter().map(|&c| num(c)).collect::<Result<_, _>>()?);
            rec.effort.push(t, eff.iter().map(|&c| num(c)).collect::<Result<_, _>>()?);
            if wrench.iter().any(|w| w.is_some()) {
                // An empty cell is a value nobody measured: it stays NaN, and the fit leaves it out.
                let w: Vec<f64> = wrench.iter().map(|&c| num(c)).collect::<Result<_, _>>()?;
                if w.iter().any(|x| x.is_finite()) {
                    rec.wrench.push(t, w);
                }
            }
            if drawer.is_some() {
                let d = num(drawer)?;
                if d.is_finite() {
                    rec.drawer.push(t, vec![d]);
                }
            }
        }
        if rec.position.is_empty() {
            return Err(err("no data rows".into()));
        }
        let t = rec.position.t.clone();
        if let Some(w) = t.windows(2).find(|w| !(w[1] > w[0])) {
            return Err(err(format!("column t goes from {} to {}: times must increase strictly", w[0], w[1])));
        }
        let w = check_times(
            &rec.file,
            &[("csv rows", &rec.position.t), ("csv wrench", &rec.wrench.t), ("csv drawer", &rec.drawer.t)],
        )?;
        rec.warnings.extend(w);
        Ok(rec)
    }

    /// The first joint-state stamp: time zero of the replay.
    pub fn start(&self) -> f64 {
        self.position.t.first().copied().unwrap_or(0.0)
    }

    pub fn duration(&self) -> f64 {
        match (self.position.t.first(), self.position.t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
}

impl Recording {
    /// Writes the recording as a bag with Baxter's topics: `/robot/joint_states` (the arm and gripper
    /// joints), `/robot/limb/right/joint_command` (position mode), `/robot/limb/right/endpoint_state`,
    /// the gripper's `go` commands and, where measured, `/cabinet/joint_states` (`drawer_joint`).
    pub fn write_bag(&self, path: &Path, compression: Compression, drawer_joint: &str) -> anyhow::Result<()> {
        let mut w = BagWriter::new(path, compression);
        // The recorder's receive time never goes back, whatever the stamps do.
        let received = |t: &[f64]| -> Vec<Time> {
            let mut last = f64::MIN;
            t.iter()
                .map(|&x| {
                    last = last.max(x);
                    Time::from_secs(last)
                })
                .collect()
        };
        let js = w.add_topic::<JointState>(topics::JOINT_STATES);
        let jc = w.add_topic::<JointCommand>(topics::JOINT_COMMAND);
        let ep = w.add_topic::<EndpointState>(topics::ENDPOINT_STATE);
        let gc = w.add_topic::<EndEffectorCommand>(topics::GRIPPER_COMMAND);
        let cab = (!self.drawer.is_empty()).then(|| w.add_topic::<JointState>(topics::CABINET_JOINT_STATES));
        let header = |i: usize, t: f64, frame: &str| std_msgs::Header {
            seq: i as u32,
            stamp: Time::from_secs(t).into(),
            frame_id: frame.into(),
        };
        let rx = received(&self.position.t);
        for (i, (&t, &received_at)) in self.position.t.iter().zip(&rx).enumerate() {
            let m = JointState {
                header: header(i, t, ""),
                name: self.position.names.clone(),
                position: self.position.values[i].clone(),
                velocity: self.velocity.values.get(i).cloned().unwrap_or_default(),
                effort: self.effort.values.get(i).cloned().unwrap_or_default(),
            };
            w.write(js, received_at, m.encode());
        }
        for i in 0..self.command.len() {
            let m = JointCommand {
                mode: JointCommand::POSITION_MODE,
                command: self.command.values[i].clone(),
                names: self.command.names.clone(),
            };
            w.write(jc, Time::from_secs(self.command.t[i]), m.encode());
        }
        for i in 0..self.gripper_command.len() {
            let m = EndEffectorCommand {
                id: 65538,
                command: EndEffectorCommand::CMD_GO.into(),
                args: format!("{{\"position\": {}}}", self.gripper_command.values[i][0]),
                sender: "simtwin".into(),
                sequence: i as u32,
            };
            w.write(gc, Time::from_secs(self.gripper_command.t[i]), m.encode());
        }
        let rx = received(&self.wrench.t);
        for (i, (&t, &received_at)) in self.wrench.t.iter().zip(&rx).enumerate() {
            let p = self.pose.values.get(i).cloned().unwrap_or_else(|| vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
            let w6 = &self.wrench.values[i];
            anyhow::ensure!(w6.len() == 6, "a wrench sample is not 6 values");
            let m = EndpointState {
                header: header(i, t, "base"),
                pose: pose(&p),
                twist: Default::default(),
                wrench: geometry_msgs::Wrench { force: vector3(&w6[..3]), torque: vector3(&w6[3..]) },
            };
            w.write(ep, received_at, m.encode());
        }
        if let Some(cab) = cab {
            for i in 0..self.drawer.len() {
                let t = self.drawer.t[i];
                let m = JointState {
                    header: header(i, t, ""),
                    name: vec![drawer_joint.to_string()],
                    position: vec![self.drawer.values[i][0]],
                    velocity: vec![],
                    effort: vec![],
                };
                w.write(cab, Time::from_secs(t), m.encode());
            }
        }
        w.finish()
    }
}
