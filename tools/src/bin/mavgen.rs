//! `mavgen`: generates policy-core's MAVLink codecs (`policy-core/src/wire/generated.rs`) from
//! the official XML message definitions (`tools/mavgen/definitions/`, copied from the MAVLink
//! project: `common.xml` with its includes `standard.xml` and `minimal.xml`).
//!
//! ```text
//! mavgen [--definitions DIR] [--out FILE]     # write the generated module (default stdout)
//! mavgen [--definitions DIR] --check FILE     # exit 1 if FILE is not what mavgen writes
//! ```
//!
//! For each message of [`MESSAGES`] it writes a struct with the fields in MAVLink wire order
//! (base fields sorted by type size, largest first, stable; then the extension fields as
//! declared), its id, CRC_EXTRA (computed here from the definition, as the MAVLink
//! generators do), base and full payload lengths, `decode` (zero-extending) and `encode`; then
//! the `Message` enum over them, `message_info`, `Message::parse_payload` and
//! `Message::encode_full`. For each enum of [`ENUMS`] it writes the values of its entries as
//! constants. The output depends only on the definitions, so `--check` in the test suite
//! catches a hand edit or a stale file.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The messages the project sends and reads, and the Rust names of fields whose XML name is
/// a Rust keyword.
const MESSAGES: &[(&str, &[(&str, &str)])] = &[
    ("HEARTBEAT", &[("type", "mav_type")]),
    ("COMMAND_LONG", &[]),
    ("SET_POSITION_TARGET_LOCAL_NED", &[]),
    ("BATTERY_STATUS", &[("type", "battery_type")]),
    ("GLOBAL_POSITION_INT", &[]),
    ("HOME_POSITION", &[]),
    ("LOCAL_POSITION_NED", &[]),
    ("TUNNEL", &[]),
];

/// The enums whose values the project uses: name, Rust type, and the entries to write (all
/// when empty).
const ENUMS: &[(&str, &str, &[&str])] = &[
    (
        "MAV_TYPE",
        "u8",
        &[
            "MAV_TYPE_QUADROTOR",
            "MAV_TYPE_GCS",
            "MAV_TYPE_ONBOARD_CONTROLLER",
        ],
    ),
    (
        "MAV_AUTOPILOT",
        "u8",
        &["MAV_AUTOPILOT_GENERIC", "MAV_AUTOPILOT_INVALID"],
    ),
    (
        "MAV_COMPONENT",
        "u8",
        &["MAV_COMP_ID_AUTOPILOT1", "MAV_COMP_ID_ONBOARD_COMPUTER"],
    ),
    ("MAV_MODE_FLAG", "u8", &[]),
    ("MAV_STATE", "u8", &[]),
    (
        "MAV_CMD",
        "u16",
        &[
            "MAV_CMD_NAV_RETURN_TO_LAUNCH",
            "MAV_CMD_NAV_LAND",
            "MAV_CMD_NAV_TAKEOFF",
            "MAV_CMD_COMPONENT_ARM_DISARM",
            "MAV_CMD_USER_1",
        ],
    ),
    ("MAV_FRAME", "u8", &["MAV_FRAME_LOCAL_NED"]),
    ("POSITION_TARGET_TYPEMASK", "u16", &[]),
    (
        "MAV_BATTERY_FUNCTION",
        "u8",
        &["MAV_BATTERY_FUNCTION_UNKNOWN", "MAV_BATTERY_FUNCTION_ALL"],
    ),
    (
        "MAV_BATTERY_TYPE",
        "u8",
        &["MAV_BATTERY_TYPE_UNKNOWN", "MAV_BATTERY_TYPE_LIPO"],
    ),
    ("MAV_BATTERY_CHARGE_STATE", "u8", &[]),
    (
        "MAV_BATTERY_MODE",
        "u8",
        &[
            "MAV_BATTERY_MODE_UNKNOWN",
            "MAV_BATTERY_MODE_AUTO_DISCHARGING",
            "MAV_BATTERY_MODE_HOT_SWAP",
        ],
    ),
];

