//! The dataset readers on real files: the repository's slices of the SAC hopper files (D4RL
//! layout, data/test-slices), files written here with deliberate faults, and (in the root crate's
//! tests) a dataset written by `minari`.

use std::path::{Path, PathBuf};

use datasets::inspect::Report;
use datasets::{DataError, Dataset, TaskChoice};
use ndarray::{Array1, Array2};

/// The repository's slices of the SAC hopper files (data/test-slices/README.md).
fn test_data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/test-slices")
}

/// What a fixture file holds; each field can be broken on purpose.
struct Fixture {
    rows: usize,
    obs: Option<Array2<f32>>,
    actions: Option<Array2<f32>>,
    rewards_f64: Option<Array1<f64>>,
    rewards_int: bool,
    terminals: Option<Array1<bool>>,
    timeouts: Option<Array1<bool>>,
}

impl Fixture {
    /// A valid hopper-like file: 10 rows, an episode end at rows 3 and 7, a tail of 2.
    fn valid() -> Fixture {
        let rows = 10;
        let mut term = Array1::from_elem(rows, false);
        term[3] = true;
        let mut tout = Array1::from_elem(rows, false);
        tout[7] = true;
        Fixture {
            rows,
            obs: Some(Array2::from_shape_fn((rows, 3), |(i, j)| {
                (i * 3 + j) as f32
            })),
            actions: Some(Array2::from_elem((rows, 2), 0.5)),
            rewards_f64: Some(Array1::from_elem(rows, 1.0)),
            rewards_int: false,
            terminals: Some(term),
            timeouts: Some(tout),
        }
    }

    fn write(&self, dir: &Path, name: &str) -> PathBuf {
        let path = dir.join(name);
        let f = hdf5::File::create(&path).unwrap();
        if let Some(o) = &self.obs {
            f.new_dataset_builder()
                .with_data(o)
                .create("observations")
                .unwrap();
        }
        if let Some(a) = &self.actions {
            f.new_dataset_builder()
                .with_data(a)
                .create("actions")
                .unwrap();
        }
        if self.rewards_int {
            f.new_dataset_builder()
                .with_data(&Array1::from_elem(self.rows, 1i32))
                .create("rewards")
                .unwrap();
        } else if let Some(r) = &self.rewards_f64 {
            f.new_dataset_builder()
                .with_data(r)
                .create("rewards")
                .unwrap();
        }
        if let Some(t) = &self.terminals {
            f.new_dataset_builder()
                .with_data(t)
                .create("terminals")
                .unwrap();
        }
        if let Some(t) = &self.timeouts {
            f.new_dataset_builder()
                .with_data(t)
                .create("timeouts")
                .unwrap();
        }
        path
    }
}

fn open_err(path: &Path) -> String {
    let e: DataError =
        Dataset::open(path, "hopper".parse().unwrap()).expect_err("must be rejected");
    let msg = e.to_string();
    assert!(
        msg.contains(&path.display().to_string()),
        "error names the file: {msg}"
    );
    msg
}

#[test]
fn sac_hopper_slices_load_and_split() {
    // (file, episodes, transitions, unfinished tail) as data/test-slices/README.md records them
    for (name, episodes, rows, tail) in [
        ("hopper-sac-medium.hdf5", 53, 15_094, 100),
        ("hopper-sac-best.hdf5", 30, 14_160, 100),
        ("hopper-sac-replay.hdf5", 365, 15_040, 95),
    ] {
        let d = Dataset::open(&test_data().join(name), TaskChoice::Auto).unwrap();
        assert_eq!(
            (d.task.name.as_str(), d.obs_dim, d.act_dim, d.len()),
            ("hopper", 11, 3, rows),
            "{name}"
        );
        let t = d.trajectories().unwrap();
        assert_eq!(
            t.len(),
            episodes,
            "{name}: episodes as in data/test-slices/README.md"
        );
        assert_eq!(t.dropped_tail, tail, "{name}: its unfinished tail");
        let r = Report::new(&d).unwrap();
        assert!(
            r.normalised[0] >= 0.0 && r.normalised[2] <= 100.0,
            "{name}: {:?}",
            r.normalised
        );
    }
}

#[test]
fn float64_rewards_and_missing_timeouts_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let mut f = Fixture::valid();
    let d = Dataset::open(&f.write(dir.path(), "hopper-a.hdf5"), TaskChoice::Auto).unwrap();
    assert_eq!(d.trajectories().unwrap().ranges, vec![0..4, 4..8]);
    f.timeouts = None; // kitchen files have none
    let d = Dataset::open(&f.write(dir.path(), "hopper-b.hdf5"), TaskChoice::Auto).unwrap();
    assert_eq!(d.trajectories().unwrap().ranges, vec![0..4]);
}

