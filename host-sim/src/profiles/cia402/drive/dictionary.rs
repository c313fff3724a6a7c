//! The object dictionary of armbus' simulated CiA 402 drive: one definition ([`groups`]) that the
//! drive stores its values in ([`Dictionary`]) and that `armbus eds` writes as the drive's EDS
//! (`reports::eds`), so that the two cannot disagree.
//!
//! What the drive does when an object is written (PDO rules, the controlword, store) is the
//! drive's (`super`); this module holds the values, their types and access, the defaults, the
//! ranges, and the SDO answers that depend on nothing else.

use armbus_protocol::canopen::cia402::{objects as o, supported_mode_bit, Access, DataType, Mode, Object};
use armbus_protocol::canopen::sdo::{abort, Address, Data};

/// How many RPDOs and TPDOs the drive has (each of 8 bytes at most).
pub const PDOS: u8 = 4;
/// Mapping entries per PDO.
pub const MAPPING_ENTRIES: u8 = 8;
/// Encoder increments per revolution (0x608F): 2²⁰, a common absolute encoder's.
pub const INCREMENTS_PER_REV: u32 = 1 << 20;
/// The vendor id armbus' simulated drive reports (0x1018.1): none is registered, so 0.
pub const VENDOR_ID: u32 = 0;
/// Its product code (0x1018.2).
pub const PRODUCT_CODE: u32 = 0x0402;
/// Device type (0x1000): profile 402, type 2 (servo drive) in bits 16..=23.
pub const DEVICE_TYPE: u32 = 0x0002_0000 | 402;
/// The modes it supports (0x6502): cyclic synchronous velocity and torque.
pub const SUPPORTED_MODES: u32 = supported_mode_bit(Mode::CyclicVelocity) | supported_mode_bit(Mode::CyclicTorque);
/// Its peak torque, per mille of the rated torque: the highest max torque (0x6072) it takes.
pub const PEAK_PERMILLE: u16 = 3000;

/// A default value: a constant, or a base plus the node id (EDS `$NODEID+base`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Default {
    /// This value.
    Value(u32),
    /// `base + node` (a COB-ID).
    NodeId(u32),
}

impl Default {
    /// The value on node `node`.
    pub fn on(self, node: u8) -> u32 {
        match self {
            Self::Value(v) => v,
            Self::NodeId(base) => base.wrapping_add(u32::from(node)),
        }
    }
}

/// One entry (an index and subindex) of the dictionary.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Subindex.
    pub sub: u8,
    /// Name.
    pub name: String,
    /// Type.
    pub ty: DataType,
    /// Access.
    pub access: Access,
    /// Its value at power-on (before anything stored).
    pub default: Default,
    /// May be mapped into a PDO.
    pub pdo: bool,
    /// Smallest and largest value a write may give (as the type's signed or unsigned value).
    pub range: Option<(i64, i64)>,
}

/// What an index is (CiA 306 object types).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// One value, at subindex 0 (VAR, 0x7).
    Var,
    /// Subindex 0 the count, the others of different types (RECORD, 0x9).
    Record,
    /// Subindex 0 the count, the others of one type (ARRAY, 0x8).
    Array,
}

/// An index with its entries.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Index.
    pub index: u16,
    /// Name.
    pub name: String,
    /// Object type.
    pub kind: Kind,
    /// Entries, by subindex.
    pub entries: Vec<Entry>,
}

fn entry(obj: &Object, default: u32, pdo: bool) -> Entry {
    Entry {
        sub: obj.sub,
        name: obj.name.to_string(),
        ty: obj.ty,
        access: obj.access,
        default: Default::Value(default),
        pdo,
        range: None,
    }
}

fn var(obj: &Object, default: u32, pdo: bool) -> Group {
    Group { index: obj.index, name: obj.name.to_string(), kind: Kind::Var, entries: vec![entry(obj, default, pdo)] }
}

fn ranged(mut g: Group, lo: i64, hi: i64) -> Group {
    if let Some(e) = g.entries.first_mut() {
        e.range = Some((lo, hi));
    }
    g
}

fn sub(sub: u8, name: &str, ty: DataType, access: Access, default: Default) -> Entry {
    Entry { sub, name: name.to_string(), ty, access, default, pdo: false, range: None }
}

fn count(n: u8, access: Access) -> Entry {
    sub(0, "highest sub-index supported", DataType::U8, access, Default::Value(u32::from(n)))
}

