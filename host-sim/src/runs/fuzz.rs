//! `armbus fuzz`: random frames, seeded, into every decoder and into a running system (the
//! firmware master and seven drives of a bus-rate run on the in-process bus), counting panics.
//!
//! Frames are drawn so that most of them reach deep into the decoders: half the identifiers are
//! the protocol's own (with random node numbers), lengths are random over 0..=64 with the valid
//! CAN FD lengths favoured, and a quarter of the payloads get a correct end-to-end CRC.
//!
//! The running system gets 20 frames per control period on top of its normal traffic, as if from
//! a rogue node: into the master's receive path and into every drive (a run the garbage stopped is
//! watched for 100 periods in its safe state, then started afresh). It must never panic and never put a
//! non-finite or out-of-limit torque on the bus, whatever state the garbage drives it into.

use std::panic::{catch_unwind, AssertUnwindSafe};

use armbus_protocol::{e2e, BusKind, Layout, Message, RawFrame};
use serde::Serialize;

use crate::formats::scenario::Catalog;
use crate::sim::rand::SplitMix64;

/// What a fuzz run did. Its JSON names the profiles' counts by the keys of the profiles' fuzz
/// table ([`ProfileFuzz::keys`]), in this order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FuzzReport {
    /// The seed.
    pub seed: u64,
    /// Frames into the decoders (each into every layout's decoder).
    pub decoder_frames: u64,
    /// Of those, frames some layout accepted.
    pub decoded: u64,
    /// Accepted frames that did not re-encode to the same bytes.
    pub reencode_mismatches: u64,
    /// Of the decoder frames, those also given to the decoder that reads a frame by its identifier
    /// ([`ProfileFuzz::on_id`], on one of [`ProfileFuzz::ids`]) that it accepted (a refused one is
    /// a wrong length or op). Their re-encoding mismatches count in `reencode_mismatches`.
    pub id_decoded: u64,
    /// Frames into the profile's simulated motors ([`ProfileFuzz::motors`], a tenth of the decoder
    /// frames), whose held torques are checked (finite, within their limit) in `torques_checked`
    /// and `bad_torques`.
    pub motor_frames: u64,
    /// Of the decoder frames, those the decoders that read a frame by its identifier's function
    /// code ([`ProfileFuzz::on_frame`], on the identifier's low 11 bits) accepted; their
    /// re-encoding mismatches count in `reencode_mismatches`.
    pub function_decoded: u64,
    /// Frames into the running master and drives.
    pub system_frames: u64,
    /// Control periods the system ran meanwhile.
    pub system_periods: u64,
    /// Torque commands seen on the bus.
    pub torques_checked: u64,
    /// Torque commands on the bus that were not finite or beyond the joint's limit.
    pub bad_torques: u64,
    /// Panics caught.
    pub panics: u64,
    /// Inputs into the scenario and URDF loaders (random bytes, and mutations of valid files).
    pub loader_inputs: u64,
    /// Of those, inputs a loader accepted (and whose arm the scenario checks ran on).
    pub loader_accepted: u64,
    /// Panics caught in the loaders.
    pub loader_panics: u64,
    /// The JSON keys of [`Self::id_decoded`], [`Self::motor_frames`] and [`Self::function_decoded`].
    pub keys: FuzzKeys,
}

/// The JSON keys of a fuzz report's profile counts (each profile's fuzz part names its own).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FuzzKeys {
    /// Of [`FuzzReport::id_decoded`].
    pub id_decoded: &'static str,
    /// Of [`FuzzReport::motor_frames`].
    pub motor_frames: &'static str,
    /// Of [`FuzzReport::function_decoded`].
    pub function_decoded: &'static str,
}

impl Default for FuzzKeys {
    fn default() -> Self {
        Self { id_decoded: "id_decoded", motor_frames: "motor_frames", function_decoded: "function_decoded" }
    }
}

impl Serialize for FuzzReport {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct as _;
        let mut st = s.serialize_struct("FuzzReport", 15)?;
        st.serialize_field("seed", &self.seed)?;
        st.serialize_field("decoder_frames", &self.decoder_frames)?;
        st.serialize_field("decoded", &self.decoded)?;
        st.serialize_field("reencode_mismatches", &self.reencode_mismatches)?;
        st.serialize_field(self.keys.id_decoded, &self.id_decoded)?;
        st.serialize_field(self.keys.motor_frames, &self.motor_frames)?;
        st.serialize_field(self.keys.function_decoded, &self.function_decoded)?;
        st.serialize_field("system_frames", &self.system_frames)?;
        st.serialize_field("system_periods", &self.system_periods)?;
        st.serialize_field("torques_checked", &self.torques_checked)?;
        st.serialize_field("bad_torques", &self.bad_torques)?;
        st.serialize_field("panics", &self.panics)?;
        st.serialize_field("loader_inputs", &self.loader_inputs)?;
        st.serialize_field("loader_accepted", &self.loader_accepted)?;
        st.serialize_field("loader_panics", &self.loader_panics)?;
        st.end()
    }
}

