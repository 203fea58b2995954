//! The ROS 2 messages our logs carry, with their `ros2msg` schema texts and CDR
//! encodings.
//!
//! Standard types (`std_msgs`, `geometry_msgs`, `sensor_msgs`, `tf2_msgs`,
//! `visualization_msgs`, `builtin_interfaces`) follow the definitions of ROS 2 Humble and
//! later; where no standard message fits we use our own package `skillplan_msgs`. A schema
//! text is the type's own definition followed by every type it uses, each after a line of
//! 80 `=` and a `MSG: pkg/Type` line, as rosbag2 writes them.

use super::cdr::{CdrError, CdrReader, CdrWriter};

/// A value with a CDR encoding (a message or a nested type).
pub trait Cdr: Sized {
    /// Appends the value.
    fn enc(&self, w: &mut CdrWriter);
    /// Reads the value.
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;
}

/// A top-level ROS 2 message type.
pub trait RosMessage: Cdr {
    /// The type's name, e.g. `std_msgs/msg/String`.
    const TYPE: &'static str;
    /// The full `ros2msg` schema text (dependencies appended).
    fn definition() -> String;

    /// The message as a CDR buffer (encapsulation header included).
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.enc(&mut w);
        w.into_bytes()
    }

    /// Decodes a CDR buffer.
    fn from_cdr(buf: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(buf)?;
        Self::dec(&mut r)
    }
}

const SEP: &str =
    "================================================================================";

fn schema(own: &str, deps: &[&str]) -> String {
    let mut s = own.trim_end().to_string();
    s.push('\n');
    for d in deps {
        let def = DEFS
            .iter()
            .find(|(n, _)| n == d)
            .map(|(_, t)| *t)
            .unwrap_or_else(|| panic!("no definition of {d}"));
        s.push_str(SEP);
        s.push_str("\nMSG: ");
        s.push_str(d);
        s.push('\n');
        s.push_str(def.trim_end());
        s.push('\n');
    }
    s
}

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const COLOR: &str = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUAT: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const POSE: &str = "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n";
const TRANSFORM: &str = "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n";
const TF_STAMPED: &str =
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n";
const MARKER: &str = "int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
visualization_msgs/UVCoordinate[] uv_coordinates
string text
string mesh_resource
visualization_msgs/MeshFile mesh_file
bool mesh_use_embedded_materials
";
const COMPRESSED_IMAGE: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const UV: &str = "float32 u\nfloat32 v\n";
const MESH_FILE: &str = "string filename\nuint8[] data\n";

/// Definitions of the nested types, by name.
const DEFS: &[(&str, &str)] = &[
    ("builtin_interfaces/Time", TIME),
    ("builtin_interfaces/Duration", TIME),
    ("std_msgs/Header", HEADER),
    ("std_msgs/ColorRGBA", COLOR),
    ("geometry_msgs/Point", POINT),
    ("geometry_msgs/Vector3", POINT),
    ("geometry_msgs/Quaternion", QUAT),
    ("geometry_msgs/Pose", POSE),
    ("geometry_msgs/Transform", TRANSFORM),
    ("geometry_msgs/TransformStamped", TF_STAMPED),
    ("sensor_msgs/CompressedImage", COMPRESSED_IMAGE),
    ("visualization_msgs/UVCoordinate", UV),
    ("visualization_msgs/MeshFile", MESH_FILE),
    ("visualization_msgs/Marker", MARKER),
];

/// `builtin_interfaces/Time` (and `Duration`): seconds and nanoseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, below 1e9.
    pub nanosec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch.
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds after the epoch (negative times clamp to 0).
    pub fn nanos(&self) -> u64 {
        (self.sec.max(0) as u64) * 1_000_000_000 + u64::from(self.nanosec)
    }
}

impl Cdr for Time {
    fn enc(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32()?,
            nanosec: r.u32()?,
        })
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame.
    pub frame_id: String,
}

