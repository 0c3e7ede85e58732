//! `uoais._native`: the Rust side of the Python package. It takes and gives plain buffers
//! (bytes + shapes); `uoais/__init__.py` does the numpy conversions and checks, so this crate
//! needs no numpy headers and builds one abi3 wheel for every CPython >= 3.10.
//!
//! Inference runs with the GIL released (`Python::detach`), so Python threads calling one or
//! several predictors run concurrently.

use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use uoais::config::yaml::resolve_config;
use uoais::DEFAULT_MODEL;
use uoais::structures::BitMask;
use uoais::{
    check_pair, depth_from_values, output, AmodalInstances, DepthImage, DepthOptions, DepthScale, Foreground, InputError,
    PredictOptions, Predictor, RgbImage, StageTimer, Trace,
};

/// The library's input message, with the command-line flags it names spelled as this
/// package's arguments.
fn input_error(e: InputError) -> PyErr {
    let mut msg = e
        .to_string()
        .replace("use --depth-scale 1000 for metres, or the factor that converts to mm", "pass depth_unit='m' for metres, or depth_unit=<mm per unit>")
        .replace("use --depth-scale to accept it", "pass depth_unit=<mm per unit> to accept it");
    if matches!(e, InputError::NonFinite { .. }) {
        msg += " (nan_as_invalid=True)";
    }
    PyValueError::new_err(msg)
}

fn runtime(e: anyhow::Error) -> PyErr {
    PyRuntimeError::new_err(format!("{e:#}"))
}

fn value(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(format!("{e:#}"))
}

/// The thread count of this process (rayon's global pool and candle's `RAYON_NUM_THREADS` can
/// be set once per process).
static THREADS: OnceLock<usize> = OnceLock::new();

fn set_threads(n: Option<usize>) -> PyResult<usize> {
    let cores = std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1);
    let want = n.unwrap_or(cores);
    if want == 0 || want > 4 * cores {
        return Err(PyValueError::new_err(format!("threads must be within 1..={} on this machine ({cores} cores), got {want}", 4 * cores)));
    }
    let got = *THREADS.get_or_init(|| {
        // Before any tensor work: candle sizes its pools from this variable.
        std::env::set_var("RAYON_NUM_THREADS", want.to_string());
        let _ = rayon::ThreadPoolBuilder::new().num_threads(want).build_global();
        want
    });
    Ok(got)
}

/// One loaded model.
#[pyclass(frozen, module = "uoais._native")]
struct NativePredictor {
    predictor: Predictor,
    cgnet: Option<Foreground>,
    config: String,
    threads: usize,
}

/// An array handed over from Python: row-major bytes and its (H, W).
type Buf<'a> = (&'a [u8], usize, usize);

fn rgb_image(rgb: Option<Buf>) -> PyResult<Option<RgbImage>> {
    let Some((bytes, h, w)) = rgb else { return Ok(None) };
    RgbImage::new(h, w, bytes.to_vec()).map(Some).map_err(|e| PyValueError::new_err(format!("rgb: {e}")))
}

/// Depth values as millimetres: `dtype` is the numpy dtype's name (uint16, uint8, float32),
/// `mm_per_unit` the factor (None: millimetres, with the library's unit checks).
fn depth_image(depth: Buf, dtype: &str, mm_per_unit: Option<f32>, nan_as_invalid: bool) -> PyResult<DepthImage> {
    let (bytes, h, w) = depth;
    let (values, eight_bit): (Vec<f32>, bool) = match dtype {
        "uint16" => (bytes.chunks_exact(2).map(|c| u16::from_ne_bytes([c[0], c[1]]) as f32).collect(), false),
        "uint8" => (bytes.iter().map(|&v| v as f32).collect(), true),
        "float32" => (bytes.chunks_exact(4).map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]])).collect(), false),
        other => return Err(PyValueError::new_err(format!("depth dtype {other} is not supported (uint16 millimetres, or float32 with depth_unit)"))),
    };
    let scale = match mm_per_unit {
        None => DepthScale::Auto,
        Some(f) if f.is_finite() && f > 0.0 => DepthScale::Factor(f),
        Some(f) => return Err(PyValueError::new_err(format!("depth_unit must be 'mm', 'm' or a positive number of mm per unit, got {f}"))),
    };
    let opts = DepthOptions { scale, non_finite_as_invalid: nan_as_invalid, ..Default::default() };
    depth_from_values(Path::new("depth array"), h, w, values, eight_bit, &opts).map_err(input_error)
}