/// The valid files the loader inputs are mutations of: every built-in scenario of `catalog` and
/// the URDFs in the repository.
fn seed_files(catalog: &Catalog) -> (Vec<&'static str>, Vec<&'static str>) {
    let scenarios = catalog.scenarios.iter().map(|(_, text)| *text).collect();
    let urdfs = vec![
        include_str!("../../../tests/data/r2-arm/r2_arm.urdf"),
        include_str!("../../../tests/data/panda/panda.urdf"),
    ];
    (scenarios, urdfs)
}

/// Tokens that stress a parser or a range check when spliced into a file.
const NASTY: [&str; 16] = [
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "18446744073709551615",
    "-1",
    "0",
    "\"",
    "<",
    ">",
    "<x>",
    "]]>",
    "[[fault]]",
    "\u{0}",
];

/// `base` changed by a few random edits: byte flips, deletions, duplicated slices, nasty tokens.
pub fn mutate(base: &str, rng: &mut SplitMix64) -> String {
    let mut b = base.as_bytes().to_vec();
    let edits = 1 + rng.next_u64() % 4;
    for _ in 0..edits {
        let len = b.len().max(1);
        let at = (rng.next_u64() as usize) % len;
        match rng.next_u64() % 5 {
            0 => {
                if let Some(x) = b.get_mut(at) {
                    *x ^= 1 << (rng.next_u64() % 8);
                }
            }
            1 => {
                let n = ((rng.next_u64() % 64) as usize).min(b.len().saturating_sub(at));
                b.drain(at..at + n);
            }
            2 => {
                let n = ((rng.next_u64() % 256) as usize).min(b.len().saturating_sub(at));
                let slice: Vec<u8> = b.get(at..at + n).map(<[u8]>::to_vec).unwrap_or_default();
                let to = (rng.next_u64() as usize) % len;
                b.splice(to.min(b.len())..to.min(b.len()), slice);
            }
            3 => {
                // A number replaced by a nasty token.
                let tok = NASTY[(rng.next_u64() % NASTY.len() as u64) as usize].as_bytes();
                let end = b.get(at..).map_or(at, |r| {
                    at + r.iter().take_while(|c| c.is_ascii_alphanumeric() || **c == b'.' || **c == b'-').count()
                });
                b.splice(at..end.min(b.len()), tok.iter().copied());
            }
            _ => b.truncate(at),
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

/// `inputs` inputs, seeded, into the scenario loader and the URDF loader: random bytes and
/// mutations of the valid files. A scenario that loads is checked against the built-in arm, a
/// URDF that loads is turned into a model: neither may panic. The scenarios are those of
/// `catalog`'s profiles.
pub fn loaders(catalog: &Catalog, rep: &mut FuzzReport, rng: &mut SplitMix64, inputs: u64) {
    let (scenarios, urdfs) = seed_files(catalog);
    let chain = crate::rig::assemble::builtin_chain();
    for k in 0..inputs {
        let pick = rng.next_u64();
        let text = if pick.is_multiple_of(10) {
            let n = (rng.next_u64() % 512) as usize;
            String::from_utf8_lossy(&(0..n).map(|_| rng.next_u64() as u8).collect::<Vec<u8>>()).into_owned()
        } else if k.is_multiple_of(2) {
            mutate(scenarios[(pick as usize / 10) % scenarios.len()], rng)
        } else {
            mutate(urdfs[(pick as usize / 10) % urdfs.len()], rng)
        };
        let r = catch_unwind(AssertUnwindSafe(|| {
            if k.is_multiple_of(2) {
                scenario_input(catalog, &text, &chain)
            } else {
                urdf_input(&text)
            }
        }));
        match r {
            Ok(accepted) => rep.loader_accepted += u64::from(accepted),
            Err(_) => rep.loader_panics += 1,
        }
        rep.loader_inputs += 1;
    }
}

/// One input into the scenario loader, as far as a user's file goes: parsed (its profile one of
/// `catalog`'s), then checked against `chain` (the arm). `true` if it loaded. Refusals are fine; a
/// panic is the bug (the in-house loop counts it, the cargo-fuzz target `scenario_loader` aborts
/// on it).
pub fn scenario_input(catalog: &Catalog, text: &str, chain: &crate::formats::urdf::Chain) -> bool {
    match crate::formats::scenario::Scenario::parse_with(text, None, catalog) {
        Ok(s) => {
            // Its checks against the arm may refuse it; they must not panic.
            let _ = crate::rig::assemble::check_scenario::<7>(&s, chain);
            true
        }
        Err(_) => false,
    }
}

/// One input into the URDF loader: parsed, then turned into a model. `true` if it loaded.
pub fn urdf_input(text: &str) -> bool {
    match crate::formats::urdf::load_str(text, None, &[]) {
        Ok(c) => {
            let n = c.len();
            let _ = crate::with_joints!(n, model_of(&c), Ok(()));
            true
        }
        Err(_) => false,
    }
}

fn model_of<const N: usize>(c: &crate::formats::urdf::Chain) -> Result<(), crate::formats::urdf::UrdfError> {
    c.model::<N>(nalgebra::Vector3::new(0.0, 0.0, -9.81)).map(|_| ())
}

/// A random frame (see the module docs).
pub fn random_frame(rng: &mut SplitMix64) -> RawFrame {
    const FD_LENS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];
    let r = rng.next_u64();
    let id: u16 = if r & 1 == 0 {
        let base = [0x000, 0x080, 0x081, 0x100, 0x180, 0x200, 0x280, 0x300, 0x700][(r >> 1) as usize % 9];
        base + ((r >> 8) % 40) as u16
    } else {
        ((r >> 8) & 0x7FF) as u16
    };
    let fd = (r >> 20) & 1 == 1;
    // Half the time the length the protocol gives this identifier (7 joints), else any.
    let proper = match id {
        0x000 => 2,
        0x080 => 16,
        0x081 | 0x082 => 8,
        0x083 => 4,
        0x101..=0x17F | 0x281..=0x2FF | 0x301..=0x37F => 8,
        0x181..=0x1FF => 4,
        0x200..=0x27F => 1,
        _ => 2,
    };
    let len = if (r >> 33) & 1 == 1 {
        proper
    } else if fd {
        FD_LENS[(r >> 21) as usize % 16]
    } else {
        (r >> 21) as usize % 9
    };
    let mut data = [0u8; 64];
    for chunk in data[..len].chunks_mut(8) {
        let b = rng.next_u64().to_le_bytes();
        chunk.copy_from_slice(&b[..chunk.len()]);
    }
    if (r >> 30) & 3 == 0 && len > 1 {
        if (0x101..=0x17F).contains(&id) {
            // A state frame's CRC covers the cycle it answers (§4): any cycle.
            e2e::fill_state(id, &mut data[..len], (r >> 40) as u8);
        } else {
            e2e::fill(id, &mut data[..len]);
        }
    }
    RawFrame::new_standard(id, &data[..len], fd, fd && (r >> 32) & 1 == 1)
        .unwrap_or_else(|| RawFrame::new_standard(0x7FF, &[], false, false).unwrap_or_else(|| unreachable!()))
}

/// One frame into the decoders of every layout in `layouts`: whether any decoded it, and how
/// many decoded it to a message that does not re-encode to the very same frame (each one a bug).
pub fn frame_input(layouts: &[Layout], f: &RawFrame) -> (bool, u64) {
    let mut any = false;
    let mut bad = 0;
    for l in layouts {
        if let Ok(m) = Message::from_fd_frame(l, f) {
            any = true;
            match m.to_raw(l) {
                Ok(back) if back.payload() == f.payload() && back.raw_id() == f.raw_id() => {}
                _ => bad += 1,
            }
        }
    }
    (any, bad)
}

/// The layouts the decoders are fuzzed with: the default arm on both bus kinds, and 1 and 31
/// joints.
pub fn layouts() -> Vec<Layout> {
    let mut v = vec![Layout::r2(BusKind::Fd { brs: true }), Layout::r2(BusKind::Classic)];
    for n in [1usize, 31] {
        for kind in [BusKind::Fd { brs: true }, BusKind::Classic] {
            if let Ok(l) = Layout::uniform(kind, n, -8) {
                v.push(l);
            }
        }
    }
    // With drive-local damping (§3.4): the default arm, and the largest layouts of each kind.
    for (kind, n) in
        [(BusKind::Fd { brs: true }, 7), (BusKind::Classic, 7), (BusKind::Fd { brs: true }, 20), (BusKind::Classic, 26)]
    {
        if let Ok(l) = Layout::uniform(kind, n, -8).and_then(|l| l.with_local_damping(&[-1; 31][..n])) {
            v.push(l);
        }
    }
    v
}

/// The profiles' decoders and simulated motors a fuzz run feeds besides the native ones: a
/// function table each profile's folder fills its part of and the registry hands down
/// (`crate::profiles::FUZZ`), with the report's keys for each part.
#[derive(Debug, Clone, Copy)]
pub struct ProfileFuzz {
    /// The identifiers of the bus whose decoder reads a frame by its identifier
    /// ([`Self::on_id`]) and whose motors [`Self::motors`] feeds.
    pub ids: fn() -> Vec<u16>,
    /// One frame on one of [`Self::ids`] into that decoder: whether it decoded, and whether it
    /// re-encodes to other bytes ([`FuzzReport::id_decoded`]).
    pub on_id: fn(u16, &RawFrame) -> (bool, bool),
    /// One frame into the decoders that read it by its identifier's function code: whether it
    /// decoded, and whether it re-encodes to other bytes ([`FuzzReport::function_decoded`]).
    pub on_frame: fn(&RawFrame) -> (bool, bool),
    /// `frames` random frames on the identifiers given into simulated motors: the torques
    /// checked and the bad ones ([`FuzzReport::motor_frames`]).
    pub motors: fn(&mut SplitMix64, &[u16], u64) -> (u64, u64),
    /// `frames` random frames into a running system of a built-in scenario (named), 20 a
    /// period on top of its traffic, counted in the report's `system_*`, `torques_checked`,
    /// `bad_torques` and `panics`.
    pub system: fn(&mut FuzzReport, &mut SplitMix64, &str, u64),
    /// The scenario format's catalog: the loaders' profiles and their seed files.
    pub catalog: &'static Catalog,
    /// The report's keys of these parts.
    pub keys: FuzzKeys,
}

/// Runs `decoder_frames` frames into the decoders and `system_frames` into a running system.
pub fn run(table: &ProfileFuzz, seed: u64, decoder_frames: u64, system_frames: u64) -> FuzzReport {
    run_all(table, seed, decoder_frames, system_frames, 0)
}

/// [`run`], then `loader_inputs` inputs into the scenario and URDF loaders ([`loaders`]).
pub fn run_all(
    table: &ProfileFuzz,
    seed: u64,
    decoder_frames: u64,
    system_frames: u64,
    loader_inputs: u64,
) -> FuzzReport {
    let mut rep = FuzzReport { seed, keys: table.keys, ..Default::default() };
    let mut rng = SplitMix64::new(seed);
    let layouts = layouts();
    let dm_ids = (table.ids)();
    let batch = 10_000u64;
    let mut done = 0;
    while done < decoder_frames {
        let n = batch.min(decoder_frames - done);
        let r = catch_unwind(AssertUnwindSafe(|| {
            let (mut ok, mut bad, mut dm, mut co) = (0u64, 0u64, 0u64, 0u64);
            for _ in 0..n {
                let f = random_frame(&mut rng);
                let (any, mismatches) = frame_input(&layouts, &f);
                ok += u64::from(any);
                bad += mismatches;
                let id = dm_ids.get((rng.next_u64() % dm_ids.len() as u64) as usize).copied().unwrap_or(0x7FF);
                let (decoded, mismatch) = (table.on_id)(id, &f);
                dm += u64::from(decoded);
                bad += u64::from(mismatch);
                let (decoded, mismatch) = (table.on_frame)(&f);
                co += u64::from(decoded);
                bad += u64::from(mismatch);
            }
            (ok, bad, dm, co)
        }));
        match r {
            Ok((ok, bad, dm, co)) => {
                rep.decoded += ok;
                rep.reencode_mismatches += bad;
                rep.id_decoded += dm;
                rep.function_decoded += co;
            }
            Err(_) => rep.panics += 1,
        }
        done += n;
    }
    rep.decoder_frames = done;
    motors(&mut rep, &mut rng, table, decoder_frames / 10);
    // Half into the native bus at 1 kHz, half into the same bus with drive-local damping (§3.4).
    (table.system)(&mut rep, &mut rng, "bus-fd-1khz", system_frames / 2);
    (table.system)(&mut rep, &mut rng, "paper-sim2-fd-1khz", system_frames - system_frames / 2);
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    loaders(table.catalog, &mut rep, &mut rng, loader_inputs);
    std::panic::set_hook(hook);
    rep
}

/// `frames` random frames into the simulated motors of [`ProfileFuzz::motors`], counted in
/// `torques_checked`, `bad_torques` and [`FuzzReport::motor_frames`].
fn motors(rep: &mut FuzzReport, rng: &mut SplitMix64, table: &ProfileFuzz, frames: u64) {
    let ids = (table.ids)();
    let r = catch_unwind(AssertUnwindSafe(|| (table.motors)(rng, &ids, frames)));
    match r {
        Ok((checked, bad)) => {
            rep.torques_checked += checked;
            rep.bad_torques += bad;
        }
        Err(_) => rep.panics += 1,
    }
    rep.motor_frames = frames;
}