impl Header {
    /// A header at `ns` nanoseconds in `frame`.
    pub fn new(ns: u64, frame: &str) -> Self {
        Self {
            stamp: Time::from_nanos(ns),
            frame_id: frame.to_string(),
        }
    }
}

impl Cdr for Header {
    fn enc(&self, w: &mut CdrWriter) {
        self.stamp.enc(w);
        w.string(&self.frame_id);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::dec(r)?,
            frame_id: r.string()?,
        })
    }
}

/// `std_msgs/msg/String`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

impl Cdr for StringMsg {
    fn enc(&self, w: &mut CdrWriter) {
        w.string(&self.data);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { data: r.string()? })
    }
}

impl RosMessage for StringMsg {
    const TYPE: &'static str = "std_msgs/msg/String";
    fn definition() -> String {
        schema("string data", &[])
    }
}

/// `std_msgs/msg/Bool`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BoolMsg {
    /// The value.
    pub data: bool,
}

impl Cdr for BoolMsg {
    fn enc(&self, w: &mut CdrWriter) {
        w.bool(self.data);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { data: r.bool()? })
    }
}

impl RosMessage for BoolMsg {
    const TYPE: &'static str = "std_msgs/msg/Bool";
    fn definition() -> String {
        schema("bool data", &[])
    }
}

/// `sensor_msgs/msg/JointState`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointState {
    /// Header.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad or m).
    pub position: Vec<f64>,
    /// Velocities.
    pub velocity: Vec<f64>,
    /// Efforts.
    pub effort: Vec<f64>,
}

impl Cdr for JointState {
    fn enc(&self, w: &mut CdrWriter) {
        self.header.enc(w);
        w.string_seq(&self.name);
        w.f64_seq(&self.position);
        w.f64_seq(&self.velocity);
        w.f64_seq(&self.effort);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::dec(r)?,
            name: r.string_seq()?,
            position: r.f64_seq()?,
            velocity: r.f64_seq()?,
            effort: r.f64_seq()?,
        })
    }
}

impl RosMessage for JointState {
    const TYPE: &'static str = "sensor_msgs/msg/JointState";
    fn definition() -> String {
        schema(
            "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort",
            &["std_msgs/Header", "builtin_interfaces/Time"],
        )
    }
}

/// A rigid transform: translation (m) and unit quaternion `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Translation.
    pub translation: [f64; 3],
    /// Rotation `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

impl Default for Transform {
    fn default() -> Self {
        Self {
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl Transform {
    /// A translation and a rotation about z by `yaw`.
    pub fn planar(x: f64, y: f64, z: f64, yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self {
            translation: [x, y, z],
            rotation: [0.0, 0.0, s, c],
        }
    }
}

fn enc3(w: &mut CdrWriter, v: &[f64; 3]) {
    v.iter().for_each(|&x| w.f64(x));
}
fn dec3(r: &mut CdrReader<'_>) -> Result<[f64; 3], CdrError> {
    Ok([r.f64()?, r.f64()?, r.f64()?])
}
fn enc4(w: &mut CdrWriter, v: &[f64; 4]) {
    v.iter().for_each(|&x| w.f64(x));
}
fn dec4(r: &mut CdrReader<'_>) -> Result<[f64; 4], CdrError> {
    Ok([r.f64()?, r.f64()?, r.f64()?, r.f64()?])
}

/// `geometry_msgs/TransformStamped`: `child` in `header.frame_id`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TransformStamped {
    /// Header (parent frame).
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent.
    pub transform: Transform,
}

impl Cdr for TransformStamped {
    fn enc(&self, w: &mut CdrWriter) {
        self.header.enc(w);
        w.string(&self.child_frame_id);
        enc3(w, &self.transform.translation);
        enc4(w, &self.transform.rotation);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::dec(r)?,
            child_frame_id: r.string()?,
            transform: Transform {
                translation: dec3(r)?,
                rotation: dec4(r)?,
            },
        })
    }
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl Cdr for TfMessage {
    fn enc(&self, w: &mut CdrWriter) {
        w.len(self.transforms.len());
        self.transforms.iter().for_each(|t| t.enc(w));
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let n = r.len(4 + 4 + 4 + 4 + 56)?;
        Ok(Self {
            transforms: (0..n)
                .map(|_| TransformStamped::dec(r))
                .collect::<Result<_, _>>()?,
        })
    }
}

impl RosMessage for TfMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
    fn definition() -> String {
        schema(
            "geometry_msgs/TransformStamped[] transforms",
            &[
                "geometry_msgs/TransformStamped",
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/Transform",
                "geometry_msgs/Vector3",
                "geometry_msgs/Quaternion",
            ],
        )
    }
}

