//! The one pyo3 boundary of `wt`: the embedded interpreter's set-up and [`PyEnv`], a Gymnasium
//! environment behind plain Rust types. No file outside this module imports pyo3; its submodule
//! `mujoco` steps supported envs' physics from Rust ([`EnvBackend::Mujoco`]).
//!
//! Each method takes the GIL for its own duration (as tch-rs's `GymEnv` does), so a [`PyEnv`] can
//! live on any thread and Python exceptions become [`EnvError`] at the call that raised them.
//! Observations come out through the buffer protocol (no Python float per value), actions go in
//! as lists; numpy's C API (and its build-time headers) stays out of the build.

use std::sync::{Mutex, OnceLock};

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use pyo3::IntoPyObjectExt;

use control::EnvBackend;

use crate::error::EnvError;
use crate::venv::Venv;

mod mujoco;

/// Set once the interpreter sees the venv; read by error messages that name it.
static VENV: OnceLock<Venv> = OnceLock::new();
/// Serialises the first set-up. Taken before the GIL, never while holding it, so it cannot deadlock
/// against a thread that holds the GIL.
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// Makes the embedded interpreter this venv's Python; idempotent.
///
/// Every function of this module calls it first, so callers need not, but calling it early gives
/// a clear error before any other work starts. A failure is not cached: fixing `WT_VENV` and
/// calling again works (unless the interpreter had already started).
pub fn init_python() -> Result<(), EnvError> {
    if VENV.get().is_some() {
        return Ok(());
    }
    // A poisoned lock only means another thread panicked during set-up; the check below redoes it.
    let _guard = INIT_LOCK.lock().unwrap_or_else(|p| p.into_inner());
    if VENV.get().is_some() {
        return Ok(());
    }
    let venv = Venv::locate()?;
    // Before start-up: a venv of another Python version would hand this libpython a foreign stdlib.
    let embedded = linked_python_version();
    if embedded != venv.major_minor() {
        return Err(EnvError::VersionMismatch {
            venv: venv.root.clone(),
            venv_version: venv.version.clone(),
            embedded,
        });
    }
    start_interpreter(&venv)?;
    Python::attach(|py| add_venv_to_path(py, &venv))?;
    // Cannot fail: we hold the lock and checked that it is unset.
    let _ = VENV.set(venv);
    Ok(())
}

/// `X.Y` of the libpython this process loaded (`Py_GetVersion` is valid before start-up).
fn linked_python_version() -> String {
    // SAFETY: Py_GetVersion returns a static NUL-terminated string and needs no interpreter.
    let full = unsafe { std::ffi::CStr::from_ptr(pyo3::ffi::Py_GetVersion()) }.to_string_lossy();
    let number = full.split(' ').next().unwrap_or_default();
    number.split('.').take(2).collect::<Vec<_>>().join(".")
}

