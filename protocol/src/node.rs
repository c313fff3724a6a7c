//! The drive state machine of `docs/protocol.md` §6, as a pure function of (state, event).
//!
//! ```text
//!   power-on / ResetNode
//!          │
//!        Boot ──(boot heartbeat sent)──► PreOperational ──Enable──► Operational
//!                                          ▲   ▲  │                  │  │
//!                         ResetFault ──────┘   │  └──GoSafe/E-stop──┐│  │ Disable
//!                                              └────────────────────┼┼──┘
//!   SafeState ◄── GoSafe / E-stop / watchdog ───────────────────────┘│
//!   Fault     ◄── drive fault (any state) ◄──────────────────────────┘
//! ```
//!
//! Only `Operational` applies the commanded torque. `SafeState` and `Fault` apply the safe
//! behaviour ([`SafeMode`]); `Boot` and `PreOperational` apply zero torque.

use crate::macros::code_enum;

code_enum! {
    /// State of a joint drive, as carried in the heartbeat and the state frame (3 bits).
    pub enum NodeState: u8 {
        /// Initialising after power-on or reset; sends one heartbeat, then enters `PreOperational`.
        Boot = 0,
        /// Configurable, answers cycle frames, applies zero torque.
        PreOperational = 1,
        /// Applies the commanded torque; the command watchdog is armed.
        Operational = 2,
        /// Applies the safe behaviour after a watchdog expiry, a `GoSafe` command or an emergency stop.
        SafeState = 3,
        /// Applies the safe behaviour after a fault of the drive itself; needs `ResetFault`.
        Fault = 4,
    }
}

impl NodeState {
    /// `true` only in `Operational`: the commanded torque reaches the motor.
    pub const fn applies_command(self) -> bool {
        matches!(self, NodeState::Operational)
    }

    /// `true` in `SafeState` and `Fault`: the configured safe behaviour is applied.
    pub const fn applies_safe_behaviour(self) -> bool {
        matches!(self, NodeState::SafeState | NodeState::Fault)
    }

    /// The state after a node command, or `Err` with the unchanged state if the command is refused in
    /// this state (the drive counts the refusal and stays where it is).
    pub const fn on_command(self, cmd: NodeCommand) -> Result<NodeState, NodeState> {
        use NodeState::*;
        match (self, cmd) {
            (_, NodeCommand::ResetNode) => Ok(Boot),
            (PreOperational, NodeCommand::Enable) => Ok(Operational),
            (Operational, NodeCommand::Enable) => Ok(Operational),
            (Operational, NodeCommand::Disable) => Ok(PreOperational),
            (PreOperational, NodeCommand::Disable) => Ok(PreOperational),
            (SafeState | Fault, NodeCommand::ResetFault) => Ok(PreOperational),
            (PreOperational | Operational | SafeState, NodeCommand::GoSafe) => Ok(SafeState),
            (s, _) => Err(s),
        }
    }

    /// The state after an emergency stop: `SafeState`, except that `Fault` stays `Fault` and `Boot`
    /// stays `Boot` (neither applies torque).
    pub const fn on_emergency_stop(self) -> NodeState {
        match self {
            NodeState::PreOperational | NodeState::Operational | NodeState::SafeState => NodeState::SafeState,
            s => s,
        }
    }

    /// The state after the command watchdog expired: `SafeState` from `Operational`, otherwise
    /// unchanged (the watchdog is armed in `Operational` only).
    pub const fn on_watchdog_expired(self) -> NodeState {
        match self {
            NodeState::Operational => NodeState::SafeState,
            s => s,
        }
    }
}

code_enum! {
    /// A node command (`docs/protocol.md` §5.3).
    pub enum NodeCommand: u8 {
        /// `PreOperational → Operational`.
        Enable = 1,
        /// `Operational → PreOperational`.
        Disable = 2,
        /// `SafeState | Fault → PreOperational`.
        ResetFault = 3,
        /// `PreOperational | Operational → SafeState`.
        GoSafe = 4,
        /// Any state `→ Boot` (re-initialise, parameters back to their defaults).
        ResetNode = 5,
    }
}

