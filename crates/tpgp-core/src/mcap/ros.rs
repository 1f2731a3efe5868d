//! The ROS message types tpgp reads, and where in each the pose, the transforms or the
//! gripper value sit: a plan of field paths made once per channel from its definition, then
//! applied to every message the CDR decoder reads.
//!
//! Definitions come from the recording (MCAP schemas, rosbag2 `message_definitions`); for
//! recordings that carry none (sqlite3 bags before ROS 2 Iron) the standard definitions
//! below stand in.

use super::cdr::{self, Budget, Value};
use super::msgdef::{MsgDef, Shape, Ty};
use super::{DecodeError, Decoded, RawPose, RawTransform};

/// `ros2msg` definition of `geometry_msgs/msg/PoseStamped`, dependencies appended the way
/// rosbag2 writes them.
pub(crate) const POSE_STAMPED_MSG: &str = include_str!("msg/geometry_msgs_PoseStamped.msg");

/// `ros2msg` definition of `tf2_msgs/msg/TFMessage`.
pub(crate) const TF_MESSAGE_MSG: &str = include_str!("msg/tf2_msgs_TFMessage.msg");

/// `ros2msg` definition of `std_msgs/msg/Float64`.
pub(crate) const FLOAT64_MSG: &str = "float64 data\n";

/// Standard definitions of the types used by the ones tpgp reads.
const DEPENDENCIES: [(&str, &str); 12] = [
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Quaternion", "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"),
    ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"),
    ("geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose pose\nfloat64[36] covariance\n"),
    ("geometry_msgs/Twist", "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"),
    ("geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist twist\nfloat64[36] covariance\n"),
    (
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    ),
    (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    ),
    ("std_msgs/Empty", ""),
];

/// Top-level types read, with their standard fields.
const TOP_LEVEL: [(&str, &str); 10] = [
    ("geometry_msgs/PoseStamped", "std_msgs/Header header\ngeometry_msgs/Pose pose\n"),
    (
        "geometry_msgs/PoseWithCovarianceStamped",
        "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose\n",
    ),
    (
        "nav_msgs/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    ),
    (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    ),
    ("tf2_msgs/TFMessage", "geometry_msgs/TransformStamped[] transforms\n"),
    ("std_msgs/Float64", "float64 data\n"),
    ("std_msgs/Float32", "float32 data\n"),
    ("std_msgs/Bool", "bool data\n"),
    (
        "sensor_msgs/JointState",
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
    ),
    ("std_msgs/Empty", ""),
];

/// The standard definition of `name` (`package/Name` or `package/msg/Name`), dependencies
/// appended; `None` for a type tpgp does not read.
pub(crate) fn standard_definition(name: &str) -> Option<String> {
    let name = super::msgdef::normalise(name);
    let (_, body) = TOP_LEVEL.iter().find(|(n, _)| *n == name)?;
    let mut text = body.to_string();
    for (dep, body) in DEPENDENCIES {
        text.push_str("================================================================================\nMSG: ");
        text.push_str(dep);
        text.push('\n');
        text.push_str(body);
    }
    Some(text)
}

/// What a channel's messages are for, from the schema name alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    /// A trajectory; `primary` types (PoseStamped) win auto-detection over the others.
    Pose {
        primary: bool,
    },
    Transforms,
    Gripper,
}

/// The role of a CDR type, by its (normalised) name.
pub(crate) fn role(schema: &str) -> Option<Role> {
    Some(match super::msgdef::normalise(schema).as_str() {
        "geometry_msgs/PoseStamped" => Role::Pose { primary: true },
        "nav_msgs/Odometry"
        | "geometry_msgs/PoseWithCovarianceStamped"
        | "geometry_msgs/TransformStamped" => Role::Pose { primary: false },
        "tf2_msgs/TFMessage" => Role::Transforms,
        "std_msgs/Float64" | "std_msgs/Float32" | "std_msgs/Bool" | "sensor_msgs/JointState" => {
            Role::Gripper
        }
        _ => return None,
    })
}

/// Full paths of a stamp (sec, nanosec), relative to a message type.
type StampPaths = [Vec<usize>; 2];