/// Starts Python with `program_name = <venv>/bin/python`, unless something already started it.
///
/// pyo3's own start-up leaves the program name to be searched on PATH, so the interpreter takes
/// its prefix (and stdlib) from whichever `python3` comes first there: with /usr/bin first that
/// was Debian's 3.11.2 stdlib under pyenv's 3.11.7 libpython, and numpy failed to import. Given
/// the venv's python, Python reads the venv's pyvenv.cfg exactly as when that binary runs.
fn start_interpreter(venv: &Venv) -> Result<(), EnvError> {
    use pyo3::ffi;
    let failed = |message: String| EnvError::Python {
        context: format!("starting Python for venv {}", venv.root.display()),
        message,
    };
    let program = std::ffi::CString::new(venv.python.as_os_str().as_encoded_bytes())
        .map_err(|_| failed(format!("{} contains a NUL byte", venv.python.display())))?;
    // SAFETY: we hold INIT_LOCK, and every Python use in this crate goes through init_python first,
    // so no other thread starts the interpreter meanwhile. The config is initialised by
    // PyConfig_InitPythonConfig before any field is read, and cleared on every path.
    unsafe {
        if ffi::Py_IsInitialized() != 0 {
            return Ok(());
        }
        let mut config = std::mem::MaybeUninit::<ffi::PyConfig>::uninit();
        ffi::PyConfig_InitPythonConfig(config.as_mut_ptr());
        let mut config = config.assume_init();
        // As pyo3's Py_InitializeEx(0): leave SIGINT and the C stdio to the Rust program.
        config.install_signal_handlers = 0;
        config.configure_c_stdio = 0;
        config.parse_argv = 0;
        let status =
            ffi::PyConfig_SetBytesString(&mut config, &mut config.program_name, program.as_ptr());
        let status = if ffi::PyStatus_Exception(status) != 0 {
            status
        } else {
            ffi::Py_InitializeFromConfig(&config)
        };
        ffi::PyConfig_Clear(&mut config);
        if ffi::PyStatus_Exception(status) != 0 {
            let message = if status.err_msg.is_null() {
                "Py_InitializeFromConfig failed".to_string()
            } else {
                std::ffi::CStr::from_ptr(status.err_msg)
                    .to_string_lossy()
                    .into_owned()
            };
            return Err(failed(message));
        }
        // Start-up leaves this thread holding the GIL; release it as pyo3's start-up does, so that
        // Python::attach works from any thread.
        ffi::PyEval_SaveThread();
    }
    Ok(())
}

/// Puts the venv's site-packages ahead of any other site directory on sys.path. After [`start_interpreter`] the venv's own
/// site set-up has done so already; this covers an interpreter someone else started first.
fn add_venv_to_path(py: Python<'_>, venv: &Venv) -> Result<(), EnvError> {
    let context = format!("adding {} to sys.path", venv.site_packages.display());
    // One dict as globals and locals: a comprehension does not see a separate locals dict.
    let scope = PyDict::new(py);
    scope
        .set_item("site_packages", venv.site_packages.to_string_lossy())
        .map_err(py_err(&context))?;
    // addsitedir also runs the venv's .pth files; it appends, so we move the venv's entries ahead of
    // any other site directory (Debian's dist-packages, ~/.local), which would shadow the venv's
    // pins, but behind the stdlib, which site-packages must not shadow.
    py.run(
        c"import site, sys\n\
          before = list(sys.path)\n\
          site.addsitedir(site_packages)\n\
          ours = [p for p in sys.path if p not in before or p == site_packages]\n\
          rest = [p for p in before if p not in ours]\n\
          site_dirs = [k for k, p in enumerate(rest) if p.rstrip('/').endswith(('site-packages', 'dist-packages'))]\n\
          i = site_dirs[0] if site_dirs else len(rest)\n\
          sys.path[:] = rest[:i] + ours + rest[i:]\n",
        Some(&scope),
        Some(&scope),
    )
    .map_err(py_err(&context))
}

fn import<'py>(py: Python<'py>, module: &str) -> Result<Bound<'py, PyModule>, EnvError> {
    py.import(module).map_err(|e| EnvError::Import {
        module: module.to_string(),
        venv: VENV.get().map(|v| v.root.clone()).unwrap_or_default(),
        message: e.to_string(),
    })
}

/// Maps a Python exception to [`EnvError::Python`]; its `Display` is `Type: message`, no traceback.
fn py_err(context: &str) -> impl FnOnce(PyErr) -> EnvError + '_ {
    move |e| EnvError::Python {
        context: context.to_string(),
        message: e.to_string(),
    }
}

