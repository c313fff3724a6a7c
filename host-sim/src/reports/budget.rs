//! `armbus budget`: the bus budget as text or JSON.

use std::fmt::Write as _;

use armbus_protocol::timing::{Budget, FrameFormat, FrameReport, Role};
use serde_json::{json, Value};

fn role_name(r: &Role) -> String {
    match r {
        Role::EmergencyStop => "emergency_stop".into(),
        Role::Cycle(k) => format!("cycle{k}"),
        Role::State(n) => format!("state{}", n.get()),
        Role::Heartbeat(n) => format!("heartbeat{}", n.get()),
        Role::Sporadic => "sporadic_max".into(),
        Role::MitCommand(k) => format!("mit_command{k}"),
        Role::MitReply(k) => format!("mit_reply{k}"),
        Role::Sync => "sync".into(),
        Role::Rpdo(k) => format!("rpdo1_node{k}"),
        Role::Tpdo(k, p) => format!("tpdo{p}_node{k}"),
    }
}

fn format_name(f: &FrameFormat) -> &'static str {
    match f {
        FrameFormat::Classic { .. } => "classic",
        FrameFormat::Fd { brs: true, .. } => "fd+brs",
        FrameFormat::Fd { brs: false, .. } => "fd",
    }
}

fn frame_json(f: &FrameReport) -> Value {
    json!({
        "name": role_name(&f.role),
        "id": f.id,
        "payload_bytes": f.payload_len,
        "format": format_name(&f.format),
        "typical_bits": f.typical_nominal_bits + f.typical_data_bits,
        "typical_nominal_bits": f.typical_nominal_bits,
        "typical_data_bits": f.typical_data_bits,
        "worst_case_bits": f.worst.total(),
        "worst_case_nominal_bits": f.worst.nominal,
        "worst_case_data_bits": f.worst.data,
        "typical_us": f.typical_us,
        "worst_case_us": f.worst_us,
        "period_us": f.period_us,
        "jitter_us": f.jitter_us,
        "response_time_us": f.response_us,
        "deadline_us": f.deadline_us,
        "meets_deadline": f.meets_deadline(),
    })
}

/// The budget as the JSON object `armbus budget --json` prints. Stable keys: `worst_case_load`,
/// `typical_load`, `feasible`.
pub fn to_json(b: &Budget) -> Value {
    let c = &b.config;
    json!({
        "bus": match c.kind { armbus_protocol::BusKind::Classic => "classic", _ => "fd" },
        "brs": matches!(c.kind, armbus_protocol::BusKind::Fd { brs: true }),
        "nominal_bps": c.rates.nominal_bps,
        "data_bps": c.rates.data_bps,
        "joints": c.joints,
        // As the command line spells it: the variant's name in lower case.
        "profile": format!("{:?}", c.profile).to_lowercase(),
        "rate_hz": c.rate_hz,
        "period_us": b.period_us,
        "compute_us": c.compute_us,
        "drive_latency_us": c.drive_latency_us,
        "master_jitter_us": c.master_jitter_us,
        "heartbeat_ms": c.heartbeat_ms,
        "cycle_typical_us": b.cycle_typical_us,
        "cycle_worst_case_us": b.cycle_worst_us,
        "typical_load": b.typical_load,
        "worst_case_load": b.worst_case_load,
        "deadlines_met": b.deadlines_met,
        "feasible": b.feasible,
        "frames": b.frames().map(frame_json).collect::<Vec<_>>(),
    })
}

/// The budget as the table `armbus budget` prints.
pub fn to_text(b: &Budget) -> String {
    let c = &b.config;
    let mut s = String::new();
    let bus = match c.kind {
        armbus_protocol::BusKind::Classic => format!("classic CAN at {} bit/s", c.rates.nominal_bps),
        armbus_protocol::BusKind::Fd { brs } => format!(
            "CAN FD at {} bit/s nominal, {} bit/s data{}",
            c.rates.nominal_bps,
            c.rates.data_bps,
            if brs { "" } else { " (no bit-rate switch: all at nominal)" }
        ),
    };
    let _ = writeln!(
        s,
        "armbus bus budget: {} joints at {} Hz (period {:.1} µs) on {bus}",
        c.joints, c.rate_hz, b.period_us
    );
    let _ = writeln!(
        s,
        "model: cyclic deadline = period − {} µs compute; drive latency {} µs; master jitter {} µs; heartbeat {} ms",
        c.compute_us, c.drive_latency_us, c.master_jitter_us, c.heartbeat_ms
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<15} {:>5} {:>5} {:<8} {:>8} {:>6} {:>9} {:>9} {:>10} {:>9} {:>9}  ok",
        "frame", "id", "bytes", "format", "bits typ", "worst", "µs typ", "µs worst", "period µs", "R µs", "D µs"
    );
    for f in b.frames() {
        let r = f.response_us.map_or("unbounded".to_string(), |r| format!("{r:.1}"));
        let d = f.deadline_us.map_or("-".to_string(), |d| format!("{d:.1}"));
        let _ = writeln!(
            s,
            "{:<15} 0x{:03X} {:>5} {:<8} {:>8.1} {:>6} {:>9.1} {:>9.1} {:>10.0} {:>9} {:>9}  {}",
            role_name(&f.role),
            f.id,
            f.payload_len,
            format_name(&f.format),
            f.typical_nominal_bits + f.typical_data_bits,
            f.worst.total(),
            f.typical_us,
            f.worst_us,
            f.period_us,
            r,
            d,
            if f.meets_deadline() { "yes" } else { "MISSED" }
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "bus time per cycle (cycle + state frames): typical {:.1} µs, worst case {:.1} µs of {:.1} µs",
        b.cycle_typical_us, b.cycle_worst_us, b.period_us
    );
    let _ = writeln!(
        s,
        "bus load (cyclic frames + heartbeats): typical {:.1} %, worst case {:.1} %",
        100.0 * b.typical_load,
        100.0 * b.worst_case_load
    );
    if b.feasible {
        let _ = writeln!(s, "verdict: FITS — every cyclic frame meets its deadline in the worst case");
    } else {
        let mut why = Vec::new();
        if b.worst_case_load >= 1.0 {
            why.push(format!("the worst-case load is {:.0} % of the bus", 100.0 * b.worst_case_load));
        }
        let missed: Vec<String> = b.frames().filter(|f| !f.meets_deadline()).map(|f| role_name(&f.role)).collect();
        if !missed.is_empty() {
            why.push(format!("{} miss their deadline", missed.join(", ")));
        }
        let _ = writeln!(s, "verdict: DOES NOT FIT — {}", why.join("; "));
    }
    s
}
