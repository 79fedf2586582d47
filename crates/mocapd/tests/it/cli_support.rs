//! Running the `mocapd` executable from a test.

use std::net::{TcpListener, UdpSocket};
use std::process::{Child, Command, Output};

/// `mocapd ARGS…`, run to completion.
pub fn mocapd(args: &[&str]) -> Output {
    mocapd_with(&[], args)
}

/// `mocapd ARGS…` with the environment variables `env` set, run to completion.
pub fn mocapd_with(env: &[(&str, &str)], args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .envs(env.iter().copied())
        .args(args)
        .output()
        .expect("run mocapd")
}

/// `mocapd ARGS…`, which must succeed: its stdout.
pub fn mocapd_ok(args: &[&str]) -> String {
    mocapd_ok_with(&[], args)
}

/// `mocapd ARGS…` with the environment variables `env` set, which must succeed: its stdout.
pub fn mocapd_ok_with(env: &[(&str, &str)], args: &[&str]) -> String {
    let output = mocapd_with(env, args);
    assert!(
        output.status.success(),
        "mocapd {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).unwrap()
}

pub fn free_tcp_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

pub fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed when the test ends, however it ends.
pub struct Running(pub Option<Child>);

impl Running {
    pub fn child(&mut self) -> &mut Child {
        self.0.as_mut().expect("running")
    }
    pub fn take(&mut self) -> Child {
        self.0.take().expect("running")
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
