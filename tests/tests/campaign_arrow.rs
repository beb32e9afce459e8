//! `swarm campaign`'s `samples.arrow`, read by an independent reader (pyarrow, installed by
//! CI): it validates in full, has the CSV's columns with their Arrow types, one record batch
//! per 256-sample chunk, and every value equal to the CSV's (which writes floats in their
//! shortest round-trip form, so equality is exact).

use std::process::{Command, Stdio};

use integration_tests::{bin, TempDir};

/// 300 short two-controller samples: two chunks, so two record batches; pulses inside the
/// flight, so `recovery_s` has finite, infinite and NaN values.
const CONFIG: &str = r#"
samples = 300
seed = 11
controllers = ["hinf", "ibs"]
[mission]
scenario = "path1"
followers = 1
duration_s = 3.0
[success]
formation_rmse_after_m = 0.5
[params]
mass_factor = { uniform = [0.7, 1.3] }
pulse_x_force_n = { choice = [0.0, 3.0] }
pulse_x_start_s = { uniform = [1.0, 2.0] }
delay_steps = { uniform = [0, 20] }
"#;

const CHECK: &str = r#"
import csv, math, sys
import pyarrow as pa, pyarrow.ipc as ipc
reader = ipc.open_file(sys.argv[1])
table = reader.read_all()
table.validate(full=True)
with open(sys.argv[2], newline="") as f:
    rows = list(csv.reader(f))
header, rows = rows[0], rows[1:]
assert table.column_names == header, (table.column_names, header)
assert reader.num_record_batches == 2, reader.num_record_batches
assert table.num_rows == len(rows) == 300, (table.num_rows, len(rows))
kinds = set()
for j, name in enumerate(header):
    col = table.column(j)
    assert col.null_count == 0, name
    if name == "sample":
        assert col.type == pa.uint64(), (name, col.type)
        want = [int(r[j]) for r in rows]
    elif name.endswith(".finite") or name.endswith(".success"):
        assert col.type == pa.bool_(), (name, col.type)
        want = [r[j] == "true" for r in rows]
    else:
        assert col.type == pa.float64(), (name, col.type)
        want = [float(r[j]) for r in rows]
    got = col.to_pylist()
    for i, (g, w) in enumerate(zip(got, want)):
        same = (isinstance(w, float) and math.isnan(w) and math.isnan(g)) or g == w
        assert same, (name, i, g, w)
        if name.endswith(".recovery_s"):
            kinds.add("nan" if math.isnan(g) else "inf" if math.isinf(g) else "finite")
print(sorted(kinds))
"#;

#[test]
fn the_campaigns_arrow_file_reads_in_pyarrow_and_equals_its_csv() {
    let Some(python) = integration_tests::python_with("pyarrow.ipc") else {
        integration_tests::skip("needs the PyPI package pyarrow (pip install pyarrow)");
        return;
    };
    let dir = TempDir::new("campaign-arrow");
    let config = dir.0.join("campaign.toml");
    std::fs::write(&config, CONFIG).expect("config");
    let out = dir.0.join("out");
    let status = Command::new(bin("swarm"))
        .args(["campaign", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .expect("swarm campaign runs");
    assert!(status.success(), "swarm campaign: {status}");
    let check = Command::new(&python)
        .args(["-c", CHECK])
        .arg(out.join("samples.arrow"))
        .arg(out.join("samples.csv"))
        .output()
        .expect("python runs");
    let said = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success(), "{said}{}", String::from_utf8_lossy(&check.stderr));
    assert!(said.contains("finite"), "no finite pulse recovery among the samples: {said}");
}
