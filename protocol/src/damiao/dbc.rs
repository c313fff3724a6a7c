//! The DBC description of a Damiao bus (`armbus dbc --profile damiao`, `docs/damiao.dbc`),
//! generated from the same encodings the codecs use ([`super::motor::MitScale`]).
//!
//! Per motor `M{k}`: the MIT command on its send id and the state reply on its reply id, the codes
//! as big-endian (Motorola) signals with factor `(max − min)/(2^bits − 1)` and offset `min`; and
//! the register request on `0x7FF`. A DBC cannot say that the special frames share the MIT id or
//! the register replies the reply id (their content tells them apart, `docs/damiao.md` §7): those
//! frames decode as MIT commands and state replies here. Values decode as the motors decode them
//! (the encoding's truncation is not a DBC notion).

use core::fmt::{self, Write};

use super::motor::{Linear, MitScale};
use super::register::REQUEST_ID;
use super::Motor;

/// A big-endian signal whose most significant bit is bit `msb_in_byte` (7..0) of byte `byte`.
fn motorola<W: Write>(
    w: &mut W,
    name: &str,
    byte: u16,
    msb_in_byte: u16,
    e: &Linear,
    unit: &str,
    rx: &str,
) -> fmt::Result {
    let start = byte * 8 + msb_in_byte;
    let factor = e.step();
    writeln!(w, " SG_ {name} : {start}|{}@0+ ({factor},{}) [{}|{}] \"{unit}\" {rx}", e.bits, e.min, e.min, e.max)
}

fn intel<W: Write>(w: &mut W, name: &str, start: u16, len: u16, unit: &str, rx: &str) -> fmt::Result {
    let hi = (1u64 << len) - 1;
    writeln!(w, " SG_ {name} : {start}|{len}@1+ (1,0) [0|{hi}] \"{unit}\" {rx}")
}

/// Writes the DBC of a bus with `motors`.
///
/// # Errors
/// Only those of the writer.
pub fn write<W: Write>(w: &mut W, motors: &[Motor]) -> fmt::Result {
    writeln!(w, "VERSION \"armbus damiao profile\"")?;
    writeln!(w)?;
    writeln!(w, "NS_ :\n\tCM_\n\tBA_DEF_\n\tBA_\n\tVAL_\n\tBA_DEF_DEF_\n")?;
    writeln!(w, "BS_:\n")?;
    write!(w, "BU_: Master")?;
    for k in 1..=motors.len() {
        write!(w, " M{k}")?;
    }
    writeln!(w, "\n")?;
    for (i, m) in motors.iter().enumerate() {
        let k = i + 1;
        let s = MitScale::of(m.kind);
        let rx = receiver(k);
        writeln!(w, "BO_ {} MitCommand_M{k}: 8 Master", m.ids.send)?;
        motorola(w, &format_name("Position", k), 0, 7, &s.position, "rad", rx.as_str())?;
        motorola(w, &format_name("Velocity", k), 2, 7, &s.velocity, "rad/s", rx.as_str())?;
        motorola(w, &format_name("Kp", k), 3, 3, &s.kp, "N*m/rad", rx.as_str())?;
        motorola(w, &format_name("Kd", k), 5, 7, &s.kd, "N*m*s/rad", rx.as_str())?;
        motorola(w, &format_name("Torque", k), 6, 3, &s.torque, "N*m", rx.as_str())?;
        writeln!(w)?;
        writeln!(w, "BO_ {} State_M{k}: 8 M{k}", m.ids.reply)?;
        intel(w, &format_name("IdNibble", k), 0, 4, "", "Master")?;
        intel(w, &format_name("Status", k), 4, 4, "", "Master")?;
        motorola(w, &format_name("StatePosition", k), 1, 7, &s.position, "rad", "Master")?;
        motorola(w, &format_name("StateVelocity", k), 3, 7, &s.velocity, "rad/s", "Master")?;
        motorola(w, &format_name("StateTorque", k), 4, 3, &s.torque, "N*m", "Master")?;
        intel(w, &format_name("TempMos", k), 48, 8, "degC", "Master")?;
        intel(w, &format_name("TempRotor", k), 56, 8, "degC", "Master")?;
        writeln!(w)?;
    }
    writeln!(w, "BO_ {REQUEST_ID} RegisterRequest: 8 Master")?;
    let all = every_motor(motors.len());
    intel(w, "MotorId", 0, 16, "", &all)?;
    intel(w, "Op", 16, 8, "", &all)?;
    intel(w, "Rid", 24, 8, "", &all)?;
    intel(w, "Value", 32, 32, "", &all)?;
    writeln!(w)?;
    for k in 1..=motors.len() {
        writeln!(
            w,
            "VAL_ {} Status_M{k} 0 \"disabled\" 1 \"enabled\" 8 \"over_voltage\" 9 \"under_voltage\" 10 \"over_current\" \
             11 \"mos_over_temperature\" 12 \"rotor_over_temperature\" 13 \"communication_lost\" 14 \"overload\" ;",
            motors.get(k - 1).map_or(0, |m| m.ids.reply)
        )?;
    }
    writeln!(w, "VAL_ {REQUEST_ID} Op 51 \"read\" 85 \"write\" 170 \"save\" 204 \"refresh\" ;")?;
    Ok(())
}

/// A short name buffer (no allocator): `{name}_M{k}`.
fn format_name(name: &str, k: usize) -> Buf {
    let mut b = Buf::default();
    let _ = write!(b, "{name}_M{k}");
    b
}

/// `M{k}`.
fn receiver(k: usize) -> Buf {
    let mut b = Buf::default();
    let _ = write!(b, "M{k}");
    b
}

/// `M1,M2,...` for `n` motors.
fn every_motor(n: usize) -> Buf {
    let mut b = Buf::default();
    for k in 1..=n {
        let _ = write!(b, "{}M{k}", if k > 1 { "," } else { "" });
    }
    b
}

/// A fixed 96-byte text buffer (names and receiver lists).
struct Buf {
    bytes: [u8; 96],
    len: usize,
}

impl Default for Buf {
    fn default() -> Self {
        Self { bytes: [0; 96], len: 0 }
    }
}

impl Buf {
    fn as_str(&self) -> &str {
        self.bytes.get(..self.len).and_then(|b| core::str::from_utf8(b).ok()).unwrap_or("")
    }
}

impl core::ops::Deref for Buf {
    type Target = str;
    fn deref(&self) -> &str {
        self.as_str()
    }
}

impl Write for Buf {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len.checked_add(s.len()).ok_or(fmt::Error)?;
        let dst = self.bytes.get_mut(self.len..end).ok_or(fmt::Error)?;
        dst.copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}
