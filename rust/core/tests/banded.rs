//! The banded (bidiagonal Sturm count + Laguerre) solver against high-precision references,
//! closed forms, Euler's column and the dense solver.

// the references are mpmath values printed to 20 digits
#![allow(clippy::excessive_precision)]

use chainstiff_core::buckling::banded::{self, Banded};
use chainstiff_core::buckling::dense;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Chains with lengths and stiffnesses over six decades; the three lowest loads computed by
/// mpmath at 50 digits (`eigsy` of `L^-1 P L^-T`, `T = L L^T`): passive base (7, 25 links),
/// elastic base (12, 40), elastic base with a passive interior joint (9), and a
/// near-mechanism (one k = 1e-9 max k, 15).
const CASES: &[(&[f64], &[f64], [f64; 3])] = &[
    (
        &[
            11.34979527479097,
            0.01931697898890462,
            0.07189723442705864,
            62.632043350092715,
            943.6535829067152,
            0.007134949304229778,
            0.0029672436053332753,
        ],
        &[
            0.0,
            0.1438405550148958,
            0.010416348417855442,
            3.4084418826259473,
            5.021634310002258,
            0.0042885855554574285,
            2.4796267118526423,
        ],
        [
            0.00086024305071944856584,
            0.085552829752307254143,
            0.4244615181414001539,
        ],
    ),
    (
        &[
            0.0010660507007405299,
            0.6176112474839976,
            714.0575011634195,
            62.599466316952295,
            3.810080926437612,
            0.08955666870713058,
            0.017300691751124083,
            0.4532662705242549,
            0.04658524656502257,
            177.72439346822486,
            0.019008334872874007,
            0.044204860617435025,
        ],
        &[
            69.67739713262782,
            0.040756037751762286,
            0.04058609031024151,
            0.0026625066758637767,
            0.6357009829427308,
            0.03847978525032368,
            215.60172347564094,
            0.05222877926455885,
            43.91385769495867,
            0.8384345500146114,
            0.6428568584252986,
            616.0007624125552,
        ],
        [
            0.000020896196706557395929,
            0.00046311902666085981081,
            0.1316729618023040819,
        ],
    ),
    (
        &[
            245.11167956705788,
            0.0029799289033686457,
            0.029595496075385176,
            0.01284465583401736,
            270.92521347762005,
            2.103740914189963,
            0.16980633360613628,
            100.78181736392892,
            0.123775722643587,
            12.300543803728376,
            0.023447871129418228,
            0.0013907008969861075,
            15.02152071052537,
            0.10498242360956024,
            0.1127082187800476,
            0.04519029829322375,
            0.03221531755831663,
            2.6341055473615618,
            0.10072501163301086,
            0.35775585680406,
            0.016277167614029114,
            1.0738856169552506,
            3.2532943732254056,
            0.3325071323021849,
            0.26343968388437633,
        ],
        &[
            0.0,
            0.0019465890313236356,
            0.09045711721957085,
            1.2989366878488677,
            3.8969510311079576,
            0.0017937860297350717,
            0.028024686548832705,
            0.0021161091301647337,
            0.00111271657190289,
            0.08562226631502089,
            0.27668923529678363,
            142.90456987382368,
            0.0012046440030367685,
            19.834151692393412,
            0.5517228941285048,
            3.4233403303144203,
            0.007557297432126056,
            64.82671507396296,
            0.18871979718802026,
            0.2876696679436773,
            2.482713833559367,
            0.03666876770243853,
            0.41509806331504184,
            0.0064404046160005364,
            16.49479604473794,
        ],
        [
            6.6206264244471190897e-6,
            0.000017104768540105409165,
            0.000031405333278223744234,
        ],
    ),
    (
        &[
            0.004012048606501949,
            0.04754517960594022,
            0.020470274586153657,
            0.0061625413181638795,
            1.9703657439655329,
            0.015196477749632457,
            32.137888839788296,
            0.04777891266511032,
            642.7596153546278,
            2.458534549291709,
            0.0033717581112690394,
            5.2648933538912575,
            0.017952112756757715,
            0.184707922544658,
            0.017589016831336343,
            0.050670126992164444,
            4.780768214534898,
            1.0784226830366108,
            0.0013113362586569953,
            316.52098209879017,
            0.030265726117132692,
            0.8216942608315155,
            0.005882444829199351,
            0.20005832429887613,
            49.427559894631706,
            0.02721995224529118,
            116.7621568653471,
            4.835883261996371,
            6.346272767070974,
            269.43094099555213,
            1.1430914368433736,
            0.006800435839761955,
            6.96425472690048,
            6.405564955868268,
            63.15517526541338,
            0.005744514716767485,
            0.02032998416811542,
            393.9336292781988,
            2.3814548723328497,
            0.01673921590246496,
        ],
        &[
            0.34904835611027074,
            0.22306062332041504,
            0.006053887246004778,
            3.576719521665112,
            0.0020492821056072364,
            0.00228366041431612,
            0.035724978568509314,
            0.16590033045081215,
            2.395622238382252,
            274.8778124567902,
            0.024224673041448243,
            0.007865110294998989,
            0.0063784594463728705,
            0.0027584826408208443,
            0.008506721198046149,
            0.020927753802907418,
            488.55728822588566,
            174.4574397170763,
            0.0069989156863429535,
            47.987475666201114,
            0.0010944747578716322,
            9.631282406415483,
            0.07513156188720521,
            0.14024256029389418,
            0.022563535278664636,
            2.3584050019849494,
            382.25507288213777,
            94.46875492871035,
            77.93202705989289,
            1.167635929720176,
            697.8629168456806,
            108.62353819037803,
            5.763268970653673,
            216.20380454820503,
            0.0033507267730859824,
            0.020236276350936836,
            278.5617281683613,
            0.012054377088736684,
            0.003161102240625662,
            0.21871928477297065,
        ],
        [
            1.8735159286527426069e-6,
            7.0147245346131110068e-6,
            0.000012631871979563365838,
        ],
    ),
    (
        &[
            20.160049286501696,
            3.7305439240407607,
            1.5630198648232734,
            28.584484807286735,
            100.17065935457151,
            0.0013369360523206248,
            241.48885130518852,
            4.106316169637018,
            181.85259032403704,
        ],
        &[
            0.8685819406098217,
            0.09952470963571229,
            0.006322890249133714,
            26.604599859045145,
            0.0,
            100.97947178545152,
            0.011698275654475265,
            0.0026428808868248824,
            11.173878899011894,
        ],
        [
            0.000021463586592948327908,
            0.00016889207174797157339,
            0.00018487739639851773548,
        ],
    ),
    (
        &[
            1.2468658556236434,
            0.012227857102755863,
            0.0017011217764308364,
            0.05051444982663348,
            157.31026087618787,
            0.17649380859858407,
            42.293874822270006,
            839.4723213880873,
            75.13406945478484,
            835.6068194699442,
            0.8236302874401737,
            510.7484999893087,
            0.014919591263544675,
            0.014004167751047035,
            14.70491205535972,
        ],
        &[
            629.4412848816779,
            7.109162287691019,
            2.7307745568330875,
            154.2514009843633,
            0.04457194012740595,
            192.90085609831192,
            6.29441284881678e-07,
            0.019304559786018437,
            74.42214226563722,
            2.279506752423617,
            105.1798696261233,
            0.19201798936339554,
            0.0015973236450748153,
            3.0973100231549093,
            7.705930592687723,
        ],
        [
            0.00010829207359995317065,
            0.00025907862903395036546,
            0.00043351010127547886613,
        ],
    ),
];

