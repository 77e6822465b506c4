//! Turns the committed IGRF-14 SHC file into constant arrays so that the field synthesis needs
//! no file and no parsing at run time.
use std::{env, fs, path::PathBuf};

const MAX_DEGREE: usize = 13;
const N_COEFF: usize = MAX_DEGREE * (MAX_DEGREE + 3) / 2; // (n, m) pairs, n = 1..=13, m = 0..=n

fn main() {
    let src = "data/IGRF14.shc";
    println!("cargo:rerun-if-changed={src}");
    let text = fs::read_to_string(src).expect("read data/IGRF14.shc");
    let mut lines = text.lines().filter(|l| !l.trim_start().starts_with('#'));
    let header: Vec<f64> = parse_row(lines.next().expect("SHC header"));
    let (n_min, n_max, n_epochs) = (header[0] as usize, header[1] as usize, header[2] as usize);
    assert_eq!((n_min, n_max), (1, MAX_DEGREE), "IGRF-14 is degree 1..13");
    let epochs = parse_row(lines.next().expect("SHC epoch row"));
    assert_eq!(epochs.len(), n_epochs, "epoch row length");
    let mut g = vec![vec![0.0; N_COEFF]; n_epochs];
    let mut h = vec![vec![0.0; N_COEFF]; n_epochs];
    let mut seen = 0;
    for line in lines {
        let row = parse_row(line);
        if row.is_empty() {
            continue;
        }
        assert_eq!(row.len(), 2 + n_epochs, "SHC row `{line}`");
        let (n, m) = (row[0] as i64, row[1] as i64);
        let k = (n * (n + 1) / 2 + m.abs() - 1) as usize;
        for (e, value) in row[2..].iter().enumerate() {
            if m >= 0 {
                g[e][k] = *value;
            } else {
                h[e][k] = *value;
            }
        }
        seen += 1;
    }
    assert_eq!(seen, MAX_DEGREE * (MAX_DEGREE + 2), "coefficient count");
    let mut out = String::new();
    out += "/// Epochs (decimal years) of the IGRF-14 coefficient columns.\n";
    out += &format!("pub const EPOCHS: [f64; {n_epochs}] = {epochs:?};\n");
    out += "/// Schmidt semi-normalised g coefficients [nT], per epoch, index n(n+1)/2 + m - 1.\n";
    out += &format!("pub static G_NT: [[f64; {N_COEFF}]; {n_epochs}] = {g:?};\n");
    out += "/// Schmidt semi-normalised h coefficients [nT], same layout (h_n0 = 0).\n";
    out += &format!("pub static H_NT: [[f64; {N_COEFF}]; {n_epochs}] = {h:?};\n");
    let dest = PathBuf::from(env::var("OUT_DIR").unwrap()).join("igrf14_coefficients.rs");
    fs::write(dest, out).expect("write generated coefficients");
}

fn parse_row(line: &str) -> Vec<f64> {
    line.split_whitespace()
        .map(|t| {
            t.parse::<f64>()
                .unwrap_or_else(|_| panic!("bad SHC number `{t}`"))
        })
        .collect()
}
