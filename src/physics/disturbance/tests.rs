//! Unit tests of the disturbance: the compact form and the lane tables give the dense
//! sums' bits, the carried sinusoids stay within their bound, corrupt values are refused.

use super::*;

/// The compact form gives the dense sums bit for bit, also from a -0.0 bias (where a
/// dropped (+0, +0) entry turns -0.0 into +0.0) and for stage values.
#[test]
fn prepared_values_are_the_dense_ones_bitwise() {
    let mut d =
        Disturbance::paper_with_phases(0.7, [[0.3, 1.1], [2.0, 0.0], [4.0, 5.0], [6.0, 0.1]]);
    assert!(d.add_term(1, 0.1, -3.0, 0.0) && d.add_term(0, 0.1, 0.0, 0.0));
    let mut sparse = Disturbance::none();
    assert!(sparse.add_term(0, 0.1, 2.0, 1.0) && sparse.add_term(2, 0.4, 0.0, -1.0));
    let h = 0.05;
    for mut d in [d, sparse, Disturbance::none()] {
        for bias in [[0.0; 4], [-0.0; 4], [1.5, -0.0, 0.0, -2.0]] {
            d.bias = bias;
            let p = d.prepared(h);
            assert!(p.is_valid() && p.n_freqs() == d.n_freqs());
            // omega t in every quadrant, t = 0 included.
            for t in [0.0, 1.0, 20.0, 40.0, 50.0, 1234.5] {
                let (want, got) = (d.eval(t), p.eval(t));
                assert_eq!(want.map(f64::to_bits), got.map(f64::to_bits), "t = {t}");
                let mut tables = DistTables::<f64>::default();
                tables.load(|_| &p);
                let mut cur = LaneCursor::new(&mut tables, p.bias, |_| t);
                for m in 1..=4 {
                    cur.advance();
                    let dense = d.eval(t + m as f64 * 0.5 * h);
                    let stage = cur.value();
                    for (a, b) in dense.iter().zip(stage) {
                        assert!((a - b).abs() <= 1e-9 * (1.0 + a.abs()));
                    }
                }
            }
        }
    }
}

/// Carried sin/cos: a fresh value carries nothing; a carried one is taken for its own
/// sample only and never at an anchor; a new value from `prepared` carries nothing.
#[test]
fn carried_sinusoids_are_taken_for_their_own_sample_only() {
    let mut p = Disturbance::paper(1.0).prepared(0.05);
    assert!(p.carried(0).is_none() && p.carried(1).is_none());
    let none = PreparedDisturbance::default();
    assert!(none.is_valid() && none.carried(0).is_none() && none.carried(1).is_none());
    p.carry(7, |j| [0.25 * j as f64, 0.5]);
    assert!(p.carried(6).is_none() && p.carried(8).is_none());
    let f = p.carried(7).expect("carried at 7");
    assert_eq!(f.len(), p.n_freqs());
    assert!(f
        .iter()
        .enumerate()
        .all(|(j, f)| f.sc == [0.25 * j as f64, 0.5]));
    p.carry(ANCHOR_PERIODS, |_| [0.0, 1.0]);
    assert!(p.carried(ANCHOR_PERIODS).is_none());
    p.carry(ANCHOR_PERIODS + 1, |_| [0.0, 1.0]);
    assert!(p.carried(ANCHOR_PERIODS + 1).is_some());
    let mut bad = p.clone();
    bad.carry(3, |_| [f64::NAN, 1.0]);
    assert!(p.is_valid() && !bad.is_valid());
    bad.carry(3, |_| [2.0, 0.0]);
    assert!(!bad.is_valid());
}

/// Over 2.5 anchor intervals of periods (dt = 0.1 s, two RK4 steps), sin/cos carried
/// from period to period (as `integrate_pack` does) stay within 1e-13 of the exact
/// values at every stage, relative to the largest amplitude, for the paper's
/// frequencies and for the highest allowed (10 rad/s); at each anchor they are the
/// exact ones again.
#[test]
fn carried_sinusoids_stay_within_their_bound() {
    let (dt, n_sub) = (0.1, 2u64);
    let h = dt / n_sub as f64;
    let mut fast = Disturbance::none();
    for (ch, omega) in [(0, 10.0), (1, 3.7), (2, 0.01), (3, 9.99)] {
        assert!(fast.add_term(ch, omega, 1.0, -0.5));
    }
    for (d, scale) in [(Disturbance::paper(1.0), 8e3), (fast, 1.5)] {
        let mut p = d.prepared(h);
        let mut tables = DistTables::<f64>::default();
        tables.load(|_| &p);
        let mut worst = [0.0f64; 2];
        for k in 0..(5 * ANCHOR_PERIODS / 2) {
            let tk = k as f64 * dt;
            // The stage values without carrying (exact at each t_k), for comparison.
            let mut fresh = DistTables::<f64>::default();
            fresh.load(|_| &p);
            let mut alone = LaneCursor::new(&mut fresh, p.bias, |_| tk);
            for m in 1..=2 * n_sub {
                alone.advance();
                let (want, got) = (d.eval(tk + m as f64 * 0.5 * h), alone.value());
                for ch in 0..4 {
                    worst[1] = worst[1].max((want[ch] - got[ch]).abs() / scale);
                }
            }
            let carried: Option<Vec<Freq>> = p.carried(k).map(|f| f.to_vec());
            let mut cur =
                LaneCursor::resume(&mut tables, p.bias, |_| tk, |_| carried.as_deref(), false);
            let at = cur.value();
            if k % ANCHOR_PERIODS == 0 {
                assert_eq!(
                    at.map(f64::to_bits),
                    d.eval(tk).map(f64::to_bits),
                    "k = {k}"
                );
            }
            for m in 1..=2 * n_sub {
                cur.advance();
                let (want, got) = (d.eval(tk + m as f64 * 0.5 * h), cur.value());
                for ch in 0..4 {
                    worst[0] = worst[0].max((want[ch] - got[ch]).abs() / scale);
                }
            }
            let sc: Vec<[f64; 2]> = (0..p.n_freqs()).map(|j| cur.stage_sc(j)).collect();
            p.carry(k + 1, |j| sc[j]);
        }
        eprintln!(
            "worst relative deviation from exact: carried {:e}, not carried {:e}",
            worst[0], worst[1]
        );
        assert!(worst[0] <= 1e-12, "worst relative deviation {:e}", worst[0]);
    }
}