/// One observation. For Dict spaces (the goal-conditioned robotics envs) the three standard keys;
/// for Box spaces `observation` is the flattened array and the goals are `None`.
#[derive(Debug, Clone, PartialEq)]
pub struct Obs {
    /// `obs["observation"]`, or the whole observation of a Box space, flattened.
    pub observation: Vec<f64>,
    /// `obs["achieved_goal"]` of a Dict space, flattened (a Dict of goals in its space's key order).
    pub achieved_goal: Option<Vec<f64>>,
    /// `obs["desired_goal"]` of a Dict space, flattened like `achieved_goal`.
    pub desired_goal: Option<Vec<f64>>,
}

/// What `step` returns, without the info dict.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub obs: Obs,
    /// The environment's reward.
    pub reward: f64,
    /// The MDP ended (goal, fall).
    pub terminated: bool,
    /// The episode was cut (time limit).
    pub truncated: bool,
}

/// A Gymnasium environment made in the embedded interpreter.
#[derive(Debug)]
pub struct PyEnv {
    id: String,
    env: Py<PyAny>,
    numpy: Py<PyModule>,
    /// The action space's dtype, so actions reach the env as the array type it declares.
    act_dtype: Py<PyAny>,
    dict_obs: bool,
    /// `gymnasium.spaces.flatten` with the achieved and desired goal spaces, where those are not
    /// Boxes (FrankaKitchen's goals are a Dict of per-task Boxes); `None` where they are.
    nested_goals: Option<NestedGoals>,
    obs_dim: usize,
    goal_dim: Option<usize>,
    act_dim: usize,
    act_low: Vec<f64>,
    act_high: Vec<f64>,
    /// Time inside `env.step` and in the conversions around it, summed over steps.
    times: StepTimes,
    /// With [`EnvBackend::Mujoco`]: what steps the env instead of `env.step`.
    mujoco: Option<mujoco::MujocoStep>,
}

/// Where [`PyEnv::step`]'s time went, nanoseconds summed over its calls.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepTimes {
    /// Inside the Python `env.step` call (with [`EnvBackend::Mujoco`]: inside `mj_step`).
    pub python_ns: u64,
    /// The same calls' CPU time on the actor's thread (the wall time also holds the turns other
    /// processes took on its core).
    pub python_cpu_ns: u64,
    /// Making the action array, and reading the observation, reward and flags back.
    pub convert_ns: u64,
}

/// What flattens non-Box goal entries of a Dict observation (see [`PyEnv::obs_from_py`]).
#[derive(Debug)]
struct NestedGoals {
    flatten: Py<PyAny>,
    achieved: Option<Py<PyAny>>,
    desired: Option<Py<PyAny>>,
}

impl PyEnv {
    /// `gymnasium.make(id, **kwargs)`. Ids gymnasium does not know are looked up again after
    /// importing `gymnasium_robotics` (PointMaze, AntMaze, FrankaKitchen live there), then, for a
    /// maze id, `ogbench.locomaze` (OGBench's `pointmaze-medium-v0` and the like).
    ///
    /// `kwargs` is a JSON object (or null) of keyword arguments, such as
    /// `{"max_episode_steps": 1000, "continuing_task": true}`.
    pub fn make(id: &str, kwargs: serde_json::Value) -> Result<PyEnv, EnvError> {
        Self::make_with(id, kwargs, EnvBackend::Gymnasium)
    }