#[test]
fn missing_key_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut f = Fixture::valid();
    f.actions = None;
    let msg = open_err(&f.write(dir.path(), "x.hdf5"));
    assert!(msg.contains("missing key `actions`"), "{msg}");
}

#[test]
fn wrong_shape_names_the_key_and_the_shapes() {
    let dir = tempfile::tempdir().unwrap();
    let mut f = Fixture::valid();
    f.actions = Some(Array2::from_elem((9, 2), 0.0));
    let msg = open_err(&f.write(dir.path(), "x.hdf5"));
    assert!(
        msg.contains("`actions`") && msg.contains("[9, 2]") && msg.contains("(10, width)"),
        "{msg}"
    );
}

#[test]
fn wrong_dtype_names_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let mut f = Fixture::valid();
    f.rewards_int = true;
    let msg = open_err(&f.write(dir.path(), "x.hdf5"));
    assert!(
        msg.contains("`rewards`") && msg.contains("float32 or float64"),
        "{msg}"
    );
}

#[test]
fn nan_and_inf_name_the_key_and_row() {
    let dir = tempfile::tempdir().unwrap();
    let mut f = Fixture::valid();
    f.obs.as_mut().unwrap()[[6, 1]] = f32::NAN;
    let msg = open_err(&f.write(dir.path(), "nan.hdf5"));
    assert!(
        msg.contains("`observations`") && msg.contains("row 6"),
        "{msg}"
    );
    let mut f = Fixture::valid();
    f.rewards_f64.as_mut().unwrap()[2] = f64::INFINITY;
    let msg = open_err(&f.write(dir.path(), "inf.hdf5"));
    assert!(msg.contains("`rewards`") && msg.contains("row 2"), "{msg}");
}

#[test]
fn empty_dataset_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let f = Fixture {
        rows: 0,
        obs: Some(Array2::zeros((0, 3))),
        actions: Some(Array2::zeros((0, 2))),
        rewards_f64: Some(Array1::zeros(0)),
        rewards_int: false,
        terminals: Some(Array1::from_elem(0, false)),
        timeouts: Some(Array1::from_elem(0, false)),
    };
    let msg = open_err(&f.write(dir.path(), "empty.hdf5"));
    assert!(msg.contains("empty"), "{msg}");
}

#[test]
fn no_complete_trajectory_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let mut f = Fixture::valid();
    f.terminals = Some(Array1::from_elem(10, false));
    f.timeouts = Some(Array1::from_elem(10, false));
    let path = f.write(dir.path(), "x.hdf5");
    let d = Dataset::open(&path, "hopper".parse().unwrap()).unwrap();
    let msg = d.trajectories().unwrap_err().to_string();
    assert!(
        msg.contains("no complete trajectory") && msg.contains("x.hdf5"),
        "{msg}"
    );
}

#[test]
fn truncated_file_is_an_hdf5_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let path = Fixture::valid().write(dir.path(), "whole.hdf5");
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.hdf5");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let msg = open_err(&cut);
    assert!(msg.contains("cannot read HDF5"), "{msg}");
    let garbage = dir.path().join("garbage.hdf5");
    std::fs::write(&garbage, b"not an hdf5 file").unwrap();
    assert!(open_err(&garbage).contains("cannot read HDF5"));
}

#[test]
fn unknown_task_and_unknown_minari_layout_are_explained() {
    let dir = tempfile::tempdir().unwrap();
    let path = Fixture::valid().write(dir.path(), "mystery.hdf5");
    let msg = Dataset::open(&path, TaskChoice::Auto)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("data.task"), "{msg}");
    let minari = dir.path().join("some-dataset-v0");
    std::fs::create_dir_all(minari.join("data")).unwrap();
    std::fs::write(minari.join("data/metadata.json"), "{}").unwrap();
    let msg = Dataset::open(&minari, "hopper".parse().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("unknown Minari layout") && msg.contains("main_data.hdf5"),
        "{msg}"
    );
    // a main_data.hdf5 whose episodes are not episode_{i} groups
    Fixture::valid().write(&minari.join("data"), "main_data.hdf5");
    let msg = Dataset::open(&minari, "hopper".parse().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("unknown Minari layout") && msg.contains("episode_"),
        "{msg}"
    );
}