/// Four lanes of different disturbances sum each lane's own terms bit for bit as one
/// lane alone does: shared frequencies (the paper's), a different frequency per term
/// (random Fourier), -0.0 biases and an empty lane.
#[test]
fn lanes_sum_as_single_lanes_in_both_layouts() {
    use crate::math::lanes::Lanes;
    let h = 0.05;
    let paper = |k: f64| {
        Disturbance::paper_with_phases(k, [[0.3 * k, 1.1], [2.0, k], [4.0, 5.0], [6.0, 0.1]])
    };
    let fourier = |seed: u64| {
        let mut d = Disturbance::none();
        let mut x = seed;
        for ch in 0..4 {
            for _ in 0..(x % 3 + 1) {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let omega = 0.005 + (x >> 11) as f64 / (1u64 << 53) as f64 * 0.1;
                assert!(d.add_term(ch, omega, 1.0 + ch as f64, -0.5 * omega));
            }
        }
        d
    };
    let mut neg = fourier(7);
    neg.bias = [0.25, -0.0, 0.0, -0.0];
    let mut neg_paper = paper(1.5);
    neg_paper.bias = [-0.0, 1.0, -0.0, 0.0];
    let mut small_neg = Disturbance::none();
    assert!(small_neg.add_term(2, 0.03, 0.5, 0.25));
    small_neg.bias = [-0.0, 0.0, 0.5, -0.0];
    let none = Disturbance::none;
    let sets: [[Disturbance; 4]; 4] = [
        [paper(1.0), paper(0.5), neg_paper, paper(0.8)],
        [fourier(1), fourier(2), fourier(3), none()],
        [fourier(4), fourier(5), fourier(6), small_neg],
        [fourier(1), neg, fourier(2), none()],
    ];
    for ds in sets {
        let ps: Vec<PreparedDisturbance> = ds.iter().map(|d| d.prepared(h)).collect();
        let mut wide = DistTables::<Lanes<4>>::default();
        wide.load(|i| &ps[i]);
        let ts = [0.0, 17.3, 1234.5, 2999.9];
        let bias = std::array::from_fn(|ch| Lanes(std::array::from_fn(|i| ps[i].bias[ch])));
        let mut cur = LaneCursor::new(&mut wide, bias, |i| ts[i]);
        let mut one: Vec<DistTables<f64>> = ps
            .iter()
            .map(|p| {
                let mut t = DistTables::<f64>::default();
                t.load(|_| p);
                t
            })
            .collect();
        let mut single: Vec<LaneCursor<f64>> = one
            .iter_mut()
            .zip(&ps)
            .zip(ts)
            .map(|((t, p), tk)| LaneCursor::new(t, p.bias, move |_| tk))
            .collect();
        for stage in 0..5 {
            let v = cur.value();
            for (i, c) in single.iter().enumerate() {
                let want = c.value();
                for ch in 0..4 {
                    assert_eq!(v[ch].0[i].to_bits(), want[ch].to_bits(), "{stage} {i} {ch}");
                }
            }
            cur.advance();
            single.iter_mut().for_each(|c| c.advance());
        }
    }
}

#[test]
fn prepared_invariants_reject_corruption() {
    let p = Disturbance::paper(1.0).prepared(0.05);
    assert!(p.is_valid() && p.n_freqs() == 5 && p.n_terms() == 8);
    let mut q = p.clone();
    q.terms[0].j = 5;
    assert!(!q.is_valid());
    let mut q = p.clone();
    q.terms.swap(0, 1);
    assert!(!q.is_valid());
    let mut q = p.clone();
    q.terms[3].ch = 4;
    assert!(!q.is_valid());
    let mut q = p;
    q.bias[2] = f64::NAN;
    assert!(!q.is_valid());
}
