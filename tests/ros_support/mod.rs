//! A private ROS master per test run (Debian's `rosmaster --core` on a free loopback port) and the
//! environment that points ROS processes at it. Without `rosmaster` the ROS tests follow the rule of
//! [`ci`]: SKIPPED, and a failure under CI (`.ci/run` installs it).
#![allow(dead_code)]

#[path = "../common/ci.rs"]
pub mod ci;

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The ROS tests of one binary run one at a time: each runs real-time loops in several processes, and
/// two at once on a two-core machine would starve each other's 100 Hz loops.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub struct Master {
    _serial: std::sync::MutexGuard<'static, ()>,
    child: Child,
    pub port: u16,
    pub home: PathBuf,
}

impl Drop for Master {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(program).is_file()))
}

/// `Some(master)`, or `None` where ROS is not installed (see [`ci::missing`]).
pub fn master(test: &str) -> Option<Master> {
    if !on_path("rosmaster") {
        ci::missing(test, "no `rosmaster` on PATH", "apt-get install python3-rosmaster");
        return None;
    }
    let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let home = std::env::temp_dir().join(format!("simtwin-ros-{test}-{}-{port}", std::process::id()));
    std::fs::create_dir_all(&home).unwrap();
    let child = Command::new("rosmaster")
        .args(["--core", "-p", &port.to_string()])
        .env("ROS_HOME", &home)
        .env("ROS_IP", "127.0.0.1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("rosmaster starts");
    let master = Master { _serial: serial, child, port, home };
    let t0 = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t0.elapsed() < Duration::from_secs(20), "{test}: rosmaster did not listen on {port} within 20 s");
        std::thread::sleep(Duration::from_millis(50));
    }
    Some(master)
}

impl Master {
    pub fn uri(&self) -> String {
        format!("http://127.0.0.1:{}/", self.port)
    }

    /// A command with the ROS environment of this master.
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("ROS_MASTER_URI", self.uri()).env("ROS_IP", "127.0.0.1").env("ROS_HOME", &self.home);
        c
    }

    pub fn simtwin(&self) -> Command {
        self.command(env!("CARGO_BIN_EXE_simtwin"))
    }
}

/// Waits for `child` at most `limit`; kills it and panics past that.
pub fn wait(mut child: Child, limit: Duration, what: &str) -> std::process::Output {
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "{what} did not finish within {:.0} s\nstdout:\n{}\nstderr:\n{}",
                limit.as_secs_f64(),
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("simtwin-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
