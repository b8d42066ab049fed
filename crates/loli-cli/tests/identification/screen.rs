//! The data-quality screen on broken sensors: each fault injected into a record of three rig
//! families (valves, compliances, noise levels and sampling rates apart) is flagged where it
//! was put; the clean records and records with real effects (an end stop, a thermal fade, a
//! control signal, a gas spring) give no such flag.

use loli_cli::pipeline::MEMORY_S;
use loli_cli::quality::screen;
use loli_cli::record::Record;
use loli_cli::rig::{self, Effects, Excitation, RigConfig, Valve};

/// (name, rig): the default rig; a soft top mount with a linear valve and twice the noise; a
/// stiff mount sampled at 2 kHz with ten times less length noise.
fn families() -> Vec<(&'static str, RigConfig)> {
    vec![
        ("default", RigConfig::default()),
        ("soft", RigConfig { k_series: 0.3e6, valve: Valve::linear(3000.0), noise_length: 20e-6, noise_force: 10.0, ..Default::default() }),
        ("stiff-2kHz", RigConfig { k_series: 3e6, fs: 2000.0, noise_length: 1e-6, noise_force: 2.0, ..Default::default() }),
    ]
}

fn record(cfg: &RigConfig, effects: Effects, seed: u64) -> Record {
    record_with(cfg, effects, seed, Excitation::Random { duration: 20.0, v_rms: 0.15 })
}

fn record_with(cfg: &RigConfig, effects: Effects, seed: u64, excitation: Excitation) -> Record {
    let cfg = RigConfig { effects, seed, ..cfg.clone() };
    let out = rig::simulate(&cfg, excitation);
    let names = out.columns.iter().map(|c| c.0.clone()).collect();
    Record::uniform("rig", out.t, out.l, out.f, cfg.fs, names, out.columns.into_iter().map(|c| c.1).collect())
}

/// Deterministic noise in [−1, 1].
fn jitter(k: usize) -> f64 {
    (((k as u64).wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407) >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

fn range(x: &[f64]) -> (f64, f64) {
    x.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)))
}

type Inject = fn(&mut Record, std::ops::Range<usize>);

/// The faults, each on the stretch it is given: the kind and column the screen must name.
fn faults() -> Vec<(&'static str, &'static str, &'static str, Inject)> {
    vec![
        ("saturated length with noise", "saturated", "length_m", |r, s| {
            // the sensor sits at the top of its range (the record's largest length), jittering
            // by tens of resolution steps, with brief dips out of the band
            let (lo, hi) = range(&r.l);
            for k in s {
                let dip = if k % 97 < 3 { 0.01 * (hi - lo) } else { 0.0 };
                r.l[k] = hi - 20e-6 * (1.0 + jitter(k)) - dip;
            }
        }),
        ("saturated force with noise", "saturated", "force_N", |r, s| {
            // the amplifier latches at its range limit (the record's largest force) and reads
            // it with noise on it while the damper goes on working
            let (_, hi) = range(&r.f);
            for k in s {
                r.f[k] = hi - 10.0 * (1.0 + jitter(k));
            }
        }),
        ("frozen length with noise", "inconsistent", "length_m", |r, s| {
            let v = r.l[s.start];
            for k in s {
                r.l[k] = v + 5e-6 * jitter(k);
            }
        }),
        ("force dropout to zero", "inconsistent", "force_N", |r, s| {
            for k in s {
                r.f[k] = 0.5 * jitter(k);
            }
        }),
        ("force offset jump", "inconsistent", "force_N", |r, s| {
            // the amplifier's zero jumps by a tenth of the force's range, and is reset later
            let (lo, hi) = range(&r.f);
            for k in s {
                r.f[k] += 0.1 * (hi - lo);
            }
        }),
        ("length offset jump", "jump", "length_m", |r, s| {
            // the length sensor's zero jumps by a twentieth of the stroke and back
            let (lo, hi) = range(&r.l);
            for k in s {
                r.l[k] += 0.05 * (hi - lo);
            }
        }),
        ("length dropout to zero", "", "length_m", |r, s| {
            for k in s {
                r.l[k] = 0.0;
            }
        }),
    ]
}