/// PDO `k` (1..=4) of the drive: its communication and mapping groups. `cob_base` is the COB-ID
/// base of PDO 1 (0x200 receive, 0x180 transmit), `enabled` its default validity, `map` its default
/// mapping.
fn pdo(k: u8, receive: bool, enabled: bool, map: &[Object]) -> [Group; 2] {
    use Access::*;
    use DataType::*;
    let (what, com, mapping, cob) = if receive {
        ("RPDO", 0x1400, 0x1600, 0x100 + 0x100 * u32::from(k))
    } else {
        ("TPDO", 0x1800, 0x1A00, 0x080 + 0x100 * u32::from(k))
    };
    let invalid = if enabled { 0 } else { 0x8000_0000 };
    let cob_default = if k <= 2 { Default::NodeId(cob | invalid) } else { Default::Value(0x8000_0000 | cob) };
    let mut com_entries = vec![
        count(if receive { 2 } else { 5 }, Ro),
        sub(1, &format!("COB-ID used by {what}"), U32, Rw, cob_default),
        sub(2, "transmission type", U8, Rw, Default::Value(if receive { 255 } else { 1 })),
    ];
    if !receive {
        com_entries.push(sub(3, "inhibit time", U16, Rw, Default::Value(0)));
        com_entries.push(sub(5, "event timer", U16, Rw, Default::Value(0)));
    }
    let mut map_entries = vec![count(map.len() as u8, Rw)];
    for j in 1..=MAPPING_ENTRIES {
        let v = map.get(usize::from(j - 1)).map_or(0, armbus_protocol::canopen::cia402::mapping_entry);
        map_entries.push(sub(j, &format!("mapped object {j}"), U32, Rw, Default::Value(v)));
    }
    let k16 = u16::from(k - 1);
    [
        Group {
            index: com + k16,
            name: format!("{what}{k} communication parameter"),
            kind: Kind::Record,
            entries: com_entries,
        },
        Group {
            index: mapping + k16,
            name: format!("{what}{k} mapping parameter"),
            kind: Kind::Record,
            entries: map_entries,
        },
    ]
}

/// The whole dictionary, by index. Defaults for a drive of rated torque `rated_mnm`.
pub fn groups(rated_mnm: u32) -> Vec<Group> {
    use Access::*;
    use DataType::*;
    let mut g = vec![
        var(&o::DEVICE_TYPE, DEVICE_TYPE, false),
        var(&o::ERROR_REGISTER, 0, true),
        var(&o::CYCLE_PERIOD, 0, false),
        Group {
            index: 0x1010,
            name: "store parameters".into(),
            kind: Kind::Array,
            entries: vec![count(1, Ro), entry(&o::STORE_ALL, 1, false)],
        },
        Group {
            index: 0x1016,
            name: "consumer heartbeat time".into(),
            kind: Kind::Array,
            entries: vec![count(1, Ro), entry(&o::CONSUMER_HEARTBEAT, 0, false)],
        },
        var(&o::PRODUCER_HEARTBEAT, 0, false),
        Group {
            index: 0x1018,
            name: "identity object".into(),
            kind: Kind::Record,
            entries: vec![
                count(4, Ro),
                entry(&o::VENDOR_ID, VENDOR_ID, false),
                sub(2, "product code", U32, Ro, Default::Value(PRODUCT_CODE)),
                sub(3, "revision number", U32, Ro, Default::Value(1)),
                sub(4, "serial number", U32, Ro, Default::NodeId(0)),
            ],
        },
    ];
    let rpdo_maps: [&[Object]; 4] =
        [&[o::CONTROLWORD, o::TARGET_TORQUE], &[o::TARGET_VELOCITY, o::TORQUE_OFFSET], &[], &[]];
    let tpdo_maps: [&[Object]; 4] =
        [&[o::STATUSWORD, o::TORQUE_ACTUAL, o::MODES_DISPLAY], &[o::POSITION_ACTUAL, o::VELOCITY_ACTUAL], &[], &[]];
    let (mut com, mut map) = (Vec::new(), Vec::new());
    for (receive, maps) in [(true, rpdo_maps), (false, tpdo_maps)] {
        for (k, m) in (1..=PDOS).zip(maps) {
            let [c, p] = pdo(k, receive, k == 1 || (!receive && k == 2), m);
            com.push(c);
            map.push(p);
        }
    }
    // By index: 0x1400.., 0x1600.., 0x1800.., 0x1A00...
    let (rc, tc) = com.split_at(usize::from(PDOS));
    let (rm, tm) = map.split_at(usize::from(PDOS));
    g.extend(rc.iter().cloned().chain(rm.iter().cloned()).chain(tc.iter().cloned()).chain(tm.iter().cloned()));
    g.extend([
        ranged(var(&o::VELOCITY_GAIN, 0, false), 0, i64::from(u32::MAX)),
        var(&o::ERROR_CODE, 0, true),
        var(&o::CONTROLWORD, 0, true),
        var(&o::STATUSWORD, 0, true),
        ranged(var(&o::MODES_OF_OPERATION, 0, true), 0, 10),
        var(&o::MODES_DISPLAY, 0, true),
        var(&o::POSITION_ACTUAL, 0, true),
        var(&o::VELOCITY_ACTUAL, 0, true),
        var(&o::TARGET_TORQUE, 0, true),
        ranged(var(&o::MAX_TORQUE, 1000, true), 0, i64::from(PEAK_PERMILLE)),
        ranged(var(&o::RATED_TORQUE, rated_mnm, false), 1, i64::from(u32::MAX)),
        var(&o::TORQUE_ACTUAL, 0, true),
        Group {
            index: 0x608F,
            name: "position encoder resolution".into(),
            kind: Kind::Array,
            entries: vec![
                count(2, Ro),
                entry(&o::ENCODER_INCREMENTS, INCREMENTS_PER_REV, false),
                entry(&o::ENCODER_REVOLUTIONS, 1, false),
            ],
        },
        var(&o::TORQUE_OFFSET, 0, true),
        var(&o::TARGET_VELOCITY, 0, true),
        var(&o::SUPPORTED_MODES, SUPPORTED_MODES, false),
    ]);
    g
}

