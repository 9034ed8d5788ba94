//! Diagnostic (issue 9, filter consistency): the actual double-difference pseudorange errors
//! of the default drive against what the filters assume, split with the world's truth ledger
//! into the rover part (multipath + thermal noise) and the correction part (everything the
//! correction did not remove: base multipath/noise left after the line fit, extrapolation
//! over the age, spatial decorrelation). Prints tables (a diagnostic: it asserts only that
//! data were seen, so it is an example, not a test).
//!
//! Run: `cargo run --release --example dd_error_budget [NAME...]` with NAME among
//! `budget`, `ec`, `ec-between`, `monitor`, `multipath`, `base-fresh` (default: all; ~1 min
//! each).
//! `monitor` also splits the base's statistic by the message's fit span and by elevation and
//! fits the zenith law of `CorrectionErrorModel::base_monitor_zenith`; `multipath` also fits
//! the filters' σ_M0 (a = 1) and the autocorrelation time τ_M; `budget` compares the truth's
//! correction part with the default and the uniform aged-correction laws (a diagnosis), and
//! with `DD_FRESH="f,h,e0"` a fresh-correction law; `DD_BUDGET_LATENCIES="0,500"` picks the
//! ages. `base-fresh` measures that law from the base's own code-minus-carrier
//! (`CorrectionErrorModel::fresh`).

use dgnss::run::{prepare, warmup_s};
use estimator::models::ephemeris::EphemerisStore;
use estimator::navigation::corrections::{CorrectionKind, RoverCorrector};
use estimator::navigation::filter::pva::PvaConfig;
use estimator::navigation::filter::settings::FilterSettings;
use estimator::types::frames::Geodetic;
use estimator::types::observation::ReceiverRole;
use estimator::types::time::GpsTime;
use sim::channel::{Channel, ChannelConfig, LatencyModel};

#[derive(Default, Clone, Copy)]
struct Acc {
    n: usize,
    rover: f64,
    corr: f64,
    assumed_noise: f64,
    assumed_mp: f64,
    mp_true: f64,
    noise_true: f64,
    dop_true: f64,
    dop_assumed: f64,
}