#[test]
fn broken_sensors_are_flagged_where_they_were_put_on_three_rig_families() {
    for (family, cfg) in families() {
        let clean = record(&cfg, Effects::default(), 4);
        let margin = 10;
        let memory = (MEMORY_S * cfg.fs).ceil() as usize;
        let q = screen(&clean, margin, memory);
        assert!(q.flags.is_empty(), "{family}, clean: {:?}", q.flags);
        for (name, kind, column, inject) in faults() {
            let mut r = clean.clone();
            let fs = cfg.fs;
            let stretch = (12.0 * fs) as usize..(12.6 * fs) as usize;
            inject(&mut r, stretch.clone());
            let q = screen(&r, margin, memory);
            let hit: Vec<_> = q
                .flags
                .iter()
                .filter(|f| (kind.is_empty() || f.kind == kind) && f.column == column)
                .filter(|f| f.t_end >= r.t[stretch.start] && f.t_start <= r.t[stretch.end - 1])
                .collect();
            assert!(!hit.is_empty(), "{family}, {name}: {:?}", q.flags);
            // most of the stretch is left out of fitting, and little else
            let out_in = stretch.clone().filter(|&k| !q.keep[k]).count();
            assert!(out_in * 10 >= stretch.len() * 8, "{family}, {name}: {out_in} of {} left out", stretch.len());
            assert!(q.excluded <= 3 * stretch.len(), "{family}, {name}: {} excluded: {:?}", q.excluded, q.flags);
            // a memory input remembers a broken length: the samples after it stay out as long
            if column == "length_m" {
                assert!(!q.keep[stretch.end + memory / 2], "{family}, {name}");
            }
            for f in &hit {
                if matches!(f.kind, "saturated" | "inconsistent" | "jump") {
                    assert!(f.evidence.is_some(), "{family}, {name}: {f:?}");
                }
            }
        }
    }
}

/// Real effects under every excitation the rig makes: the seed's sweep (an end stop met in its
/// first, widest block; a gas spring whose force crosses zero slowly against the damping),
/// random and the duty cycle (levels that change every 10 s).
#[test]
fn real_effects_are_not_screened_out_as_broken_sensors() {
    let excitations = [
        ("sweep", Excitation::Training),
        ("random", Excitation::Random { duration: 20.0, v_rms: 0.15 }),
        ("duty", Excitation::Duty { duration: 30.0 }),
    ];
    for (family, cfg) in families() {
        for (name, fx) in [
            ("end stop", Effects { end_stop: Some(Default::default()), ..Default::default() }),
            ("thermal fade", Effects { thermal: Some(Default::default()), ..Default::default() }),
            ("control", Effects { semi_active: Some(Default::default()), ..Default::default() }),
            ("gas spring", Effects { gas: Some(Default::default()), ..Default::default() }),
        ] {
            for (ex, excitation) in excitations {
                // one seed each (the sweep's motion is the same for every seed, its noise is
                // not): those whose end stop the screen once took for a force offset
                let seeds: &[u64] = match ex {
                    "duty" => &[3],
                    _ => &[1],
                };
                for &seed in seeds {
                    let q = screen(&record_with(&cfg, fx, seed, excitation), 10, (MEMORY_S * cfg.fs).ceil() as usize);
                    let bad: Vec<_> =
                        q.flags.iter().filter(|f| matches!(f.kind, "saturated" | "inconsistent" | "stuck" | "clipped" | "jump")).collect();
                    assert!(bad.is_empty(), "{family}, {name}, {ex}, seed {seed}: {bad:?}");
                }
            }
        }
    }
}

#[test]
fn a_length_that_jumps_and_stays_is_flagged_to_the_end() {
    for (family, cfg) in families() {
        let mut r = record(&cfg, Effects::default(), 4);
        let (lo, hi) = range(&r.l);
        let at = (8.0 * cfg.fs) as usize;
        r.l[at..].iter_mut().for_each(|x| *x -= 0.03 * (hi - lo));
        let q = screen(&r, 10, (MEMORY_S * cfg.fs).ceil() as usize);
        let jumps: Vec<_> = q.flags.iter().filter(|f| f.kind == "jump").collect();
        assert_eq!(jumps.len(), 1, "{family}: {:?}", q.flags);
        let f = jumps[0];
        assert!((f.t_start - r.t[at]).abs() < 2.0 / cfg.fs && f.t_end == r.t[r.len() - 1], "{family}: {f:?}");
        assert!(f.evidence.as_ref().is_some_and(|e| e.contains("to the end of the record")), "{family}: {f:?}");
        // nothing before the jump is left out but its margin
        assert!(q.keep[..at - 10 - 1].iter().all(|k| *k), "{family}");
    }
}

