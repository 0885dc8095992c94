//! Baxter's topic names for one arm (baxter_interface 1.2.0).

#[derive(Clone, Debug)]
pub struct Topics {
    pub joint_command: String,
    pub joint_states: String,
    pub endpoint_state: String,
    pub command_timeout: String,
    pub speed_ratio: String,
    pub gripper_command: String,
    pub gripper_state: String,
}

impl Topics {
    /// `side`: `right` or `left`.
    pub fn new(side: &str) -> Topics {
        Topics {
            joint_command: format!("/robot/limb/{side}/joint_command"),
            joint_states: "/robot/joint_states".into(),
            endpoint_state: format!("/robot/limb/{side}/endpoint_state"),
            command_timeout: format!("/robot/limb/{side}/joint_command_timeout"),
            speed_ratio: format!("/robot/limb/{side}/set_speed_ratio"),
            gripper_command: format!("/robot/end_effector/{side}_gripper/command"),
            gripper_state: format!("/robot/end_effector/{side}_gripper/state"),
        }
    }
}

/// FIFO priority of deploy's and emulate's loops: above ordinary work, below the kernel's own threads.
pub const REALTIME_PRIORITY: i32 = 40;

/// Baxter's position mode in `JointCommand.mode`.
pub const POSITION_MODE: i32 = 1;
/// The electric gripper's end-effector id.
pub const GRIPPER_ID: u32 = 65538;

/// Starts this process's ROS node (once per process), without rosrust's own Ctrl-C handler so that the
/// caller's handler can stop commanding first. Names the environment variables to set when it fails.
pub fn init(name: &str) -> anyhow::Result<()> {
    if rosrust::is_initialized() {
        return Ok(());
    }
    rosrust::try_init_with_options(name, false).map_err(|e| {
        anyhow::anyhow!(
            "cannot start the ROS node '{name}': {e}; is a ROS master running at ROS_MASTER_URI={}? (set ROS_MASTER_URI, and ROS_IP to this machine's address)",
            std::env::var("ROS_MASTER_URI").unwrap_or_else(|_| "(unset: http://localhost:11311)".into())
        )
    })
}

/// Sleeps until `deadline` on a monotonic clock: the thread sleeps to within a millisecond, then
/// yields until the deadline, for sub-millisecond periods without burning a core.
pub fn sleep_until(deadline: std::time::Instant) {
    let now = std::time::Instant::now();
    if deadline <= now {
        return;
    }
    let left = deadline - now;
    if left > std::time::Duration::from_micros(1500) {
        std::thread::sleep(left - std::time::Duration::from_micros(1000));
    }
    while std::time::Instant::now() < deadline {
        std::thread::yield_now();
    }
}

/// Sets TCP_NODELAY on every TCP socket of this process and returns how many it set.
///
/// rosrust never sets it, so its TCP streams run Nagle's algorithm: a 100 Hz stream of small messages
/// then waits for the peer's delayed acknowledgements and arrives in bursts (measured on loopback:
/// feedback 17 ms old at the median, 40 ms at p99, and stale-feedback stops). roscpp publishers, Baxter's
/// among them, disable Nagle when the subscriber asks, as baxter_interface does. The sockets are rosrust's
/// own, so they are found through the process's descriptor table; new connections appear as peers
/// subscribe, so callers repeat this now and then.
#[cfg(target_os = "linux")]
pub fn tcp_nodelay() -> usize {
    let Ok(dir) = std::fs::read_dir("/proc/self/fd") else { return 0 };
    let mut set = 0;
    for entry in dir.flatten() {
        let Some(fd) = entry.file_name().to_str().and_then(|s| s.parse::<libc::c_int>().ok()) else { continue };
        if !std::fs::read_link(entry.path()).is_ok_and(|l| l.to_string_lossy().starts_with("socket:")) {
            continue;
        }
        let get = |level, name| {
            let mut v: libc::c_int = 0;
            let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
            // SAFETY: `fd` is a socket of this process (it may close meanwhile: then the call fails and
            // nothing is read); `v` and `len` are valid for the int the option returns.
            let r = unsafe { libc::getsockopt(fd, level, name, &mut v as *mut libc::c_int as *mut libc::c_void, &mut len) };
            (r == 0).then_some(v)
        };
        let tcp = get(libc::SOL_SOCKET, libc::SO_TYPE) == Some(libc::SOCK_STREAM)
            && matches!(get(libc::SOL_SOCKET, libc::SO_DOMAIN), Some(libc::AF_INET) | Some(libc::AF_INET6));
        if !tcp || get(libc::IPPROTO_TCP, libc::TCP_NODELAY) == Some(1) {
            continue;
        }
        let one: libc::c_int = 1;
        // SAFETY: as above; `one` is a valid int option value.
        let r = unsafe {
            libc::setsockopt(
                fd,
                libc::IPPROTO_TCP,
                libc::TCP_NODELAY,
                &one as *const libc::c_int as *const libc::c_void,
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if r == 0 {
            set += 1;
        }
    }
    set
}

#[cfg(not(target_os = "linux"))]
pub fn tcp_nodelay() -> usize {
    0
}

/// Puts this thread, and the threads it starts afterwards (rosrust's), on the real-time FIFO scheduler
/// at `priority` (1..99), so that a 100 Hz loop keeps its period on a busy machine. Needs root or
/// CAP_SYS_NICE (or an rtprio limit); says why when it cannot.
#[cfg(target_os = "linux")]
pub fn realtime(priority: i32) -> Result<(), String> {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: plain system call on the calling thread with a valid parameter block.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(format!("real-time scheduling (SCHED_FIFO {priority}) refused: {}", std::io::Error::last_os_error()))
    }
}

#[cfg(not(target_os = "linux"))]
pub fn realtime(_priority: i32) -> Result<(), String> {
    Err("real-time scheduling is only set up on Linux".into())
}