    /// [`make`](Self::make), stepped by `backend`. [`EnvBackend::Mujoco`] is refused, saying why,
    /// for an env that `mujoco` does not step (see its table).
    pub fn make_with(
        id: &str,
        kwargs: serde_json::Value,
        backend: EnvBackend,
    ) -> Result<PyEnv, EnvError> {
        init_python()?;
        let kwargs_map = match kwargs {
            serde_json::Value::Null => serde_json::Map::new(),
            serde_json::Value::Object(m) => m,
            other => {
                return Err(EnvError::Unsupported {
                    id: id.to_string(),
                    reason: format!("make kwargs must be a JSON object, got {other}"),
                })
            }
        };
        Python::attach(|py| {
            let gym = import(py, "gymnasium")?;
            let registry = gym
                .getattr("registry")
                .map_err(py_err("gymnasium.registry"))?;
            let known = |r: &Bound<'_, PyAny>| r.contains(id).map_err(py_err("gymnasium.registry"));
            if !known(&registry)? {
                import_robotics(py, &gym)?;
                // OGBench registers its mazes on import (`pointmaze-medium-v0`, ...).
                if !known(&registry)? && id.contains("maze-") {
                    import(py, "ogbench.locomaze")?;
                }
                if !known(&registry)? {
                    return Err(EnvError::UnknownEnv {
                        id: id.to_string(),
                        close: close_ids(py, &registry, id),
                    });
                }
            }

            let context = format!("gymnasium.make(\"{id}\")");
            let kw = PyDict::new(py);
            for (k, v) in &kwargs_map {
                kw.set_item(k, json_to_py(py, v).map_err(py_err(&context))?)
                    .map_err(py_err(&context))?;
            }
            let env = gym
                .call_method("make", (id,), Some(&kw))
                .map_err(py_err(&context))?;
            let numpy = import(py, "numpy")?;
            let mujoco = match backend {
                EnvBackend::Gymnasium => None,
                EnvBackend::Mujoco => Some(
                    mujoco::MujocoStep::new(&env)
                        .map_err(py_err(&format!("{context} for the mujoco backend")))?
                        .map_err(|reason| EnvError::Unsupported {
                            id: id.to_string(),
                            reason: format!(
                                "env_backend `mujoco` cannot step it: {reason}; use `gymnasium`"
                            ),
                        })?,
                ),
            };
            let mut env = Self::from_env(py, id, env, numpy)?;
            env.mujoco = mujoco;
            Ok(env)
        })
    }

