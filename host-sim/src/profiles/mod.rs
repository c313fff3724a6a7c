//! The drive profiles, listed in one place: [`Profile`] (the CLI's `--profile` values) and one
//! folder per profile with what is its own — its fault campaign's cases (`campaign.rs`), its file
//! formats (`formats.rs`), its rules in the scenario format and its built-in scenarios
//! (`scenario.rs`), its conformance rules, served drives and broken doubles (`conformance/`), its
//! simulated drive or motor and how the simulator's node plays it
//! ([`crate::sim::ticked::TickedDrive`]), its firmware master as the host drives it
//! ([`crate::bus::master::HostMaster`]) and its rig glue ([`crate::rig::profile::HostProfile`]);
//! what every profile shares is written once elsewhere (e.g. [`crate::conformance`],
//! [`crate::runs::campaign`]) and generic over the profile.
//!
//! In: a profile named on the command line or in a scenario. Out: the profile's parts, through the
//! dispatch helpers of [`Profile`], the [`Registry`] handed down to the wings below, the scenario
//! format's [`CATALOG`] (every profile's rules and built-in scenarios; [`LoadScenario`] loads over
//! it) and the fuzz table [`FUZZ`], so that the wings that use them name no profile. The wings
//! below (`formats`, `sim`, `bus`, `rig`, `runs`) do not import this module.

use armbus_protocol::Layout;

use serde_json::Value;

use crate::formats::scenario::{Catalog, ProfileRules, Scenario, ScenarioError};
use crate::formats::urdf::Chain;
use crate::rig::profile::{HostProfile, OnProfile, Profiles};
use crate::runs::campaign::{self, Case, Outcome};
use crate::Error;

pub mod cia402;
pub mod damiao;
pub mod native;

/// A drive profile on the command line: which protocol the drives speak.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Profile {
    /// armbus' own joint-bus protocol (`docs/protocol.md`).
    #[default]
    Armbus,
    /// Damiao motors in MIT mode, the OpenArm arm's (`docs/damiao.md`).
    Damiao,
    /// CiA 402 servo drives on CANopen (`docs/cia402.md`).
    Cia402,
}

impl Profile {
    /// Every profile, in the order of the command line's help.
    pub const ALL: [Self; 3] = [Self::Armbus, Self::Damiao, Self::Cia402];

    /// The profile's name, as typed (`--profile`, `[bus] profile`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Armbus => "armbus",
            Self::Damiao => "damiao",
            Self::Cia402 => "cia402",
        }
    }

    /// The profile named `name` (`[bus] profile`).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// What the scenario format checks of this profile (its folder's `scenario::RULES`).
    pub const fn rules(self) -> &'static ProfileRules {
        match self {
            Self::Armbus => &native::scenario::RULES,
            Self::Damiao => &damiao::scenario::RULES,
            Self::Cia402 => &cia402::scenario::RULES,
        }
    }

    /// `run` on this profile: the native path or the played path, with the profile's
    /// [`crate::rig::profile::HostProfile`].
    pub fn on<const N: usize, R: OnProfile<N>>(self, run: R) -> R::Out {
        match self {
            Self::Armbus => run.native::<native::rig::Native>(),
            Self::Damiao => run.played::<damiao::rig::Damiao>(),
            Self::Cia402 => run.played::<cia402::rig::Cia402>(),
        }
    }

    /// Runs the profile's fault campaign: its cases and what each did.
    pub fn run_campaign(self) -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
        match self {
            Self::Armbus => campaign::run_all(&native::campaign::NativeCampaign),
            Self::Damiao => campaign::run_all(&damiao::campaign::DamiaoCampaign),
            Self::Cia402 => campaign::run_all(&cia402::campaign::Cia402Campaign),
        }
    }

    /// Runs the profile's fault campaign under gravity (`crate::runs::gravity`).
    pub fn run_campaign_under_gravity(self) -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
        use crate::runs::gravity::run_all;
        match self {
            Self::Armbus => run_all(&native::campaign::NativeCampaign),
            Self::Damiao => run_all(&damiao::campaign::DamiaoCampaign),
            Self::Cia402 => run_all(&cia402::campaign::Cia402Campaign),
        }
    }

    /// Writes the profile's fault campaign document (`docs/faults*.md`) around `table` and the
    /// table under gravity, `gravity_table`.
    ///
    /// # Errors
    /// The file cannot be written.
    pub fn write_campaign_doc(self, path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error> {
        use campaign::Campaign as _;
        match self {
            Self::Armbus => native::campaign::NativeCampaign.write_doc(path, table, gravity_table),
            Self::Damiao => damiao::campaign::DamiaoCampaign.write_doc(path, table, gravity_table),
            Self::Cia402 => cia402::campaign::Cia402Campaign.write_doc(path, table, gravity_table),
        }
    }

    /// A candump log decoded on this profile's bus (`layout`: the native bus's frames): the text,
    /// the frames read and the lines that did not decode.
    ///
    /// # Errors
    /// `--json` on a profile without DBC names.
    pub fn decode_log(self, layout: &Layout, text: &str, json: bool) -> Result<(String, usize, usize), Error> {
        match (self, json) {
            (Self::Armbus, _) => Ok(native::decode_log(layout, text, json)),
            (_, true) => Err(Error::invalid("--json", "has the armbus profile's DBC names only")),
            (Self::Damiao, false) => Ok(damiao::decode_log(text)),
            (Self::Cia402, false) => Ok(cia402::formats::decode_log(text)),
        }
    }

    /// The timing model's profile, for the bus budget.
    pub const fn budget_profile(self) -> armbus_protocol::timing::budget::Profile {
        match self {
            Self::Armbus => armbus_protocol::timing::budget::Profile::Armbus,
            Self::Damiao => armbus_protocol::timing::budget::Profile::Damiao,
            Self::Cia402 => armbus_protocol::timing::budget::Profile::Cia402,
        }
    }

    /// What the profile's bus budget refuses before the timing model sees it: `joints` drives,
    /// a classic bus or not, drive-local damping or not.
    ///
    /// # Errors
    /// A flag the profile cannot take, naming it.
    pub fn check_budget(self, joints: usize, classic: bool, local_damping: bool) -> Result<(), Error> {
        match self {
            Self::Armbus => Ok(()),
            Self::Damiao => damiao::check_budget(joints, local_damping),
            Self::Cia402 => cia402::check_budget(joints, classic),
        }
    }

    /// The profile's own DBC (`None`: the native bus's, from its layout).
    ///
    /// # Errors
    /// The DBC cannot be written.
    pub fn dbc(self) -> Option<Result<String, Error>> {
        match self {
            Self::Damiao => Some(damiao::dbc()),
            Self::Armbus | Self::Cia402 => None,
        }
    }
}