/// A value as the type's signed or unsigned number.
pub fn typed(ty: DataType, raw: u32) -> i64 {
    match ty {
        DataType::I8 => i64::from(raw as u8 as i8),
        DataType::I16 => i64::from(raw as u16 as i16),
        DataType::I32 => i64::from(raw as i32),
        DataType::U8 => i64::from(raw as u8),
        DataType::U16 => i64::from(raw as u16),
        DataType::U32 => i64::from(raw),
    }
}

/// The raw (little-endian, zero-extended) bits of `v` in type `ty`.
pub fn raw_of(ty: DataType, v: i64) -> u32 {
    let bits = u32::from(ty.size_bytes()) * 8;
    let mask = if bits == 32 { u32::MAX } else { (1u32 << bits) - 1 };
    (v as u32) & mask
}

/// The values of one drive's dictionary.
#[derive(Debug, Clone, PartialEq)]
pub struct Dictionary {
    slots: Vec<Slot>,
}

#[derive(Debug, Clone, PartialEq)]
struct Slot {
    index: u16,
    entry: Entry,
    value: u32,
}

impl Dictionary {
    /// The defaults of node `node` with rated torque `rated_mnm`.
    pub fn new(node: u8, rated_mnm: u32) -> Self {
        let mut slots = Vec::new();
        for g in groups(rated_mnm) {
            for e in g.entries {
                slots.push(Slot { index: g.index, value: e.default.on(node), entry: e });
            }
        }
        Self { slots }
    }

    fn slot(&self, a: Address) -> Result<&Slot, u32> {
        self.slots.iter().find(|s| s.index == a.index && s.entry.sub == a.sub).ok_or_else(|| self.missing(a))
    }

    fn missing(&self, a: Address) -> u32 {
        if self.slots.iter().any(|s| s.index == a.index) {
            abort::NO_SUBINDEX
        } else {
            abort::NO_OBJECT
        }
    }

    /// The entry at `a` (its type, access, mappability), or the abort code for a missing one.
    ///
    /// # Errors
    /// `NO_OBJECT` or `NO_SUBINDEX`.
    pub fn entry(&self, a: Address) -> Result<&Entry, u32> {
        self.slot(a).map(|s| &s.entry)
    }

    /// The raw value at `a` (0 where there is none).
    pub fn get(&self, a: Address) -> u32 {
        self.slot(a).map_or(0, |s| s.value)
    }

    /// The value of object `obj`, typed.
    pub fn value(&self, obj: &Object) -> i64 {
        typed(obj.ty, self.get(Address { index: obj.index, sub: obj.sub }))
    }

    /// Sets the raw value at `a`, as the drive itself does (no access check); ignored where there is
    /// no entry.
    pub fn set(&mut self, a: Address, raw: u32) {
        if let Some(s) = self.slots.iter_mut().find(|s| s.index == a.index && s.entry.sub == a.sub) {
            s.value = raw_of(s.entry.ty, typed(s.entry.ty, raw));
        }
    }

    /// Sets object `obj` to `v` (saturated to its type's range).
    pub fn set_value(&mut self, obj: &Object, v: i64) {
        let (lo, hi) = type_range(obj.ty);
        self.set(Address { index: obj.index, sub: obj.sub }, raw_of(obj.ty, v.clamp(lo, hi)));
    }

    /// An SDO upload: the value with its size.
    ///
    /// # Errors
    /// The abort code.
    pub fn upload(&self, a: Address) -> Result<Data, u32> {
        let s = self.slot(a)?;
        Ok(Data::of(s.value, s.entry.ty.size_bytes()))
    }