fn diag(latency_s: f64, kind: CorrectionKind) {
    let sc = dgnss::run::load_scenario(None).expect("scenario").scenario;
    // DD_BUDGET_SEED: another world seed (the `monitor` statistics use seeds 1–3).
    let seed = std::env::var("DD_BUDGET_SEED").ok().and_then(|v| v.parse().ok());
    let sc = sc
        .edit_world(|w| {
            w.time.duration_s = 500.0 + latency_s + 300.0;
            if let Some(s) = seed {
                w.seed = s;
            }
        })
        .expect("scenario");
    let p = prepare(&sc).expect("prepare");
    let data = &p.dataset;
    let noise = FilterSettings::default().noise();
    let pva = PvaConfig::default();
    let msgs = &data.messages[&kind];
    let mut channel = Channel::new(
        ChannelConfig::default().with_latency(LatencyModel::Fixed { latency_s }).expect("latency"),
        data.start,
        1,
    );
    let mut corr = RoverCorrector::new(latency_s + 900.0);
    let mut ephs = EphemerisStore::new();
    let p_iono = data.klobuchar;
    let iono = move |t: GpsTime, rx: &Geodetic, az: f64, el: f64| {
        estimator::models::atmosphere::klobuchar_l1_delay_m(&p_iono, t, rx, az, el)
    };
    // Elevation bins of 10° for the undifferenced rover terms; DD rows pooled.
    let mut bins = [Acc::default(); 9];
    let mut dd = Acc::default();
    let mut ce_bins = [(0.0f64, 0.0f64, 0.0f64, 0usize, 0.0f64); 9];
    // DD_FRESH="f,h,e0": a fresh-correction law σ_f(el) = f + h·e^{−el/e0} (m, m, deg) to print
    // beside the truth (`base-fresh` measures it from the base's data).
    let fresh = std::env::var("DD_FRESH").ok().and_then(|v| {
        let x: Vec<f64> = v.split(',').filter_map(|x| x.trim().parse().ok()).collect();
        (x.len() == 3).then(|| estimator::navigation::double_difference::FreshCorrectionError {
            floor_m: x[0],
            horizon_m: x[1],
            el_scale_deg: x[2],
            tau_s: 240.0,
        })
    });
    let ce_model = estimator::navigation::double_difference::CorrectionErrorModel::base_monitor_zenith();
    let ce_uniform = estimator::navigation::double_difference::CorrectionErrorModel::base_monitor();
    // Correction error per satellite (undifferenced, common mode removed per epoch).
    let t_from = 500.0 + latency_s;
    for (k, ep) in data.epochs.iter().enumerate() {
        if !msgs[k].is_empty() {
            channel.send(ep.t, &msgs[k]);
        }
        for m in channel.deliver_until(ep.t) {
            corr.receive(m);
        }
        for n in &ep.nav {
            ephs.insert(n.clone());
        }
        let ant = ep.rover_antenna_pos_m;
        let clock_s = ep.rover_clock.bias_s;
        let comp = corr.compensate(&ep.rover, &ephs, &iono, &ant, clock_s);
        if data.elapsed_s(ep.t) < t_from {
            continue;
        }
        // (el, rover part, correction part, assumed noise var, assumed mp var)
        let mut rows = Vec::new();
        for c in &comp.measurements {
            let Some(l) = ep.ledger.iter().find(|l| l.receiver == ReceiverRole::Rover && l.sat == c.sat)
            else {
                continue;
            };
            let Some(o) = ep.rover.get(c.sat) else { continue };
            let geom = (ant.0 - c.sat_pos_m.0).norm();
            let total = c.compensated_m + c.sat_clock_m - geom - l.rx_clock_m;
            let rover = l.multipath_m + l.noise_m;
            let (s_pr, s_rr) = noise.sigmas(c.el_rad, o.cn0_dbhz);
            let dop = l.doppler_noise_hz * estimator::types::frames::GPS_L1_WAVELENGTH_M;
            rows.push((
                c.el_rad,
                rover,
                total - rover,
                s_pr * s_pr,
                pva.multipath.variance_m2(c.el_rad),
                l.multipath_m,
                l.noise_m,
                dop,
                s_rr,
            ));
        }
        rows.retain(|r| r.0 >= 10f64.to_radians());
        if rows.len() < 2 {
            continue;
        }
        // The correction part about the epoch's satellite mean (× n/(n − 1)), per elevation
        // bin, against the filters' aged-correction law at this age (truth: a diagnosis).
        {
            let k = rows.len() as f64;
            let mean = rows.iter().map(|r| r.2).sum::<f64>() / k;
            let age = comp.measurements.first().map(|c| c.age_s);
            for r in &rows {
                let b = &mut ce_bins[((r.0.to_degrees() / 10.0) as usize).min(8)];
                b.0 += (r.2 - mean).powi(2) * k / (k - 1.0);
                b.1 += ce_model.variance_m2(age, r.0);
                b.2 += ce_uniform.variance_m2(age, r.0);
                b.3 += 1;
                b.4 += fresh.map_or(0.0, |f| f.variance_m2(r.0));
            }
        }
        for r in &rows {
            let b = &mut bins[((r.0.to_degrees() / 10.0) as usize).min(8)];
            b.n += 1;
            b.mp_true += r.5 * r.5;
            b.noise_true += r.6 * r.6;
            b.dop_true += r.7 * r.7;
            b.dop_assumed += r.8 * r.8;
            b.assumed_noise += r.3;
            b.assumed_mp += r.4;
        }
        let piv = rows.iter().copied().max_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
        for r in rows.iter().filter(|r| r.0 != piv.0) {
            dd.n += 1;
            dd.rover += (r.1 - piv.1).powi(2);
            dd.corr += (r.2 - piv.2).powi(2);
            dd.assumed_noise += r.3 + piv.3;
            dd.assumed_mp += r.4 + piv.4;
        }
    }
    println!("ℓ = {latency_s} s {kind:?}, epochs [{t_from}, {}) s", sc.time.duration_s);
    println!("  el bin | n | rms true MP | rms true noise | assumed σ_noise (Cn0) | assumed σ_M prior (PVA/INS) | rms true Doppler noise m/s | assumed σ_rr");
    for (i, b) in bins.iter().enumerate().filter(|(_, b)| b.n > 0) {
        let n = b.n as f64;
        println!(
            "  {:2}-{:2}° | {:5} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} | {:.4}",
            10 * i,
            10 * i + 10,
            b.n,
            (b.mp_true / n).sqrt(),
            (b.noise_true / n).sqrt(),
            (b.assumed_noise / n).sqrt(),
            (b.assumed_mp / n).sqrt(),
            (b.dop_true / n).sqrt(),
            (b.dop_assumed / n).sqrt()
        );
    }
    println!("  el bin | n | actual correction part about the satellite mean, m² | zenith law (base_monitor_zenith) | uniform base-monitor law | DD_FRESH law");
    for (i, b) in ce_bins.iter().enumerate().filter(|(_, b)| b.3 > 0) {
        let n = b.3 as f64;
        println!(
            "  {:2}-{:2}° | {:5} | {:.4} | {:.4} | {:.4} | {:.4}",
            10 * i,
            10 * i + 10,
            b.3,
            b.0 / n,
            b.1 / n,
            b.2 / n,
            b.4 / n
        );
    }
    let n = dd.n as f64;
    println!(
        "  DD rows {}: actual rms rover part {:.3} m, correction part {:.3} m; assumed rms noise {:.3} m, MP prior {:.3} m (sum {:.3})",
        dd.n,
        (dd.rover / n).sqrt(),
        (dd.corr / n).sqrt(),
        (dd.assumed_noise / n).sqrt(),
        (dd.assumed_mp / n).sqrt(),
        ((dd.assumed_noise + dd.assumed_mp) / n).sqrt()
    );
    assert!(dd.n > 100);
}

fn dd_error_budget_actual_vs_assumed() {
    // DD_BUDGET_LATENCIES="0,500": the ages to print (default 0, 100, 250, 500 s).
    let ls: Vec<f64> = std::env::var("DD_BUDGET_LATENCIES")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![0.0, 100.0, 250.0, 500.0]);
    for l in ls {
        diag(l, CorrectionKind::LineFit);
    }
}