/// `std_msgs/ColorRGBA`.
pub type Color = [f32; 4];

/// Marker types of `visualization_msgs/Marker`.
pub mod marker_type {
    /// ARROW.
    pub const ARROW: i32 = 0;
    /// CUBE.
    pub const CUBE: i32 = 1;
    /// SPHERE.
    pub const SPHERE: i32 = 2;
    /// CYLINDER.
    pub const CYLINDER: i32 = 3;
    /// LINE_STRIP.
    pub const LINE_STRIP: i32 = 4;
    /// LINE_LIST.
    pub const LINE_LIST: i32 = 5;
    /// TEXT_VIEW_FACING.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// TRIANGLE_LIST.
    pub const TRIANGLE_LIST: i32 = 11;
}

/// `visualization_msgs/msg/Marker` (texture and mesh fields are written empty and skipped
/// when read).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Marker {
    /// Header.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Type ([`marker_type`]).
    pub kind: i32,
    /// Action (0 add, 2 delete, 3 delete all).
    pub action: i32,
    /// Pose.
    pub pose: Transform,
    /// Scale.
    pub scale: [f64; 3],
    /// Colour.
    pub color: Color,
    /// Points (line strips, triangle lists).
    pub points: Vec<[f64; 3]>,
    /// Per-point colours (may be empty).
    pub colors: Vec<Color>,
    /// Text (TEXT_VIEW_FACING).
    pub text: String,
    /// Mesh resource URI (MESH_RESOURCE).
    pub mesh_resource: String,
}

fn enc_color(w: &mut CdrWriter, c: &Color) {
    c.iter().for_each(|&x| w.f32(x));
}
fn dec_color(r: &mut CdrReader<'_>) -> Result<Color, CdrError> {
    Ok([r.f32()?, r.f32()?, r.f32()?, r.f32()?])
}

impl Cdr for Marker {
    fn enc(&self, w: &mut CdrWriter) {
        self.header.enc(w);
        w.string(&self.ns);
        w.i32(self.id);
        w.i32(self.kind);
        w.i32(self.action);
        enc3(w, &self.pose.translation);
        enc4(w, &self.pose.rotation);
        enc3(w, &self.scale);
        enc_color(w, &self.color);
        Time::default().enc(w); // lifetime: forever
        w.bool(false); // frame_locked
        w.len(self.points.len());
        self.points.iter().for_each(|p| enc3(w, p));
        w.len(self.colors.len());
        self.colors.iter().for_each(|c| enc_color(w, c));
        w.string(""); // texture_resource
        Header::default().enc(w); // texture.header
        w.string(""); // texture.format
        w.u8_seq(&[]); // texture.data
        w.len(0); // uv_coordinates
        w.string(&self.text);
        w.string(&self.mesh_resource);
        w.string(""); // mesh_file.filename
        w.u8_seq(&[]); // mesh_file.data
        w.bool(false); // mesh_use_embedded_materials
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::dec(r)?;
        let ns = r.string()?;
        let id = r.i32()?;
        let kind = r.i32()?;
        let action = r.i32()?;
        let pose = Transform {
            translation: dec3(r)?,
            rotation: dec4(r)?,
        };
        let scale = dec3(r)?;
        let color = dec_color(r)?;
        Time::dec(r)?;
        r.bool()?;
        let n = r.len(24)?;
        let points = (0..n).map(|_| dec3(r)).collect::<Result<_, _>>()?;
        let n = r.len(16)?;
        let colors = (0..n).map(|_| dec_color(r)).collect::<Result<_, _>>()?;
        r.string()?;
        Header::dec(r)?;
        r.string()?;
        r.u8_seq()?;
        let n = r.len(8)?;
        for _ in 0..n {
            r.f32()?;
            r.f32()?;
        }
        let text = r.string()?;
        let mesh_resource = r.string()?;
        r.string()?;
        r.u8_seq()?;
        r.bool()?;
        Ok(Self {
            header,
            ns,
            id,
            kind,
            action,
            pose,
            scale,
            color,
            points,
            colors,
            text,
            mesh_resource,
        })
    }
}

