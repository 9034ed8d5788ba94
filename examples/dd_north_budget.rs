//! Diagnostic (issue 14 item 3): which satellite and which error term moves a position
//! estimate over a stretch of the drive. At every epoch of the window the rover's own
//! compensated measurements (the chain of `dgnss run` at ℓ = 0: `RoverReceiver` and the
//! corrector) are double-differenced at the TRUE antenna position, and the weighted
//! least-squares solution of the residuals (pseudorange rows → position, range-rate rows →
//! velocity, each with the rows' own DD covariance) is split row by row, and each row's
//! residual into the rover part (code multipath + noise, Doppler noise, from the world's truth
//! ledger) and the rest (what the correction and the rover's models left). The split is
//! exact (the solution is linear in the residuals), so the columns sum to the totals.
//! Prints tables; asserts only that rows were seen (a diagnostic, so an example).
//!
//! With `prior` the pseudorange rows are weighted as the filters weight them over times long
//! against the multipath correlation time: their DD noise covariance plus the DD of the
//! filters' per-satellite multipath prior σ²_M(el) (the `[filter]` multipath model).
//!
//! Run: `cargo run --release --example dd_north_budget SCENARIO.toml FROM_S TO_S [prior]`.

use dgnss::run::prepare;
use estimator::models::ephemeris::EphemerisStore;
use estimator::navigation::corrections::receiver::RoverReceiver;
use estimator::navigation::corrections::RoverCorrector;
use estimator::navigation::double_difference::{DdCovariance, DdKind, DdSet};
use estimator::types::frames::{Geodetic, GPS_L1_WAVELENGTH_M};
use estimator::types::observation::ReceiverRole;
use estimator::types::time::GpsTime;
use nalgebra::{DMatrix, Matrix3xX};
use std::collections::BTreeMap;

/// Per row (satellite) sums over the window.
#[derive(Default)]
struct Row {
    n: usize,
    el_deg: f64,
    az_deg: f64,
    res: f64,
    rover: f64,
    north: f64,
    north_rover: f64,
}

