//! `cloth_gpu._native`: the Rust side of the Python package. A thin layer over the library:
//! [`NativeEnv`] wraps [`cloth_gpu::env::SmoothingEnv`] (the Gymnasium vector env in
//! `cloth_gpu/vector_env.py` is built on it) and [`read_png`] decodes a dataset's PNGs at their
//! full bit depth. Arrays go to numpy without a copy (each is one buffer made once in Rust); every
//! simulating call releases the GIL.

use cloth_gpu::config::{Config, Preset};
use cloth_gpu::env::{EnvAction, EnvSpec, SmoothingEnv, ACTION_DIM, MAX_LIFT_M};
use cloth_gpu::episode::Stepper;
use cloth_gpu::infra::gpu_context::{AdapterChoice, GpuContext};
use cloth_gpu::render::Shading;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::sync::{Mutex, OnceLock};

/// A file that could not be read is an `OSError`, input refused a `ValueError`; anything else
/// failed while running.
fn py_err(e: cloth_gpu::Error) -> PyErr {
    if matches!(e, cloth_gpu::Error::Io { .. }) {
        PyOSError::new_err(e.to_string())
    } else if e.is_input() || matches!(e, cloth_gpu::Error::InvalidArgument(_)) {
        PyValueError::new_err(e.to_string())
    } else {
        PyRuntimeError::new_err(e.to_string())
    }
}

/// One wgpu context per process, shared by every env (and alive until the process ends: an env
/// borrows it for as long as it lives).
fn context(adapter: AdapterChoice) -> PyResult<&'static GpuContext> {
    static CTX: OnceLock<(AdapterChoice, &'static GpuContext)> = OnceLock::new();
    static MAKING: Mutex<()> = Mutex::new(());
    let _guard = MAKING.lock().map_err(|_| PyRuntimeError::new_err("the GPU context's lock is poisoned"))?;
    if let Some((choice, ctx)) = CTX.get() {
        if *choice != adapter && adapter != AdapterChoice::Auto {
            return Err(PyValueError::new_err(format!(
                "this process already opened the {:?} adapter: one adapter per process",
                choice
            )));
        }
        return Ok(ctx);
    }
    let ctx: &'static GpuContext = Box::leak(Box::new(GpuContext::new(adapter).map_err(py_err)?));
    // What "auto" opened, so that a later env asking for that adapter by name is not refused.
    let opened = if ctx.is_software() { AdapterChoice::Cpu } else { AdapterChoice::Gpu };
    Ok(CTX.get_or_init(|| (opened, ctx)).1)
}

/// A keyword's value as one of the library's lowercase names (serde's spelling of the enum).
fn parse<T: serde::de::DeserializeOwned>(what: &str, value: &str, choices: &str) -> PyResult<T> {
    serde_json::from_value(serde_json::Value::String(value.to_string()))
        .map_err(|_| PyValueError::new_err(format!("{what} must be one of {choices}, not {value:?}")))
}

fn parse_adapter(value: &str) -> PyResult<AdapterChoice> {
    match value {
        "auto" => Ok(AdapterChoice::Auto),
        "gpu" => Ok(AdapterChoice::Gpu),
        "cpu" => Ok(AdapterChoice::Cpu),
        v => Err(PyValueError::new_err(format!("adapter must be one of auto, gpu, cpu, not {v:?}"))),
    }
}

/// `num_envs` smoothing episodes stepped together (see `cloth_gpu.SmoothingVectorEnv`).
#[pyclass(module = "cloth_gpu._native")]
struct NativeEnv {
    env: SmoothingEnv<'static>,
}