const MARKER_DEPS: &[&str] = &[
    "std_msgs/Header",
    "builtin_interfaces/Time",
    "geometry_msgs/Pose",
    "geometry_msgs/Point",
    "geometry_msgs/Quaternion",
    "geometry_msgs/Vector3",
    "std_msgs/ColorRGBA",
    "builtin_interfaces/Duration",
    "sensor_msgs/CompressedImage",
    "visualization_msgs/UVCoordinate",
    "visualization_msgs/MeshFile",
];

impl RosMessage for Marker {
    const TYPE: &'static str = "visualization_msgs/msg/Marker";
    fn definition() -> String {
        schema(MARKER, MARKER_DEPS)
    }
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

impl Cdr for MarkerArray {
    fn enc(&self, w: &mut CdrWriter) {
        w.len(self.markers.len());
        self.markers.iter().for_each(|m| m.enc(w));
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let n = r.len(100)?;
        Ok(Self {
            markers: (0..n).map(|_| Marker::dec(r)).collect::<Result<_, _>>()?,
        })
    }
}

impl RosMessage for MarkerArray {
    const TYPE: &'static str = "visualization_msgs/msg/MarkerArray";
    fn definition() -> String {
        let mut deps = vec!["visualization_msgs/Marker"];
        deps.extend_from_slice(MARKER_DEPS);
        schema("visualization_msgs/Marker[] markers", &deps)
    }
}

/// `skillplan_msgs/msg/NeedleStep`: one row of a Needle Master trial file, exactly.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NeedleStep {
    /// Row index in the trial.
    pub index: u32,
    /// Milliseconds since the level was created.
    pub t_ms: i64,
    /// Tip x, screen pixels.
    pub x: f64,
    /// Tip y, screen pixels, y down.
    pub y: f64,
    /// Heading `w`, radians.
    pub w: f64,
    /// Raw movement command.
    pub movement: f64,
    /// Raw rotation command.
    pub rotation: f64,
}

impl Cdr for NeedleStep {
    fn enc(&self, w: &mut CdrWriter) {
        w.u32(self.index);
        w.i64(self.t_ms);
        for v in [self.x, self.y, self.w, self.movement, self.rotation] {
            w.f64(v);
        }
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            index: r.u32()?,
            t_ms: r.i64()?,
            x: r.f64()?,
            y: r.f64()?,
            w: r.f64()?,
            movement: r.f64()?,
            rotation: r.f64()?,
        })
    }
}

impl RosMessage for NeedleStep {
    const TYPE: &'static str = "skillplan_msgs/msg/NeedleStep";
    fn definition() -> String {
        schema(
            "uint32 index\nint64 t_ms\nfloat64 x\nfloat64 y\nfloat64 w\nfloat64 movement\nfloat64 rotation",
            &[],
        )
    }
}

/// `skillplan_msgs/msg/Features`: a step's features under its active action.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Features {
    /// The active action.
    pub action: String,
    /// Feature names.
    pub names: Vec<String>,
    /// Values, one per name.
    pub values: Vec<f64>,
}

impl Cdr for Features {
    fn enc(&self, w: &mut CdrWriter) {
        w.string(&self.action);
        w.string_seq(&self.names);
        w.f64_seq(&self.values);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            action: r.string()?,
            names: r.string_seq()?,
            values: r.f64_seq()?,
        })
    }
}