#[test]
fn six_decades_against_mpmath() {
    for (c, (l, k, want)) in CASES.iter().enumerate() {
        let a = banded::analysis(l, k, 3).unwrap();
        for (i, w) in want.iter().enumerate() {
            let r = rel(a.modes[i].load, *w);
            assert!(
                r < 1e-13,
                "case {c} load {i}: {} vs {w} ({r:.2e})",
                a.modes[i].load
            );
            assert_eq!(a.modes[i].energy_factor, a.modes[i].energy_factor);
            assert!(rel(a.modes[i].energy_factor, *w) < 1e-12);
        }
        let p = banded::critical_force(l, k).unwrap();
        assert!(rel(p, want[0]) < 1e-13, "case {c}");
    }
}

#[test]
fn dense_is_inaccurate_at_six_decades() {
    // documents why the six-decade references are mpmath, not the dense solver
    let mut worst = 0.0f64;
    for (l, k, want) in CASES {
        let d = dense::analysis(l, k, None).unwrap();
        for i in 0..3 {
            worst = worst.max(rel(d.modes[i].load, want[i]));
        }
    }
    assert!(worst > 1e-9, "dense worst {worst:.1e}");
}

#[test]
fn closed_forms() {
    for &(k, l) in &[(1.0, 1.0), (3.0, 0.5), (0.02, 7.0), (1e4, 1e-2)] {
        // n = 2, passive base: 2k/L; n = 3 uniform passive base: k/L, 3k/L
        let p = banded::critical_force(&[l, l], &[0.0, k]).unwrap();
        assert!(rel(p, 2.0 * k / l) < 1e-15);
        let a = banded::analysis(&[l; 3], &[0.0, k, k], 2).unwrap();
        assert!(rel(a.modes[0].load, k / l) < 1e-15);
        assert!(rel(a.modes[1].load, 3.0 * k / l) < 1e-15);
    }
    // uniform pinned chain: (4k/L) sin^2(j pi / 2n), coinciding entries
    for n in [4usize, 17, 100, 1000] {
        let (l, k) = (0.5, 2.0);
        let a = banded::analysis(
            &vec![l; n],
            &[&[0.0][..], &vec![k; n - 1]].concat(),
            5.min(n - 1),
        )
        .unwrap();
        for (j, m) in a.modes.iter().enumerate() {
            let x = std::f64::consts::PI * (j + 1) as f64 / (2.0 * n as f64);
            let exact = 4.0 * k / l * x.sin().powi(2);
            assert!(
                rel(m.load, exact) < 1e-13,
                "n {n} j {j}: {} vs {exact}",
                m.load
            );
            assert_eq!(m.half_waves, j + 1);
        }
    }
}

