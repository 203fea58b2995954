//! The crate's one error type.

use std::path::PathBuf;

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in `skillplan-sim`; each variant names the file and line
/// (or the field) at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A line of a file is malformed (line 0: the file as a whole).
    #[error("{}{}: {message}", .path.display(), if *.line == 0 { String::new() } else { format!(":{}", .line) })]
    Parse {
        /// The file (or `<string>`).
        path: PathBuf,
        /// 1-based line number (0 when the file as a whole is at fault).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A value given in code is out of its range.
    #[error("invalid {field}: {reason}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// A task specification is malformed or inconsistent: the file and the key path (such as
    /// `objects[1].shapes[0].box`) at fault.
    #[error("{}: {key}: {message}", .path.display())]
    Spec {
        /// The file (or `<dict>`, `<string>`).
        path: PathBuf,
        /// The key path at fault (`""` for the document as a whole).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A recording given as data is malformed: the field (`time`, `q`, `gripper`,
    /// `objects`, `labels`) and, where one step is at fault, the step.
    #[error("recording: {field}{}: {message}", .step.map(|s| format!(" at step {s}")).unwrap_or_default())]
    Recording {
        /// The field.
        field: &'static str,
        /// The step at fault, if one is.
        step: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// An error of the core library.
    #[error(transparent)]
    Core(#[from] skillplan_core::Error),
    /// A URDF document could not be parsed (unreadable XML, a missing required element or
    /// attribute, a bad number): urdf-rs's message, or ours.
    #[error("{}: invalid URDF: {message}", .path.display())]
    Urdf {
        /// The file (or `<string>`).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A joint names a parent or child link that the document does not define.
    #[error("{}: joint '{joint}' names unknown {role} link '{link}'", .path.display())]
    UnknownLink {
        /// The file (or `<string>`).
        path: PathBuf,
        /// The joint.
        joint: String,
        /// `"parent"` or `"child"`.
        role: &'static str,
        /// The link name it gives.
        link: String,
    },
    /// Two links or two joints share a name.
    #[error("{}: duplicate {kind} name '{name}'", .path.display())]
    DuplicateName {
        /// The file (or `<string>`).
        path: PathBuf,
        /// `"link"` or `"joint"`.
        kind: &'static str,
        /// The name.
        name: String,
    },
    /// A link is the child of more than one joint.
    #[error("{}: link '{link}' is the child of several joints: {}", .path.display(), .joints.join(", "))]
    SeveralParents {
        /// The file (or `<string>`).
        path: PathBuf,
        /// The link.
        link: String,
        /// The joints that name it as child.
        joints: Vec<String>,
    },
    /// The joints form a cycle: these links are not reachable from a root.
    #[error("{}: kinematic cycle through links {}", .path.display(), .links.join(", "))]
    KinematicCycle {
        /// The file (or `<string>`).
        path: PathBuf,
        /// The links on (or hanging from) the cycle.
        links: Vec<String>,
    },
    /// The link tree has more than one root (a link that is no joint's child).
    #[error("{}: several root links: {}", .path.display(), .roots.join(", "))]
    SeveralRoots {
        /// The file (or `<string>`).
        path: PathBuf,
        /// The roots.
        roots: Vec<String>,
    },
    /// A movable joint's axis is zero (or not finite).
    #[error("{}: joint '{joint}' has a zero axis {axis:?}", .path.display())]
    ZeroAxis {
        /// The file (or `<string>`).
        path: PathBuf,
        /// The joint.
        joint: String,
        /// The axis as written.
        axis: [f64; 3],
    },
    /// A joint type or feature the model does not support (floating, planar, spherical; a
    /// mimic of a fixed joint or of another mimic).
    #[error("{}: joint '{joint}': {what}", .path.display())]
    UnsupportedJoint {
        /// The file (or `<string>`).
        path: PathBuf,
        /// The joint.
        joint: String,
        /// What is unsupported.
        what: String,
    },
    /// A collision mesh could not be found, read or parsed.
    #[error("{}: link '{link}': mesh '{filename}' ({}): {message}", .path.display(), .resolved.display())]
    Mesh {
        /// The URDF file (or `<string>`).
        path: PathBuf,
        /// The link whose collision element names the mesh.
        link: String,
        /// The filename as the URDF writes it.
        filename: String,
        /// Where we looked for it.
        resolved: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A slice or matrix given to a kinematics function has the wrong size.
    #[error("{what}: expected {expected}, got {got}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// The size the robot needs.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// A link or joint name (or index) the robot does not have.
    #[error("robot '{robot}' has no {kind} '{name}'")]
    UnknownName {
        /// The robot.
        robot: String,
        /// `"link"` or `"joint"`.
        kind: &'static str,
        /// The name (or index) asked for.
        name: String,
    },
    /// Inverse kinematics did not reach the target within the iteration cap.
    #[error(
        "IK for link '{link}' did not converge in {iterations} iterations ({restarts} restarts): \
         position error {position_error:.3e} m, angle error {angle_error:.3e} rad"
    )]
    IkNotConverged {
        /// The target link.
        link: String,
        /// Iterations spent over all attempts.
        iterations: usize,
        /// Restarts tried after the first attempt.
        restarts: usize,
        /// Best position error reached (m).
        position_error: f64,
        /// Best angle error reached (rad).
        angle_error: f64,
    },
    /// A collision shape parry cannot build (a zero or non-finite extent, a flat or empty
    /// mesh hull).
    #[error("'{owner}': unusable collision shape {shape}")]
    CollisionShape {
        /// The link or obstacle it belongs to.
        owner: String,
        /// The shape, as debug text.
        shape: String,
    },
    /// An MCAP log is not one we can read (not MCAP, damaged before any message, a
    /// record mcap cannot parse), or a log could not be written.
    #[error("{}: MCAP: {message}", .path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A channel of an MCAP log has a schema (name or encoding) or a message encoding we
    /// do not read.
    #[error("{}: channel '{topic}' has {found}; expected {expected}", .path.display())]
    UnknownSchema {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// What it has: schema name, schema encoding, message encoding.
        found: String,
        /// What was expected there.
        expected: String,
    },
    /// An MCAP log lacks a channel its kind of log needs.
    #[error("{}: no channel '{topic}' ({schema}) in the log{}", .path.display(), if .topics.is_empty() { String::new() } else { format!("; it has {}", .topics.join(", ")) })]
    MissingChannel {
        /// The file.
        path: PathBuf,
        /// The topic needed.
        topic: String,
        /// Its schema.
        schema: String,
        /// The topics the log has.
        topics: Vec<String>,
    },
    /// A message of an MCAP log does not decode as its schema says.
    #[error("{}: message {index} on '{topic}' ({schema}): {message}", .path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The schema.
        schema: String,
        /// Index of the message on its topic.
        index: usize,
        /// What is wrong.
        message: String,
    },
    /// Random object placements kept overlapping.
    #[error("no non-overlapping placement of {} in {attempts} attempts", .objects.join(", "))]
    Placement {
        /// The objects to place.
        objects: Vec<String>,
        /// Attempts made.
        attempts: u64,
    },
}

impl Error {
    /// An MCAP log error of `path`.
    #[cfg(feature = "record")]
    pub(crate) fn mcap(path: &std::path::Path, message: impl Into<String>) -> Self {
        Error::Mcap {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// Reads a whole file, naming it on failure.
#[cfg(any(feature = "needle", feature = "arm"))]
pub(crate) fn read_text(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a whole file, naming it on failure.
#[cfg(feature = "needle")]
pub(crate) fn write_text(path: &std::path::Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}