impl RosMessage for Features {
    const TYPE: &'static str = "skillplan_msgs/msg/Features";
    fn definition() -> String {
        schema("string action\nstring[] names\nfloat64[] values", &[])
    }
}

/// `skillplan_msgs/msg/PlannerIteration`: one CEM iteration of one action.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlannerIteration {
    /// The action's name.
    pub action: String,
    /// The action's index in the chain.
    pub action_index: u32,
    /// Iteration index.
    pub iteration: u32,
    /// Cost `J_t = -(1/M) sum_j l_j` (plot `/planner/iteration.cost`).
    pub cost: f64,
    /// Samples accepted.
    pub accepted: u32,
    /// Samples rejected.
    pub rejected: u32,
    /// Rejection reasons.
    pub rejected_reasons: Vec<String>,
    /// Rejections per reason.
    pub rejected_counts: Vec<u32>,
    /// Highest log-weight.
    pub best_log_weight: f64,
    /// Diagonal term added to the covariance.
    pub diag: f64,
    /// Surrogate mean after the update.
    pub mean: Vec<f64>,
}

impl Cdr for PlannerIteration {
    fn enc(&self, w: &mut CdrWriter) {
        w.string(&self.action);
        w.u32(self.action_index);
        w.u32(self.iteration);
        w.f64(self.cost);
        w.u32(self.accepted);
        w.u32(self.rejected);
        w.string_seq(&self.rejected_reasons);
        w.u32_seq(&self.rejected_counts);
        w.f64(self.best_log_weight);
        w.f64(self.diag);
        w.f64_seq(&self.mean);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            action: r.string()?,
            action_index: r.u32()?,
            iteration: r.u32()?,
            cost: r.f64()?,
            accepted: r.u32()?,
            rejected: r.u32()?,
            rejected_reasons: r.string_seq()?,
            rejected_counts: r.u32_seq()?,
            best_log_weight: r.f64()?,
            diag: r.f64()?,
            mean: r.f64_seq()?,
        })
    }
}

impl RosMessage for PlannerIteration {
    const TYPE: &'static str = "skillplan_msgs/msg/PlannerIteration";
    fn definition() -> String {
        schema(
            "string action\nuint32 action_index\nuint32 iteration\nfloat64 cost\nuint32 accepted\nuint32 rejected\nstring[] rejected_reasons\nuint32[] rejected_counts\nfloat64 best_log_weight\nfloat64 diag\nfloat64[] mean",
            &[],
        )
    }
}

/// `skillplan_msgs/msg/PlannerSamples`: every sample one CEM iteration drew.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlannerSamples {
    /// The action's name.
    pub action: String,
    /// The action's index in the chain.
    pub action_index: u32,
    /// Iteration index.
    pub iteration: u32,
    /// Parameter dimension `d`.
    pub dim: u32,
    /// Parameters, row-major `(n, d)`.
    pub params: Vec<f64>,
    /// Log-weight per sample (NaN when rejected).
    pub log_weights: Vec<f64>,
    /// Whether each sample was accepted.
    pub accepted: Vec<bool>,
    /// Rejection reason per sample (empty when accepted).
    pub reasons: Vec<String>,
}

impl Cdr for PlannerSamples {
    fn enc(&self, w: &mut CdrWriter) {
        w.string(&self.action);
        w.u32(self.action_index);
        w.u32(self.iteration);
        w.u32(self.dim);
        w.f64_seq(&self.params);
        w.f64_seq(&self.log_weights);
        w.bool_seq(&self.accepted);
        w.string_seq(&self.reasons);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            action: r.string()?,
            action_index: r.u32()?,
            iteration: r.u32()?,
            dim: r.u32()?,
            params: r.f64_seq()?,
            log_weights: r.f64_seq()?,
            accepted: r.bool_seq()?,
            reasons: r.string_seq()?,
        })
    }
}