fn frame(rgb: Option<Buf>, depth: Buf, dtype: &str, mm_per_unit: Option<f32>, nan_as_invalid: bool) -> PyResult<(Option<RgbImage>, DepthImage)> {
    let rgb = rgb_image(rgb)?;
    let depth = depth_image(depth, dtype, mm_per_unit, nan_as_invalid)?;
    if let Some(r) = &rgb {
        check_pair(Path::new("rgb array"), r, Path::new("depth array"), &depth).map_err(input_error)?;
    }
    Ok((rgb, depth))
}

#[pymethods]
impl NativePredictor {
    #[new]
    #[pyo3(signature = (config=None, weights=None, device="cpu", threads=None, score_thresh=0.5, nms_thresh=0.5, cgnet=None))]
    fn new(
        py: Python<'_>,
        config: Option<&str>,
        weights: Option<PathBuf>,
        device: &str,
        threads: Option<usize>,
        score_thresh: f32,
        nms_thresh: f32,
        cgnet: Option<PathBuf>,
    ) -> PyResult<NativePredictor> {
        for (name, v) in [("score_thresh", score_thresh), ("nms_thresh", nms_thresh)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(PyValueError::new_err(format!("{name} must be within [0, 1], got {v}")));
            }
        }
        let device = match device {
            "cpu" => candle_core::Device::Cpu,
            #[cfg(feature = "cuda")]
            "cuda" => candle_core::Device::new_cuda(0).map_err(|e| PyRuntimeError::new_err(format!("cannot open CUDA device 0: {e}")))?,
            #[cfg(not(feature = "cuda"))]
            "cuda" => return Err(PyValueError::new_err("this build of uoais has no CUDA support (build the package with the `cuda` feature)")),
            other => return Err(PyValueError::new_err(format!("device must be 'cpu' or 'cuda', got {other:?}"))),
        };
        let (config, weights) = match uoais::ModelChoice::from_options(config, weights.as_deref()) {
            uoais::ModelChoice::Shipped(_) => (None, None),
            uoais::ModelChoice::Files { config, weights } => (Some(config), Some(weights.to_path_buf())),
            uoais::ModelChoice::ConfigWithoutWeights(c) => {
                return Err(PyValueError::new_err(format!(
                    "config={c:?} needs weights=...; give neither to use the shipped model ({})",
                    DEFAULT_MODEL.name
                )))
            }
        };
        if let Some(config) = config {
            let looks_like_file = config.ends_with(".yaml") || config.ends_with(".yml") || config.contains('/');
            if looks_like_file && !Path::new(config).is_file() {
                return Err(PyFileNotFoundError::new_err(format!("config file {config} does not exist")));
            }
        }
        if let Some(w) = weights.as_ref().filter(|w| !w.is_file()) {
            return Err(PyFileNotFoundError::new_err(format!("weights file {} does not exist", w.display())));
        }
        if let Some(c) = cgnet.as_ref().filter(|c| !c.is_file()) {
            return Err(PyFileNotFoundError::new_err(format!("CG-Net weights file {} does not exist", c.display())));
        }
        let threads = set_threads(threads)?;
        let mut cfg = match config {
            Some(config) => resolve_config(config).map_err(|e| value(e.context(format!("cannot load config {config}"))))?,
            None => DEFAULT_MODEL.config().map_err(value)?,
        };
        cfg.roi_heads.score_thresh_test = score_thresh;
        cfg.roi_heads.nms_thresh_test = nms_thresh;
        let config = config.map(str::to_string).unwrap_or_else(|| DEFAULT_MODEL.label());
        py.detach(move || {
            let predictor = match &weights {
                Some(weights) => Predictor::load(&cfg, weights, &device)
                    .map_err(|e| value(e.context(format!("cannot load UOAIS-Net weights from {}", weights.display()))))?,
                None => DEFAULT_MODEL.predictor(&cfg, &device).map_err(value)?,
            };
            let cgnet = cgnet.map(|p| Foreground::load(&p, &device)).transpose().map_err(value)?;
            Ok(NativePredictor { predictor, cgnet, config, threads })
        })
    }

    #[getter]
    fn config(&self) -> &str {
        &self.config
    }

    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }

    /// (width, height) of the network input.
    #[getter]
    fn input_size(&self) -> (usize, usize) {
        self.predictor.input_spec().img_size
    }

    #[getter]
    fn needs_rgb(&self) -> bool {
        self.predictor.input_spec().layout.needs_colour()
    }

    /// (score, NMS) thresholds the model was loaded with.
    #[getter]
    fn thresholds(&self) -> (f32, f32) {
        let t = self.predictor.thresholds();
        (t.score, t.nms)
    }

    #[pyo3(signature = (rgb, depth, depth_dtype, mm_per_unit, nan_as_invalid, score_thresh, nms_thresh, original_size, image))]
    #[allow(clippy::too_many_arguments)]
    fn predict(
        &self,
        py: Python<'_>,
        rgb: Option<Buf>,
        depth: Buf,
        depth_dtype: &str,
        mm_per_unit: Option<f32>,
        nan_as_invalid: bool,
        score_thresh: Option<f32>,
        nms_thresh: Option<f32>,
        original_size: bool,
        image: String,
    ) -> PyResult<NativeResult> {
        if self.predictor.input_spec().layout.needs_colour() && rgb.is_none() {
            return Err(PyValueError::new_err(format!("the {} model needs a colour image: give rgb", self.config)));
        }
        for (name, v) in [("score_thresh", score_thresh), ("nms_thresh", nms_thresh)] {
            if let Some(v) = v.filter(|v| !(0.0..=1.0).contains(v)) {
                return Err(PyValueError::new_err(format!("{name} must be within [0, 1], got {v}")));
            }
        }
        let rgb = rgb.map(|(b, h, w)| (b.to_vec(), h, w));
        let depth = (depth.0.to_vec(), depth.1, depth.2);
        let dtype = depth_dtype.to_string();
        py.detach(move || {
            let (rgb, depth) = frame(rgb.as_ref().map(|(b, h, w)| (b.as_slice(), *h, *w)), (&depth.0, depth.1, depth.2), &dtype, mm_per_unit, nan_as_invalid)?;
            let opts = PredictOptions { output_hw: original_size.then_some((depth.height, depth.width)), score_thresh, nms_thresh };
            let mut timer = StageTimer::disabled();
            let mut pred = self.predictor.predict_with(rgb.as_ref(), Some(&depth), &opts, &mut Trace::off(), &mut timer).map_err(runtime)?;
            if let Some(fg) = &self.cgnet {
                fg.filter_demo(&mut pred.instances, &pred.input).map_err(runtime)?;
            }
            let vis_network = if original_size { None } else { Some(pred.network_panels().map_err(runtime)?) };
            let graph = uoais::scene::graph_of_frame(&pred.instances, Some(&depth), &Default::default());
            Ok(NativeResult { instances: pred.instances, image, vis_network, graph })
        })
    }
}

