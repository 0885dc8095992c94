//! The ROS 1 messages a Baxter recording holds, in plain Rust: their serialisation (little endian; strings
//! and arrays carry a u32 length), their full definitions and their MD5 sums as ROS computes them, both
//! derived from the `.msg` files in `msg/`, so that a bag written here is read by ROS tools and a bag
//! recorded by ROS is checked against the same definitions.

use super::bag::Time;
use std::fmt::Write;

/// `.msg` files by full type name.
const MSG_FILES: &[(&str, &str)] = &[
    ("std_msgs/Header", include_str!("../../msg/std_msgs/msg/Header.msg")),
    ("geometry_msgs/Point", include_str!("../../msg/geometry_msgs/msg/Point.msg")),
    ("geometry_msgs/Quaternion", include_str!("../../msg/geometry_msgs/msg/Quaternion.msg")),
    ("geometry_msgs/Pose", include_str!("../../msg/geometry_msgs/msg/Pose.msg")),
    ("geometry_msgs/Vector3", include_str!("../../msg/geometry_msgs/msg/Vector3.msg")),
    ("geometry_msgs/Twist", include_str!("../../msg/geometry_msgs/msg/Twist.msg")),
    ("geometry_msgs/Wrench", include_str!("../../msg/geometry_msgs/msg/Wrench.msg")),
    ("sensor_msgs/JointState", include_str!("../../msg/sensor_msgs/msg/JointState.msg")),
    ("baxter_core_msgs/JointCommand", include_str!("../../msg/baxter_core_msgs/msg/JointCommand.msg")),
    ("baxter_core_msgs/EndpointState", include_str!("../../msg/baxter_core_msgs/msg/EndpointState.msg")),
    ("baxter_core_msgs/EndEffectorCommand", include_str!("../../msg/baxter_core_msgs/msg/EndEffectorCommand.msg")),
];

const BUILTIN: &[&str] = &[
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "float32", "float64",
    "string", "time", "duration",
];

fn msg_text(full: &str) -> &'static str {
    MSG_FILES.iter().find(|(n, _)| *n == full).map(|(_, t)| *t).unwrap_or_else(|| panic!("no .msg file for {full}"))
}

/// The full type a field's type names, from inside package `pkg`; `None` for built-in types.
fn resolve(ty: &str, pkg: &str) -> Option<String> {
    let bare = ty.split('[').next().unwrap_or(ty);
    if BUILTIN.contains(&bare) {
        None
    } else if bare == "Header" {
        Some("std_msgs/Header".into())
    } else if bare.contains('/') {
        Some(bare.into())
    } else {
        Some(format!("{pkg}/{bare}"))
    }
}

enum Line {
    Constant { ty: String, name: String, value: String },
    Field { ty: String, name: String },
}

fn parse_msg(text: &str) -> Vec<Line> {
    let mut out = Vec::new();
    for raw in text.lines() {
        let no_comment = raw.split('#').next().unwrap_or("").trim();
        if no_comment.is_empty() {
            continue;
        }
        let mut parts = no_comment.splitn(2, char::is_whitespace);
        let ty = parts.next().unwrap_or("").to_string();
        let rest = parts.next().unwrap_or("").trim();
        if let Some(eq) = rest.find('=') {
            // String constants keep everything after `=`, comments included, as genmsg does.
            let value = if ty == "string" {
                raw[raw.find('=').unwrap() + 1..].trim().to_string()
            } else {
                rest[eq + 1..].trim().to_string()
            };
            out.push(Line::Constant { ty, name: rest[..eq].trim().to_string(), value });
        } else {
            out.push(Line::Field { ty, name: rest.to_string() });
        }
    }
    out
}

/// ROS's MD5 sum of a message type: over its constants, then its fields with nested types replaced by
/// their own sums.
pub fn md5sum(full: &str) -> String {
    let pkg = full.split('/').next().unwrap_or("");
    let lines = parse_msg(msg_text(full));
    let mut text = String::new();
    for l in &lines {
        if let Line::Constant { ty, name, value } = l {
            let _ = writeln!(text, "{ty} {name}={value}");
        }
    }
    for l in &lines {
        if let Line::Field { ty, name } = l {
            match resolve(ty, pkg) {
                None => {
                    let _ = writeln!(text, "{ty} {name}");
                }
                Some(sub) => {
                    let _ = writeln!(text, "{} {name}", md5sum(&sub));
                }
            }
        }
    }
    hex(&md5(text.trim_end().as_bytes()))
}