/// Where a pose sits: header stamp and frame id, position and orientation leaves.
#[derive(Debug)]
struct PoseLeaves {
    stamp: StampPaths,
    frame: Vec<usize>,
    position: [Vec<usize>; 3],
    orientation: [Vec<usize>; 4],
}

fn leaf(def: &MsgDef, ty: usize, dotted: &str) -> Result<Vec<usize>, String> {
    match def.path_in(ty, dotted) {
        Some((p, Ty::Prim(_), Shape::One)) => Ok(p),
        _ => Err(format!(
            "the definition of {} has no field {dotted} (a number or string)",
            def.types[ty].name
        )),
    }
}

impl PoseLeaves {
    fn new(def: &MsgDef, ty: usize, position: &str, orientation: &str) -> Result<Self, String> {
        let l = |p: &str| leaf(def, ty, p);
        let xyz = |base: &str| -> Result<[Vec<usize>; 3], String> {
            Ok([l(&format!("{base}.x"))?, l(&format!("{base}.y"))?, l(&format!("{base}.z"))?])
        };
        let [x, y, z] = xyz(orientation)?;
        Ok(Self {
            stamp: [l("header.stamp.sec")?, l("header.stamp.nanosec")?],
            frame: l("header.frame_id")?,
            position: xyz(position)?,
            orientation: [x, y, z, l(&format!("{orientation}.w"))?],
        })
    }
}

/// How to read the trajectory from one channel's messages.
#[derive(Debug)]
pub(crate) struct PosePlan {
    def: MsgDef,
    leaves: PoseLeaves,
}

/// How to read transforms from one channel's messages (`tf2_msgs/msg/TFMessage`).
#[derive(Debug)]
pub(crate) struct TfPlan {
    def: MsgDef,
    transforms: Vec<usize>,
    leaves: PoseLeaves,
    child: Vec<usize>,
}

/// How to read a gripper value from one channel's messages.
#[derive(Debug)]
pub(crate) enum GripperPlan {
    /// `data` of `std_msgs/msg/Float64`, `Float32` or `Bool` (false 0, true 1).
    Scalar { def: MsgDef, data: Vec<usize> },
    /// `sensor_msgs/msg/JointState`: the position of one joint.
    Joint {
        def: MsgDef,
        stamp: StampPaths,
        names: Vec<usize>,
        positions: Vec<usize>,
        joint: Option<String>,
    },
}

impl PosePlan {
    pub(crate) fn new(def: MsgDef) -> Result<Self, String> {
        let (position, orientation) = match def.name() {
            "geometry_msgs/PoseStamped" => ("pose.position", "pose.orientation"),
            "geometry_msgs/TransformStamped" => ("transform.translation", "transform.rotation"),
            _ => ("pose.pose.position", "pose.pose.orientation"),
        };
        let leaves = PoseLeaves::new(&def, 0, position, orientation)?;
        Ok(Self { def, leaves })
    }

    pub(crate) fn decode(
        &self,
        data: &[u8],
        budget: &mut Budget,
    ) -> Result<Decoded<RawPose>, DecodeError> {
        let v = cdr::decode(&self.def, data, budget)?;
        let (stamp_ns, frame_id, position, orientation) = pose_of(&v, &self.leaves)?;
        Ok(Decoded { stamp_ns: Some(stamp_ns), value: RawPose { frame_id, position, orientation } })
    }
}

fn number(v: &Value, path: &[usize]) -> Result<f64, DecodeError> {
    v.at(path).and_then(Value::as_f64).ok_or_else(|| DecodeError::new("field", "a number"))
}

fn stamp(v: &Value, p: &StampPaths) -> Result<i64, DecodeError> {
    let sec = v
        .at(&p[0])
        .and_then(Value::as_i64)
        .ok_or_else(|| DecodeError::new("header.stamp.sec", "an integer"))?;
    let nsec = v
        .at(&p[1])
        .and_then(Value::as_i64)
        .ok_or_else(|| DecodeError::new("header.stamp.nanosec", "an integer"))?;
    sec.checked_mul(1_000_000_000).and_then(|s| s.checked_add(nsec)).ok_or_else(|| {
        DecodeError::new("header.stamp", format!("a time within +-292 years of 1970, got {sec} s"))
    })
}

type PoseParts = (i64, String, [f64; 3], [f64; 4]);