/// A field of a message definition.
#[derive(Clone, Debug)]
struct Field {
    /// XML type without the array suffix (`uint16_t`, `float`, `uint8_t_mavlink_version`).
    xml_type: String,
    name: String,
    array: Option<usize>,
    units: Option<String>,
    doc: String,
    extension: bool,
}

impl Field {
    /// The C type name the CRC_EXTRA is computed over.
    fn crc_type(&self) -> &str {
        if self.xml_type == "uint8_t_mavlink_version" {
            "uint8_t"
        } else {
            &self.xml_type
        }
    }

    /// Rust scalar type and byte size of one element.
    fn rust(&self) -> Result<(&'static str, usize), String> {
        Ok(match self.crc_type() {
            "uint8_t" | "char" => ("u8", 1),
            "int8_t" => ("i8", 1),
            "uint16_t" => ("u16", 2),
            "int16_t" => ("i16", 2),
            "uint32_t" => ("u32", 4),
            "int32_t" => ("i32", 4),
            "float" => ("f32", 4),
            "uint64_t" => ("u64", 8),
            "int64_t" => ("i64", 8),
            "double" => ("f64", 8),
            other => return Err(format!("field {}: unknown type {other}", self.name)),
        })
    }

    fn len(&self) -> Result<usize, String> {
        Ok(self.rust()?.1 * self.array.unwrap_or(1))
    }
}

#[derive(Clone, Debug)]
struct MessageDef {
    id: u32,
    name: String,
    doc: String,
    fields: Vec<Field>,
}

#[derive(Clone, Debug)]
struct Entry {
    name: String,
    value: u64,
    doc: String,
}

/// Everything read from the definitions.
#[derive(Default)]
struct Definitions {
    version: Option<u8>,
    messages: BTreeMap<String, MessageDef>,
    enums: BTreeMap<String, Vec<Entry>>,
}