/// Weighted least-squares gain (HᵀR⁻¹H)⁻¹HᵀR⁻¹ of the rows `idx` of `dd`, in NED.
fn gain(
    dd: &DdSet,
    idx: &[usize],
    cov: &DMatrix<f64>,
    ned: &nalgebra::Matrix3<f64>,
) -> Option<Matrix3xX<f64>> {
    let m = idx.len();
    if m < 3 {
        return None;
    }
    let mut h = DMatrix::zeros(m, 3);
    let mut r = DMatrix::zeros(m, m);
    for (a, &i) in idx.iter().enumerate() {
        let g = ned * dd.rows[i].geometry();
        for c in 0..3 {
            h[(a, c)] = g[c];
        }
        for (b, &j) in idx.iter().enumerate() {
            r[(a, b)] = cov[(i, j)];
        }
    }
    let ri = r.try_inverse()?;
    let n = (h.transpose() * &ri * &h).try_inverse()?;
    let g = n * h.transpose() * ri;
    Some(Matrix3xX::from_iterator(m, g.iter().copied()))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sc = dgnss::run::load_scenario(args.first().map(std::path::Path::new)).expect("scenario").scenario;
    let from_s: f64 = args.get(1).map(|s| s.parse().expect("FROM_S")).unwrap_or(1194.0);
    let to_s: f64 = args.get(2).map(|s| s.parse().expect("TO_S")).unwrap_or(1235.0);
    let prior = args.get(3).is_some_and(|a| a == "prior");
    let mp = sc.filter().multipath();
    let p = prepare(&sc).expect("prepare");
    let data = &p.dataset;
    let noise = sc.filter().noise();
    let opts = sc.filter().dd();
    let msgs = &data.messages[&data.corrections.kind()];
    let mut corr = RoverCorrector::new(data.corrections.max_age_s())
        .with_max_extrapolation_ratio(data.corrections.max_extrapolation_ratio())
        .with_rates_of(&data.corrections);
    let mut receiver = RoverReceiver::new();
    let mut ephs = EphemerisStore::new();
    let k = data.klobuchar;
    let iono = move |t: GpsTime, rx: &Geodetic, az: f64, el: f64| {
        estimator::models::atmosphere::klobuchar_l1_delay_m(&k, t, rx, az, el)
    };
    let mut pr_rows: BTreeMap<String, Row> = BTreeMap::new();
    let mut rr_rows: BTreeMap<String, Row> = BTreeMap::new();
    println!("t s | pivot | PR north m (rover part) | PR east m | RR north m/s (noise part) | RR east m/s");
    let (mut sum_n, mut sum_vn, mut epochs) = (0.0, 0.0, 0usize);
    for (i, ep) in data.epochs.iter().enumerate() {
        for m in &msgs[i] {
            corr.receive(*m);
        }
        for n in &ep.nav {
            ephs.insert(n.clone());
        }
        let Some(ge) = receiver.epoch(&ep.rover, &mut corr, &ephs, &iono, &noise) else { continue };
        let t = data.elapsed_s(ep.t);
        if t < from_s || t > to_s {
            continue;
        }
        let (ant, vel) = (ep.rover_antenna_pos_m, ep.rover_antenna_vel_m_s);
        let ned = ant.to_geodetic().rot_ned_from_ecef();
        let Ok(dd) = DdSet::form(&ge, &ant, &opts) else { continue };
        let mut cov = dd.covariance(DdCovariance::Full);
        if prior {
            let el = |sat| ge.meas.iter().find(|m| m.sat == sat).expect("measurement").el_rad;
            for i in 0..dd.rows.len() {
                for j in 0..dd.rows.len() {
                    let (a, b) = (&dd.rows[i], &dd.rows[j]);
                    if a.kind != DdKind::Pseudorange || b.kind != DdKind::Pseudorange {
                        continue;
                    }
                    cov[(i, j)] += mp.variance_m2(el(a.pivot));
                    if a.sat == b.sat {
                        cov[(i, j)] += mp.variance_m2(el(a.sat));
                    }
                }
            }
        }
        let ledger = |sat| {
            ep.ledger.iter().find(|l| l.receiver == ReceiverRole::Rover && l.sat == sat).expect("ledger")
        };
        let mut line = format!("{t:6.0} | {}", dd.pivot);
        for kind in [DdKind::Pseudorange, DdKind::RangeRate] {
            let idx: Vec<usize> = (0..dd.rows.len()).filter(|&i| dd.rows[i].kind == kind).collect();
            let Some(g) = gain(&dd, &idx, &cov, &ned) else { continue };
            let (mut tot, mut rov) = (nalgebra::Vector3::zeros(), nalgebra::Vector3::zeros());
            for (a, &i) in idx.iter().enumerate() {
                let row = &dd.rows[i];
                let res = row.z - row.predicted(&ant, &vel);
                let (ls, lp) = (ledger(row.sat), ledger(row.pivot));
                // The rover's own part: code multipath + noise, or the Doppler's thermal noise
                // as a range rate (−λ D).
                let rover = match kind {
                    DdKind::Pseudorange => (ls.multipath_m + ls.noise_m) - (lp.multipath_m + lp.noise_m),
                    DdKind::RangeRate => -GPS_L1_WAVELENGTH_M * (ls.doppler_noise_hz - lp.doppler_noise_hz),
                };
                let c = g.column(a);
                tot += c * res;
                rov += c * rover;
                let book = if kind == DdKind::Pseudorange { &mut pr_rows } else { &mut rr_rows };
                let e = book.entry(format!("{}-{}", row.sat, row.pivot)).or_default();
                e.n += 1;
                e.el_deg += ls.el_rad.to_degrees();
                e.az_deg += ls.az_rad.to_degrees().rem_euclid(360.0);
                e.res += res;
                e.rover += rover;
                e.north += c[0] * res;
                e.north_rover += c[0] * rover;
            }
            line += &format!(" | {:+.3} ({:+.3}) | {:+.3}", tot[0], rov[0], tot[1]);
            if kind == DdKind::Pseudorange {
                sum_n += tot[0];
                epochs += 1;
            } else {
                sum_vn += tot[0];
            }
        }
        println!("{line}");
    }
    let ne = epochs as f64;
    println!("{}: window [{from_s}, {to_s}] s, {epochs} epochs; mean snapshot north {:+.3} m, mean north velocity {:+.4} m/s", sc.name, sum_n / ne, sum_vn / ne);
    for (name, book) in [("pseudorange, m", &pr_rows), ("range rate, m/s", &rr_rows)] {
        println!("  {name}: sat-pivot | epochs | el ° | az ° | mean residual | rover part | rest | north contribution per window epoch | of it rover");
        for (pair, e) in book {
            let n = e.n as f64;
            println!(
                "  {pair} | {} | {:.1} | {:.0} | {:+.4} | {:+.4} | {:+.4} | {:+.4} | {:+.4}",
                e.n,
                e.el_deg / n,
                e.az_deg / n,
                e.res / n,
                e.rover / n,
                (e.res - e.rover) / n,
                e.north / ne,
                e.north_rover / ne
            );
        }
    }
    assert!(epochs > 0, "no epochs in the window");
}