/// The profiles' rules, in the order of [`Profile::ALL`].
const RULES: [ProfileRules; 3] = [*Profile::ALL[0].rules(), *Profile::ALL[1].rules(), *Profile::ALL[2].rules()];

/// The built-in scenarios (`host-sim/scenarios/`), each profile's from its folder, in this order.
const SCENARIOS: [(&str, &str); 15] =
    concat([&native::scenario::SCENARIOS, &damiao::scenario::SCENARIOS, &cia402::scenario::SCENARIOS]);

/// `parts` one after another (a const array of exactly their length: a wrong length is a build
/// error).
const fn concat<const M: usize>(parts: [&[(&'static str, &'static str)]; 3]) -> [(&'static str, &'static str); M] {
    let mut out = [("", ""); M];
    let (mut k, mut p) = (0, 0);
    while p < parts.len() {
        let mut i = 0;
        while i < parts[p].len() {
            out[k] = parts[p][i];
            k += 1;
            i += 1;
        }
        p += 1;
    }
    assert!(k == M, "the built-in scenarios' count");
    out
}

/// What the scenario format is told of the profiles: their rules and the built-in scenarios.
pub const CATALOG: Catalog = Catalog { profiles: &RULES, scenarios: &SCENARIOS };

/// Names of the built-in scenarios.
pub fn built_in() -> Vec<&'static str> {
    CATALOG.scenario_names()
}

/// The text of a built-in scenario.
pub fn built_in_text(name: &str) -> Option<&'static str> {
    CATALOG.scenario_text(name)
}

/// Scenario loading over the registry's [`CATALOG`]: `Scenario::load(name)` and
/// `Scenario::parse(text, base)` where this trait is in scope (the format's own take the catalog,
/// [`Scenario::load_with`], [`Scenario::parse_with`]).
pub trait LoadScenario: Sized {
    /// A built-in scenario by name, or a file.
    ///
    /// # Errors
    /// The file cannot be read, or the scenario is refused (the field named).
    fn load(name_or_path: &str) -> Result<Self, ScenarioError>;
    /// Parses TOML text; `base` resolves a relative URDF path.
    ///
    /// # Errors
    /// The scenario is refused (the field named).
    fn parse(text: &str, base: Option<&std::path::Path>) -> Result<Self, ScenarioError>;
}