impl RosMessage for PlannerSamples {
    const TYPE: &'static str = "skillplan_msgs/msg/PlannerSamples";
    fn definition() -> String {
        schema(
            "string action\nuint32 action_index\nuint32 iteration\nuint32 dim\nfloat64[] params\nfloat64[] log_weights\nbool[] accepted\nstring[] reasons",
            &[],
        )
    }
}

/// `skillplan_msgs/msg/ArmStep`: one step of an arm demonstration, exactly.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ArmStep {
    /// Step index.
    pub index: u32,
    /// Time since the start (s).
    pub time: f64,
    /// Joint values.
    pub q: Vec<f64>,
    /// Grasp frame pose in the base frame: `[x, y, z, qx, qy, qz, qw]`.
    pub ee: Vec<f64>,
    /// Gripper command: closed.
    pub gripper_closed: bool,
    /// Object poses in the base frame, 7 values each (as `ee`), in workcell order.
    pub objects: Vec<f64>,
    /// Predicate values, in the order of the channel's `predicates` metadata.
    pub predicates: Vec<bool>,
}

impl Cdr for ArmStep {
    fn enc(&self, w: &mut CdrWriter) {
        w.u32(self.index);
        w.f64(self.time);
        w.f64_seq(&self.q);
        w.f64_seq(&self.ee);
        w.bool(self.gripper_closed);
        w.f64_seq(&self.objects);
        w.bool_seq(&self.predicates);
    }
    fn dec(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            index: r.u32()?,
            time: r.f64()?,
            q: r.f64_seq()?,
            ee: r.f64_seq()?,
            gripper_closed: r.bool()?,
            objects: r.f64_seq()?,
            predicates: r.bool_seq()?,
        })
    }
}

impl RosMessage for ArmStep {
    const TYPE: &'static str = "skillplan_msgs/msg/ArmStep";
    fn definition() -> String {
        schema(
            "uint32 index\nfloat64 time\nfloat64[] q\nfloat64[] ee\nbool gripper_closed\nfloat64[] objects\nbool[] predicates",
            &[],
        )
    }
}

/// The schema names this crate writes and reads, with their definitions.
pub fn known_schemas() -> Vec<(&'static str, String)> {
    vec![
        (StringMsg::TYPE, StringMsg::definition()),
        (BoolMsg::TYPE, BoolMsg::definition()),
        (JointState::TYPE, JointState::definition()),
        (TfMessage::TYPE, TfMessage::definition()),
        (Marker::TYPE, Marker::definition()),
        (MarkerArray::TYPE, MarkerArray::definition()),
        (NeedleStep::TYPE, NeedleStep::definition()),
        (Features::TYPE, Features::definition()),
        (PlannerIteration::TYPE, PlannerIteration::definition()),
        (PlannerSamples::TYPE, PlannerSamples::definition()),
        (ArmStep::TYPE, ArmStep::definition()),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marker_array_round_trips_and_schema_lists_dependencies() {
        let m = Marker {
            header: Header::new(1_500_000_000, "map"),
            ns: "gates".into(),
            id: 3,
            kind: marker_type::LINE_STRIP,
            points: vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
            colors: vec![[0.1, 0.2, 0.3, 1.0]],
            text: "hi".into(),
            scale: [0.01, 0.0, 0.0],
            ..Marker::default()
        };
        let a = MarkerArray {
            markers: vec![m.clone(), m],
        };
        let b = a.to_cdr();
        assert_eq!(MarkerArray::from_cdr(&b).unwrap(), a);
        let d = MarkerArray::definition();
        assert!(d.starts_with("visualization_msgs/Marker[] markers\n"));
        assert!(d.contains(&format!("{SEP}\nMSG: visualization_msgs/MeshFile\n")));
        assert_eq!(d.matches("MSG: ").count(), 12);
        assert_eq!(
            a.markers[0].header.stamp,
            Time {
                sec: 1,
                nanosec: 500_000_000
            }
        );
    }
}