fn pose_of(v: &Value, l: &PoseLeaves) -> Result<PoseParts, DecodeError> {
    let frame = match v.at(&l.frame) {
        Some(Value::Str(s)) => s.clone(),
        _ => return Err(DecodeError::new("header.frame_id", "a string")),
    };
    let p = [number(v, &l.position[0])?, number(v, &l.position[1])?, number(v, &l.position[2])?];
    let q = [
        number(v, &l.orientation[0])?,
        number(v, &l.orientation[1])?,
        number(v, &l.orientation[2])?,
        number(v, &l.orientation[3])?,
    ];
    Ok((stamp(v, &l.stamp)?, frame, p, q))
}

impl TfPlan {
    pub(crate) fn new(def: MsgDef) -> Result<Self, String> {
        let transforms = match def.path("transforms") {
            Some((p, Ty::Msg(_), Shape::Sequence)) => p,
            _ => {
                return Err(format!(
                    "the definition of {} has no sequence 'transforms'",
                    def.name()
                ));
            }
        };
        let Some((_, Ty::Msg(element), _)) = def.path("transforms") else {
            return Err("transforms is not a message sequence".to_string());
        };
        let leaves = PoseLeaves::new(&def, element, "transform.translation", "transform.rotation")?;
        let child = leaf(&def, element, "child_frame_id")?;
        Ok(Self { def, transforms, leaves, child })
    }

    pub(crate) fn decode(
        &self,
        data: &[u8],
        budget: &mut Budget,
    ) -> Result<Vec<RawTransform>, DecodeError> {
        let v = cdr::decode(&self.def, data, budget)?;
        let Some(Value::List(list)) = v.at(&self.transforms) else {
            return Err(DecodeError::new("transforms", "a sequence"));
        };
        let mut out = Vec::with_capacity(list.len());
        for (i, t) in list.iter().enumerate() {
            let within = |e: DecodeError| e.within(&format!("transforms[{i}]"));
            let (stamp_ns, parent, translation, rotation) =
                pose_of(t, &self.leaves).map_err(within)?;
            let child = match t.at(&self.child) {
                Some(Value::Str(s)) => s.clone(),
                _ => return Err(within(DecodeError::new("child_frame_id", "a string"))),
            };
            out.push(RawTransform {
                stamp_ns: Some(stamp_ns),
                parent,
                child,
                translation,
                rotation: Some(rotation),
            });
        }
        Ok(out)
    }
}

impl GripperPlan {
    /// A plan for a gripper type; `joint` picks the joint of a JointState.
    pub(crate) fn new(def: MsgDef, joint: Option<&str>) -> Result<Self, String> {
        if def.name() == "sensor_msgs/JointState" {
            let seq = |name: &str| match def.path(name) {
                Some((p, Ty::Prim(_), Shape::Sequence)) => Ok(p),
                _ => Err(format!("the definition of {} has no sequence '{name}'", def.name())),
            };
            let names = seq("name")?;
            let positions = seq("position")?;
            let stamp =
                [leaf(&def, 0, "header.stamp.sec")?, leaf(&def, 0, "header.stamp.nanosec")?];
            return Ok(Self::Joint {
                def,
                stamp,
                names,
                positions,
                joint: joint.map(str::to_string),
            });
        }
        let data = leaf(&def, 0, "data")?;
        Ok(Self::Scalar { def, data })
    }

    /// The gripper value and, for a JointState, its stamp.
    pub(crate) fn decode(
        &self,
        data: &[u8],
        budget: &mut Budget,
    ) -> Result<Decoded<f64>, DecodeError> {
        match self {
            Self::Scalar { def, data: path } => {
                let v = cdr::decode(def, data, budget)?;
                Ok(Decoded {
                    stamp_ns: None,
                    value: number(&v, path).map_err(|e| e.within("data"))?,
                })
            }
            Self::Joint { def, stamp: sp, names, positions, joint } => {
                let v = cdr::decode(def, data, budget)?;
                let (Some(Value::List(names)), Some(Value::List(positions))) =
                    (v.at(names), v.at(positions))
                else {
                    return Err(DecodeError::new("name", "sequences name and position"));
                };
                let names: Vec<&str> = names
                    .iter()
                    .map(|n| if let Value::Str(s) = n { s.as_str() } else { "" })
                    .collect();
                let k = match joint {
                    Some(j) => names.iter().position(|n| n == j).ok_or_else(|| {
                        DecodeError::new(
                            "name",
                            format!(
                                "a joint named '{j}' (--gripper-joint), got [{}]",
                                names.join(", ")
                            ),
                        )
                    })?,
                    None if names.len() == 1 => 0,
                    None => {
                        return Err(DecodeError::new(
                            "name",
                            format!(
                                "one joint, or --gripper-joint naming one of [{}]",
                                names.join(", ")
                            ),
                        ));
                    }
                };
                let value = positions.get(k).and_then(Value::as_f64).ok_or_else(|| {
                    DecodeError::new(
                        "position",
                        format!("a position for joint {k} ({} given)", positions.len()),
                    )
                })?;
                Ok(Decoded { stamp_ns: Some(stamp(&v, sp)?), value })
            }
        }
    }
}