#[pymethods]
impl NativeEnv {
    #[new]
    #[pyo3(signature = (
        num_envs, *, preset = None, pushes = None, image_size = None, aux = false, max_steps = 5,
        success_coverage = 0.95, stepper = "auto", shading = None, config = None, adapter = "auto"
    ))]
    #[allow(clippy::too_many_arguments)] // Python's keyword arguments, each with its default
    fn new(
        py: Python<'_>,
        num_envs: usize,
        preset: Option<&str>,
        pushes: Option<u32>,
        image_size: Option<u32>,
        aux: bool,
        max_steps: u32,
        success_coverage: f32,
        stepper: &str,
        shading: Option<&str>,
        config: Option<std::path::PathBuf>,
        adapter: &str,
    ) -> PyResult<Self> {
        let spec = EnvSpec {
            config: Config::load(config.as_deref()).map_err(py_err)?,
            preset: preset.map(|p| parse::<Preset>("preset", p, "paper, random")).transpose()?,
            shading: shading.map(|s| parse::<Shading>("shading", s, "flat, smooth")).transpose()?,
            pushes,
            size: image_size,
            aux,
            max_steps,
            success_coverage,
            stepper: parse::<Stepper>("stepper", stepper, "auto, gpu, cpu")?,
        };
        // Reject the settings before the adapter opens (seconds on a software one).
        let side = spec.resolved().map_err(py_err)?.render.size;
        if side < 16 {
            return Err(PyValueError::new_err(format!("image_size must be at least 16 px, not {side}")));
        }
        let adapter = parse_adapter(adapter)?;
        let ctx = py.detach(|| context(adapter))?;
        let env = py.detach(|| SmoothingEnv::new(ctx, spec, num_envs)).map_err(py_err)?;
        Ok(Self { env })
    }

    /// Starts every env's first episode: env i shows sample i of `generate --seed seed`.
    fn reset(&mut self, py: Python<'_>, seed: u64) -> PyResult<()> {
        let env = &mut self.env;
        py.detach(|| env.reset(seed)).map_err(py_err)
    }

    /// Executes one action per env, `actions` of shape (num_envs, 5), float32; returns (reward,
    /// terminated, truncated, reset), one entry per env. A refused batch changes nothing.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let a = actions.as_array();
        let n = self.env.num_envs();
        if a.shape() != [n, ACTION_DIM] {
            return Err(PyValueError::new_err(format!(
                "actions have shape {:?}: expected ({n}, {ACTION_DIM}), one action per env",
                a.shape()
            )));
        }
        let acts: Vec<EnvAction> = a.rows().into_iter().map(|r| std::array::from_fn(|j| r[j])).collect();
        let env = &mut self.env;
        let out = py.detach(|| env.step(&acts)).map_err(py_err)?;
        Ok((
            out.reward.into_pyarray(py),
            out.terminated.into_pyarray(py),
            out.truncated.into_pyarray(py),
            out.reset.into_pyarray(py),
        ))
    }

    /// The supervisor's action for every env's state, shape (num_envs, 5).
    fn expert_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let env = &self.env;
        let acts = py.detach(|| env.expert_actions()).map_err(py_err)?;
        let flat: Vec<f32> = acts.into_iter().flatten().collect();
        flat.into_pyarray(py).reshape([self.env.num_envs(), ACTION_DIM])
    }

    /// Every env's image, (num_envs, H, W, 3) uint8.
    fn rgb<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyUntypedArray>> {
        let s = self.env.size() as usize;
        let v = self.env.rgb().map_err(py_err)?;
        Ok(v.into_pyarray(py).reshape([self.env.num_envs(), s, s, 3])?.as_untyped().clone())
    }

    /// Every env's depth along the optical axis, m, (num_envs, H, W) float32.
    fn depth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyUntypedArray>> {
        let s = self.env.size() as usize;
        let v = self.env.depth().map_err(py_err)?;
        Ok(v.into_pyarray(py).reshape([self.env.num_envs(), s, s])?.as_untyped().clone())
    }

    /// Every env's cloth mask, 1 on the cloth, (num_envs, H, W) uint8.
    fn mask<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyUntypedArray>> {
        let s = self.env.size() as usize;
        let v = self.env.mask().map_err(py_err)?;
        Ok(v.into_pyarray(py).reshape([self.env.num_envs(), s, s])?.as_untyped().clone())
    }

    /// Every env's coverage now (the cloth's area seen from above over its flat area).
    fn coverage<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.env.coverage().to_vec().into_pyarray(py)
    }

    /// Every env's sample id in its seed's stream (what `generate` names the sample).
    fn sample_ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.env.sample_ids().to_vec().into_pyarray(py)
    }

    /// Every env's steps in its current episode.
    fn steps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.env.steps().to_vec().into_pyarray(py)
    }

    /// Every env's health flags after its last simulated motion ("" when healthy).
    fn health_flags(&self) -> Vec<String> {
        self.env.health_flags()
    }

    /// Wall time the last reset or step spent (simulating, rendering), s.
    fn timing(&self) -> (f64, f64) {
        self.env.timing()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    #[getter]
    fn image_size(&self) -> u32 {
        self.env.size()
    }

    /// Who steps the simulation ("gpu" or "cpu"), once "auto" is decided.
    #[getter]
    fn stepper(&self) -> &'static str {
        self.env.stepper().name()
    }
}