    /// Reads the spaces once so `step` can check actions without asking Python.
    fn from_env(
        py: Python<'_>,
        id: &str,
        env: Bound<'_, PyAny>,
        numpy: Bound<'_, PyModule>,
    ) -> Result<PyEnv, EnvError> {
        let unsupported = |reason: String| EnvError::Unsupported {
            id: id.to_string(),
            reason,
        };
        let ctx = format!("reading the spaces of `{id}`");
        let spaces = import(py, "gymnasium.spaces")?;
        let is = |obj: &Bound<'_, PyAny>, class: &str| -> Result<bool, EnvError> {
            obj.is_instance(&spaces.getattr(class).map_err(py_err(&ctx))?)
                .map_err(py_err(&ctx))
        };
        let flat_len = |space: &Bound<'_, PyAny>| -> Result<usize, EnvError> {
            let shape: Vec<usize> = space
                .getattr("shape")
                .and_then(|s| s.extract())
                .map_err(py_err(&ctx))?;
            Ok(shape.iter().product())
        };

        let obs_space = env.getattr("observation_space").map_err(py_err(&ctx))?;
        let (dict_obs, obs_dim, goal_dim, nested_goals) = if is(&obs_space, "Dict")? {
            let sub = |key: &str| -> Result<Option<Bound<'_, PyAny>>, EnvError> {
                let inner = obs_space.getattr("spaces").map_err(py_err(&ctx))?;
                if inner.contains(key).map_err(py_err(&ctx))? {
                    inner.get_item(key).map(Some).map_err(py_err(&ctx))
                } else {
                    Ok(None)
                }
            };
            let observation = sub("observation")?.ok_or_else(|| {
                unsupported("Dict observation space without an `observation` key".into())
            })?;
            let (achieved, desired) = (sub("achieved_goal")?, sub("desired_goal")?);
            // Goals that are not Boxes (a Dict per task) are flattened the way gymnasium does it, in
            // the space's key order, so their width is `flatdim` rather than a shape.
            let mut nested = false;
            for space in achieved.iter().chain(desired.iter()) {
                nested |= !is(space, "Box")?;
            }
            let goal_dim = match &desired {
                Some(space) => Some(
                    spaces
                        .call_method1("flatdim", (space,))
                        .and_then(|d| d.extract())
                        .map_err(py_err(&ctx))?,
                ),
                None => None,
            };
            let nested_goals = if nested {
                Some(NestedGoals {
                    flatten: spaces.getattr("flatten").map_err(py_err(&ctx))?.unbind(),
                    achieved: achieved.map(Bound::unbind),
                    desired: desired.map(Bound::unbind),
                })
            } else {
                None
            };
            (true, flat_len(&observation)?, goal_dim, nested_goals)
        } else if is(&obs_space, "Box")? {
            (false, flat_len(&obs_space)?, None, None)
        } else {
            return Err(unsupported(format!(
                "observation space {obs_space} is neither Box nor Dict"
            )));
        };

        let act_space = env.getattr("action_space").map_err(py_err(&ctx))?;
        if !is(&act_space, "Box")? {
            return Err(unsupported(format!(
                "action space {act_space} is not a Box"
            )));
        }
        let bound = |name: &str| -> Result<Vec<f64>, EnvError> {
            let arr = act_space.getattr(name).map_err(py_err(&ctx))?;
            to_vec(&numpy, &arr).map_err(py_err(&ctx))
        };
        let (act_low, act_high) = (bound("low")?, bound("high")?);
        let act_dtype = act_space.getattr("dtype").map_err(py_err(&ctx))?;
        Ok(PyEnv {
            id: id.to_string(),
            env: env.unbind(),
            numpy: numpy.unbind(),
            act_dtype: act_dtype.unbind(),
            dict_obs,
            nested_goals,
            obs_dim,
            goal_dim,
            act_dim: act_low.len(),
            act_low,
            act_high,
            times: StepTimes::default(),
            mujoco: None,
        })
    }

    /// `env.reset(seed=seed, options=options)`; `options` is a JSON object or null, for example
    /// `{"reset_cell": [1, 1], "goal_cell": [7, 9]}` for the mazes.
    pub fn reset(
        &mut self,
        seed: Option<u64>,
        options: serde_json::Value,
    ) -> Result<Obs, EnvError> {
        self.reset_reading(seed, options, None).map(|(obs, _)| obs)
    }

    /// [`reset`](Self::reset), with the reset's `info[key]` flattened (`None` where `info` has no
    /// such key): OGBench hands the episode's goal out there.
    pub fn reset_with_info(
        &mut self,
        seed: Option<u64>,
        options: serde_json::Value,
        key: &str,
    ) -> Result<(Obs, Option<Vec<f64>>), EnvError> {
        self.reset_reading(seed, options, Some(key))
    }

    fn reset_reading(
        &mut self,
        seed: Option<u64>,
        options: serde_json::Value,
        info_key: Option<&str>,
    ) -> Result<(Obs, Option<Vec<f64>>), EnvError> {
        Python::attach(|py| {
            let context = format!("{}: reset(seed={seed:?}, options={options})", self.id);
            let kw = PyDict::new(py);
            kw.set_item("seed", seed).map_err(py_err(&context))?;
            kw.set_item(
                "options",
                json_to_py(py, &options).map_err(py_err(&context))?,
            )
            .map_err(py_err(&context))?;
            let out = self
                .env
                .bind(py)
                .call_method("reset", (), Some(&kw))
                .map_err(py_err(&context))?;
            let obs = out.get_item(0).map_err(py_err(&context))?;
            let obs = self.obs_from_py(&obs).map_err(py_err(&context))?;
            if let Some(stepper) = &mut self.mujoco {
                stepper.on_reset(&obs);
            }
            let Some(key) = info_key else {
                return Ok((obs, None));
            };
            let info = out.get_item(1).map_err(py_err(&context))?;
            let entry = if info.contains(key).map_err(py_err(&context))? {
                let value = info.get_item(key).map_err(py_err(&context))?;
                Some(to_vec(self.numpy.bind(py), &value).map_err(py_err(&context))?)
            } else {
                None
            };
            Ok((obs, entry))
        })
    }

    /// `numpy.random.seed(seed mod 2^32)`: for envs that draw from numpy's global generator
    /// rather than from the one `reset(seed=...)` seeds (OGBench's mazes).
    pub fn seed_global_numpy(&self, seed: u64) -> Result<(), EnvError> {
        Python::attach(|py| {
            self.numpy
                .bind(py)
                .getattr("random")
                .and_then(|r| r.call_method1("seed", ((seed % (1 << 32)) as u32,)))
                .map(drop)
                .map_err(py_err(&format!("{}: numpy.random.seed({seed})", self.id)))
        })
    }

    /// `env.step(action)`; the action must have [`act_dim`](Self::act_dim) components.
    pub fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        if action.len() != self.act_dim {
            return Err(EnvError::ActionLength {
                id: self.id.clone(),
                expected: self.act_dim,
                got: action.len(),
            });
        }
        if let Some(stepper) = &mut self.mujoco {
            if !stepper.has_reset() {
                return Err(EnvError::NoEpisode {
                    id: self.id.clone(),
                });
            }
            return Python::attach(|py| {
                stepper
                    .step(py, action, &mut self.times)
                    .map_err(py_err(&format!("{}: mj_step", self.id)))
            });
        }
        Python::attach(|py| {
            let mut step = || -> PyResult<Step> {
                let t0 = std::time::Instant::now();
                let numpy = self.numpy.bind(py);
                let arr =
                    numpy.call_method1("asarray", (action.to_vec(), self.act_dtype.bind(py)))?;
                let t1 = std::time::Instant::now();
                let cpu = procs::thread_cpu_ns();
                let out = self.env.bind(py).call_method1("step", (arr,))?;
                self.times.python_cpu_ns += procs::thread_cpu_ns() - cpu;
                let t2 = std::time::Instant::now();
                let step = Step {
                    obs: self.obs_from_py(&out.get_item(0)?)?,
                    reward: out.get_item(1)?.extract()?,
                    // numpy.bool_ is not a Python bool; truthiness accepts both.
                    terminated: out.get_item(2)?.is_truthy()?,
                    truncated: out.get_item(3)?.is_truthy()?,
                };
                self.times.python_ns += (t2 - t1).as_nanos() as u64;
                self.times.convert_ns += ((t1 - t0) + t2.elapsed()).as_nanos() as u64;
                Ok(step)
            };
            step().map_err(|e| EnvError::Python {
                context: format!("{}: step", self.id),
                message: e.to_string(),
            })
        })
    }

    fn obs_from_py(&self, obs: &Bound<'_, PyAny>) -> PyResult<Obs> {
        let numpy = self.numpy.bind(obs.py());
        if !self.dict_obs {
            return Ok(Obs {
                observation: to_vec(numpy, obs)?,
                achieved_goal: None,
                desired_goal: None,
            });
        }
        let py = obs.py();
        let key = |k: &str, space: Option<&Py<PyAny>>| -> PyResult<Option<Vec<f64>>> {
            if !obs.contains(k)? {
                return Ok(None);
            }
            let value = obs.get_item(k)?;
            match (&self.nested_goals, space) {
                (Some(nested), Some(space)) => {
                    let flat = nested.flatten.bind(py).call1((space.bind(py), value))?;
                    Ok(Some(to_vec(numpy, &flat)?))
                }
                _ => Ok(Some(to_vec(numpy, &value)?)),
            }
        };
        let (achieved, desired) = match &self.nested_goals {
            Some(n) => (n.achieved.as_ref(), n.desired.as_ref()),
            None => (None, None),
        };
        Ok(Obs {
            observation: to_vec(numpy, &obs.get_item("observation")?)?,
            achieved_goal: key("achieved_goal", achieved)?,
            desired_goal: key("desired_goal", desired)?,
        })
    }

    /// Where its steps' time went so far.
    pub fn step_times(&self) -> StepTimes {
        self.times
    }

    /// What steps it.
    pub fn backend(&self) -> EnvBackend {
        if self.mujoco.is_some() {
            EnvBackend::Mujoco
        } else {
            EnvBackend::Gymnasium
        }
    }

    /// The id it was made with.
    pub fn id(&self) -> &str {
        &self.id
    }
    /// Length of [`Obs::observation`].
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// Length of [`Obs::desired_goal`], for Dict spaces that have one.
    pub fn goal_dim(&self) -> Option<usize> {
        self.goal_dim
    }
    /// Number of action components.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }
    /// The action space's lower bounds.
    pub fn act_low(&self) -> &[f64] {
        &self.act_low
    }
    /// The action space's upper bounds.
    pub fn act_high(&self) -> &[f64] {
        &self.act_high
    }
}