impl LoadScenario for Scenario {
    fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        Scenario::load_with(name_or_path, &CATALOG)
    }
    fn parse(text: &str, base: Option<&std::path::Path>) -> Result<Self, ScenarioError> {
        Scenario::parse_with(text, base, &CATALOG)
    }
}

/// The registry handed down to the lower wings ([`crate::rig::profile::Profiles`]): it runs an
/// [`OnProfile`] on the profile a scenario names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Registry;

impl Profiles for Registry {
    fn catalog(&self) -> &'static Catalog {
        &CATALOG
    }

    fn on<const N: usize, R: OnProfile<N>>(&self, profile: &str, run: R) -> R::Out {
        Profile::from_name(profile).unwrap_or_default().on(run)
    }

    fn gain_verdict<P: HostProfile<N>, const N: usize>(
        &self,
        scenario: &Scenario,
        chain: &Chain,
        law_name: &str,
    ) -> Result<(f64, Value), Error> {
        crate::runs::demo::gain_verdict::<P, N>(scenario, chain, law_name)
    }
}

/// The profiles' parts of `armbus fuzz`: the Damiao decoder and motors, the CANopen decoders, the
/// native running system, the catalog of the scenario loader.
pub const FUZZ: crate::runs::fuzz::ProfileFuzz = crate::runs::fuzz::ProfileFuzz {
    ids: damiao::fuzz::damiao_ids,
    on_id: damiao::fuzz::damiao_input,
    on_frame: cia402::fuzz::canopen_input,
    motors: damiao::fuzz::damiao_motors,
    system: native::fuzz::system,
    catalog: &CATALOG,
    keys: crate::runs::fuzz::FuzzKeys {
        id_decoded: damiao::fuzz::DECODED_KEY,
        motor_frames: damiao::fuzz::MOTOR_FRAMES_KEY,
        function_decoded: cia402::fuzz::DECODED_KEY,
    },
};

/// The EDS (CiA 306) of the simulated CiA 402 drive with rated torque `rated_torque_mnm`
/// (`armbus eds`).
pub fn eds(rated_torque_mnm: u32) -> String {
    cia402::eds::generate(rated_torque_mnm)
}

/// The simulated CiA 402 drive's rated torque by default (0x6076), mN·m.
pub fn eds_default_rated_torque_mnm() -> u32 {
    crate::profiles::cia402::drive::Cia402Options::default().rated_torque_mnm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scenario_format_knows_the_same_profiles() {
        let names: Vec<&str> = Profile::ALL.iter().map(|p| p.name()).collect();
        assert_eq!(names, CATALOG.profile_names());
        for p in Profile::ALL {
            assert_eq!(Profile::from_name(p.name()), Some(p));
            assert_eq!(p.rules().name, p.name());
            assert_eq!(p.rules().budget, p.budget_profile());
            let typed = <Profile as clap::ValueEnum>::to_possible_value(&p).map(|v| v.get_name().to_string());
            assert_eq!(typed.as_deref(), Some(p.name()));
        }
    }

    #[test]
    fn every_scenario_file_is_built_in_and_loads_under_its_own_name() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let mut files: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok()?.file_name().to_str()?.strip_suffix(".toml").map(String::from))
            .collect();
        files.sort();
        let mut names = built_in();
        names.sort_unstable();
        assert_eq!(files, names, "host-sim/scenarios/ and the built-in scenarios differ");
        for name in built_in() {
            let s = Scenario::load(name).unwrap();
            assert_eq!(s.name, name);
            assert_eq!(s.bus.rules().name, s.bus.profile);
            let from_file = Scenario::load(dir.join(format!("{name}.toml")).to_str().unwrap()).unwrap();
            assert_eq!(from_file.name, name);
            assert_eq!(from_file.control.period_us, s.control.period_us);
        }
    }

    /// `armbus fuzz` over the registry's table: every profile's decoders and a running master.
    #[test]
    fn a_short_fuzz_run_is_clean_and_reproducible() {
        let a = crate::runs::fuzz::run(&FUZZ, 7, 20_000, 20_000);
        let b = crate::runs::fuzz::run(&FUZZ, 7, 20_000, 20_000);
        assert_eq!(a, b, "seeded");
        assert_eq!(a.panics, 0);
        assert_eq!(a.reencode_mismatches, 0);
        assert_eq!(a.bad_torques, 0);
        assert!(a.decoded > 50, "the generator reaches the decoders: {a:?}");
        assert!(a.id_decoded > 2_000, "and the by-identifier decoder: {a:?}");
        assert!(a.torques_checked > 0, "{a:?}");
    }
}