/// Decodes an 8- or 16-bit grey, grey-alpha, RGB or RGBA PNG (what the dataset writes) at its
/// bit depth: (H, W) or (H, W, C), uint8 or uint16 (Pillow reads a 16-bit RGB PNG as 8 bits).
/// Palette and 1-, 2- or 4-bit images are refused.
#[pyfunction]
fn read_png<'py>(py: Python<'py>, path: std::path::PathBuf) -> PyResult<Bound<'py, PyUntypedArray>> {
    let (buf, info) = py.detach(|| cloth_gpu::infra::png::read_png(&path)).map_err(py_err)?;
    if info.color_type == png::ColorType::Indexed {
        return Err(PyValueError::new_err(format!("{}: a palette PNG, not one the dataset writes", path.display())));
    }
    let (h, w, c) = (info.height as usize, info.width as usize, info.color_type.samples());
    let shape: Vec<usize> = if c == 1 { vec![h, w] } else { vec![h, w, c] };
    Ok(match info.bit_depth {
        png::BitDepth::Sixteen => {
            let v: Vec<u16> = buf.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
            v.into_pyarray(py).reshape(shape)?.as_untyped().clone()
        }
        png::BitDepth::Eight => buf.into_pyarray(py).reshape(shape)?.as_untyped().clone(),
        d => return Err(PyValueError::new_err(format!("{}: unexpected bit depth {d:?}", path.display()))),
    })
}

/// The height channel a policy on rgb+depth sees (`dataset::outputs::height_channel`): each
/// pixel's height above the farthest point in view in 0.2 mm steps, uint8 (H, W), from one depth
/// image in metres, float32 (H, W).
#[pyfunction]
fn height_channel<'py>(py: Python<'py>, depth: PyReadonlyArray2<'py, f32>) -> PyResult<Bound<'py, PyUntypedArray>> {
    let shape = depth.shape().to_vec();
    let h = cloth_gpu::dataset::outputs::height_channel(depth.as_slice()?);
    Ok(h.into_pyarray(py).reshape(shape)?.as_untyped().clone())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativeEnv>()?;
    m.add_function(wrap_pyfunction!(read_png, m)?)?;
    m.add_function(wrap_pyfunction!(height_channel, m)?)?;
    m.add("ACTION_DIM", ACTION_DIM)?;
    m.add("MAX_LIFT_M", MAX_LIFT_M)?;
    m.add("DEPTH_UNIT_M", cloth_gpu::dataset::outputs::DEPTH_UNIT_M)?;
    // One source for what the Python side mirrors: output folders, the grasps' lifts.
    let folders = pyo3::types::PyDict::new(m.py());
    for kind in cloth_gpu::dataset::Output::ALL {
        folders.set_item(kind.name(), kind.dir())?;
    }
    m.add("OUTPUT_FOLDERS", folders)?;
    m.add("SUPERVISOR_LIFTS", cloth_gpu::sim::scenario::SUPERVISOR_LIFTS.to_vec())?;
    Ok(())
}