impl Drop for PyEnv {
    fn drop(&mut self) {
        // Releases MuJoCo's model and any renderer. `try_attach` because at process exit the
        // interpreter may already be finalising; a failing close has no one left to report to.
        let _ = Python::try_attach(|py| {
            let _ = self.env.bind(py).call_method0("close");
        });
    }
}

/// Imports gymnasium_robotics, which registers its envs on import (`register_envs` only documents it).
fn import_robotics(py: Python<'_>, gym: &Bound<'_, PyModule>) -> Result<(), EnvError> {
    // gymnasium_robotics 1.4.2 prints an Adroit-only notice to stderr on import; our callers print
    // nothing unasked, so stderr is captured for the import and the notice dropped.
    let sys = import(py, "sys")?;
    let ctx = "redirecting sys.stderr while importing gymnasium_robotics";
    let saved = sys.getattr("stderr").map_err(py_err(ctx))?;
    let sink = import(py, "io")?
        .call_method0("StringIO")
        .map_err(py_err(ctx))?;
    sys.setattr("stderr", sink).map_err(py_err(ctx))?;
    let robotics = import(py, "gymnasium_robotics");
    sys.setattr("stderr", saved).map_err(py_err(ctx))?;
    gym.call_method1("register_envs", (robotics?,))
        .map_err(py_err("gymnasium.register_envs(gymnasium_robotics)"))?;
    Ok(())
}

