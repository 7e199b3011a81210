//! ROS 2 type descriptions and their RIHS01 type hashes (REP-2011, as
//! rosidl_generator_type_description computes them): the hash is the
//! SHA-256 of the JSON text of `type_description_interfaces/msg/TypeDescription`
//! (the type and every type it refers to, sorted by name, default values
//! left out), written with `", "` and `": "` separators.
//!
//! The descriptions come from `.msg` text (the ros2msg subset the MCAP log's
//! schemas use), so the uhp types follow the record layouts they are
//! generated from.

use sha2::{Digest, Sha256};

/// `type_description_interfaces/msg/FieldType` ids of the primitives.
const PRIMITIVES: [(&str, u8); 14] = [
    ("int8", 2),
    ("uint8", 3),
    ("int16", 4),
    ("uint16", 5),
    ("int32", 6),
    ("uint32", 7),
    ("int64", 8),
    ("uint64", 9),
    ("float32", 10),
    ("float64", 11),
    ("char", 13),
    ("bool", 15),
    ("byte", 16),
    ("string", 17),
];
const NESTED: u8 = 1;
/// Added to a type id for a fixed-size array of it.
const ARRAY: u8 = 48;

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldType {
    pub type_id: u8,
    /// Array length, 0 for a scalar.
    pub capacity: u64,
    /// `pkg/msg/Name` of a nested type, empty otherwise.
    pub nested_type_name: String,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub ty: FieldType,
}

/// One type's own fields.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TypeDescription {
    /// `pkg/msg/Name`.
    pub type_name: String,
    pub fields: Vec<Field>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MsgError {
    /// A line that is not `TYPE NAME` or `TYPE[N] NAME`.
    Syntax { line: usize, text: String },
    /// A field or type name outside `[A-Za-z0-9_]` (the hash JSON is written
    /// without escaping).
    Name { line: usize, name: String },
    /// A nested type that the library does not hold.
    Unknown(String),
}

impl core::fmt::Display for MsgError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MsgError::Syntax { line, text } => write!(
                f,
                "line {line}: `{text}` is not `TYPE NAME` or `TYPE[N] NAME`"
            ),
            MsgError::Name { line, name } => {
                write!(f, "line {line}: `{name}` is not a ROS 2 field name")
            }
            MsgError::Unknown(t) => write!(f, "type `{t}` is not described"),
        }
    }
}
impl core::error::Error for MsgError {}

fn is_name(s: &str) -> bool {
    !s.is_empty()
        && s.starts_with(|c: char| c.is_ascii_alphabetic())
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// `pkg/Name` or `pkg/msg/Name` to `pkg/msg/Name`.
fn nested_name(t: &str) -> Option<String> {
    let parts: Vec<&str> = t.split('/').collect();
    match parts.as_slice() {
        [pkg, name] if is_name(pkg) && is_name(name) => Some(format!("{pkg}/msg/{name}")),
        [pkg, "msg", name] if is_name(pkg) && is_name(name) => Some(t.to_string()),
        _ => None,
    }
}

impl TypeDescription {
    /// The fields of `.msg` text: `TYPE NAME` or `TYPE[N] NAME` a line,
    /// `#` comments and blank lines ignored.
    pub fn from_msg(type_name: &str, text: &str) -> Result<TypeDescription, MsgError> {
        let mut fields = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let l = raw.split('#').next().unwrap_or("").trim();
            if l.is_empty() {
                continue;
            }
            let syntax = || MsgError::Syntax {
                line,
                text: raw.to_string(),
            };
            let mut words = l.split_whitespace();
            let (ty, name) = match (words.next(), words.next(), words.next()) {
                (Some(t), Some(n), None) => (t, n),
                _ => return Err(syntax()),
            };
            if !is_name(name) {
                return Err(MsgError::Name {
                    line,
                    name: name.to_string(),
                });
            }
            let (base, capacity) = match ty.split_once('[') {
                Some((b, n)) => {
                    let n = n
                        .strip_suffix(']')
                        .and_then(|n| n.parse::<u64>().ok())
                        .filter(|n| *n > 0);
                    (b, n.ok_or_else(syntax)?)
                }
                None => (ty, 0),
            };
            let (id, nested) = match PRIMITIVES.iter().find(|(p, _)| *p == base) {
                Some((_, id)) => (*id, String::new()),
                None => (NESTED, nested_name(base).ok_or_else(syntax)?),
            };
            fields.push(Field {
                name: name.to_string(),
                ty: FieldType {
                    type_id: if capacity > 0 { id + ARRAY } else { id },
                    capacity,
                    nested_type_name: nested,
                },
            });
        }
        Ok(TypeDescription {
            type_name: type_name.to_string(),
            fields,
        })
    }

    /// The JSON object rosidl hashes (without default values).
    fn json(&self) -> String {
        let fields: Vec<String> = self
            .fields
            .iter()
            .map(|f| {
                format!(
                    "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": 0, \"nested_type_name\": \"{}\"}}}}",
                    f.name, f.ty.type_id, f.ty.capacity, f.ty.nested_type_name
                )
            })
            .collect();
        format!(
            "{{\"type_name\": \"{}\", \"fields\": [{}]}}",
            self.type_name,
            fields.join(", ")
        )
    }
}

/// Types by name, for resolving the nested ones.
#[derive(Clone, Debug, Default)]
pub struct TypeLibrary {
    types: Vec<TypeDescription>,
}

impl TypeLibrary {
    pub fn add(&mut self, t: TypeDescription) {
        self.types.retain(|x| x.type_name != t.type_name);
        self.types.push(t);
    }

    pub fn get(&self, name: &str) -> Option<&TypeDescription> {
        self.types.iter().find(|t| t.type_name == name)
    }

    /// `name` and every type it refers to, directly or not, sorted by name.
    pub fn referenced(&self, name: &str) -> Result<Vec<&TypeDescription>, MsgError> {
        let top = self
            .get(name)
            .ok_or_else(|| MsgError::Unknown(name.into()))?;
        let mut seen: Vec<&TypeDescription> = Vec::new();
        let mut queue: Vec<String> = top
            .fields
            .iter()
            .map(|f| f.ty.nested_type_name.clone())
            .collect();
        while let Some(n) = queue.pop() {
            if n.is_empty() || seen.iter().any(|t| t.type_name == n) {
                continue;
            }
            let t = self.get(&n).ok_or_else(|| MsgError::Unknown(n.clone()))?;
            queue.extend(t.fields.iter().map(|f| f.ty.nested_type_name.clone()));
            seen.push(t);
        }
        seen.sort_by(|a, b| a.type_name.cmp(&b.type_name));
        Ok(seen)
    }

    /// The RIHS01 hash of `name`: `RIHS01_` and 64 hex digits.
    pub fn type_hash(&self, name: &str) -> Result<String, MsgError> {
        let top = self
            .get(name)
            .ok_or_else(|| MsgError::Unknown(name.into()))?;
        let refs: Vec<String> = self.referenced(name)?.iter().map(|t| t.json()).collect();
        let text = format!(
            "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
            top.json(),
            refs.join(", ")
        );
        let digest = Sha256::digest(text.as_bytes());
        let mut s = String::from("RIHS01_");
        for b in digest {
            s += &format!("{b:02x}");
        }
        Ok(s)
    }
}

/// The DDS name rmw_zenoh puts in keys: `pkg::msg::dds_::Name_`.
pub fn dds_type_name(type_name: &str) -> String {
    match type_name.rsplit_once('/') {
        Some((ns, name)) => format!("{}::dds_::{name}_", ns.replace('/', "::")),
        None => format!("{type_name}_"),
    }
}