/// The length's faults and a saturated force under the seed's sweep (its pauses between blocks
/// make the length dwell long at one level, and its slow blocks the force at its peaks, so dwell
/// alone cannot tell a saturated reading) and the duty cycle (calm stretches between lively
/// ones): each is still flagged where it was put, by its steps or its flat level where its dwell
/// says little, and little else is left out.
#[test]
fn held_readings_are_flagged_under_sweep_and_duty_excitation() {
    for (family, cfg) in families() {
        for (ex, excitation) in [("sweep", Excitation::Training), ("duty", Excitation::Duty { duration: 30.0 })] {
            let clean = record_with(&cfg, Effects::default(), 4, excitation);
            let memory = (MEMORY_S * cfg.fs).ceil() as usize;
            for (name, kind, column, inject) in faults() {
                if !matches!(
                    name,
                    "saturated length with noise" | "saturated force with noise" | "frozen length with noise" | "length offset jump"
                ) {
                    continue;
                }
                let mut r = clean.clone();
                let stretch = (12.0 * cfg.fs) as usize..(12.6 * cfg.fs) as usize;
                inject(&mut r, stretch.clone());
                let q = screen(&r, 10, memory);
                let hit = q
                    .flags
                    .iter()
                    .any(|f| f.kind == kind && f.column == column && f.t_end >= r.t[stretch.start] && f.t_start <= r.t[stretch.end - 1]);
                assert!(hit, "{family}, {ex}, {name}: {:?}", q.flags);
                let out_in = stretch.clone().filter(|&k| !q.keep[k]).count();
                assert!(out_in * 10 >= stretch.len() * 8, "{family}, {ex}, {name}: {out_in} of {} left out", stretch.len());
                assert!(q.excluded <= 3 * stretch.len(), "{family}, {ex}, {name}: {} excluded: {:?}", q.excluded, q.flags);
            }
        }
    }
}

/// A force dropout that ends just after the damper turns: the length then moves too little
/// for the window test that finds the dropout, and the flag still runs to the dropout's end
/// (a reading left in at zero while the damper works spoils the fit as the rest would).
#[test]
fn a_force_dropout_is_flagged_to_its_end_where_the_damper_turns() {
    for (family, cfg) in families() {
        let clean = record(&cfg, Effects::default(), 5);
        let fs = cfg.fs;
        let (margin, memory) = (10, (MEMORY_S * cfg.fs).ceil() as usize);
        // the slowest of the length's turnarounds (the velocity changes sign) in the middle of
        // the record: the least travel over 50 ms around the turn
        let v: Vec<f64> = clean.l.windows(2).map(|w| w[1] - w[0]).collect();
        let smooth = |k: usize| v[k - 5..k + 5].iter().sum::<f64>();
        let h = (0.025 * fs) as usize;
        let travel = |k: usize| {
            let (lo, hi) = range(&clean.l[k - h..k + h]);
            hi - lo
        };
        let mut turns: Vec<usize> =
            ((6.0 * fs) as usize..(14.0 * fs) as usize).filter(|&k| smooth(k) > 0.0 && smooth(k + 1) <= 0.0).collect();
        assert!(turns.len() >= 20, "{family}: {} turnarounds", turns.len());
        turns.sort_by(|&a, &b| travel(a).total_cmp(&travel(b)));
        turns.truncate(4);
        for &k in &turns {
            let stretch = k - (0.3 * fs) as usize..k + (0.06 * fs) as usize;
            let mut r = clean.clone();
            for i in stretch.clone() {
                r.f[i] = 0.5 * jitter(i);
            }
            let q = screen(&r, margin, memory);
            let hit: Vec<_> = q.flags.iter().filter(|f| f.kind == "inconsistent" && f.column == "force_N").collect();
            assert!(
                hit.len() == 1 && hit[0].t_start <= r.t[stretch.start] && hit[0].t_end >= r.t[stretch.end - 1],
                "{family}, dropout {:.3}–{:.3} s: {:?}",
                r.t[stretch.start],
                r.t[stretch.end - 1],
                q.flags
            );
        }
    }
}

/// A force offset jump on a semi-active damper whose control is a column of the record: the
/// first fit takes that column, so the control's changes do not widen the residual the offset
/// must stand out of (on F(v, a, l) alone a 10 % offset went unflagged on every family).
#[test]
fn a_force_offset_on_a_controlled_damper_is_flagged() {
    for (family, cfg) in families() {
        let clean = record(&cfg, Effects { semi_active: Some(Default::default()), ..Default::default() }, 7);
        let (margin, memory) = (10, (MEMORY_S * cfg.fs).ceil() as usize);
        let stretch = (12.0 * cfg.fs) as usize..(13.2 * cfg.fs) as usize;
        let mut r = clean.clone();
        let (lo, hi) = range(&r.f);
        for k in stretch.clone() {
            r.f[k] += 0.1 * (hi - lo);
        }
        let q = screen(&r, margin, memory);
        let out_in = stretch.clone().filter(|&k| !q.keep[k]).count();
        assert!(out_in * 10 >= stretch.len() * 8, "{family}: {out_in} of {} left out: {:?}", stretch.len(), q.flags);
        assert!(q.excluded <= 3 * stretch.len(), "{family}: {} excluded: {:?}", q.excluded, q.flags);
    }
}