/// Up to three registered ids close to `id`, for the unknown-id message; empty if that fails.
fn close_ids(py: Python<'_>, registry: &Bound<'_, PyAny>, id: &str) -> Vec<String> {
    let lookup = || -> PyResult<Vec<String>> {
        let keys = PyList::new(
            py,
            registry
                .call_method0("keys")?
                .try_iter()?
                .collect::<PyResult<Vec<_>>>()?,
        )?;
        py.import("difflib")?
            .call_method1("get_close_matches", (id, keys, 3))?
            .extract()
    };
    lookup().unwrap_or_default()
}

/// A numpy array (or anything `numpy.ravel` takes) as a flat `Vec<f64>`, in C order. Float64
/// and float32 arrays (MuJoCo's observations) are read straight from their buffer; anything else
/// goes through `numpy.ravel(...).tolist()`, a Python float object per value.
fn to_vec(numpy: &Bound<'_, PyModule>, arr: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    use pyo3::buffer::PyBuffer;
    if let Ok(buf) = PyBuffer::<f64>::get(arr) {
        return buf.to_vec(arr.py());
    }
    if let Ok(buf) = PyBuffer::<f32>::get(arr) {
        return Ok(buf.to_vec(arr.py())?.into_iter().map(f64::from).collect());
    }
    numpy
        .call_method1("ravel", (arr,))?
        .call_method0("tolist")?
        .extract()
}