    /// What an SDO download of `d` to `a` would write: the raw value, after the access, size and
    /// range checks (the caller stores it with [`Dictionary::set`] once its own rules allow).
    ///
    /// # Errors
    /// The abort code: `READ_ONLY`, `LENGTH`, `RANGE`, or a missing entry's.
    pub fn check_download(&self, a: Address, d: Data) -> Result<u32, u32> {
        let s = self.slot(a)?;
        if s.entry.access == Access::Ro {
            return Err(abort::READ_ONLY);
        }
        if d.len != s.entry.ty.size_bytes() {
            return Err(abort::LENGTH);
        }
        let v = typed(s.entry.ty, d.value());
        if let Some((lo, hi)) = s.entry.range {
            if v < lo || v > hi {
                return Err(abort::RANGE);
            }
        }
        Ok(d.value())
    }

    /// The values of indices in `lo..=hi` from `other` (a restore of stored values).
    pub fn restore(&mut self, other: &Self, lo: u16, hi: u16) {
        for (s, t) in self.slots.iter_mut().zip(&other.slots) {
            if (lo..=hi).contains(&s.index) && s.entry.access == Access::Rw {
                s.value = t.value;
            }
        }
    }
}

/// The range of a type's values.
pub fn type_range(ty: DataType) -> (i64, i64) {
    match ty {
        DataType::I8 => (i64::from(i8::MIN), i64::from(i8::MAX)),
        DataType::U8 => (0, i64::from(u8::MAX)),
        DataType::I16 => (i64::from(i16::MIN), i64::from(i16::MAX)),
        DataType::U16 => (0, i64::from(u16::MAX)),
        DataType::I32 => (i64::from(i32::MIN), i64::from(i32::MAX)),
        DataType::U32 => (0, i64::from(u32::MAX)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(index: u16, sub: u8) -> Address {
        Address { index, sub }
    }

    #[test]
    fn defaults_types_and_aborts() {
        let d = Dictionary::new(5, 12_000);
        assert_eq!(d.upload(at(0x1000, 0)), Ok(Data::of(0x0002_0192, 4)));
        assert_eq!(d.get(at(0x1400, 1)), 0x205);
        assert_eq!(d.get(at(0x1401, 1)), 0x8000_0305);
        assert_eq!(d.get(at(0x1800, 1)), 0x185);
        assert_eq!(d.get(at(0x1801, 1)), 0x285);
        assert_eq!(d.get(at(0x1A00, 0)), 3);
        assert_eq!(d.get(at(0x1A00, 1)), 0x6041_0010);
        assert_eq!(d.get(at(0x1A01, 2)), 0x606C_0020);
        assert_eq!(d.get(at(0x6076, 0)), 12_000);
        assert_eq!(d.get(at(0x6502, 0)), 0x300);
        assert_eq!(d.upload(at(0x6041, 0)).map(|x| x.len), Ok(2));
        assert_eq!(d.upload(at(0x1234, 0)), Err(abort::NO_OBJECT));
        assert_eq!(d.upload(at(0x6041, 1)), Err(abort::NO_SUBINDEX));
        assert_eq!(d.check_download(at(0x6041, 0), Data::of(1, 2)), Err(abort::READ_ONLY));
        assert_eq!(d.check_download(at(0x6040, 0), Data::of(1, 4)), Err(abort::LENGTH));
        assert_eq!(d.check_download(at(0x6072, 0), Data::of(3001, 2)), Err(abort::RANGE));
        assert_eq!(d.check_download(at(0x6072, 0), Data::of(3000, 2)), Ok(3000));
        assert_eq!(d.check_download(at(0x6060, 0), Data::of(0xFF, 1)), Err(abort::RANGE));
        assert_eq!(d.check_download(at(0x6060, 0), Data::of(10, 1)), Ok(10));
    }

    #[test]
    fn signed_values_keep_their_width() {
        let mut d = Dictionary::new(1, 1000);
        d.set_value(&o::TARGET_TORQUE, -418);
        assert_eq!(d.get(at(0x6071, 0)), 0xFE5E);
        assert_eq!(d.value(&o::TARGET_TORQUE), -418);
        d.set_value(&o::TORQUE_ACTUAL, 100_000);
        assert_eq!(d.value(&o::TORQUE_ACTUAL), 32_767);
        d.set_value(&o::POSITION_ACTUAL, -5);
        assert_eq!(d.value(&o::POSITION_ACTUAL), -5);
        assert_eq!(d.upload(at(0x6064, 0)).map(|x| x.bytes), Ok((-5i32).to_le_bytes()));
    }
}
