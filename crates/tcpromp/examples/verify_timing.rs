//! Times the sampling verification on a task-space problem file, at its prior or at the weight
//! distribution of a `tcpromp optimize --problem` output (second argument).
use nalgebra::{DMatrix, DVector};
use tcpromp::optimize::task_space::TaskSpaceProblem;
use tcpromp::optimize::verify::VerifyOptions;

fn main() {
    let path = std::env::args().nth(1).expect("problem file");
    let text = std::fs::read_to_string(&path).unwrap();
    let p = TaskSpaceProblem::parse(&text, &path).unwrap();
    let (mean, cov) = match std::env::args().nth(2) {
        Some(r) => {
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(r).unwrap()).unwrap();
            let m: Vec<f64> = serde_json::from_value(v["w_mean"].clone()).unwrap();
            let c: Vec<Vec<f64>> = serde_json::from_value(v["w_cov"].clone()).unwrap();
            let n = m.len();
            (DVector::from_vec(m), DMatrix::from_fn(n, n, |i, j| c[i][j]))
        }
        None => (p.w_mean.clone(), p.w_cov.clone()),
    };
    let opts = VerifyOptions::default();
    for _ in 0..15 {
        let t = std::time::Instant::now();
        let v = p.verify(&mean, &cov, &opts).unwrap();
        println!(
            "verify {:.4} s ({} shortfalls)",
            t.elapsed().as_secs_f64(),
            v.shortfalls.len()
        );
    }
}
