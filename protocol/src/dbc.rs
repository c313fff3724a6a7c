//! The DBC description of the bus, generated from the same field definitions the codecs use.
//!
//! `armbus dbc` prints [`write()`]'s output for the default arm, and `docs/armbus.dbc` is that output,
//! committed; a test fails when the two drift apart. One DBC holds both cycle-frame variants (the FD
//! frame `0x080` and the classic frames `0x081..`), since their identifiers differ; the FD frame is
//! marked with the `VFrameFormat` attribute `StandardCAN_FD`. Physical value = raw · factor, factors
//! are powers of two written out exactly.

use core::fmt::{self, Write};

use crate::bits::BitField;
use crate::id::{FrameId, NodeId, Target};
use crate::layout::{BusKind, Layout, CLASSIC_TORQUES_PER_FRAME};
use crate::node::{FaultCode, NodeCommand, NodeState};
use crate::params::{ParamStatus, PARAMS};
use crate::wire::{acyclic, cycle, param, state};

struct Receivers<'a>(&'a Layout, Option<NodeId>);

impl fmt::Display for Receivers<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.1 {
            Some(n) => write!(f, "Drive{}", n.get()),
            None => {
                for (i, n) in self.0.nodes().enumerate() {
                    if i > 0 {
                        f.write_char(',')?;
                    }
                    write!(f, "Drive{}", n.get())?;
                }
                Ok(())
            }
        }
    }
}

fn pow2(exp: i8) -> f64 {
    libm::scalbn(1.0, i32::from(exp))
}

fn signal<W: Write>(
    w: &mut W,
    name: fmt::Arguments<'_>,
    field: BitField,
    lsb_exp: i8,
    unit: &str,
    receivers: &dyn fmt::Display,
) -> fmt::Result {
    let factor = pow2(lsb_exp);
    let sign = if field.signed { '-' } else { '+' };
    let lo = field.raw_min() as f64 * factor;
    let hi = field.raw_max() as f64 * factor;
    writeln!(w, " SG_ {name} : {}|{}@1{sign} ({factor},0) [{lo}|{hi}] \"{unit}\" {receivers}", field.start, field.len)
}

/// The damping codes cycle frame `k` of `l` carries (none without local damping).
fn damping_signals<W: Write>(w: &mut W, l: &Layout, k: usize, all: &Layout) -> fmt::Result {
    for j in l.frame_damping_joints(k) {
        let n = NodeId::from_index(j).ok_or(fmt::Error)?;
        let f = l.command_damping(n).ok_or(fmt::Error)?;
        signal(w, format_args!("DampingCmd_J{}", n.get()), f.field, f.lsb_exp, "Nm*s/rad", &Receivers(all, Some(n)))?;
    }
    Ok(())
}

fn raw<W: Write>(w: &mut W, name: &str, field: BitField, receivers: &dyn fmt::Display) -> fmt::Result {
    signal(w, format_args!("{name}"), field, 0, "", receivers)
}

/// A reserved field: declared, with 0 as its only valid value (a non-zero one is malformed, §10).
fn reserved<W: Write>(w: &mut W, field: BitField, receivers: &dyn fmt::Display) -> fmt::Result {
    writeln!(w, " SG_ Reserved : {}|{}@1+ (1,0) [0|0] \"\" {receivers}", field.start, field.len)
}

/// One value table: `VAL_ id signal value "name" … ;`.
fn val_table<W: Write, T: fmt::Display>(
    w: &mut W,
    id: u16,
    signal: &str,
    entries: impl IntoIterator<Item = (u32, T)>,
) -> fmt::Result {
    write!(w, "VAL_ {id} {signal}")?;
    for (value, name) in entries {
        write!(w, " {value} \"{name}\"")?;
    }
    writeln!(w, " ;")
}

/// The emergency stop's source as named in its value table: 0 the master, else drive `j`.
struct SourceName(u8);

impl fmt::Display for SourceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            0 => f.write_str("master"),
            j => write!(f, "drive{j}"),
        }
    }
}