/// One image's instances.
#[pyclass(frozen, module = "uoais._native")]
struct NativeResult {
    instances: AmodalInstances,
    image: String,
    /// The network-size panels, for results at the network size.
    vis_network: Option<(image::RgbImage, image::GrayImage)>,
    graph: uoais::OcclusionGraph,
}

#[pymethods]
impl NativeResult {
    fn __len__(&self) -> usize {
        self.instances.len()
    }

    /// (height, width) of the masks.
    #[getter]
    fn image_size(&self) -> (usize, usize) {
        self.instances.image_size
    }

    #[getter]
    fn image(&self) -> &str {
        &self.image
    }

    #[getter]
    fn boxes(&self) -> Vec<[f32; 4]> {
        self.instances.boxes.clone()
    }

    #[getter]
    fn scores(&self) -> Vec<f32> {
        self.instances.scores.clone()
    }

    #[getter]
    fn occluded(&self) -> Vec<bool> {
        self.instances.occluded.clone()
    }

    #[getter]
    fn occlusion_scores(&self) -> Vec<f32> {
        self.instances.occlusion_scores.clone()
    }

    /// `which` (visible, amodal, invisible) masks as N·H·W bytes of 0/1.
    fn masks<'py>(&self, py: Python<'py>, which: &str) -> PyResult<Bound<'py, PyBytes>> {
        let m: &[BitMask] = match which {
            "visible" => &self.instances.visible_masks,
            "amodal" => &self.instances.amodal_masks,
            "invisible" => &self.instances.invisible_masks,
            other => return Err(PyValueError::new_err(format!("no {other:?} masks (visible, amodal, invisible)"))),
        };
        let mut out = Vec::with_capacity(m.len() * self.instances.image_size.0 * self.instances.image_size.1);
        for mask in m {
            out.extend(mask.to_bytes().iter().map(|&v| u8::from(v != 0)));
        }
        Ok(PyBytes::new(py, &out))
    }

    /// The retrieval plan of `uoais plan` as JSON: `target` an instance index or `point` an
    /// (x, y) pixel; `rule` "graph" or "paper".
    #[pyo3(signature = (target=None, point=None, rule="graph"))]
    fn plan(&self, target: Option<usize>, point: Option<(usize, usize)>, rule: &str) -> PyResult<String> {
        let rule = match rule {
            "graph" => uoais::Rule::Graph,
            "paper" => uoais::Rule::Paper,
            other => return Err(PyValueError::new_err(format!("rule must be 'graph' or 'paper', got {other:?}"))),
        };
        let target = match (target, point) {
            (Some(i), None) => uoais::scene::Target::Index(i),
            (None, Some((x, y))) => uoais::scene::Target::Point(x, y),
            _ => return Err(PyValueError::new_err("give exactly one of target (an instance index) or point (x, y)")),
        };
        let plan = uoais::scene::plan_for_instances(&self.instances, &self.graph, target, rule).map_err(value)?;
        serde_json::to_string(&plan).map_err(|e| runtime(e.into()))
    }

    /// The saved-predictions JSON `uoais infer` writes (one line).
    fn to_json(&self) -> PyResult<String> {
        let mut record = output::from_instances(&self.image, &self.instances);
        record.occlusion_graph = Some(self.graph.clone());
        record.to_json_string().map_err(runtime)
    }

    /// colour | depth | predictions as (bytes, height, width) of an RGB image, like
    /// `uoais infer`'s PNG. Results at the network size draw the images the model saw; results
    /// at the input size draw `rgb`/`depth` as given.
    #[pyo3(signature = (rgb, depth, depth_dtype, mm_per_unit, nan_as_invalid))]
    fn visualize<'py>(
        &self,
        py: Python<'py>,
        rgb: Option<Buf>,
        depth: Option<Buf>,
        depth_dtype: &str,
        mm_per_unit: Option<f32>,
        nan_as_invalid: bool,
    ) -> PyResult<(Bound<'py, PyBytes>, usize, usize)> {
        let (c, d) = match (&self.vis_network, depth) {
            (Some(panels), _) => panels.clone(),
            (None, Some(depth)) => {
                let (rgb, depth) = frame(rgb, depth, depth_dtype, mm_per_unit, nan_as_invalid)?;
                output::original_panels(rgb.as_ref(), Some(&depth)).map_err(value)?
            }
            (None, None) => return Err(PyValueError::new_err("visualize needs the depth image of the result")),
        };
        let img = output::render(&c, &d, &self.instances).map_err(value)?;
        let (w, h) = img.dimensions();
        Ok((PyBytes::new(py, img.as_raw()), h as usize, w as usize))
    }

    /// The visualisation as PNG file bytes (what `uoais infer` writes).
    #[staticmethod]
    fn encode_png<'py>(py: Python<'py>, rgb: &[u8], height: usize, width: usize) -> PyResult<Bound<'py, PyBytes>> {
        let img = image::RgbImage::from_raw(width as u32, height as u32, rgb.to_vec()).ok_or_else(|| PyValueError::new_err("rgb buffer size"))?;
        Ok(PyBytes::new(py, &output::encode_png(&img).map_err(runtime)?))
    }
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativePredictor>()?;
    m.add_class::<NativeResult>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
