//! What the bag format and the message types share: ROS's time and what a bag needs of a message type.
//! Both [`super::bag`] and [`super::rosmsg`] build on this file and neither on the other, so a bag can be
//! read without the generated messages and a message knows nothing of bags.

/// A ROS time: seconds and nanoseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_secs(t: f64) -> Time {
        let t = t.max(0.0);
        let mut sec = t.floor() as u32;
        let mut nsec = ((t - sec as f64) * 1e9).round() as u32;
        if nsec >= 1_000_000_000 {
            sec += 1;
            nsec -= 1_000_000_000;
        }
        Time { sec, nsec }
    }
    pub fn as_secs(&self) -> f64 {
        self.sec as f64 + self.nsec as f64 * 1e-9
    }
    /// ROS's serialisation: seconds, then nanoseconds, each a little-endian `u32`.
    pub(super) fn to_bytes(self) -> [u8; 8] {
        let mut b = [0u8; 8];
        b[..4].copy_from_slice(&self.sec.to_le_bytes());
        b[4..].copy_from_slice(&self.nsec.to_le_bytes());
        b
    }
    pub(super) fn from_bytes(b: &[u8]) -> Option<Time> {
        let word = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().unwrap());
        (b.len() == 8).then(|| Time { sec: word(0), nsec: word(4) })
    }
}

/// A message type as a bag holds it.
pub trait RosMessage: Sized {
    /// `package/Name`, as in a bag's connection record.
    const TYPE: &'static str;
    fn md5sum() -> String;
    /// The full definition a bag's connection record carries: the message, then each type it uses.
    fn definition() -> String;
    /// The serialised message as a bag stores it: without the length prefix of the wire.
    fn encode(&self) -> Vec<u8>;
}