/// Writes the DBC file for `layout`'s joints and torque scales.
///
/// # Errors
/// Only those of the writer.
pub fn write<W: Write>(w: &mut W, layout: &Layout) -> fmt::Result {
    let all = Receivers(layout, None);
    let master = "Master";
    writeln!(w, "VERSION \"armbus protocol {}\"", crate::params::PROTOCOL_VERSION)?;
    writeln!(w)?;
    writeln!(w, "NS_ :\n\tCM_\n\tBA_DEF_\n\tBA_\n\tVAL_\n\tBA_DEF_DEF_\n")?;
    writeln!(w, "BS_:\n")?;
    write!(w, "BU_: Master")?;
    for n in layout.nodes() {
        write!(w, " Drive{}", n.get())?;
    }
    writeln!(w, "\n")?;

    // Emergency stop.
    writeln!(w, "BO_ {} EmergencyStop: 2 {master}", FrameId::EmergencyStop.raw())?;
    raw(w, "Reason", acyclic::ESTOP_REASON, &all)?;
    raw(w, "Source", acyclic::ESTOP_SOURCE, &all)?;
    writeln!(w)?;

    // FD cycle frame.
    // Both variants of the layout, with the damping codes when it has them (§3.4).
    let variant = |kind| {
        let l = Layout::new(kind, layout.torque_lsb_exps()).map_err(|_| fmt::Error)?;
        if layout.local_damping() {
            l.with_local_damping(layout.damping_lsb_exps()).map_err(|_| fmt::Error)
        } else {
            Ok(l)
        }
    };
    let fd = variant(BusKind::Fd { brs: true })?;
    let fd_bytes = fd.cycle_frame_len(0);
    writeln!(w, "BO_ {} CycleFd: {fd_bytes} {master}", FrameId::CycleFd.raw())?;
    raw(w, "Crc", cycle::CRC, &all)?;
    raw(w, "Counter", cycle::COUNTER, &all)?;
    for n in fd.nodes() {
        let f = fd.command_torque(n);
        signal(w, format_args!("TorqueCmd_J{}", n.get()), f.field, f.lsb_exp, "Nm", &Receivers(layout, Some(n)))?;
    }
    damping_signals(w, &fd, 0, layout)?;
    writeln!(w)?;

    // Classic cycle frames.
    let cl = variant(BusKind::Classic)?;
    for k in 0..cl.cycle_frames() {
        let id = cl.cycle_frame_id(k).ok_or(fmt::Error)?.raw();
        writeln!(w, "BO_ {id} Cycle{k}: {} {master}", cl.cycle_frame_len(k))?;
        raw(w, "Crc", cycle::CRC, &all)?;
        raw(w, "Counter", cycle::COUNTER, &all)?;
        for slot in 0..cl.torques_in_frame(k) {
            let n = NodeId::from_index(k * CLASSIC_TORQUES_PER_FRAME + slot).ok_or(fmt::Error)?;
            let f = cl.command_torque(n);
            signal(w, format_args!("TorqueCmd_J{}", n.get()), f.field, f.lsb_exp, "Nm", &Receivers(layout, Some(n)))?;
        }
        damping_signals(w, &cl, k, layout)?;
        writeln!(w)?;
    }

    for n in layout.nodes() {
        let j = n.get();
        writeln!(w, "BO_ {} State{j}: 8 Drive{j}", FrameId::State(n).raw())?;
        raw(w, "Crc", state::CRC, &master)?;
        raw(w, "Counter", state::COUNTER, &master)?;
        raw(w, "State", state::STATE, &master)?;
        raw(w, "Limit", state::LIMIT, &master)?;
        signal(w, format_args!("Position_J{j}"), state::POSITION, state::POSITION_LSB_EXP, "rad", &master)?;
        signal(w, format_args!("Velocity_J{j}"), state::VELOCITY, state::VELOCITY_LSB_EXP, "rad/s", &master)?;
        let t = layout.measured_torque(n);
        signal(w, format_args!("Torque_J{j}"), t.field, t.lsb_exp, "Nm", &master)?;
        writeln!(w)?;

        writeln!(w, "BO_ {} Fault{j}: 4 Drive{j}", FrameId::Fault(n).raw())?;
        raw(w, "Code", acyclic::FAULT_CODE, &master)?;
        raw(w, "State", acyclic::FAULT_STATE, &master)?;
        raw(w, "Detail", acyclic::FAULT_DETAIL, &master)?;
        writeln!(w)?;

        writeln!(w, "BO_ {} NodeCommand{j}: 1 {master}", FrameId::NodeCommand(Target::Node(n)).raw())?;
        raw(w, "Command", acyclic::COMMAND, &Receivers(layout, Some(n)))?;
        writeln!(w)?;

        let me = Receivers(layout, Some(n));
        writeln!(w, "BO_ {} ParamRequest{j}: 8 {master}", FrameId::ParamRequest(n).raw())?;
        raw(w, "Op", param::OP, &me)?;
        raw(w, "Index", param::INDEX, &me)?;
        reserved(w, param::REQ_RESERVED, &me)?;
        raw(w, "Value", param::VALUE, &me)?;
        writeln!(w)?;

        writeln!(w, "BO_ {} ParamResponse{j}: 8 Drive{j}", FrameId::ParamResponse(n).raw())?;
        raw(w, "Op", param::OP, &master)?;
        raw(w, "Index", param::INDEX, &master)?;
        raw(w, "Status", param::STATUS, &master)?;
        reserved(w, param::RESP_RESERVED, &master)?;
        raw(w, "Value", param::VALUE, &master)?;
        writeln!(w)?;

        writeln!(w, "BO_ {} Heartbeat{j}: 2 Drive{j}", FrameId::Heartbeat(n).raw())?;
        raw(w, "State", acyclic::HB_STATE, &master)?;
        raw(w, "Fault", acyclic::HB_FAULT, &master)?;
        writeln!(w)?;
    }
    writeln!(w, "BO_ {} NodeCommandAll: 1 {master}", FrameId::NodeCommand(Target::All).raw())?;
    raw(w, "Command", acyclic::COMMAND, &all)?;
    writeln!(w)?;

    // Any node may send the emergency stop (§5.1).
    write!(w, "BO_TX_BU_ {} : {master}", FrameId::EmergencyStop.raw())?;
    for n in layout.nodes() {
        write!(w, ",Drive{}", n.get())?;
    }
    writeln!(w, ";\n")?;

    writeln!(w, "CM_ \"armbus joint bus; generated by `armbus dbc` from armbus-protocol. Spec: docs/protocol.md\";")?;
    writeln!(
        w,
        "CM_ \"Torque signals use the configured torque_lsb_exp of each joint (docs/protocol.md 1.1, \
written by the master at bring-up); a drive's own default is -8 (7), so a torque a drive sends before \
it is configured decodes here at the configured scale. State frames: the CRC also covers the SYNC's \
8-bit counter, which the DBC cannot express (4).\";"
    )?;
    writeln!(w, "CM_ BO_ {} \"Cycle frame and SYNC, CAN FD with bit-rate switch\";", FrameId::CycleFd.raw())?;
    writeln!(w, "CM_ BO_ {} \"Classic cycle frame 0 (SYNC)\";", FrameId::CycleClassic { index: 0 }.raw())?;
    writeln!(
        w,
        "BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"J1939PG\",\"reserved\",\
\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\
\"StandardCAN_FD\",\"ExtendedCAN_FD\";"
    )?;
    writeln!(w, "BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";")?;
    writeln!(w, "BA_ \"VFrameFormat\" BO_ {} 14;", FrameId::CycleFd.raw())?;

    let states =
        [NodeState::Boot, NodeState::PreOperational, NodeState::Operational, NodeState::SafeState, NodeState::Fault];
    let state_name = |s: NodeState| match s {
        NodeState::Boot => "boot",
        NodeState::PreOperational => "pre_operational",
        NodeState::Operational => "operational",
        NodeState::SafeState => "safe_state",
        NodeState::Fault => "fault",
    };
    let commands = [
        (NodeCommand::Enable, "enable"),
        (NodeCommand::Disable, "disable"),
        (NodeCommand::ResetFault, "reset_fault"),
        (NodeCommand::GoSafe, "go_safe"),
        (NodeCommand::ResetNode, "reset_node"),
    ];
    let estop = FrameId::EmergencyStop.raw();
    let reasons = [
        (acyclic::StopReason::Operator, "operator"),
        (acyclic::StopReason::MasterFault, "master_fault"),
        (acyclic::StopReason::DriveRequest, "drive_request"),
        (acyclic::StopReason::External, "external"),
    ];
    val_table(w, estop, "Reason", reasons.iter().map(|(r, name)| (*r as u32, *name)))?;
    let sources = core::iter::once(0).chain(layout.nodes().map(|n| n.get()));
    val_table(w, estop, "Source", sources.map(|s| (u32::from(s), SourceName(s))))?;
    let ops = [(param::ParamOp::Read, "read"), (param::ParamOp::Write, "write")];
    let statuses = [
        (ParamStatus::Ok, "ok"),
        (ParamStatus::UnknownParam, "unknown_param"),
        (ParamStatus::ReadOnly, "read_only"),
        (ParamStatus::OutOfRange, "out_of_range"),
        (ParamStatus::WrongState, "wrong_state"),
    ];
    for n in layout.nodes() {
        for id in [FrameId::State(n).raw(), FrameId::Heartbeat(n).raw(), FrameId::Fault(n).raw()] {
            val_table(w, id, "State", states.iter().map(|s| (*s as u32, state_name(*s))))?;
        }
        // A fault frame always names a fault (§5.2: never 0); a heartbeat's 0 is "none".
        for (id, sig, with_none) in
            [(FrameId::Fault(n).raw(), "Code", false), (FrameId::Heartbeat(n).raw(), "Fault", true)]
        {
            let codes = FaultCode::ALL.iter().filter(|c| with_none || **c != FaultCode::None);
            val_table(w, id, sig, codes.map(|c| (*c as u32, c.name())))?;
        }
        for id in [FrameId::ParamRequest(n).raw(), FrameId::ParamResponse(n).raw()] {
            val_table(w, id, "Op", ops.iter().map(|(o, name)| (*o as u32, *name)))?;
        }
        val_table(w, FrameId::ParamResponse(n).raw(), "Status", statuses.iter().map(|(st, name)| (*st as u32, *name)))?;
        for id in [FrameId::ParamRequest(n).raw(), FrameId::ParamResponse(n).raw()] {
            val_table(w, id, "Index", PARAMS.iter().map(|p| (p.id as u32, p.name)))?;
        }
        val_table(
            w,
            FrameId::NodeCommand(Target::Node(n)).raw(),
            "Command",
            commands.iter().map(|(c, name)| (*c as u32, *name)),
        )?;
    }
    Ok(())
}