#[test]
fn euler_column() {
    // L = 1/n, k = n (EI = l = 1), passive base: exact (4k/L) sin^2(pi/2n) -> pi^2 and
    // n^2 (pi^2 - P) -> pi^4 / 12
    let pi = std::f64::consts::PI;
    let mut ws = Banded::new();
    for n in [10usize, 100, 1000, 10_000, 100_000] {
        let nf = n as f64;
        let l = vec![1.0 / nf; n];
        let mut k = vec![nf; n];
        k[0] = 0.0;
        let p = ws.critical_force(&l, &k).unwrap();
        let exact = 4.0 * nf * nf * (pi / (2.0 * nf)).sin().powi(2);
        assert!(
            rel(p, exact) < 1e-12,
            "n {n}: {p} vs {exact} ({:.2e})",
            rel(p, exact)
        );
        let ratio = nf * nf * (pi * pi - p) / (pi.powi(4) / 12.0);
        // the series: 1 - pi^2/(30 n^2) + ..., plus the load's round-off times n^2
        assert!(
            (ratio - 1.0).abs() < 0.5 / (nf * nf) + 1e-15 * nf * nf * 12.0,
            "n {n}: {ratio}"
        );
    }
}

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

fn random_chain(seed: &mut u64, n: usize, decades: f64, passive: bool) -> (Vec<f64>, Vec<f64>) {
    let l: Vec<f64> = (0..n)
        .map(|_| 10f64.powf(decades * (lcg(seed) - 0.5)))
        .collect();
    let mut k: Vec<f64> = (0..n)
        .map(|_| 10f64.powf(decades * (lcg(seed) - 0.5)))
        .collect();
    if passive {
        k[0] = 0.0;
    }
    (l, k)
}

#[test]
fn matches_dense_where_dense_is_accurate() {
    // two decades: dense (~eps cond) is accurate to ~1e-12 here
    let mut seed = 5u64;
    for trial in 0..120 {
        let n = 2 + (trial * 53) % 500;
        if n > 150 && trial % 8 != 0 {
            continue;
        }
        let (l, mut k) = random_chain(&mut seed, n, 2.0, trial % 2 == 0);
        if trial % 7 == 3 && n > 3 {
            k[n / 2] = 0.0; // elastic or passive base with one passive interior joint
        }
        let d = dense::analysis(&l, &k, None).unwrap();
        let cnt = (n - 1).min(3);
        let b = banded::analysis(&l, &k, cnt)
            .unwrap_or_else(|e| panic!("trial {trial} n {n}: {e} {l:?} {k:?}"));
        for i in 0..cnt {
            let r = rel(b.modes[i].load, d.modes[i].load);
            assert!(
                r < 1e-10,
                "trial {trial} n {n} mode {i}: {} vs {} ({r:.1e})",
                b.modes[i].load,
                d.modes[i].load
            );
        }
        assert_eq!(banded::critical_force(&l, &k).unwrap(), b.critical_force);
    }
}

#[test]
fn mechanisms_and_near_mechanisms() {
    for k in [
        vec![0.0, 0.0, 1.0, 1.0],
        vec![1.0, 0.0, 1.0, 0.0, 2.0],
        vec![0.0, 1.0, 0.0, 0.0, 1.0, 1.0],
    ] {
        let n = k.len();
        let l = vec![1.0; n];
        assert_eq!(banded::critical_force(&l, &k).unwrap(), 0.0);
        let a = banded::analysis(&l, &k, n - 1).unwrap();
        let d = dense::analysis(&l, &k, None).unwrap();
        let zeros = k.iter().filter(|&&v| v == 0.0).count() - 1;
        for (i, (x, y)) in a.modes.iter().zip(&d.modes).enumerate() {
            if i < zeros {
                assert_eq!(x.load, 0.0);
            } else {
                assert!(rel(x.load, y.load) < 1e-12, "{k:?} {i}");
            }
        }
    }
    // one nearly passive joint: the load tends to that of the passive chain, stays > 0
    for eps in [1e-3, 1e-6, 1e-9, 1e-12] {
        let l = vec![1.0; 6];
        let k = vec![1.0, 1.0, eps, 1.0, 1.0, 1.0];
        let d = dense::analysis(&l, &k, Some(1)).unwrap().critical_force;
        let b = banded::critical_force(&l, &k).unwrap();
        assert!(b > 0.0 && rel(b, d) < 1e-9, "{eps}: {b} vs {d}");
    }
}

#[test]
fn workspace_reuse_is_deterministic() {
    let mut seed = 9u64;
    let mut ws = Banded::new();
    for trial in 0..100 {
        let n = 2 + trial % 9;
        let (l, k) = random_chain(&mut seed, n, 6.0, trial % 3 == 0);
        let a = ws.critical_force(&l, &k).unwrap();
        let b = banded::critical_force(&l, &k).unwrap();
        assert_eq!(a.to_bits(), b.to_bits());
    }
}
