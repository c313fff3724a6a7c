//! The controller's own footprint: the bus master (bring-up, cycle, law, safe stop) for the 7-joint
//! arm in f32 over an in-memory bus that answers like seven drives at rest, without the test
//! vectors of the main binary. `run.sh` reports its flash and RAM (static + stack high-water mark).
#![no_std]
#![no_main]

use armbus_firmware::bus::{BusError, CanBus};
use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Gains, Law, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::{Master, Phase, RuntimeConfig};
use armbus_protocol::node::{FaultCode, NodeState};
use armbus_protocol::params::ParamStore;
use armbus_protocol::wire::acyclic::HeartbeatRepr;
use armbus_protocol::wire::param::{ParamOp, ParamResponseRepr};
use armbus_protocol::wire::state::StateRepr;
use armbus_protocol::{BusKind, Layout, Message, NodeId, RawFrame};
#[path = "../common.rs"]
mod common;

use common::{halt, paint_stack, stack_high_water};
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use nalgebra::SVector;

struct Wire(heapless::Deque<RawFrame, 64>);

impl CanBus for Wire {
    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, BusError> {
        self.0.push_back(*frame).map_err(|_| nb::Error::WouldBlock)?;
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<RawFrame, BusError> {
        Err(nb::Error::WouldBlock)
    }
}

#[entry]
fn main() -> ! {
    let (lo, top) = paint_stack();
    let layout = Layout::r2(BusKind::Fd { brs: true });
    let model = Model::<f32, 7>::r2();
    let q0 = SVector::<f32, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    let ctl = Controller::new(model, Law::Gauss, Gains::isotropic(50.0, 0.2, 0.05));
    let Ok(mut m) = Master::new(layout, ctl, reference, RuntimeConfig::default()) else { halt() };
    let mut wire = Wire(heapless::Deque::new());
    let mut stores: [ParamStore; 7] = core::array::from_fn(|_| ParamStore::default());
    let mut states = [NodeState::PreOperational; 7];
    let node = |j: usize| NodeId::new(j as u8 + 1);
    for j in 0..7 {
        if let Some(n) = node(j) {
            let hb = HeartbeatRepr { state: NodeState::Boot, fault: FaultCode::None };
            if let Ok(f) = Message::Heartbeat(n, hb).to_raw(&layout) {
                m.handle_frame(0, &f);
            }
        }
    }
    let mut t = 0u64;
    for _ in 0..400 {
        m.start_cycle(t);
        m.flush(&mut wire);
        while let Some(f) = wire.0.pop_front() {
            match Message::from_fd_frame(&layout, &f) {
                Ok(Message::ParamRequest(n, r)) => {
                    let k = usize::from(n.get() - 1);
                    let (status, value) = match r.op {
                        ParamOp::Read => stores[k].read(r.index),
                        ParamOp::Write => stores[k].write(r.index, r.value, NodeState::PreOperational),
                    };
                    let resp = ParamResponseRepr { op: r.op, index: r.index, status, value };
                    if let Ok(f) = Message::ParamResponse(n, resp).to_raw(&layout) {
                        m.handle_frame(t, &f);
                    }
                }
                Ok(Message::NodeCommand(_, c)) => {
                    for s in &mut states {
                        if let Ok(next) = s.on_command(c) {
                            *s = next;
                        }
                    }
                }
                Ok(Message::Cycle { repr, .. }) => {
                    for (j, s) in states.iter().enumerate() {
                        let Some(n) = node(j) else { continue };
                        let st = StateRepr::from_physical(
                            repr.counter,
                            *s,
                            false,
                            q0[j],
                            0.0f32,
                            0.0,
                            layout.measured_torque(n),
                        );
                        if let Ok(f) = st.and_then(|(st, _)| Message::State(n, st).to_raw(&layout)) {
                            m.handle_frame(t, &f);
                        }
                    }
                }
                _ => {}
            }
        }
        t += 1000;
        m.end_cycle(t);
    }
    let stack = stack_high_water(lo, top);
    let ok = m.phase() == Phase::Operational && m.diagnostics().commanded_cycles > 100;
    hprintln!(
        "footprint: phase {:?}, {} commanded cycles; stack high-water mark {} bytes",
        m.phase(),
        m.diagnostics().commanded_cycles,
        stack
    );
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    halt()
}