/// What the base itself can compute (seed eq. 40, Fig. 2a): the RMS over satellites and
/// epochs of e_c(ℓ) = ĉ(k; k) − ĉ(k; k − ℓ), line-fit corrections, three seeds.
fn base_ec_rms_vs_latency() {
    for seed in [1u64, 2, 3] {
        let sc = dgnss::run::load_scenario(None).expect("scenario").scenario;
        let sc = sc
            .edit_world(|w| {
                w.seed = seed;
                w.time.duration_s = 1800.0;
            })
            .expect("scenario");
        let p = prepare(&sc).expect("prepare");
        let mut line = format!("seed {seed}:");
        for l in [30.0, 60.0, 120.0, 250.0, 500.0] {
            let ec =
                dgnss::experiments::ec_per_satellite(&p.dataset, CorrectionKind::LineFit, l, warmup_s(&p));
            let n: usize = ec.iter().map(|s| s.n).sum();
            let ms: f64 =
                ec.iter().map(|s| s.n as f64 * (s.mean_m.powi(2) + s.std_m.powi(2))).sum::<f64>() / n as f64;
            line += &format!(" ℓ={l}: rms {:.3} m ({:.5} m/s)", ms.sqrt(), ms.sqrt() / l);
        }
        println!("{line}");
    }
}

/// The part of e_c(ℓ) that survives between-satellite differencing: per epoch, e_c of every
/// satellite minus the epoch's mean over satellites (what is common cancels in DDs).
fn base_ec_between_satellites_rms_vs_latency() {
    use std::collections::BTreeMap;
    for seed in [1u64, 2, 3] {
        let sc = dgnss::run::load_scenario(None).expect("scenario").scenario;
        let sc = sc
            .edit_world(|w| {
                w.seed = seed;
                w.time.duration_s = 1800.0;
            })
            .expect("scenario");
        let p = prepare(&sc).expect("prepare");
        let msgs = &p.dataset.messages[&CorrectionKind::LineFit];
        let mut by_t: BTreeMap<GpsTime, Vec<estimator::navigation::corrections::CorrectionMessage>> =
            BTreeMap::new();
        for m in msgs.iter().flatten() {
            by_t.entry(m.t0).or_default().push(*m);
        }
        let mut line = format!("seed {seed}:");
        for l in [30.0, 120.0, 250.0, 500.0] {
            let (mut ss, mut n, mut ss_raw) = (0.0, 0usize, 0.0);
            for (t, now) in by_t.range(p.dataset.start.add_seconds(500.0)..) {
                let Some(old) = by_t.get(&t.add_seconds(-l)) else { continue };
                let d: Vec<f64> = now
                    .iter()
                    .filter_map(|m| {
                        let o = old.iter().find(|o| o.sat == m.sat && o.iode == m.iode)?;
                        Some(m.linear_part_m(*t) - o.linear_part_m(*t))
                    })
                    .collect();
                if d.len() < 2 {
                    continue;
                }
                let mean = d.iter().sum::<f64>() / d.len() as f64;
                for v in &d {
                    ss += (v - mean).powi(2) * d.len() as f64 / (d.len() - 1) as f64;
                    ss_raw += v * v;
                    n += 1;
                }
            }
            let r = (ss / n as f64).sqrt();
            line +=
                &format!(" ℓ={l}: rms {:.3} (raw {:.3}) m = {:.5}·ℓ", r, (ss_raw / n as f64).sqrt(), r / l);
        }
        println!("{line}");
    }
}