/// The definition a bag's connection record carries: the message's text, then each type it uses once,
/// depth first, after a line of `=` and `MSG: type`.
pub fn full_definition(full: &str) -> String {
    fn deps(full: &str, seen: &mut Vec<String>) {
        let pkg = full.split('/').next().unwrap_or("");
        for l in parse_msg(msg_text(full)) {
            if let Line::Field { ty, .. } = l {
                if let Some(sub) = resolve(&ty, pkg) {
                    if !seen.contains(&sub) {
                        seen.push(sub.clone());
                        deps(&sub, seen);
                    }
                }
            }
        }
    }
    let mut seen = Vec::new();
    deps(full, &mut seen);
    let mut out = msg_text(full).trim_end().to_string();
    out.push('\n');
    for d in seen {
        let _ = write!(out, "{}\nMSG: {d}\n{}\n", "=".repeat(80), msg_text(&d).trim_end());
    }
    out
}

/// MD5 (RFC 1321), for the message sums only.
pub fn md5(input: &[u8]) -> [u8; 16] {
    const S: [u32; 64] = [
        7, 12, 17, 22, 7, 12, 17, 22, 7, 12, 17, 22, 7, 12, 17, 22, 5, 9, 14, 20, 5, 9, 14, 20, 5, 9, 14, 20, 5, 9, 14, 20, 4,
        11, 16, 23, 4, 11, 16, 23, 4, 11, 16, 23, 4, 11, 16, 23, 6, 10, 15, 21, 6, 10, 15, 21, 6, 10, 15, 21, 6, 10, 15, 21,
    ];
    let k: Vec<u32> = (0..64).map(|i| ((i as f64 + 1.0).sin().abs() * 4294967296.0) as u32).collect();
    let mut msg = input.to_vec();
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&((input.len() as u64).wrapping_mul(8)).to_le_bytes());
    let (mut a0, mut b0, mut c0, mut d0) = (0x67452301u32, 0xefcdab89u32, 0x98badcfeu32, 0x10325476u32);
    for block in msg.chunks(64) {
        let m: Vec<u32> = block.chunks(4).map(|w| u32::from_le_bytes(w.try_into().unwrap())).collect();
        let (mut a, mut b, mut c, mut d) = (a0, b0, c0, d0);
        for i in 0..64 {
            let (f, g) = match i / 16 {
                0 => ((b & c) | (!b & d), i),
                1 => ((d & b) | (!d & c), (5 * i + 1) % 16),
                2 => (b ^ c ^ d, (3 * i + 5) % 16),
                _ => (c ^ (b | !d), (7 * i) % 16),
            };
            let f = f.wrapping_add(a).wrapping_add(k[i]).wrapping_add(m[g]);
            a = d;
            d = c;
            c = b;
            b = b.wrapping_add(f.rotate_left(S[i]));
        }
        a0 = a0.wrapping_add(a);
        b0 = b0.wrapping_add(b);
        c0 = c0.wrapping_add(c);
        d0 = d0.wrapping_add(d);
    }
    let mut out = [0u8; 16];
    for (i, v) in [a0, b0, c0, d0].iter().enumerate() {
        out[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
    }
    out
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Serialisation buffer.
#[derive(Default)]
pub struct Writer(pub Vec<u8>);

impl Writer {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn str(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        v.iter().for_each(|x| self.f64(*x));
    }
    fn strs(&mut self, v: &[String]) {
        self.u32(v.len() as u32);
        v.iter().for_each(|x| self.str(x));
    }
    fn header(&mut self, h: &Header) {
        self.u32(h.seq);
        self.u32(h.stamp.sec);
        self.u32(h.stamp.nsec);
        self.str(&h.frame_id);
    }
}

/// Deserialisation cursor; errors say what ran past the end.
pub struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    pub fn new(b: &'a [u8]) -> Reader<'a> {
        Reader { b, at: 0 }
    }
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let s = self.b.get(self.at..self.at + n).ok_or_else(|| format!("the message ends inside {what} (byte {})", self.at))?;
        self.at += n;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }
    fn i32(&mut self, what: &str) -> Result<i32, String> {
        Ok(i32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }
    fn f64(&mut self, what: &str) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8, what)?.try_into().unwrap()))
    }
    fn str(&mut self, what: &str) -> Result<String, String> {
        let n = self.u32(what)? as usize;
        Ok(String::from_utf8_lossy(self.take(n, what)?).into_owned())
    }
    fn len(&mut self, what: &str, elem: usize) -> Result<usize, String> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(elem) > self.b.len() - self.at {
            return Err(format!("{what} claims {n} elements, more than the message holds"));
        }
        Ok(n)
    }
    fn f64s(&mut self, what: &str) -> Result<Vec<f64>, String> {
        let n = self.len(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }
    fn strs(&mut self, what: &str) -> Result<Vec<String>, String> {
        let n = self.len(what, 4)?;
        (0..n).map(|_| self.str(what)).collect()
    }
    fn header(&mut self) -> Result<Header, String> {
        Ok(Header {
            seq: self.u32("header.seq")?,
            stamp: Time { sec: self.u32("header.stamp")?, nsec: self.u32("header.stamp")? },
            frame_id: self.str("header.frame_id")?,
        })
    }
    fn end(&self, ty: &str) -> Result<(), String> {
        if self.at != self.b.len() {
            return Err(format!("{} bytes left after a {ty}: the topic carries another type", self.b.len() - self.at));
        }
        Ok(())
    }
}