fn collapse(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn parse_value(text: &str) -> Result<u64, String> {
    let t = text.trim();
    if let Some(hex) = t.strip_prefix("0x") {
        return u64::from_str_radix(hex, 16).map_err(|e| format!("value {t}: {e}"));
    }
    if let Some((base, exp)) = t.split_once("**") {
        let (b, e): (u64, u32) = (
            base.trim().parse().map_err(|e| format!("value {t}: {e}"))?,
            exp.trim().parse().map_err(|e| format!("value {t}: {e}"))?,
        );
        return b
            .checked_pow(e)
            .ok_or_else(|| format!("value {t} overflows"));
    }
    t.parse().map_err(|e| format!("value {t}: {e}"))
}

/// Reads `file` and, first, the files it includes (relative to its folder).
fn load(file: &Path, defs: &mut Definitions, seen: &mut Vec<PathBuf>) -> Result<(), String> {
    let canonical = file
        .canonicalize()
        .map_err(|e| format!("{}: {e}", file.display()))?;
    if seen.contains(&canonical) {
        return Ok(());
    }
    seen.push(canonical);
    let text = std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| format!("{}: {e}", file.display()))?;
    let root = doc.root_element();
    let dir = file.parent().unwrap_or(Path::new("."));
    for node in root.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "include" => {
                let name = node.text().unwrap_or("").trim();
                load(&dir.join(name), defs, seen)?;
            }
            "version" => {
                let v = node.text().unwrap_or("").trim();
                defs.version = Some(v.parse().map_err(|e| format!("version {v}: {e}"))?);
            }
            "enums" => {
                for e in node.children().filter(|n| n.has_tag_name("enum")) {
                    let name = e.attribute("name").unwrap_or("").to_string();
                    let list = defs.enums.entry(name).or_default();
                    for entry in e.children().filter(|n| n.has_tag_name("entry")) {
                        let doc = entry
                            .children()
                            .find(|n| n.has_tag_name("description"))
                            .and_then(|d| d.text())
                            .map(collapse)
                            .unwrap_or_default();
                        list.push(Entry {
                            name: entry.attribute("name").unwrap_or("").to_string(),
                            value: parse_value(entry.attribute("value").unwrap_or(""))?,
                            doc,
                        });
                    }
                }
            }
            "messages" => {
                for m in node.children().filter(|n| n.has_tag_name("message")) {
                    let name = m.attribute("name").unwrap_or("").to_string();
                    let id: u32 = m
                        .attribute("id")
                        .unwrap_or("")
                        .parse()
                        .map_err(|e| format!("message {name}: id: {e}"))?;
                    let mut fields = Vec::new();
                    let mut extension = false;
                    let mut doc = String::new();
                    for f in m.children().filter(|n| n.is_element()) {
                        match f.tag_name().name() {
                            "description" => doc = collapse(f.text().unwrap_or("")),
                            "extensions" => extension = true,
                            "field" => {
                                let ty = f.attribute("type").unwrap_or("");
                                let (xml_type, array) = match ty.split_once('[') {
                                    Some((base, n)) => (
                                        base.to_string(),
                                        Some(n.trim_end_matches(']').parse().map_err(|e| {
                                            format!("{name}: array length {ty}: {e}")
                                        })?),
                                    ),
                                    None => (ty.to_string(), None),
                                };
                                fields.push(Field {
                                    xml_type,
                                    name: f.attribute("name").unwrap_or("").to_string(),
                                    array,
                                    units: f.attribute("units").map(str::to_string),
                                    doc: collapse(f.text().unwrap_or("")),
                                    extension,
                                });
                            }
                            _ => {}
                        }
                    }
                    defs.messages.insert(
                        name.clone(),
                        MessageDef {
                            id,
                            name,
                            doc,
                            fields,
                        },
                    );
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// The fields in wire order: base fields by element size, largest first (stable), then the
/// extensions as declared.
fn wire_order(m: &MessageDef) -> Result<Vec<Field>, String> {
    let mut base: Vec<Field> = m.fields.iter().filter(|f| !f.extension).cloned().collect();
    for f in &base {
        f.rust()?;
    }
    base.sort_by_key(|f| std::cmp::Reverse(f.rust().map_or(0, |r| r.1)));
    base.extend(m.fields.iter().filter(|f| f.extension).cloned());
    Ok(base)
}

/// CRC-16/MCRF4XX accumulate (the MAVLink X.25 checksum).
fn crc_accumulate(crc: u16, bytes: &[u8]) -> u16 {
    bytes.iter().fold(crc, |crc, &b| {
        let mut tmp = b ^ (crc & 0xFF) as u8;
        tmp ^= tmp << 4;
        (crc >> 8) ^ (u16::from(tmp) << 8) ^ (u16::from(tmp) << 3) ^ (u16::from(tmp) >> 4)
    })
}

/// CRC_EXTRA: the checksum of `NAME ` and, per base field in wire order, `type name ` and
/// the array length byte, folded to one byte.
fn crc_extra(m: &MessageDef, fields: &[Field]) -> u8 {
    let mut crc = crc_accumulate(0xFFFF, format!("{} ", m.name).as_bytes());
    for f in fields.iter().filter(|f| !f.extension) {
        crc = crc_accumulate(crc, format!("{} ", f.crc_type()).as_bytes());
        crc = crc_accumulate(crc, format!("{} ", f.name).as_bytes());
        if let Some(n) = f.array {
            crc = crc_accumulate(crc, &[n as u8]);
        }
    }
    ((crc & 0xFF) ^ (crc >> 8)) as u8
}

fn camel(name: &str) -> String {
    name.split('_')
        .map(|w| {
            let mut c = w.chars();
            match c.next() {
                Some(f) => f.to_ascii_uppercase().to_string() + &c.as_str().to_ascii_lowercase(),
                None => String::new(),
            }
        })
        .collect()
}

/// A word of a definition's description as rustdoc should see it: a bare URL in angle
/// brackets (a link, not a warning), trailing punctuation kept outside.
fn doc_word(word: &str) -> String {
    if word.starts_with("http://") || word.starts_with("https://") {
        let url = word.trim_end_matches(['.', ',', ';', ':', ')']);
        return format!("<{url}>{}", &word[url.len()..]);
    }
    word.to_string()
}

/// `text` as `///` lines of at most 100 columns at `indent`.
fn doc_lines(out: &mut String, indent: &str, text: &str) {
    let width = 100usize.saturating_sub(indent.len() + 4).max(40);
    let mut line = String::new();
    for word in text.split_whitespace().map(doc_word) {
        let word = word.as_str();
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            let _ = writeln!(out, "{indent}/// {line}");
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        let _ = writeln!(out, "{indent}/// {line}");
    }
}

/// The Rust field name: the XML name, or its rename.
fn field_name(renames: &[(&str, &str)], f: &Field) -> String {
    renames
        .iter()
        .find(|(x, _)| *x == f.name)
        .map_or_else(|| f.name.clone(), |(_, r)| r.to_string())
}

fn generate(defs: &Definitions) -> Result<String, String> {
    let mut out = String::new();
    out.push_str(
        "// @generated by `cargo run -p tools --bin mavgen -- --out policy-core/src/wire/generated.rs`\n\
         // from tools/mavgen/definitions/common.xml (MAVLink common dialect). Do not edit: change\n\
         // tools/src/bin/mavgen.rs and generate again (the test suite checks the file with\n\
         // `mavgen --check`).\n\
         \n\
         //! Codecs and enum values generated from the MAVLink XML definitions.\n\
         \n\
         use super::bytes::{zero_extended, Reader, Writer};\n\
         use super::message::{write_payload, MessageInfo, Payload};\n\
         use super::WireError;\n\n",
    );
    let version = defs.version.ok_or("no <version> in the definitions")?;
    let _ = writeln!(
        out,
        "/// `MAVLINK_VERSION` of the dialect (`<version>` of the definitions), sent in\n\
         /// `HEARTBEAT.mavlink_version`.\npub const MAVLINK_VERSION: u8 = {version};\n"
    );

    // Enums.
    out.push_str("/// Enum values of the definitions, as constants.\npub mod enums {\n");
    for (name, ty, only) in ENUMS {
        let entries = defs
            .enums
            .get(*name)
            .ok_or_else(|| format!("no enum {name} in the definitions"))?;
        let _ = writeln!(out, "    // {name}");
        for want in only.iter() {
            if !entries.iter().any(|e| e.name == *want) {
                return Err(format!("enum {name} has no entry {want}"));
            }
        }
        for e in entries
            .iter()
            .filter(|e| only.is_empty() || only.contains(&e.name.as_str()))
        {
            let doc = if e.doc.is_empty() {
                format!("`{}`.", e.name)
            } else {
                format!("`{}`: {}", e.name, e.doc)
            };
            doc_lines(&mut out, "    ", &doc);
            let _ = writeln!(out, "    pub const {}: {ty} = {};", e.name, e.value);
        }
    }
    out.push_str("}\n\n");

    // Messages.
    let mut names = Vec::new();
    let mut max_len = 0usize;
    for (msg, renames) in MESSAGES {
        let m = defs
            .messages
            .get(*msg)
            .ok_or_else(|| format!("no message {msg} in the definitions"))?;
        let fields = wire_order(m)?;
        let base_len: usize = fields
            .iter()
            .filter(|f| !f.extension)
            .map(Field::len)
            .sum::<Result<_, _>>()?;
        let len: usize = fields.iter().map(Field::len).sum::<Result<_, _>>()?;
        max_len = max_len.max(len);
        let crc = crc_extra(m, &fields);
        let rust = camel(msg);
        let floats = fields
            .iter()
            .any(|f| matches!(f.crc_type(), "float" | "double"));
        doc_lines(
            &mut out,
            "",
            &format!("`{}` (id {}): {}", m.name, m.id, m.doc),
        );
        // `Default` is derived only up to 32 array elements; a longer array (TUNNEL's payload)
        // gets the all-zero message from `decode` instead.
        let long_array = fields.iter().any(|f| f.array.is_some_and(|n| n > 32));
        let _ = writeln!(
            out,
            "#[derive(Debug, Clone, Copy, PartialEq{}{})]\n\
             #[cfg_attr(feature = \"defmt\", derive(defmt::Format))]\npub struct {rust} {{",
            if floats { "" } else { ", Eq" },
            if long_array { "" } else { ", Default" }
        );
        for f in &fields {
            let (ty, _) = f.rust()?;
            let mut doc = String::new();
            if f.extension {
                doc.push_str("Extension. ");
            }
            doc.push_str(&f.doc);
            if let Some(u) = &f.units {
                let _ = write!(doc, " ({u})");
            }
            if f.name != field_name(renames, f) {
                let _ = write!(doc, " (the field `{}`)", f.name);
            }
            doc_lines(&mut out, "    ", &doc);
            let fty = match f.array {
                Some(n) => format!("[{ty}; {n}]"),
                None => ty.to_string(),
            };
            let _ = writeln!(out, "    pub {}: {fty},", field_name(renames, f));
        }
        out.push_str("}\n\n");
        if long_array {
            let _ = writeln!(
                out,
                "impl Default for {rust} {{\n    /// Every field zero.\n    fn default() -> Self {{\n        \
                 Self::decode(&[])\n    }}\n}}\n"
            );
        }
        let _ = writeln!(
            out,
            "impl {rust} {{\n    /// Message id.\n    pub const ID: u32 = {};\n    \
             /// CRC_EXTRA seed.\n    pub const CRC_EXTRA: u8 = {crc};\n    \
             /// Payload length without the extension fields.\n    pub const BASE_LEN: usize = {base_len};\n    \
             /// Full payload length, extensions included.\n    pub const LEN: usize = {len};\n    \
             /// Framing information.\n    pub const INFO: MessageInfo = MessageInfo {{\n        \
             id: Self::ID,\n        name: \"{}\",\n        crc_extra: Self::CRC_EXTRA,\n        \
             base_len: Self::BASE_LEN as u8,\n        len: Self::LEN as u8,\n    }};\n    \
             /// Its bit in a set of messages ([`Message::parse_payload_only`]).\n    \
             pub const BIT: u32 = 1 << {};\n",
            m.id,
            m.name,
            names.len()
        );
        out.push_str(
            "    /// Decodes a payload; missing trailing bytes (extensions included) read as zero,\n    \
             /// extra bytes are ignored.\n    pub fn decode(payload: &[u8]) -> Self {\n        \
             let full = zero_extended::<{ Self::LEN }>(payload);\n        \
             let mut r = Reader::new(&full);\n",
        );
        let _ = writeln!(out, "        {rust} {{");
        for f in &fields {
            let (ty, _) = f.rust()?;
            let name = field_name(renames, f);
            match f.array {
                Some(_) if ty == "u8" => {
                    // A byte array in one copy.
                    let _ = writeln!(out, "            {name}: r.array(),");
                }
                Some(_) => {
                    let _ = writeln!(
                        out,
                        "            {name}: core::array::from_fn(|_| r.{ty}()),"
                    );
                }
                None => {
                    let _ = writeln!(out, "            {name}: r.{ty}(),");
                }
            }
        }
        out.push_str("        }\n    }\n\n");
        out.push_str(
            "    /// Encodes the full (untruncated) payload, extensions included.\n    \
             pub fn encode(&self) -> [u8; Self::LEN] {\n        \
             let mut out = [0u8; Self::LEN];\n        let mut w = Writer::new(&mut out);\n",
        );
        for f in &fields {
            let (ty, _) = f.rust()?;
            let name = field_name(renames, f);
            match f.array {
                Some(_) if ty == "u8" => {
                    let _ = writeln!(out, "        w.bytes(&self.{name});");
                }
                Some(_) => {
                    let _ = writeln!(
                        out,
                        "        for &v in &self.{name} {{\n            w.{ty}(v);\n        }}"
                    );
                }
                None => {
                    let _ = writeln!(out, "        w.{ty}(self.{name});");
                }
            }
        }
        out.push_str("        out\n    }\n}\n\n");
        names.push((m.name.clone(), rust));
    }

    // The field visitor: every field under its XML name, in wire order (the names pymavlink
    // and the JSON lines use).
    let mut arrays: Vec<&'static str> = Vec::new();
    for (msg, _) in MESSAGES {
        let m = defs.messages.get(*msg).ok_or("message vanished")?;
        for f in &m.fields {
            if f.array.is_some() {
                let (ty, _) = f.rust()?;
                if !arrays.contains(&ty) {
                    arrays.push(ty);
                }
            }
        }
    }
    arrays.sort_unstable();
    out.push_str(
        "/// One field of a message as [`Message::visit_fields`] hands it out: integers widened\n\
         /// to `i64` (`u64` apart), floats as they are, arrays as slices.\n\
         #[derive(Debug, Clone, Copy, PartialEq)]\npub enum FieldValue<'a> {\n    \
         /// An integer field of up to 32 bits, or `int64_t`.\n    Int(i64),\n    \
         /// A `uint64_t` field.\n    U64(u64),\n    /// A `float` field.\n    F32(f32),\n    \
         /// A `double` field.\n    F64(f64),\n",
    );
    for ty in &arrays {
        let _ = writeln!(
            out,
            "    /// An array of `{ty}`.\n    {}s(&'a [{ty}]),",
            ty.to_ascii_uppercase()
        );
    }
    out.push_str("}\n\n");
    let mut visit = String::from(
        "    /// Hands every field to `f` under its `common.xml` name, in wire order.\n    \
         pub fn visit_fields(&self, f: &mut dyn FnMut(&'static str, FieldValue<'_>)) {\n        \
         match self {\n",
    );
    for (msg, renames) in MESSAGES {
        let m = defs.messages.get(*msg).ok_or("message vanished")?;
        let _ = writeln!(visit, "            Message::{}(m) => {{", camel(msg));
        for fld in wire_order(m)? {
            let (ty, _) = fld.rust()?;
            let name = field_name(renames, &fld);
            let value = match (fld.array, ty) {
                (Some(_), t) => format!("FieldValue::{}s(&m.{name})", t.to_ascii_uppercase()),
                (None, "u64") => format!("FieldValue::U64(m.{name})"),
                (None, "f32") => format!("FieldValue::F32(m.{name})"),
                (None, "f64") => format!("FieldValue::F64(m.{name})"),
                (None, "i64") => format!("FieldValue::Int(m.{name})"),
                (None, _) => format!("FieldValue::Int(i64::from(m.{name}))"),
            };
            let _ = writeln!(visit, "                f(\"{}\", {value});", fld.name);
        }
        visit.push_str("            }\n");
    }
    visit.push_str("        }\n    }\n");
    let _ = writeln!(
        out,
        "/// Full payload length of the longest generated message.\npub const MAX_PAYLOAD_LEN: usize = {max_len};\n"
    );
    let _ = writeln!(
        out,
        "/// The set of every generated message ([`Message::parse_payload_only`]).\npub const ALL_MESSAGES: u32 = {};\n",
        if names.len() >= 32 { u32::MAX } else { (1u32 << names.len()) - 1 }
    );
    out.push_str(
        "/// Looks up a message id; `None` for ids this layer does not know.\n\
         pub const fn message_info(id: u32) -> Option<&'static MessageInfo> {\n    match id {\n",
    );
    for (_, r) in &names {
        let _ = writeln!(out, "        {r}::ID => Some(&{r}::INFO),");
    }
    out.push_str("        _ => None,\n    }\n}\n\n");
    out.push_str(
        "/// One message of the project's common-dialect subset.\n\
         #[derive(Debug, Clone, Copy, PartialEq)]\n\
         #[cfg_attr(feature = \"defmt\", derive(defmt::Format))]\npub enum Message {\n",
    );
    for (n, r) in &names {
        let _ = writeln!(out, "    /// `{n}`.\n    {r}({r}),");
    }
    out.push_str("}\n\nimpl Message {\n");
    out.push_str(&visit);
    out.push('\n');
    out.push_str(
        "    /// Framing information of the message.\n    \
         pub const fn info(&self) -> &'static MessageInfo {\n        match self {\n",
    );
    for (_, r) in &names {
        let _ = writeln!(out, "            Message::{r}(_) => &{r}::INFO,");
    }
    out.push_str("        }\n    }\n\n");
    out.push_str(
        "    /// Decodes the payload of message `msg_id`, zero-extending a truncated payload.\n    \
         ///\n    /// Errors: [`WireError::UnknownMessage`] for an id this layer does not know,\n    \
         /// [`WireError::BadLength`] for a payload longer than the message.\n    \
         pub fn parse_payload(msg_id: u32, payload: &[u8]) -> Result<Message, WireError> {\n        \
         Self::parse_payload_only::<ALL_MESSAGES>(msg_id, payload)\n    }\n\n    \
         /// [`Message::parse_payload`] for the messages of `SET` (their `BIT`s) only; the others\n    \
         /// are [`WireError::UnknownMessage`]. The decoders of the others are not linked in, which\n    \
         /// saves a reader that needs few messages (a flight controller's telemetry) their flash.\n    \
         pub fn parse_payload_only<const SET: u32>(\n        msg_id: u32,\n        payload: &[u8],\n    ) -> Result<Message, WireError> {\n        \
         let info = message_info(msg_id).ok_or(WireError::UnknownMessage(msg_id))?;\n        \
         if payload.len() > usize::from(info.len) {\n            return Err(WireError::BadLength);\n        }\n        \
         Ok(match msg_id {\n",
    );
    for (_, r) in &names {
        let _ = writeln!(
            out,
            "            {r}::ID if SET & {r}::BIT != 0 => Message::{r}({r}::decode(payload)),"
        );
    }
    out.push_str(
        "            _ => return Err(WireError::UnknownMessage(msg_id)),\n        })\n    }\n\n",
    );
    out.push_str(
        "    /// The full (untruncated) payload.\n    pub(crate) fn encode_full(&self) -> Payload {\n        match self {\n",
    );
    for (_, r) in &names {
        let _ = writeln!(
            out,
            "            Message::{r}(m) => Payload::from_array(m.encode()),"
        );
    }
    out.push_str("        }\n    }\n\n");
    out.push_str(
        "    /// Writes the full (untruncated) payload at the start of `out` and returns its length;\n    \
         /// `None` (nothing written) when `out` is shorter.\n    \
         pub(crate) fn encode_into(&self, out: &mut [u8]) -> Option<usize> {\n        match self {\n",
    );
    for (_, r) in &names {
        let _ = writeln!(
            out,
            "            Message::{r}(m) => write_payload(m.encode(), out),"
        );
    }
    out.push_str("        }\n    }\n}\n");
    for (_, r) in &names {
        let _ = writeln!(
            out,
            "\nimpl From<{r}> for Message {{\n    fn from(m: {r}) -> Self {{\n        Message::{r}(m)\n    }}\n}}"
        );
    }
    Ok(out)
}

fn main() -> ExitCode {
    let mut defs_dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/mavgen/definitions"));
    let mut out_path: Option<PathBuf> = None;
    let mut check: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--definitions" => defs_dir = args.next().map(PathBuf::from).unwrap_or(defs_dir),
            "--out" => out_path = args.next().map(PathBuf::from),
            "--check" => check = args.next().map(PathBuf::from),
            "-h" | "--help" => {
                println!(
                    "mavgen: policy-core's MAVLink codecs from the XML definitions\n\n\
                     Usage: mavgen [--definitions DIR] [--out FILE | --check FILE]\n\n  \
                     --definitions DIR  folder with common.xml and its includes (default tools/mavgen/definitions)\n  \
                     --out FILE         write the generated module there (default: standard output)\n  \
                     --check FILE       exit with status 1 if FILE differs from what mavgen writes"
                );
                return ExitCode::SUCCESS;
            }
            other => {
                eprintln!("error: unknown argument `{other}` (see --help)");
                return ExitCode::from(2);
            }
        }
    }
    let mut defs = Definitions::default();
    if let Err(e) = load(&defs_dir.join("common.xml"), &mut defs, &mut Vec::new()) {
        eprintln!("error: {e}");
        return ExitCode::from(1);
    }
    let code = match generate(&defs) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(path) = check {
        return match std::fs::read_to_string(&path) {
            Ok(have) if have == code => ExitCode::SUCCESS,
            Ok(_) => {
                eprintln!(
                    "error: {} differs from what mavgen generates; run \
                     `cargo run -p tools --bin mavgen -- --out {}`",
                    path.display(),
                    path.display()
                );
                ExitCode::from(1)
            }
            Err(e) => {
                eprintln!("error: {}: {e}", path.display());
                ExitCode::from(1)
            }
        };
    }
    match out_path {
        Some(p) => match std::fs::write(&p, code) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {}: {e}", p.display());
                ExitCode::from(1)
            }
        },
        None => {
            print!("{code}");
            ExitCode::SUCCESS
        }
    }
}
