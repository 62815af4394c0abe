//! The paper's published values of Tables 2–5, for the side-by-side tables.

/// The paper's published values of one table, for the side-by-side tables: one row per
/// (key, method), keys and methods spelled as in our JSON rows, then the values in the order of
/// the table's value columns.
pub(super) struct PaperTable {
    pub(super) experiment: &'static str,
    /// Where in the paper, and what the table holds.
    pub(super) title: &'static str,
    pub(super) rows: &'static [&'static [&'static str]],
}

#[rustfmt::skip]
pub(super) const PAPER: &[PaperTable] = &[
    PaperTable {
        experiment: "table2",
        title: "the paper's Table 2 (§4.3.1): trajectory similarity, DMPs vs ours, 20 configurations per offset bucket",
        rows: &[
            &["0.0-0.2", "dmp", "0.9563 ± 0.1064"],
            &["0.2-0.4", "dmp", "0.8973 ± 0.1564"],
            &["0.4-0.6", "dmp", "0.7654 ± 0.1318"],
            &["0.6-0.8", "dmp", "0.6424 ± 0.1389"],
            &["0.8-1.0", "dmp", "0.5575 ± 0.2289"],
            &["0.0-0.2", "ours", "0.9845 ± 0.0184"],
            &["0.2-0.4", "ours", "0.9732 ± 0.0264"],
            &["0.4-0.6", "ours", "0.9667 ± 0.0187"],
            &["0.6-0.8", "ours", "0.9674 ± 0.0204"],
            &["0.8-1.0", "ours", "0.9574 ± 0.0584"],
        ],
    },
    PaperTable {
        experiment: "table3",
        title: "the paper's Table 3 (§4.3.1): trajectory smoothness, VMPs vs ours",
        rows: &[
            &["single", "vmp", "0.1043 ± 0.0275"],
            &["segment_1", "vmp", "0.1843 ± 0.0395"],
            &["segment_2", "vmp", "0.2864 ± 0.0286"],
            &["segment_3", "vmp", "0.3365 ± 0.0489"],
            &["single", "ours", "0.0752 ± 0.0146"],
            &["segment_1", "ours", "0.0864 ± 0.0123"],
            &["segment_2", "ours", "0.0796 ± 0.0452"],
            &["segment_3", "ours", "0.0852 ± 0.0204"],
        ],
    },
    PaperTable {
        experiment: "table4",
        title: "the paper's Table 4 (§4.3.2 (1)): Algorithm 1 vs ref. [22], 30 configurations per scenario",
        rows: &[
            &["single", "cpromp", "665", "20.46 ± 4.24 s", "96.67 %", "85.46 ± 3.24 %"],
            &["single", "ours", "679 ± 14", "1.79 ± 0.20 s", "100 %", "98.74 ± 0.16 %"],
            &["segment_1", "cpromp", "665", "1204.32 ± 48.52 s", "63.33 %", "64.72 ± 5.79 %"],
            &["segment_1", "ours", "749 ± 56", "346.08 ± 86.34 s", "93.33 %", "85.48 ± 3.56 %"],
            &["segment_2", "cpromp", "665", "1365.38 ± 49.37 s", "73.33 %", "62.62 ± 4.28 %"],
            &["segment_2", "ours", "805 ± 70", "479.28 ± 65.28 s", "90.00 %", "79.49 ± 4.68 %"],
            &["segment_3", "cpromp", "665", "864.37 ± 32.58 s", "80.00 %", "73.52 ± 5.62 %"],
            &["segment_3", "ours", "707 ± 42", "273.58 ± 57.42 s", "96.67 %", "89.37 ± 3.56 %"],
        ],
    },
    PaperTable {
        experiment: "table5",
        title: "the paper's Table 5 (§4.3.2 (2)): Algorithm 2 vs STOMP and RRT-Connect, 30 configurations per scenario",
        rows: &[
            &["hazardous", "stomp", "0.81 ± 0.19", "10.37 ± 1.52 m", "63.25 ± 5.76 %", "96.67 %", "0", "0.063 ± 0.023 s"],
            &["hazardous", "rrt_connect", "0.87 ± 0.13", "11.36 ± 2.34 m", "59.25 ± 6.38 %", "100 %", "0", "0.054 ± 0.068 s"],
            &["hazardous", "ours", "0.15 ± 0.05", "0.82 ± 0.03 m", "84.62 ± 2.34 %", "96.67 %", "304.2 ± 42.4 s", "0.015 ± 0.004 s"],
            &["infinitely_high", "stomp", "0.75 ± 0.14", "6.72 ± 0.96 m", "68.64 ± 3.28 %", "83.33 %", "0", "0.123 ± 0.032 s"],
            &["infinitely_high", "rrt_connect", "0.82 ± 0.25", "7.48 ± 2.31 m", "67.24 ± 2.48 %", "80.00 %", "0", "0.086 ± 0.029 s"],
            &["infinitely_high", "ours", "0.22 ± 0.12", "0.52 ± 0.04 m", "86.26 ± 1.34 %", "93.33 %", "2.83 ± 0.65 s", "0.017 ± 0.006 s"],
            &["varying", "stomp", "0.76 ± 0.13", "9.52 ± 1.46 m", "56.72 ± 4.38 %", "100 %", "0", "0.076 ± 0.024 s"],
            &["varying", "rrt_connect", "0.68 ± 0.25", "10.28 ± 2.74 m", "53.47 ± 2.42 %", "100 %", "0", "0.046 ± 0.013 s"],
            &["varying", "ours", "0.09 ± 0.02", "0.42 ± 0.02 m", "93.25 ± 1.59 %", "100 %", "4.96 ± 0.35 s", "0.012 ± 0.003 s"],
        ],
    },
];
