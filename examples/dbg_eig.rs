use nalgebra::DMatrix;
fn main() {
    let n = 25;
    let mut p = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            let si = if i < 9 { 1.0 } else { 1.2e-71 };
            let sj = if j < 9 { 1.0 } else { 1.2e-71 };
            let c = if i == j {
                1.0
            } else {
                0.3 * (((i * 7 + j * 3) % 5) as f64 / 5.0 - 0.4)
            };
            p[(i, j)] = si * sj * c;
        }
    }
    let p = (&p + p.transpose()) * 0.5;
    let e = p.clone().symmetric_eigen().eigenvalues;
    println!("{:?}", e.iter().take(12).collect::<Vec<_>>());
}
