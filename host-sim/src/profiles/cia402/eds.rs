//! `armbus eds`: the EDS (CiA 306 electronic data sheet) of armbus' simulated CiA 402 drive, written
//! from the dictionary the drive itself keeps (`profiles::cia402::drive::dictionary::groups`), as the
//! DBC is written from the frame layout. The committed `docs/armbus-cia402.eds` is its output.

use std::fmt::Write;

use armbus_protocol::canopen::cia402::{Access, DataType};

use crate::profiles::cia402::drive::dictionary::{groups, Default, Group, Kind, PDOS, PRODUCT_CODE, VENDOR_ID};

/// CiA 306 data type codes.
const fn type_code(ty: DataType) -> u16 {
    match ty {
        DataType::I8 => 0x0002,
        DataType::I16 => 0x0003,
        DataType::I32 => 0x0004,
        DataType::U8 => 0x0005,
        DataType::U16 => 0x0006,
        DataType::U32 => 0x0007,
    }
}

const fn kind_code(k: Kind) -> u8 {
    match k {
        Kind::Var => 0x7,
        Kind::Array => 0x8,
        Kind::Record => 0x9,
    }
}

fn default_text(d: Default) -> String {
    match d {
        Default::Value(v) if v > 0xFFFF => format!("0x{v:08X}"),
        Default::Value(v) => format!("{v}"),
        Default::NodeId(0) => "$NODEID".into(),
        Default::NodeId(b) => format!("$NODEID+0x{b:X}"),
    }
}

fn entry_lines(s: &mut String, name: &str, e: &crate::profiles::cia402::drive::dictionary::Entry) {
    let access = match e.access {
        Access::Ro => "ro",
        Access::Rw => "rw",
    };
    let _ = writeln!(s, "ParameterName={name}");
    let _ = writeln!(s, "ObjectType=0x7");
    let _ = writeln!(s, "DataType=0x{:04X}", type_code(e.ty));
    let _ = writeln!(s, "AccessType={access}");
    if let Some((lo, hi)) = e.range {
        let _ = writeln!(s, "LowLimit={lo}");
        let _ = writeln!(s, "HighLimit={hi}");
    }
    let _ = writeln!(s, "DefaultValue={}", default_text(e.default));
    let _ = writeln!(s, "PDOMapping={}", u8::from(e.pdo));
}

fn list(s: &mut String, section: &str, gs: &[&Group]) {
    let _ = writeln!(s, "[{section}]");
    let _ = writeln!(s, "SupportedObjects={}", gs.len());
    for (k, g) in gs.iter().enumerate() {
        let _ = writeln!(s, "{}=0x{:04X}", k + 1, g.index);
    }
    s.push('\n');
}

/// The EDS of a simulated drive of rated torque `rated_mnm` (its node id left as `$NODEID`).
pub fn generate(rated_mnm: u32) -> String {
    let gs = groups(rated_mnm);
    let mut s = String::new();
    s.push_str(
        "; armbus' simulated CiA 402 servo drive (cyclic synchronous torque and velocity).\n\
         ; Written by `armbus eds` from the dictionary the simulated drive keeps; do not edit.\n\n",
    );
    s.push_str("[FileInfo]\nFileName=armbus-cia402.eds\nFileVersion=1\nFileRevision=0\nEDSVersion=4.0\n");
    s.push_str("Description=armbus simulated CiA 402 drive\nCreatedBy=armbus eds\n\n");
    let _ = write!(
        s,
        "[DeviceInfo]\nVendorName=armbus (simulation)\nVendorNumber=0x{VENDOR_ID:08X}\n\
         ProductName=armbus simulated CiA 402 drive\nProductNumber=0x{PRODUCT_CODE:08X}\nRevisionNumber=0x00000001\n\
         OrderCode=\nBaudRate_10=0\nBaudRate_20=0\nBaudRate_50=0\nBaudRate_125=1\nBaudRate_250=1\nBaudRate_500=1\n\
         BaudRate_800=0\nBaudRate_1000=1\nSimpleBootUpMaster=0\nSimpleBootUpSlave=1\nGranularity=8\n\
         DynamicChannelsSupported=0\nGroupMessaging=0\nNrOfRXPDO={PDOS}\nNrOfTXPDO={PDOS}\nLSS_Supported=0\n\n"
    );
    s.push_str(
        "[DummyUsage]\nDummy0001=0\nDummy0002=0\nDummy0003=0\nDummy0004=0\nDummy0005=0\nDummy0006=0\nDummy0007=0\n\n",
    );
    let mandatory: Vec<&Group> = gs.iter().filter(|g| matches!(g.index, 0x1000 | 0x1001 | 0x1018)).collect();
    let optional: Vec<&Group> =
        gs.iter().filter(|g| !matches!(g.index, 0x1000 | 0x1001 | 0x1018 | 0x2000..=0x5FFF)).collect();
    let manufacturer: Vec<&Group> = gs.iter().filter(|g| (0x2000..=0x5FFF).contains(&g.index)).collect();
    list(&mut s, "MandatoryObjects", &mandatory);
    list(&mut s, "OptionalObjects", &optional);
    list(&mut s, "ManufacturerObjects", &manufacturer);
    for g in mandatory.iter().chain(&optional).chain(&manufacturer) {
        let _ = writeln!(s, "[{:04X}]", g.index);
        match (g.kind, g.entries.as_slice()) {
            (Kind::Var, [e]) => entry_lines(&mut s, &g.name, e),
            _ => {
                let _ = writeln!(s, "ParameterName={}", g.name);
                let _ = writeln!(s, "ObjectType=0x{:X}", kind_code(g.kind));
                let _ = writeln!(s, "SubNumber={}", g.entries.len());
                for e in &g.entries {
                    let _ = writeln!(s, "\n[{:04X}sub{:X}]", g.index, e.sub);
                    entry_lines(&mut s, &e.name, e);
                }
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sections_of_the_drive() {
        let e = generate(10_000);
        assert!(e.contains("[1000]\nParameterName=device type\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00020192\nPDOMapping=0\n"), "{e}");
        assert!(e.contains("[1400sub1]\nParameterName=COB-ID used by RPDO\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=$NODEID+0x200\n"));
        assert!(e.contains("[1A00]\nParameterName=TPDO1 mapping parameter\nObjectType=0x9\nSubNumber=9\n"));
        assert!(e.contains("[6071]\nParameterName=target torque\nObjectType=0x7\nDataType=0x0003\nAccessType=rw\nDefaultValue=0\nPDOMapping=1\n"));
        assert!(e.contains("[6072]\nParameterName=max torque\nObjectType=0x7\nDataType=0x0006\nAccessType=rw\nLowLimit=0\nHighLimit=3000\n"));
        assert!(e.contains("[ManufacturerObjects]\nSupportedObjects=1\n1=0x2000\n"));
        assert!(e.contains("DefaultValue=10000\n"));
        // Every index once.
        for g in groups(10_000) {
            assert_eq!(e.matches(&format!("\n[{:04X}]\n", g.index)).count(), 1, "{:04X}", g.index);
        }
    }
}
