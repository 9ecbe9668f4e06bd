//! TCP poses.

/// A TCP pose.
#[derive(Debug, Clone, PartialEq)]
pub struct TcpPose;

/// TCP poses.
pub fn tcp_poses() {}