code_enum! {
    /// What a drive does in `SafeState` and `Fault` (parameter `safe_mode`).
    pub enum SafeMode: u32 {
        /// Zero motor torque: the joint is free (it falls under gravity).
        ZeroTorque = 0,
        /// Joint damping, `τ = −d · q̇` with `d` = parameter `safe_damping`, limited by
        /// `torque_limit`; with `safe_stiffness` `k` > 0 a position hold around the position `q_e`
        /// latched on entry, `τ = τ_ff + k (q_e − q) − d · q̇` (`τ_ff` the last command taken in
        /// operational), limited by `torque_limit` (`docs/protocol.md` §6.3).
        Damping = 1,
    }
}

code_enum! {
    /// Fault codes carried by the fault frame and the heartbeat (`docs/protocol.md` §5.2).
    pub enum FaultCode: u8 {
        /// No fault (heartbeat only).
        None = 0,
        /// No valid command within `watchdog_cycles` control periods. State: `SafeState`.
        Watchdog = 1,
        /// An emergency-stop frame was received. State: `SafeState`.
        EmergencyStop = 2,
        /// Joint position outside `[position_min, position_max]`. State: `Fault`.
        PositionLimit = 3,
        /// Joint speed above `velocity_limit`. State: `Fault`.
        VelocityLimit = 4,
        /// Measured torque above 1.25 × `torque_limit`. State: `Fault`.
        OverTorque = 5,
        /// Motor or power stage over temperature. State: `Fault`.
        OverTemperature = 6,
        /// Position sensor failure. State: `Fault`.
        Encoder = 7,
        /// Too many end-to-end errors (more than `e2e_error_limit` in a row). State: `SafeState`.
        EndToEnd = 8,
        /// The CAN controller went error-passive or bus-off. State: `SafeState`.
        Bus = 9,
        /// Any other internal error. State: `Fault`.
        Internal = 10,
        /// In safe state or fault the joint moved more than `standstill_window` from the
        /// position latched on entry (standstill monitoring, §6.3). State: `Fault`, torque off.
        Standstill = 11,
    }
}

impl FaultCode {
    /// Name as used in `docs/protocol.md` and the DBC value table.
    pub const fn name(self) -> &'static str {
        use FaultCode::*;
        match self {
            None => "none",
            Watchdog => "watchdog",
            EmergencyStop => "emergency_stop",
            PositionLimit => "position_limit",
            VelocityLimit => "velocity_limit",
            OverTorque => "over_torque",
            OverTemperature => "over_temperature",
            Encoder => "encoder",
            EndToEnd => "end_to_end",
            Bus => "bus",
            Internal => "internal",
            Standstill => "standstill",
        }
    }

    /// The state a drive enters on this fault.
    pub const fn resulting_state(self, current: NodeState) -> NodeState {
        use FaultCode::*;
        match self {
            None => current,
            Watchdog | EmergencyStop | EndToEnd | Bus => current.on_emergency_stop(),
            _ => NodeState::Fault,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transitions() {
        use NodeCommand::*;
        use NodeState::*;
        assert_eq!(PreOperational.on_command(Enable), Ok(Operational));
        assert_eq!(Boot.on_command(Enable), Err(Boot));
        assert_eq!(SafeState.on_command(Enable), Err(SafeState));
        assert_eq!(Fault.on_command(Enable), Err(Fault));
        assert_eq!(Operational.on_command(Disable), Ok(PreOperational));
        assert_eq!(Fault.on_command(ResetFault), Ok(PreOperational));
        assert_eq!(Operational.on_command(GoSafe), Ok(SafeState));
        assert_eq!(Fault.on_command(GoSafe), Err(Fault));
        assert_eq!(Fault.on_command(ResetNode), Ok(Boot));
        assert_eq!(Operational.on_emergency_stop(), SafeState);
        assert_eq!(Fault.on_emergency_stop(), Fault);
        assert_eq!(Operational.on_watchdog_expired(), SafeState);
        assert_eq!(PreOperational.on_watchdog_expired(), PreOperational);
        assert_eq!(FaultCode::Standstill.resulting_state(SafeState), Fault);
        assert_eq!(FaultCode::from_raw(11), Some(FaultCode::Standstill));
        assert_eq!(FaultCode::from_raw(12), None);
        for v in 0..=255u8 {
            if let Some(s) = NodeState::from_raw(v) {
                assert_eq!(s as u8, v);
            }
            if let Some(c) = NodeCommand::from_raw(v) {
                assert_eq!(c as u8, v);
            }
            if let Some(f) = FaultCode::from_raw(v) {
                assert_eq!(f as u8, v);
            }
        }
    }
}