/// A message type of a recording.
pub trait RosMessage: Sized {
    const TYPE: &'static str;
    fn encode(&self) -> Vec<u8>;
    fn decode(b: &[u8]) -> Result<Self, String>;
    fn md5sum() -> String {
        md5sum(Self::TYPE)
    }
    fn definition() -> String {
        full_definition(Self::TYPE)
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    pub seq: u32,
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/JointState`: by joint name; any of the arrays may be empty.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl RosMessage for JointState {
    const TYPE: &'static str = "sensor_msgs/JointState";
    fn encode(&self) -> Vec<u8> {
        let mut w = Writer::default();
        w.header(&self.header);
        w.strs(&self.name);
        w.f64s(&self.position);
        w.f64s(&self.velocity);
        w.f64s(&self.effort);
        w.0
    }
    fn decode(b: &[u8]) -> Result<Self, String> {
        let mut r = Reader::new(b);
        let m = JointState {
            header: r.header()?,
            name: r.strs("name")?,
            position: r.f64s("position")?,
            velocity: r.f64s("velocity")?,
            effort: r.f64s("effort")?,
        };
        r.end(Self::TYPE)?;
        Ok(m)
    }
}

/// `baxter_core_msgs/JointCommand`: it has no header; a recording's receive time dates it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointCommand {
    pub mode: i32,
    pub command: Vec<f64>,
    pub names: Vec<String>,
}

impl JointCommand {
    pub const POSITION_MODE: i32 = 1;
    pub const VELOCITY_MODE: i32 = 2;
    pub const TORQUE_MODE: i32 = 3;
    pub const RAW_POSITION_MODE: i32 = 4;
}

impl RosMessage for JointCommand {
    const TYPE: &'static str = "baxter_core_msgs/JointCommand";
    fn encode(&self) -> Vec<u8> {
        let mut w = Writer::default();
        w.i32(self.mode);
        w.f64s(&self.command);
        w.strs(&self.names);
        w.0
    }
    fn decode(b: &[u8]) -> Result<Self, String> {
        let mut r = Reader::new(b);
        let m = JointCommand { mode: r.i32("mode")?, command: r.f64s("command")?, names: r.strs("names")? };
        r.end(Self::TYPE)?;
        Ok(m)
    }
}

/// `baxter_core_msgs/EndpointState`: pose (position, orientation x y z w), twist and wrench (linear
/// then angular), in the robot base frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EndpointState {
    pub header: Header,
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub twist: [f64; 6],
    pub wrench: [f64; 6],
}

impl RosMessage for EndpointState {
    const TYPE: &'static str = "baxter_core_msgs/EndpointState";
    fn encode(&self) -> Vec<u8> {
        let mut w = Writer::default();
        w.header(&self.header);
        self.position.iter().chain(&self.orientation).chain(&self.twist).chain(&self.wrench).for_each(|v| w.f64(*v));
        w.0
    }
    fn decode(b: &[u8]) -> Result<Self, String> {
        let mut r = Reader::new(b);
        let mut m = EndpointState { header: r.header()?, ..Default::default() };
        for v in m.position.iter_mut().chain(&mut m.orientation).chain(&mut m.twist).chain(&mut m.wrench) {
            *v = r.f64("pose, twist and wrench")?;
        }
        r.end(Self::TYPE)?;
        Ok(m)
    }
}

/// `baxter_core_msgs/EndEffectorCommand`: the gripper's `go` command carries `{"position": P}` in `args`,
/// P in percent of the travel (0 closed, 100 open).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EndEffectorCommand {
    pub id: u32,
    pub command: String,
    pub args: String,
    pub sender: String,
    pub sequence: u32,
}

impl EndEffectorCommand {
    /// The position a `go` command asks for, in percent; `None` for other commands.
    pub fn go_position(&self) -> Option<f64> {
        if self.command != "go" {
            return None;
        }
        let v: serde_json::Value = serde_json::from_str(&self.args).ok()?;
        v.get("position")?.as_f64()
    }
}

impl RosMessage for EndEffectorCommand {
    const TYPE: &'static str = "baxter_core_msgs/EndEffectorCommand";
    fn encode(&self) -> Vec<u8> {
        let mut w = Writer::default();
        w.u32(self.id);
        w.str(&self.command);
        w.str(&self.args);
        w.str(&self.sender);
        w.u32(self.sequence);
        w.0
    }
    fn decode(b: &[u8]) -> Result<Self, String> {
        let mut r = Reader::new(b);
        let m = EndEffectorCommand {
            id: r.u32("id")?,
            command: r.str("command")?,
            args: r.str("args")?,
            sender: r.str("sender")?,
            sequence: r.u32("sequence")?,
        };
        r.end(Self::TYPE)?;
        Ok(m)
    }
}