fn json_to_py<'py>(py: Python<'py>, value: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    match value {
        Value::Null => Ok(py.None().into_bound(py)),
        Value::Bool(b) => b.into_bound_py_any(py),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_bound_py_any(py),
            (None, Some(u)) => u.into_bound_py_any(py),
            // Neither fits an integer, so serde_json holds it as f64.
            _ => n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py),
        },
        Value::String(s) => s.into_bound_py_any(py),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(json_to_py(py, item)?)?;
            }
            Ok(list.into_any())
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (k, v) in map {
                dict.set_item(k, json_to_py(py, v)?)?;
            }
            Ok(dict.into_any())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn missing_module_names_module_and_venv() {
        init_python().unwrap();
        let err = Python::attach(|py| {
            ["gymnasium", "wt_no_such_module"]
                .iter()
                .try_for_each(|m| import(py, m).map(drop))
        })
        .unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, EnvError::Import { .. }), "{msg}");
        assert!(
            msg.contains("wt_no_such_module") && msg.contains("venv"),
            "{msg}"
        );
        assert!(
            msg.contains(&VENV.get().unwrap().root.display().to_string()),
            "{msg}"
        );
    }

    #[test]
    fn interpreter_is_the_venvs_python() {
        init_python().unwrap();
        let venv = VENV.get().unwrap();
        let (prefix, first_site): (String, String) = Python::attach(|py| -> PyResult<_> {
            let sys = py.import("sys")?;
            let entries: Vec<String> = sys.getattr("path")?.extract()?;
            let first_site = entries
                .into_iter()
                .find(|p| p.ends_with("-packages"))
                .unwrap_or_default();
            Ok((sys.getattr("prefix")?.extract()?, first_site))
        })
        .unwrap();
        // Every Python use in this test binary goes through init_python, so we started it.
        assert_eq!(prefix, venv.root.to_string_lossy());
        assert_eq!(first_site, venv.site_packages.to_string_lossy());
    }

    #[test]
    fn unknown_env_id_is_named() {
        let err = PyEnv::make("PointMaze_Huge-v3", json!({})).unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(err, EnvError::UnknownEnv { .. }) && msg.contains("PointMaze_Huge-v3"),
            "{msg}"
        );
    }

    #[test]
    fn point_maze_spaces_reset_and_step() {
        let mut env = PyEnv::make("PointMaze_UMaze-v3", json!({"continuing_task": true})).unwrap();
        assert_eq!(
            (env.obs_dim(), env.goal_dim(), env.act_dim()),
            (4, Some(2), 2)
        );
        assert_eq!(
            (env.act_low(), env.act_high()),
            (&[-1.0, -1.0][..], &[1.0, 1.0][..])
        );

        let obs = env
            .reset(Some(3), json!({"reset_cell": [1, 1], "goal_cell": [3, 1]}))
            .unwrap();
        // Cell (1, 1) of the 5x5 U-maze is centred at (-1, 1); reset adds at most 0.25 per axis.
        assert!(
            (obs.observation[0] + 1.0).abs() <= 0.25 && (obs.observation[1] - 1.0).abs() <= 0.25,
            "{obs:?}"
        );
        assert_eq!(obs.achieved_goal.as_deref(), Some(&obs.observation[..2]));

        let step = env.step(&[1.0, 0.0]).unwrap();
        assert!(
            step.obs.observation[2] > 0.0,
            "pushing +x gives +x velocity: {step:?}"
        );
        assert!(!step.terminated && !step.truncated);

        let err = env.step(&[1.0]).unwrap_err();
        assert!(
            matches!(
                err,
                EnvError::ActionLength {
                    expected: 2,
                    got: 1,
                    ..
                }
            ),
            "{err}"
        );
        // The env's own assertion (goal in a wall) comes back as a Python error with context.
        let err = env.reset(None, json!({"goal_cell": [0, 0]})).unwrap_err();
        assert!(
            matches!(err, EnvError::Python { .. }) && err.to_string().contains("reset"),
            "{err}"
        );
    }
}