/// Decode `data` as every standard type tpgp reads (for the `cdr` fuzz target); how many
/// accepted it.
pub(crate) fn fuzz_standard(data: &[u8], limit: usize) -> usize {
    let mut ok = 0;
    for (name, _) in TOP_LEVEL {
        let Some(def) = standard_definition(name).and_then(|t| MsgDef::parse(name, &t).ok()) else {
            continue;
        };
        let mut budget = Budget::new(limit);
        let accepted = match role(name) {
            Some(Role::Pose { .. }) => {
                PosePlan::new(def).is_ok_and(|p| p.decode(data, &mut budget).is_ok())
            }
            Some(Role::Transforms) => {
                TfPlan::new(def).is_ok_and(|p| p.decode(data, &mut budget).is_ok())
            }
            Some(Role::Gripper) => {
                GripperPlan::new(def, None).is_ok_and(|p| p.decode(data, &mut budget).is_ok())
            }
            None => cdr::decode(&def, data, &mut budget).is_ok(),
        };
        ok += usize::from(accepted);
    }
    ok
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mcap::cdr::{encode_pose_stamped, encode_tf_message};

    #[test]
    fn standard_definitions_parse_and_plan() {
        for (name, _) in TOP_LEVEL {
            let text = standard_definition(name).unwrap();
            let def = MsgDef::parse(name, &text).unwrap_or_else(|e| panic!("{name}: {e}"));
            match role(name) {
                Some(Role::Pose { .. }) => {
                    PosePlan::new(def).unwrap();
                }
                Some(Role::Transforms) => {
                    TfPlan::new(def).unwrap();
                }
                Some(Role::Gripper) => {
                    GripperPlan::new(def, None).unwrap();
                }
                None => assert_eq!(name, "std_msgs/Empty"),
            }
        }
        assert!(standard_definition("sensor_msgs/msg/Image").is_none());
    }

    #[test]
    fn reads_pose_and_tf_through_the_schema() {
        let def = MsgDef::parse("geometry_msgs/msg/PoseStamped", POSE_STAMPED_MSG).unwrap();
        let plan = PosePlan::new(def).unwrap();
        let data = encode_pose_stamped(7_000_000_500, "map", [1.0, 2.0, 3.0], [0.0, 0.0, 0.6, 0.8]);
        let d = plan.decode(&data, &mut Budget::new(1000)).unwrap();
        assert_eq!(d.stamp_ns, Some(7_000_000_500));
        assert_eq!(d.value.frame_id, "map");
        assert_eq!(d.value.position, [1.0, 2.0, 3.0]);
        assert_eq!(d.value.orientation, [0.0, 0.0, 0.6, 0.8]);
        // Too small a budget is a limit error, not a partial result.
        assert!(matches!(plan.decode(&data, &mut Budget::new(5)), Err(DecodeError::Limit { .. })));
        let tf =
            TfPlan::new(MsgDef::parse("tf2_msgs/msg/TFMessage", TF_MESSAGE_MSG).unwrap()).unwrap();
        let t = vec![RawTransform {
            stamp_ns: Some(-1_500_000_000),
            parent: "a".into(),
            child: "bb".into(),
            translation: [4.0, 5.0, 6.0],
            rotation: Some([0.0, 0.0, 0.0, 1.0]),
        }];
        assert_eq!(tf.decode(&encode_tf_message(0, &t), &mut Budget::new(1000)).unwrap(), t);
    }
}