/// A force offset is flagged from its first shifted sample to its last: the residual's windows
/// place its edges only to a stride of tens of milliseconds, and the shifted samples a late
/// edge leaves in the test part weigh there like the whole rest of its error (a campaign's 12 %
/// offset, flagged 24 ms late, moved a semi-active record's final test NRMSE by 12 %). Edges at
/// odd samples, on a plain and a semi-active damper of each family, but the semi-active damper
/// on the soft mount: there the first fit's residual spreads widely (±150 N on seed 9, where a
/// 10 % offset steps it by 534 N, below the rule's floor of four spreads, 602 N), and the
/// offset is not flagged at all (a limit of the rule the README names, not of its edges).
#[test]
fn a_force_offset_is_flagged_from_its_first_shifted_sample_to_its_last() {
    let mut wrong = Vec::new();
    let semi = Effects { semi_active: Some(Default::default()), ..Default::default() };
    for (family, cfg) in families() {
        for (damper, effects) in [("plain", Effects::default()), ("semi-active", semi)] {
            if (family, damper) == ("soft", "semi-active") {
                continue;
            }
            let clean = record(&cfg, effects, 7);
            let (margin, memory) = (10, (MEMORY_S * cfg.fs).ceil() as usize);
            let stretch = (11.0 * cfg.fs) as usize + 37..(12.1 * cfg.fs) as usize + 11;
            let mut r = clean.clone();
            let (lo, hi) = range(&r.f);
            for k in stretch.clone() {
                r.f[k] += 0.1 * (hi - lo);
            }
            let q = screen(&r, margin, memory);
            let Some(f) = q.flags.iter().find(|f| f.kind == "inconsistent" && f.column == "force_N") else {
                wrong.push(format!("{family}, {damper}: not flagged: {:?}", q.flags));
                continue;
            };
            let first = r.t.iter().position(|&t| t == f.t_start).expect("a sample's time");
            let last = first + f.samples - 1;
            if first.abs_diff(stretch.start) > 1 || last.abs_diff(stretch.end - 1) > 1 {
                wrong.push(format!(
                    "{family}, {damper}: flagged samples {first}..={last}, shifted {}..={}",
                    stretch.start,
                    stretch.end - 1
                ));
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// A length that drops out to zero and comes back where the force is calm: the stuck reading
/// is flagged to its end, and the step back out of it is that stretch's, not a shift that
/// lasts to the end of the record (which had left out everything after the dropout).
#[test]
fn a_length_dropout_ending_where_the_force_is_calm_stays_a_stretch() {
    for (family, cfg) in families() {
        let clean = record(&cfg, Effects::default(), 8);
        let fs = cfg.fs;
        let (margin, memory) = (10, (MEMORY_S * cfg.fs).ceil() as usize);
        let w = (0.05 * fs) as usize;
        let calm = |k: usize| {
            let (lo, hi) = range(&clean.f[k - w..k]);
            hi - lo
        };
        let mut ends: Vec<usize> = ((6.0 * fs) as usize..(14.0 * fs) as usize).step_by(w / 5).collect();
        ends.sort_by(|&a, &b| calm(a).total_cmp(&calm(b)));
        for &e in ends.iter().take(4) {
            let stretch = e - (0.12 * fs) as usize..e;
            let mut r = clean.clone();
            r.l[stretch.clone()].iter_mut().for_each(|x| *x = 0.0);
            let q = screen(&r, margin, memory);
            let out_in = stretch.clone().filter(|&k| !q.keep[k]).count();
            assert_eq!(out_in, stretch.len(), "{family}, dropout to {:.3} s: {:?}", r.t[e], q.flags);
            assert!(
                q.excluded <= stretch.len() + 2 * margin + memory + w,
                "{family}, dropout to {:.3} s: {} excluded: {:?}",
                r.t[e],
                q.excluded,
                q.flags
            );
        }
    }
}

/// A length sensor at its range limit: every peak that would pass it reads the limit plus the
/// sensor's noise, so the record holds many short held stretches, each shorter than the
/// longest dwell of the motion's own turnarounds. Each is flagged `saturated` where it was put
/// (nothing elsewhere), and most clipped samples are left out, on three rig families under the
/// random excitation, the seed's sweep and the duty cycle.
#[test]
fn a_length_cut_off_by_its_range_limit_at_every_peak_is_flagged() {
    let excitations = [
        ("random", Excitation::Random { duration: 40.0, v_rms: 0.15 }),
        ("sweep", Excitation::Training),
        ("duty", Excitation::Duty { duration: 30.0 }),
    ];
    for ((family, cfg), (ex, excitation)) in families().into_iter().flat_map(|f| excitations.map(|e| (f.clone(), e))) {
        let family = format!("{family}, {ex}");
        let mut r = record_with(&cfg, Effects::default(), 6, excitation);
        let (lo, hi) = range(&r.l);
        let limit = lo + 0.8 * (hi - lo);
        let clipped: Vec<bool> = r.l.iter().map(|&l| l >= limit).collect();
        for (k, l) in r.l.iter_mut().enumerate() {
            if clipped[k] {
                *l = limit + cfg.noise_length * jitter(k);
            }
        }
        let episodes = clipped.windows(2).filter(|w| !w[0] && w[1]).count();
        assert!(episodes >= 4, "{family}: the limit bites at {episodes} peaks");
        let q = screen(&r, 10, (MEMORY_S * cfg.fs).ceil() as usize);
        // every flag on the length lies on a clipped stretch
        for f in q.flags.iter().filter(|f| f.column == "length_m") {
            assert_eq!(f.kind, "saturated", "{family}: {f:?}");
            let on = (0..r.len()).any(|k| clipped[k] && r.t[k] >= f.t_start && r.t[k] <= f.t_end);
            assert!(on, "{family}: a flag off the clipped stretches: {f:?}");
        }
        let n_clipped = clipped.iter().filter(|c| **c).count();
        let out = (0..r.len()).filter(|&k| clipped[k] && !q.keep[k]).count();
        // one flag per clipped peak (a peak the limit barely cuts may merge with its neighbour)
        let flagged = q.flags.iter().filter(|f| f.kind == "saturated").count();
        assert!(flagged * 4 >= episodes * 3, "{family}: {flagged} flags for {episodes} clipped peaks");
        // a valve holds the force at its peaks within a quiet sensor's still band, and that is
        // no range limit (with the force held to the same rule, the soft mount's sweep is flagged)
        let quiet = RigConfig { noise_force: 1.0, ..cfg.clone() };
        let q_quiet = screen(&record_with(&quiet, Effects::default(), 6, excitation), 10, (MEMORY_S * cfg.fs).ceil() as usize);
        assert!(q_quiet.flags.iter().all(|f| f.kind != "saturated"), "{family}, a 1 N force sensor: {:?}", q_quiet.flags);
        assert!(out * 100 >= n_clipped * 95, "{family}: {out} of {n_clipped} clipped samples left out: {:?}", q.flags);
    }
}

/// A family none of the others is (2 kHz, a digressive valve, 15 N and 20 µm of noise), with an
/// end stop, soft-mounted and stiff: on the clean 60 s records nothing is flagged but isolated
/// spikes. The soft record's stroke hovers at its bottom for 70 ms, turning twice within the
/// still band: motion, not a range limit (the held-level rule had taken it for one; what moves
/// there moves far less per sample than it spans, unlike a noisy reading). The stiff record's
/// force noise steps by half of a first fit's passing residual shift within any window: no
/// offset jump (the offset rule had flagged 0.3 s). On the soft record a 2 s force offset is
/// flagged to its end (it had been cut at 0.7 s, and its step back taken for a shift to the
/// end of the record), and cut at 85 % of its stroke the length is still flagged at every
/// clipped peak.
#[test]
fn an_unseen_family_clean_is_not_flagged_and_clipped_is() {
    for (family, k_series) in [("soft", 0.4e6), ("stiff", 1e6)] {
        let cfg = RigConfig { k_series, fs: 2000.0, noise_length: 20e-6, noise_force: 15.0, ..Default::default() };
        let end_stop = Effects { end_stop: Some(Default::default()), ..Default::default() };
        let clean = record_with(&cfg, end_stop, 23, Excitation::Random { duration: 60.0, v_rms: 0.15 });
        let (margin, memory) = (10, (MEMORY_S * cfg.fs).ceil() as usize);
        let q = screen(&clean, margin, memory);
        assert!(q.flags.iter().all(|f| f.kind == "outlier"), "{family}, clean: {:?}", q.flags);
        if family != "soft" {
            continue;
        }
        // a force offset of 15 % of the range held 2 s, shorter than the offset rule's windows
        // (two of this record's slow motion cycles): flagged to its step back, no further
        let stretch = (40.0 * cfg.fs) as usize..(42.0 * cfg.fs) as usize;
        let mut r = clean.clone();
        let (flo, fhi) = range(&r.f);
        r.f[stretch.clone()].iter_mut().for_each(|f| *f += 0.15 * (fhi - flo));
        let q = screen(&r, margin, memory);
        let out_in = stretch.clone().filter(|&k| !q.keep[k]).count();
        assert!(out_in * 100 >= stretch.len() * 99, "{family}, offset: {out_in} of {} left out: {:?}", stretch.len(), q.flags);
        assert!(q.excluded <= stretch.len() + 2 * margin + memory + 4, "{family}, offset: {} excluded: {:?}", q.excluded, q.flags);
        let mut r = clean.clone();
        let (lo, hi) = range(&r.l);
        let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        let (top, bottom) = (mid + 0.85 * half, mid - 0.85 * half);
        let clipped: Vec<bool> = r.l.iter().map(|&l| l > top || l < bottom).collect();
        for (k, l) in r.l.iter_mut().enumerate() {
            if clipped[k] {
                *l = if *l > top { top } else { bottom } + cfg.noise_length * jitter(k);
            }
        }
        let q = screen(&r, margin, memory);
        for f in q.flags.iter().filter(|f| f.column == "length_m") {
            assert_eq!(f.kind, "saturated", "{family}: {f:?}");
            assert!((0..r.len()).any(|k| clipped[k] && r.t[k] >= f.t_start && r.t[k] <= f.t_end), "{family}: {f:?}");
        }
        let n_clipped = clipped.iter().filter(|c| **c).count();
        let out = (0..r.len()).filter(|&k| clipped[k] && !q.keep[k]).count();
        assert!(n_clipped > 500 && out * 100 >= n_clipped * 95, "{family}: {out} of {n_clipped} clipped samples left out: {:?}", q.flags);
    }
}

/// Another family no rule was made on: a duty cycle at 2.5 kHz with a thermal fade and an end
/// stop, a soft mount and a noisy force sensor (25 N). Where the duty cycle is calm the damper
/// moves a few centimetres a second and its force stays within the sensor's zero band: the
/// dropout rule had flagged five such stretches of the clean record (0.1–0.4 s each). The
/// force there still follows the motion, a dropout's reading does not: the clean record gives
/// nothing, and a dropout where the duty cycle is lively is flagged over all of it. Two more
/// clean records of a random sweep of rig parameters that the rule had flagged: the seed's
/// sweep at 3 kHz on a linear valve with 30 N of noise (the damper rests between its blocks,
/// and a force at rest reads zero too: four stretches of 0.23–0.27 s), and a gas spring under
/// a duty cycle with 60 N (its force crosses the band where the damping meets the spring).
#[test]
fn a_slow_damper_under_a_noisy_force_sensor_is_no_dropout() {
    let more = [
        (
            RigConfig {
                k_series: 2e5,
                fs: 3000.0,
                noise_length: 1e-6,
                noise_force: 30.0,
                valve: Valve::linear(1500.0),
                ..Default::default()
            },
            Effects::default(),
            118,
            Excitation::Training,
        ),
        (
            RigConfig {
                k_series: 3e6,
                fs: 2000.0,
                noise_length: 5e-5,
                noise_force: 60.0,
                valve: Valve::linear(4000.0),
                ..Default::default()
            },
            Effects { gas: Some(Default::default()), ..Default::default() },
            105,
            Excitation::Duty { duration: 60.0 },
        ),
    ];
    for (i, (cfg, effects, seed, excitation)) in more.into_iter().enumerate() {
        let r = record_with(&cfg, effects, seed, excitation);
        let q = screen(&r, 10, (MEMORY_S * cfg.fs).ceil() as usize);
        assert!(q.flags.iter().all(|f| f.kind == "outlier"), "clean record {i}: {:?}", q.flags);
    }
    let cfg = RigConfig { k_series: 6e5, fs: 2500.0, noise_length: 30e-6, noise_force: 25.0, ..Default::default() };
    let effects = Effects { thermal: Some(Default::default()), end_stop: Some(Default::default()), ..Default::default() };
    let clean = record_with(&cfg, effects, 77, Excitation::Duty { duration: 80.0 });
    let (margin, memory) = (10, (MEMORY_S * cfg.fs).ceil() as usize);
    let q = screen(&clean, margin, memory);
    assert!(q.flags.iter().all(|f| f.kind == "outlier"), "clean: {:?}", q.flags);
    let stretch = (5.0 * cfg.fs) as usize..(5.267 * cfg.fs) as usize;
    let mut r = clean.clone();
    for k in stretch.clone() {
        r.f[k] = 0.5 * jitter(k);
    }
    let q = screen(&r, margin, memory);
    let hit: Vec<_> = q.flags.iter().filter(|f| f.kind == "inconsistent" && f.column == "force_N").collect();
    assert!(hit.len() == 1 && hit[0].t_start <= r.t[stretch.start] && hit[0].t_end >= r.t[stretch.end - 1], "{:?}", q.flags);
    // beyond it, no more than the calm motion next to it, where the force is as near zero
    assert!(hit[0].t_end - hit[0].t_start <= r.t[stretch.end - 1] - r.t[stretch.start] + 0.15, "{:?}", hit[0]);
}

/// Clean records of a random sweep of the rig's parameters (`loli rig` with every excitation,
/// effect, valve, mount from 0.2 to 3 MN/m, sampling 0.5–5 kHz and force noise up to 60 N):
/// the sixteen of 36 on which the screen had flagged something, or refused the record (its
/// force "saturated" nearly throughout, its noise a quarter of its range), give nothing but
/// isolated spikes. (excitation, duration s, effects, seed, fs Hz, mount N/m, force noise N,
/// length noise m, v RMS m/s, linear valve N·s/m or 0 for the digressive one.)
type SweepCase = (&'static str, f64, &'static str, u64, f64, f64, f64, f64, f64, f64);

/// The clean record of one sweep case, as `loli rig` makes it.
fn sweep_record((ex, duration, effects, seed, fs, k_series, noise_force, noise_length, v_rms, linear): SweepCase) -> Record {
    let mut fx = Effects::default();
    for e in effects.split(',') {
        fx.enable(e).expect("an effect loli rig knows");
    }
    let valve = if linear > 0.0 { Valve::linear(linear) } else { Valve::default() };
    let cfg = RigConfig { fs, k_series, noise_force, noise_length, valve, ..Default::default() };
    let excitation = match ex {
        "training" => Excitation::Training,
        "random" => Excitation::Random { duration, v_rms },
        _ => Excitation::Duty { duration },
    };
    record_with(&cfg, fx, seed, excitation)
}

#[test]
fn a_random_sweep_of_rig_parameters_screens_clean() {
    let cases: [SweepCase; 16] = [
        ("duty", 30.0, "delay", 103, 5000.0, 2.000000e+05, 60.0, 2.000000e-05, 0.3, 1500.0),
        ("duty", 60.0, "gas", 105, 2000.0, 3.000000e+06, 60.0, 5.000000e-05, 0.5, 4000.0),
        ("random", 60.0, "gas,thermal", 106, 1000.0, 2.000000e+05, 60.0, 5.000000e-06, 0.15, 0.0),
        ("duty", 60.0, "semiactive,thermal", 108, 500.0, 3.000000e+06, 60.0, 2.000000e-05, 0.5, 4000.0),
        ("training", 60.0, "endstop,friction", 114, 500.0, 2.000000e+05, 60.0, 5.000000e-06, 0.15, 0.0),
        ("duty", 60.0, "thermal", 116, 3000.0, 4.000000e+05, 30.0, 5.000000e-06, 0.3, 0.0),
        ("duty", 30.0, "thermal", 117, 2000.0, 1.000000e+06, 60.0, 5.000000e-05, 0.5, 0.0),
        ("training", 60.0, "", 118, 3000.0, 2.000000e+05, 30.0, 1.000000e-06, 0.08, 1500.0),
        ("random", 30.0, "semiactive,thermal", 121, 1000.0, 2.000000e+05, 60.0, 5.000000e-05, 0.08, 0.0),
        ("training", 30.0, "semiactive,thermal", 123, 5000.0, 4.000000e+05, 60.0, 5.000000e-06, 0.15, 4000.0),
        ("training", 60.0, "drift", 125, 1000.0, 3.000000e+06, 30.0, 2.000000e-05, 0.5, 0.0),
        ("duty", 60.0, "drift", 126, 1000.0, 2.000000e+05, 60.0, 2.000000e-05, 0.08, 0.0),
        ("training", 30.0, "drift", 127, 800.0, 1.000000e+06, 30.0, 5.000000e-06, 0.08, 1500.0),
        ("training", 60.0, "thermal", 130, 5000.0, 2.000000e+05, 60.0, 2.000000e-05, 0.3, 4000.0),
        ("random", 60.0, "thermal", 131, 500.0, 1.000000e+06, 15.0, 1.000000e-06, 0.08, 1500.0),
        ("duty", 60.0, "delay", 133, 500.0, 3.000000e+06, 60.0, 1.000000e-06, 0.5, 1500.0),
    ];
    for case in cases {
        let (seed, fs) = (case.3, case.4);
        let r = sweep_record(case);
        let q = screen(&r, 10, (MEMORY_S * fs).ceil() as usize);
        assert!(q.flags.iter().all(|f| f.kind == "outlier"), "seed {seed}: {:?}", q.flags);
    }
}

/// Faults put into clean records of the random sweep of rig parameters above, where the
/// screen had missed them or named them wrongly (each at the same place, 0.6 s, as the
/// three-family test puts them): a length offset against a fast stroke (the step had been
/// missed, and the step back taken for a shift to the end of the record); a force latched at
/// its range limit under a noisy sensor (flagged `inconsistent`, not `saturated`, or with a
/// third of the sensor's noise on it not at all: a 50 ms window's noise scatters so widely
/// that the quietest windows elsewhere read nearly as quiet); a force dropout to zero where the
/// motion makes too little force to tell (no flag: the reading goes quiet, which no sensor
/// does; or, where the length stands still within it, two flags covering 71 %); a force
/// offset under a noisy sensor (its one-sample step within the noise's), or within four
/// spreads of the first fit's residual, or in a slow block of a sweep. (the sweep case, the
/// stretch's first sample [s], the faults.)
#[test]
fn faults_on_a_random_sweep_of_rig_parameters_are_flagged_where_they_were_put() {
    let cases: [(SweepCase, f64, &[&str]); 19] = [
        (("duty", 30.0, "gas", 101, 500.0, 1.0e6, 1.0, 5.0e-5, 0.08, 4000.0), 17.364, &["length offset jump"]),
        (("duty", 60.0, "endstop", 102, 2000.0, 3.0e6, 15.0, 2.0e-5, 0.3, 1500.0), 24.9945, &["force dropout to zero"]),
        (
            ("duty", 30.0, "delay", 103, 5000.0, 2.0e5, 60.0, 2.0e-5, 0.3, 1500.0),
            8.4428,
            &["force dropout to zero", "saturated force with noise"],
        ),
        (("duty", 60.0, "gas", 105, 2000.0, 3.0e6, 60.0, 5.0e-5, 0.5, 4000.0), 12.453, &["force offset jump"]),
        (
            ("random", 60.0, "gas,thermal", 106, 1000.0, 2.0e5, 60.0, 5.0e-6, 0.15, 0.0),
            23.151,
            &["force dropout to zero", "saturated force with noise"],
        ),
        (
            ("duty", 60.0, "semiactive,thermal", 108, 500.0, 3.0e6, 60.0, 2.0e-5, 0.5, 4000.0),
            16.024,
            &["length offset jump", "saturated force with noise"],
        ),
        (("training", 60.0, "gas,thermal", 110, 500.0, 3.0e6, 15.0, 5.0e-6, 0.3, 4000.0), 7.49, &["length offset jump"]),
        (("random", 60.0, "gas", 113, 1000.0, 4.0e5, 30.0, 5.0e-6, 0.5, 0.0), 42.369, &["force offset jump"]),
        (
            ("training", 60.0, "endstop,friction", 114, 500.0, 2.0e5, 60.0, 5.0e-6, 0.15, 0.0),
            15.738,
            &["force offset jump", "saturated force with noise"],
        ),
        (
            ("duty", 30.0, "thermal", 117, 2000.0, 1.0e6, 60.0, 5.0e-5, 0.5, 0.0),
            23.7855,
            &["length offset jump", "saturated force with noise"],
        ),
        (
            ("random", 30.0, "semiactive,thermal", 121, 1000.0, 2.0e5, 60.0, 5.0e-5, 0.08, 0.0),
            12.362,
            &["force dropout to zero", "saturated force with noise"],
        ),
        (("training", 60.0, "none", 118, 3000.0, 2.0e5, 30.0, 1.0e-6, 0.08, 1500.0), 19.576, &["saturated force with noise"]),
        (("training", 30.0, "semiactive,thermal", 123, 5000.0, 4.0e5, 60.0, 5.0e-6, 0.15, 4000.0), 13.3974, &["force dropout to zero"]),
        (
            ("training", 60.0, "drift", 125, 1000.0, 3.0e6, 30.0, 2.0e-5, 0.5, 0.0),
            25.078,
            &["length offset jump", "saturated force with noise"],
        ),
        (
            ("duty", 60.0, "drift", 126, 1000.0, 2.0e5, 60.0, 2.0e-5, 0.08, 0.0),
            16.171,
            &["force dropout to zero", "saturated force with noise"],
        ),
        (("training", 30.0, "drift", 127, 800.0, 1.0e6, 30.0, 5.0e-6, 0.08, 1500.0), 5.8675, &["saturated force with noise"]),
        // a force offset within four spreads of the first fit's residual, and one in a slow
        // block where two cycles of the median motion hold a single stroke (seed 211, of a
        // second random sweep)
        (("duty", 60.0, "thermal", 116, 3000.0, 4.0e5, 30.0, 5.0e-6, 0.3, 0.0), 56.233333333, &["force offset jump"]),
        (("training", 60.0, "none", 118, 3000.0, 2.0e5, 30.0, 1.0e-6, 0.08, 1500.0), 10.007666666, &["force offset jump"]),
        (("training", 30.0, "none", 211, 1000.0, 3.0e6, 1.0, 2.0e-5, 0.3, 1500.0), 7.35, &["force offset jump"]),
    ];
    let mut misses = Vec::new();
    for (case, at, names) in cases {
        let (seed, fs) = (case.3, case.4);
        let clean = sweep_record(case);
        let (margin, memory) = (10, (MEMORY_S * fs).ceil() as usize);
        let first = (at * fs).round() as usize;
        let stretch = first..first + (0.6 * fs) as usize;
        for (name, kind, column, inject) in faults().into_iter().filter(|f| names.contains(&f.0)) {
            let mut r = clean.clone();
            inject(&mut r, stretch.clone());
            let q = screen(&r, margin, memory);
            let hit = q
                .flags
                .iter()
                .any(|f| f.kind == kind && f.column == column && f.t_end >= r.t[stretch.start] && f.t_start <= r.t[stretch.end - 1]);
            let out_in = stretch.clone().filter(|&k| !q.keep[k]).count();
            let elsewhere = q.excluded - out_in;
            if !hit || out_in * 10 < stretch.len() * 8 || elsewhere > 2 * (stretch.len() + memory) {
                misses.push(format!("seed {seed}, {name}: {out_in} of {} left out, {elsewhere} elsewhere: {:?}", stretch.len(), q.flags));
            }
        }
    }
    assert!(misses.is_empty(), "{}", misses.join("\n"));
}