/// The base as its own integrity monitor (the RTCM/DO-229 practice of checking broadcast
/// corrections against the reference receiver's later measurements): e_mon(k, ℓ) =
/// d̃(k) − (a + b·ℓ) of the message published at k − ℓ (same satellite and IODE), with d̃ the
/// base's raw iono-free correction sample (eq. 7) at k. Its variance is the aged-correction
/// error variance plus the base's own multipath + noise at k (independent of the aged fit
/// for ℓ ≫ the base multipath correlation time); the latter is what the fit residual RMS
/// (`residual_rms_m`, carried in every message) measures. Prints
/// √(Var e_mon(ℓ) − mean residual²).
fn base_monitor_aged_correction_error() {
    use estimator::navigation::corrections::BaseStation;
    use std::collections::BTreeMap;
    let mut all_zenith = Vec::new();
    // MONITOR_SEEDS=N: seeds 1..=N instead of 1–3 (the base monitors for as long as it runs).
    let n_seeds: u64 = std::env::var("MONITOR_SEEDS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    for seed in 1..=n_seeds {
        let sc = dgnss::run::load_scenario(None).expect("scenario").scenario;
        let sc = sc
            .edit_world(|w| {
                w.seed = seed;
                w.time.duration_s = 1800.0;
            })
            .expect("scenario");
        let p = prepare(&sc).expect("prepare");
        let data = &p.dataset;
        let base_pos = sc.base.position.to_ecef();
        let mut base = BaseStation::new(base_pos, data.corrections.clone()).expect("base");
        let kl = data.klobuchar;
        let iono = move |t: GpsTime, rx: &Geodetic, az: f64, el: f64| {
            estimator::models::atmosphere::klobuchar_l1_delay_m(&kl, t, rx, az, el)
        };
        let tropo =
            |_t: GpsTime, rx: &Geodetic, el: f64| estimator::models::atmosphere::tropo_slant_delay_m(rx, el);
        let mut ephs = EphemerisStore::new();
        // (sat, iode, t) → d̃; (sat, iode, t0) → message.
        let mut samples = BTreeMap::new();
        let mut msgs = BTreeMap::new();
        for ep in &data.epochs {
            for n in &ep.nav {
                ephs.insert(n.clone());
            }
            let rep = base.process_epoch(&ep.base, &ephs, &iono, &tropo).expect("base epoch");
            for s in rep.samples.iter().filter(|s| s.selected) {
                samples.insert((s.sat, s.iode, ep.t), (s.d_m, s.el_rad));
            }
            for m in rep.messages {
                msgs.insert((m.sat, m.iode, m.t0), m);
            }
        }
        let mut line = format!("seed {seed}:");
        let mut between = format!("seed {seed} between satellites:");
        let mut windows = format!("seed {seed} between satellites by the message's fit span:");
        let mut elevs = format!("seed {seed} between satellites by elevation, m²:");
        let mut zenith = Vec::new();
        for l in [0.0, 60.0, 120.0, 250.0, 500.0] {
            let (mut ss, mut res2, mut n) = (0.0, 0.0, 0usize);
            // Per epoch: (e_mon, residual²) of every satellite with a message of age ℓ.
            let mut per_epoch: BTreeMap<GpsTime, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
            for (&(sat, iode, t), &(d, el)) in samples.range(..) {
                if t.seconds_since(data.start) < 500.0 + l {
                    continue;
                }
                let Some(m) = msgs.get(&(sat, iode, t.add_seconds(-l))) else { continue };
                let e = d - m.linear_part_m(t);
                ss += e.powi(2);
                res2 += m.residual_rms_m.powi(2);
                n += 1;
                per_epoch.entry(t).or_default().push((e, m.residual_rms_m.powi(2), m.window_s, el));
            }
            let (v, r) = (ss / n as f64, res2 / n as f64);
            line += &format!(
                " ℓ={l}: rms e_mon {:.3}, residual {:.3}, aged error {:.3} m",
                v.sqrt(),
                r.sqrt(),
                (v - r).max(0.0).sqrt()
            );
            // The part a double difference sees: e_mon about the epoch's satellite mean. For
            // independent per-satellite errors E(e − ē)² = σ²(1 − 1/n), hence the n/(n − 1).
            let (mut sb, mut rb, mut nb) = (0.0, 0.0, 0usize);
            for es in per_epoch.values().filter(|es| es.len() >= 2) {
                let k = es.len() as f64;
                let mean = es.iter().map(|x| x.0).sum::<f64>() / k;
                sb += es.iter().map(|x| (x.0 - mean).powi(2)).sum::<f64>() / (k - 1.0) * k;
                rb += es.iter().map(|x| x.1).sum::<f64>();
                nb += es.len();
            }
            let (vb, rb) = (sb / nb as f64, rb / nb as f64);
            between += &format!(
                " ℓ={l}: e_mon {:.3}, aged {:.3} m ({:.4} m²)",
                vb.sqrt(),
                (vb - rb).max(0.0).sqrt(),
                (vb - rb).max(0.0)
            );
            // The same, split by the message's own fit span (the window actually used: a
            // rising satellite's or a new IODE's fit is shorter than L) and by elevation.
            let window = sc.corrections().window_s();
            let mut classes = [(0.0, 0.0, 0usize); 4];
            for es in per_epoch.values().filter(|es| es.len() >= 2) {
                let k = es.len() as f64;
                let mean = es.iter().map(|x| x.0).sum::<f64>() / k;
                for x in es {
                    let c = if x.2 >= 0.9 * window {
                        0
                    } else if x.2 >= 0.5 * window {
                        1
                    } else if x.2 >= 0.25 * window {
                        2
                    } else {
                        3
                    };
                    classes[c].0 += (x.0 - mean).powi(2) / (k - 1.0) * k;
                    classes[c].1 += x.1;
                    classes[c].2 += 1;
                }
            }
            // By elevation: σ² per bin and σ²·sin²(el) (a law ∝ 1/sin² el has it flat).
            let edges = [0.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.1];
            let mut by_el = [(0.0, 0.0, 0usize, 0.0); 6];
            for es in per_epoch.values().filter(|es| es.len() >= 2) {
                let k = es.len() as f64;
                let mean = es.iter().map(|x| x.0).sum::<f64>() / k;
                for x in es {
                    let deg = x.3.to_degrees();
                    let Some(b) = edges.windows(2).position(|w| deg >= w[0] && deg < w[1]) else { continue };
                    let v = (x.0 - mean).powi(2) / (k - 1.0) * k - x.1;
                    by_el[b].0 += v;
                    by_el[b].2 += 1;
                    by_el[b].3 += v * x.3.sin().powi(2);
                }
            }
            let (zs, zn) = by_el.iter().fold((0.0, 0usize), |(a, c), b| (a + b.3, c + b.2));
            zenith.push((l, zs / zn.max(1) as f64));
            elevs += &format!(" ℓ={l}: zenith-equivalent {:.4};", zs / zn.max(1) as f64);
            for (w, (sv, _, n, ss)) in edges.windows(2).zip(by_el) {
                elevs += &format!(
                    " [{:.0},{:.0}) n{n} {:.4} (·sin² {:.4})",
                    w[0],
                    w[1],
                    sv / n.max(1) as f64,
                    ss / n.max(1) as f64
                );
            }
            windows += &format!(" ℓ={l}:");
            for (name, (sv, sr, n)) in ["W≥0.9L", "[0.5,0.9)L", "[0.25,0.5)L", "<0.25L"].iter().zip(classes)
            {
                let (v, r) = (sv / n.max(1) as f64, sr / n.max(1) as f64);
                windows += &format!(" {name} n{n} {:.4} m²", v - r);
            }
        }
        println!("{line}");
        println!("{between}");
        println!("{windows}");
        println!("{elevs}");
        all_zenith.extend(zenith);
    }
    // The law σ_z² = σ₀² + q·ℓ + (k·ℓ)² fitted to the zenith-equivalent statistic of all
    // seeds (σ²(el) = σ_z² / sin² el), least squares in the relative error (weights 1/σ_z⁴).
    let mut n = [[0.0f64; 3]; 3];
    let mut b = [0.0f64; 3];
    for &(l, v) in &all_zenith {
        let x = [1.0, l, l * l];
        let w = 1.0 / (v * v).max(1e-12);
        for i in 0..3 {
            for j in 0..3 {
                n[i][j] += w * x[i] * x[j];
            }
            b[i] += w * x[i] * v;
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&n);
    let coef: Vec<f64> = (0..3)
        .map(|c| {
            let mut m = n;
            for (r, row) in m.iter_mut().enumerate() {
                row[c] = b[r];
            }
            det(&m) / d
        })
        .collect();
    println!(
        "zenith-equivalent law (σ² = σ_z²/sin² el): σ₀ = {:.4} m, q = {:.3e} m²/s, k = {:.3e} m/s",
        coef[0].max(0.0).sqrt(),
        coef[1],
        coef[2].max(0.0).sqrt()
    );
}

/// Rover code-multipath calibration from the rover's own data, as a receiver maker or
/// integrator does it: code-minus-carrier CMC = ρ − λφ = M + η + 2I − λN (carrier multipath
/// and noise negligible), per continuous arc minus its centred 600 s moving average (removes
/// λN and the slowly varying 2I), binned by elevation; the code noise variance of the
/// filters' C/N0 model is subtracted. Prints σ_M per bin and the least-squares fit of the
/// exponential elevation law σ_M(el) = f + h·e^{−el/e₀} (Hofmann-Wellenhof et al., *GNSS*,
/// §5.3.2; Rost & Wanninger 2009). Two seeds of the default drive.
fn rover_multipath_from_code_minus_carrier() {
    use std::collections::BTreeMap;
    const W: usize = 600;
    let noise = FilterSettings::default().noise();
    let mut bins = vec![(0.0f64, 0usize); 18];
    // Autocovariance of the detrended CMC at lags 0..=LAGS epochs (the noise is white, so
    // lags ≥ 1 see multipath only) and the noise variance, for the correlation time τ_M.
    const LAGS: usize = 60;
    let mut acov = [(0.0f64, 0usize); LAGS + 1];
    let mut noise_var = 0.0;
    for seed in [1u64, 2] {
        let sc = dgnss::run::load_scenario(None).expect("scenario").scenario;
        let sc = sc.edit_world(|w| w.seed = seed).expect("scenario");
        let p = prepare(&sc).expect("prepare");
        // Per satellite: consecutive (epoch index, cmc, el, σ_noise²).
        let mut arcs: BTreeMap<_, Vec<(usize, f64, f64, f64)>> = BTreeMap::new();
        for (k, ep) in p.dataset.epochs.iter().enumerate() {
            for o in &ep.rover.obs {
                let (Some(phi), Some(l)) = (
                    o.carrier_cycles,
                    ep.ledger.iter().find(|l| l.receiver == ReceiverRole::Rover && l.sat == o.sat),
                ) else {
                    continue;
                };
                let cmc = o.pseudorange_m - phi * estimator::types::frames::GPS_L1_WAVELENGTH_M;
                let s = noise.sigmas(l.el_rad, o.cn0_dbhz).0;
                arcs.entry(o.sat).or_default().push((k, cmc, l.el_rad, s * s));
            }
        }
        for v in arcs.values() {
            // Split into gap-free arcs.
            let mut start = 0;
            for i in 1..=v.len() {
                if i == v.len() || v[i].0 != v[i - 1].0 + 1 {
                    let arc = &v[start..i];
                    if arc.len() > W {
                        let mut res = Vec::with_capacity(arc.len());
                        let mut sum: f64 = arc[..W].iter().map(|x| x.1).sum();
                        for c in W / 2..arc.len() - W / 2 {
                            if c > W / 2 {
                                sum += arc[c + W / 2 - 1].1 - arc[c - W / 2 - 1].1;
                            }
                            let r = arc[c].1 - sum / W as f64;
                            let b = ((arc[c].2.to_degrees() / 5.0) as usize).min(17);
                            bins[b].0 += r * r - arc[c].3;
                            bins[b].1 += 1;
                            res.push(r);
                            noise_var += arc[c].3;
                        }
                        for (j, a) in acov.iter_mut().enumerate() {
                            for w in 0..res.len().saturating_sub(j) {
                                a.0 += res[w] * res[w + j];
                                a.1 += 1;
                            }
                        }
                    }
                    start = i;
                }
            }
        }
    }
    let pts: Vec<(f64, f64, usize)> = bins
        .iter()
        .enumerate()
        .filter(|(_, b)| b.1 > 200)
        .map(|(i, b)| (5.0 * i as f64 + 2.5, (b.0 / b.1 as f64).max(0.0).sqrt(), b.1))
        .collect();
    for (el, s, n) in &pts {
        println!("  el {el:4.1}°: σ_M {s:.3} m ({n} samples)");
    }
    // Grid search of (f, h, e0) minimizing the relative squared error of σ.
    let mut best = (f64::INFINITY, 0.0, 0.0, 0.0);
    for fi in 0..=60 {
        for hi in 0..=100 {
            for ei in 10..=60 {
                let (f, h, e0) = (0.01 * fi as f64, 0.05 * hi as f64, 0.5 * ei as f64);
                let c: f64 =
                    pts.iter().map(|(el, s, _)| ((f + h * (-el / e0).exp()) / s - 1.0).powi(2)).sum();
                if c < best.0 {
                    best = (c, f, h, e0);
                }
            }
        }
    }
    println!(
        "fit σ_M(el) = {:.2} + {:.2}·exp(−el/{:.1}°), rms relative error {:.3}",
        best.1,
        best.2,
        best.3,
        (best.0 / pts.len() as f64).sqrt()
    );
    // The filters' law σ_M² = σ_M0² (1 + a/sin² el) at the default a = 1: σ_M0² by least
    // squares on the binned variances (weighted by their sample counts).
    let a = FilterSettings::default().multipath().elevation_a;
    let (mut num, mut den) = (0.0, 0.0);
    for (el, s, n) in &pts {
        let g = 1.0 + a / el.to_radians().sin().powi(2);
        num += *n as f64 * g * s * s;
        den += *n as f64 * g * g;
    }
    println!("filters' law, a = {a}: σ_M0 = {:.3} m", (num / den).sqrt());
    // The same law with both parameters, on the variances divided by the fraction of a
    // Gauss–Markov variance that the centred W-second moving average keeps (at the τ whose
    // detrended autocorrelation fits the measured one best, lags 1–30 s; `base-fresh` does
    // the same for the base).
    let c0m = acov[0].0 / acov[0].1 as f64 - noise_var / acov[0].1 as f64;
    let rho_m: Vec<f64> = acov.iter().map(|(s, n)| s / *n as f64 / c0m).collect();
    let mut best_tau = (f64::INFINITY, 0.0);
    for ti in 5..=120 {
        let tau = ti as f64;
        let m0 = detrended_gm_acov(W, tau, 0);
        let c: f64 = [1usize, 5, 10, 15, 20, 30]
            .iter()
            .map(|&j| (detrended_gm_acov(W, tau, j) / m0 - rho_m[j]).powi(2))
            .sum();
        if c < best_tau.0 {
            best_tau = (c, tau);
        }
    }
    let kept = detrended_gm_acov(W, best_tau.1, 0);
    // σ² = s0 + s1/sin² el by count-weighted least squares, on the variances as measured and
    // corrected.
    for (what, k) in [("as measured", 1.0), ("corrected", kept)] {
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (el, s, n) in &pts {
            let (w, x, y) = (*n as f64, 1.0 / el.to_radians().sin().powi(2), s * s / k);
            a11 += w;
            a12 += w * x;
            a22 += w * x * x;
            b1 += w * y;
            b2 += w * x * y;
        }
        let det = a11 * a22 - a12 * a12;
        let (s0, s1) = ((b1 * a22 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det);
        println!(
            "two-parameter law {what} (detrending: τ_M {:.0} s keeps {kept:.3} of the variance): σ² = {s0:.4} + {s1:.4}/sin² el, σ_M0 = {:.3} m, a = {:.2}",
            best_tau.1,
            s0.max(0.0).sqrt(),
            s1 / s0
        );
    }
    // The exponential law on the corrected bins (the grid of the fit above).
    let mut best_c = (f64::INFINITY, 0.0, 0.0, 0.0);
    for fi in 0..=60 {
        for hi in 0..=100 {
            for ei in 10..=60 {
                let (f, h, e0) = (0.01 * fi as f64, 0.05 * hi as f64, 0.5 * ei as f64);
                let c: f64 = pts
                    .iter()
                    .map(|(el, s, _)| ((f + h * (-el / e0).exp()) / (s / kept.sqrt()) - 1.0).powi(2))
                    .sum();
                if c < best_c.0 {
                    best_c = (c, f, h, e0);
                }
            }
        }
    }
    println!(
        "corrected exponential law σ_M(el) = {:.2} + {:.2}·exp(−el/{:.1}°), rms relative error {:.3}",
        best_c.1,
        best_c.2,
        best_c.3,
        (best_c.0 / pts.len() as f64).sqrt()
    );
    // Multipath autocorrelation ρ(j) = C(j)/(C(0) − noise variance), and its 1/e time.
    let c0 = acov[0].0 / acov[0].1 as f64 - noise_var / acov[0].1 as f64;
    let rho: Vec<f64> = acov.iter().map(|(s, n)| s / *n as f64 / c0).collect();
    let tau = rho.iter().skip(1).position(|r| *r < (-1.0f64).exp()).map(|j| j + 1);
    let show: Vec<String> =
        [1, 5, 10, 15, 20, 30, 45, 60].iter().map(|&j| format!("{j} s {:.3}", rho[j])).collect();
    println!("multipath autocorrelation (1 s epochs): {}; 1/e at {:?} s", show.join(", "), tau);
}

/// A unit-variance Gauss–Markov process of correlation time `tau` (1 s samples) minus its
/// centred `w`-sample moving average, r_c = x_c − (1/w)Σ_{i∈[c−w/2, c+w/2)} x_i (the
/// code-minus-carrier detrending of `multipath` and `base-fresh`): Cov(r_c, r_{c+j}), from
/// Cov(a·x, b·x) = (Q(a + b) − Q(a − b))/4 with Q the process's quadratic form.
fn detrended_gm_acov(w: usize, tau: f64, j: usize) -> f64 {
    let gm_q = |u: &[f64], phi: f64| {
        let mut acc = 0.0;
        let mut lower = 0.0;
        for &x in u {
            acc = phi * acc + x;
            lower += x * acc;
        }
        2.0 * lower - u.iter().map(|x| x * x).sum::<f64>()
    };
    let phi = (-1.0 / tau).exp();
    let len = w + j + 1;
    let (mut a, mut b) = (vec![0.0; len], vec![0.0; len]);
    for i in 0..w {
        a[i] -= 1.0 / w as f64;
        b[i + j] -= 1.0 / w as f64;
    }
    a[w / 2] += 1.0;
    b[w / 2 + j] += 1.0;
    let s: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
    let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    (gm_q(&s, phi) - gm_q(&d, phi)) / 4.0
}

/// The fresh correction's error from the base's own multipath, from the base's own data
/// (`CorrectionErrorModel::fresh`, GBAS's σ_pr_gnd idea): the base's code-minus-carrier per
/// continuous arc minus its centred `W`-second moving average (removes λN and the slow 2I),
/// its multipath variance per 5° bin from the lag-1 products (the code noise is white, so it
/// drops out), the correlation time τ from the pooled autocorrelation at lags 1–`LAGS` against
/// the same detrending applied to a Gauss–Markov process (grid search), the bins' variances
/// divided by the detrending's retained fraction at τ, the law σ_M(el) = f + h·e^{−el/e₀}
/// fitted to them, and the line's end-value factor after the base's Hatch filter
/// (`gm_smoothed_line_variance_factors`) that turns it into the fresh correction's σ_f and
/// the time over which that error keeps its value (`gm_smoothed_line_end_correlation`).
/// BASE_FRESH_SEEDS (default 1,2,3,4; none a test seed), the default drive's 1800 s each.
fn base_fresh_correction_error() {
    use estimator::navigation::corrections::{
        gm_smoothed_line_end_correlation, gm_smoothed_line_variance_factors,
    };
    use std::collections::BTreeMap;
    const W: usize = 600;
    const LAGS: usize = 300;
    let seeds: Vec<u64> = std::env::var("BASE_FRESH_SEEDS")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1, 2, 3, 4]);
    let mut bins = vec![(0.0f64, 0usize); 18];
    let mut acov = vec![(0.0f64, 0usize); LAGS + 1];
    let mut window_s = 500.0;
    let mut hatch_s = 0.0;
    for &seed in &seeds {
        let sc = dgnss::run::load_scenario(None).expect("scenario").scenario;
        let sc = sc.edit_world(|w| w.seed = seed).expect("scenario");
        window_s = sc.corrections().window_s();
        hatch_s = sc.corrections().smoothing_tau_s();
        let p = prepare(&sc).expect("prepare");
        // Per satellite: (epoch index, cmc, el). The elevation is the base's own (its surveyed
        // position and the ephemeris give it to far better than a 5° bin).
        let mut arcs: BTreeMap<_, Vec<(usize, f64, f64)>> = BTreeMap::new();
        for (k, ep) in p.dataset.epochs.iter().enumerate() {
            for o in &ep.base.obs {
                let (Some(phi), Some(l)) = (
                    o.carrier_cycles,
                    ep.ledger.iter().find(|l| l.receiver == ReceiverRole::Base && l.sat == o.sat),
                ) else {
                    continue;
                };
                let cmc = o.pseudorange_m - phi * estimator::types::frames::GPS_L1_WAVELENGTH_M;
                arcs.entry(o.sat).or_default().push((k, cmc, l.el_rad));
            }
        }
        for v in arcs.values() {
            let mut start = 0;
            for i in 1..=v.len() {
                if i == v.len() || v[i].0 != v[i - 1].0 + 1 {
                    let arc = &v[start..i];
                    if arc.len() > W + 1 {
                        let mut res = Vec::with_capacity(arc.len());
                        let mut sum: f64 = arc[..W].iter().map(|x| x.1).sum();
                        for c in W / 2..arc.len() - W / 2 {
                            if c > W / 2 {
                                sum += arc[c + W / 2 - 1].1 - arc[c - W / 2 - 1].1;
                            }
                            res.push((arc[c].1 - sum / W as f64, arc[c].2));
                        }
                        for w in 0..res.len() - 1 {
                            let b = ((res[w].1.to_degrees() / 5.0) as usize).min(17);
                            bins[b].0 += res[w].0 * res[w + 1].0;
                            bins[b].1 += 1;
                        }
                        for (j, a) in acov.iter_mut().enumerate() {
                            for w in 0..res.len().saturating_sub(j) {
                                a.0 += res[w].0 * res[w + j].0;
                                a.1 += 1;
                            }
                        }
                    }
                    start = i;
                }
            }
        }
    }
    let detrended_acov = |tau: f64, j: usize| detrended_gm_acov(W, tau, j);
    let c1 = acov[1].0 / acov[1].1 as f64;
    let rho: Vec<f64> = acov.iter().map(|(s, n)| s / *n as f64 / c1).collect();
    let lags = [1usize, 10, 30, 60, 120, 180, 240, 300];
    let mut best = (f64::INFINITY, 0.0);
    for ti in 10..=600 {
        let tau = ti as f64;
        let m1 = detrended_acov(tau, 1);
        let c: f64 = lags.iter().map(|&j| (detrended_acov(tau, j) / m1 - rho[j]).powi(2)).sum();
        if c < best.0 {
            best = (c, tau);
        }
    }
    let tau = best.1;
    let show: Vec<String> = lags
        .iter()
        .map(|&j| format!("{j} s {:.3} (GM {:.3})", rho[j], detrended_acov(tau, j) / detrended_acov(tau, 1)))
        .collect();
    println!("base CMC autocorrelation (relative to lag 1), seeds {seeds:?}: {}", show.join(", "));
    let retained = detrended_acov(tau, 1) / (-1.0 / tau).exp();
    println!("τ_M(base) = {tau:.0} s; a {W} s moving average keeps {retained:.3} of its variance at lag 1");
    let pts: Vec<(f64, f64, usize)> = bins
        .iter()
        .enumerate()
        .filter(|(_, b)| b.1 > 200)
        .map(|(i, b)| {
            (5.0 * i as f64 + 2.5, (b.0 / b.1 as f64 / detrended_acov(tau, 1)).max(0.0).sqrt(), b.1)
        })
        .collect();
    for (el, s, n) in &pts {
        println!("  el {el:4.1}°: σ_M(base) {s:.3} m ({n} samples)");
    }
    let mut fit = (f64::INFINITY, 0.0, 0.0, 0.0);
    for fi in 0..=60 {
        for hi in 0..=100 {
            for ei in 10..=60 {
                let (f, h, e0) = (0.005 * fi as f64, 0.02 * hi as f64, 0.5 * ei as f64);
                let c: f64 =
                    pts.iter().map(|(el, s, _)| ((f + h * (-el / e0).exp()) / s - 1.0).powi(2)).sum();
                if c < fit.0 {
                    fit = (c, f, h, e0);
                }
            }
        }
    }
    println!(
        "fit σ_M(base)(el) = {:.3} + {:.2}·exp(−el/{:.1}°), rms relative error {:.3}",
        fit.1,
        fit.2,
        fit.3,
        (fit.0 / pts.len() as f64).sqrt()
    );
    let (g, _) = gm_smoothed_line_variance_factors(window_s, 1.0, tau, hatch_s, 0.0);
    let corr: Vec<String> = [30.0, 60.0, 120.0, 250.0, 500.0]
        .iter()
        .map(|&d| format!("{d} s {:.3}", gm_smoothed_line_end_correlation(window_s, 1.0, tau, hatch_s, d)))
        .collect();
    let tau_f = (1..=200)
        .map(|k| 5.0 * k as f64)
        .find(|&d| gm_smoothed_line_end_correlation(window_s, 1.0, tau, hatch_s, d) < (-1.0f64).exp());
    println!("end-value correlation 1/e after {tau_f:?} s");
    println!(
        "line end-value factor (L = {window_s} s, Hatch {hatch_s} s, τ {tau:.0} s) {g:.3}: fresh law σ_f(el) = {:.4} + {:.4}·exp(−el/{:.1}°) m; end-value correlation at {}",
        fit.1 * g.sqrt(),
        fit.2 * g.sqrt(),
        fit.3,
        corr.join(", ")
    );
}

fn main() {
    let all: [(&str, fn()); 6] = [
        ("budget", dd_error_budget_actual_vs_assumed),
        ("ec", base_ec_rms_vs_latency),
        ("ec-between", base_ec_between_satellites_rms_vs_latency),
        ("monitor", base_monitor_aged_correction_error),
        ("multipath", rover_multipath_from_code_minus_carrier),
        ("base-fresh", base_fresh_correction_error),
    ];
    let wanted: Vec<String> = std::env::args().skip(1).collect();
    for (name, run) in all {
        if wanted.is_empty() || wanted.iter().any(|w| w == name) {
            println!("== {name}");
            run();
        }
    }
}
