//! Arm demonstrations as MCAP logs.
