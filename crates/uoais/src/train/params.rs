//! The model's tensors for training: trainable ones as candle `Var`s, frozen ones (FrozenBN
//! statistics and affine terms, the RGB stem / res2 under FREEZE_AT 2) as plain tensors; served
//! to the inference modules' constructors through a `VarBuilder`, so the checkpoint names map
//! one to one and the same code runs in both modes (TRAINING.md §4).

use super::init::init_tensor;
use super::rng::TrainRng;
use super::solver::Param;
use crate::config::{BackboneKind, UoaisConfig};
use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::VarBuilder;
use std::collections::{BTreeMap, HashMap};
use std::sync::Mutex;

/// Whether the tensor `name` is updated by the optimizer.
///
/// FrozenBN tensors (`*.norm.*`) never are; with `FREEZE_AT = k`, the RGB branch's stem
/// (k ≥ 1) and stages res2..res_k (k ≥ 2) are frozen (the single ResNet's in the depth-only /
/// RGB-only models). The depth branch of the RGB-D model is never frozen.
pub fn is_trainable(name: &str, cfg: &UoaisConfig) -> bool {
    if name.contains(".norm.") || name.ends_with("running_mean") || name.ends_with("running_var") {
        return false;
    }
    let prefix = match cfg.backbone.kind {
        BackboneKind::RgbdLateFusion => "backbone.bottom_up_rgb.",
        BackboneKind::Depth | BackboneKind::Rgb => "backbone.bottom_up.",
    };
    let Some(rest) = name.strip_prefix(prefix) else { return true };
    let freeze_at = cfg.backbone.resnet.freeze_at;
    if rest.starts_with("stem.") {
        return freeze_at < 1;
    }
    for stage in 2..=5 {
        if rest.starts_with(&format!("res{stage}.")) {
            return freeze_at < stage;
        }
    }
    true
}

enum Entry {
    Trainable(Var),
    Fixed(Tensor),
}

/// Every tensor the model asked for, by checkpoint name.
pub struct ParamStore {
    entries: Mutex<BTreeMap<String, Entry>>,
    /// Loaded values not yet requested (taken when the model asks for them).
    loaded: Mutex<HashMap<String, Tensor>>,
    /// Generator for tensors missing from `loaded` (from-scratch init); `None`: missing is an error.
    rng: Option<Mutex<TrainRng>>,
    cfg: UoaisConfig,
    device: Device,
}

impl ParamStore {
    /// A store over `loaded` (e.g. a checkpoint's state dict); tensors the model requests
    /// that are not in it are initialised by the official rules from `rng`, or are an error
    /// when `rng` is `None`.
    pub fn new(loaded: HashMap<String, Tensor>, cfg: &UoaisConfig, rng: Option<TrainRng>, device: &Device) -> Self {
        ParamStore {
            entries: Mutex::new(BTreeMap::new()),
            loaded: Mutex::new(loaded),
            rng: rng.map(Mutex::new),
            cfg: cfg.clone(),
            device: device.clone(),
        }
    }

    fn fetch(&self, name: &str, shape: &Shape) -> candle_core::Result<Tensor> {
        let mut entries = self.entries.lock().map_err(|_| candle_core::Error::Msg("param store poisoned".into()))?;
        if let Some(e) = entries.get(name) {
            let t = match e {
                Entry::Trainable(v) => v.as_tensor().clone(),
                Entry::Fixed(t) => t.clone(),
            };
            if t.shape() != shape {
                candle_core::bail!("`{name}`: requested shape {shape:?}, stored {:?}", t.shape());
            }
            return Ok(t);
        }
        let loaded = self.loaded.lock().map_err(|_| candle_core::Error::Msg("param store poisoned".into()))?.remove(name);
        let value = match loaded {
            Some(t) => {
                if t.shape() != shape {
                    candle_core::bail!("checkpoint tensor `{name}` has shape {:?}, the model expects {shape:?}", t.shape());
                }
                t.to_dtype(DType::F32)?.to_device(&self.device)?
            }
            None => match &self.rng {
                Some(rng) => {
                    let mut rng = rng.lock().map_err(|_| candle_core::Error::Msg("param store poisoned".into()))?;
                    init_tensor(name, shape, &mut rng, &self.device)?
                }
                None => candle_core::bail!("the checkpoint has no tensor `{name}` (shape {shape:?})"),
            },
        };
        let (entry, t) = if is_trainable(name, &self.cfg) {
            let v = Var::from_tensor(&value)?;
            let t = v.as_tensor().clone();
            (Entry::Trainable(v), t)
        } else {
            (Entry::Fixed(value.clone()), value)
        };
        entries.insert(name.to_string(), entry);
        Ok(t)
    }

    /// The trainable tensors requested so far, by name.
    pub fn trainable(&self) -> Vec<Param> {
        let entries = self.entries.lock().expect("param store poisoned");
        entries
            .iter()
            .filter_map(|(n, e)| match e {
                Entry::Trainable(v) => Some(Param { name: n.clone(), var: v.clone() }),
                Entry::Fixed(_) => None,
            })
            .collect()
    }

    /// Every requested tensor (current values), by name: the model's state dict.
    pub fn state_dict(&self) -> BTreeMap<String, Tensor> {
        let entries = self.entries.lock().expect("param store poisoned");
        entries
            .iter()
            .map(|(n, e)| {
                let t = match e {
                    Entry::Trainable(v) => v.as_tensor().detach(),
                    Entry::Fixed(t) => t.clone(),
                };
                (n.clone(), t)
            })
            .collect()
    }

    /// Where the store's tensors live.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The current value of a tensor the model already requested (detached).
    pub fn value(&self, name: &str) -> candle_core::Result<Tensor> {
        let entries = self.entries.lock().map_err(|_| candle_core::Error::Msg("param store poisoned".into()))?;
        match entries.get(name) {
            Some(Entry::Trainable(v)) => Ok(v.as_tensor().detach()),
            Some(Entry::Fixed(t)) => Ok(t.clone()),
            None => candle_core::bail!("the model never requested `{name}`"),
        }
    }

    /// Replaces the value of a frozen tensor the model already requested (e.g. FrozenBN
    /// statistics set by a calibration pass); trainable ones go through the optimizer only.
    pub fn set_fixed(&self, name: &str, value: Tensor) -> candle_core::Result<()> {
        let mut entries = self.entries.lock().map_err(|_| candle_core::Error::Msg("param store poisoned".into()))?;
        match entries.get_mut(name) {
            Some(Entry::Fixed(t)) => {
                if t.shape() != value.shape() {
                    candle_core::bail!("`{name}`: stored shape {:?}, new value {:?}", t.shape(), value.shape());
                }
                *t = value.to_dtype(DType::F32)?.to_device(&self.device)?;
                Ok(())
            }
            Some(Entry::Trainable(_)) => candle_core::bail!("`{name}` is trainable; only frozen tensors can be replaced"),
            None => candle_core::bail!("the model never requested `{name}`"),
        }
    }

    /// Names in the loaded state dict the model never asked for (e.g. `pixel_mean`).
    pub fn unused_loaded(&self) -> Vec<String> {
        let mut v: Vec<String> = self.loaded.lock().expect("param store poisoned").keys().cloned().collect();
        v.sort();
        v
    }
}

/// The `VarBuilder` backend over a shared [`ParamStore`].
pub struct StoreBackend(pub std::sync::Arc<ParamStore>);

impl SimpleBackend for StoreBackend {
    fn get(&self, s: Shape, name: &str, _h: candle_nn::Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let t = self.0.fetch(name, &s)?;
        // Casting or moving would create a new tensor id and cut the gradient path.
        if t.dtype() != dtype || !t.device().same_device(dev) {
            candle_core::bail!("`{name}`: requested {dtype:?} on {dev:?}, the training store holds f32 on its device");
        }
        Ok(t)
    }

    fn get_unchecked(&self, name: &str, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let shape = {
            let loaded = self.0.loaded.lock().map_err(|_| candle_core::Error::Msg("param store poisoned".into()))?;
            let entries = self.0.entries.lock().map_err(|_| candle_core::Error::Msg("param store poisoned".into()))?;
            match (entries.get(name), loaded.get(name)) {
                (Some(Entry::Trainable(v)), _) => v.shape().clone(),
                (Some(Entry::Fixed(t)), _) | (None, Some(t)) => t.shape().clone(),
                (None, None) => candle_core::bail!("the training store has no tensor `{name}`"),
            }
        };
        self.get(shape, name, candle_nn::Init::Const(0.0), dtype, dev)
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.0.entries.lock().map(|e| e.contains_key(name)).unwrap_or(false)
            || self.0.loaded.lock().map(|l| l.contains_key(name)).unwrap_or(false)
            || self.0.rng.is_some()
    }
}

/// A root `VarBuilder` over `store` (f32, the store's device).
pub fn var_builder(store: std::sync::Arc<ParamStore>) -> VarBuilder<'static> {
    let device = store.device.clone();
    VarBuilder::from_backend(Box::new(StoreBackend(store)), DType::F32, device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::presets;

    #[test]
    fn freeze_at_two_freezes_rgb_stem_and_res2_only() {
        let c = presets::rgbd();
        assert!(!is_trainable("backbone.bottom_up_rgb.stem.conv1.weight", &c));
        assert!(!is_trainable("backbone.bottom_up_rgb.res2.0.conv1.weight", &c));
        assert!(!is_trainable("backbone.bottom_up_rgb.res3.0.conv1.norm.weight", &c));
        assert!(is_trainable("backbone.bottom_up_rgb.res3.0.conv1.weight", &c));
        assert!(is_trainable("backbone.bottom_up_depth.stem.conv_1.weight", &c));
        assert!(is_trainable("backbone.bottom_up_depth.res_2.0.conv1.weight", &c));
        assert!(is_trainable("roi_heads.occ_cls_mask_head.deconv.weight", &c));
        let d = presets::depth();
        assert!(!is_trainable("backbone.bottom_up.res2.2.conv3.weight", &d));
        assert!(is_trainable("backbone.bottom_up.res4.0.conv1.weight", &d));
    }

    #[test]
    fn builder_serves_vars_for_trainable_and_tensors_for_frozen() -> anyhow::Result<()> {
        let c = presets::tiny_rgbd();
        let dev = Device::Cpu;
        let mut loaded = HashMap::new();
        loaded.insert("a.weight".to_string(), Tensor::ones((2, 3), DType::F32, &dev)?);
        loaded.insert("backbone.bottom_up_rgb.stem.conv1.weight".to_string(), Tensor::ones(4, DType::F32, &dev)?);
        let store = std::sync::Arc::new(ParamStore::new(loaded, &c, None, &dev));
        let vb = var_builder(store.clone());
        let a = vb.pp("a").get((2, 3), "weight")?;
        let _f = vb.pp("backbone.bottom_up_rgb.stem.conv1").get(4, "weight")?;
        assert!(vb.get(5, "missing").is_err());
        let params = store.trainable();
        assert_eq!(params.len(), 1);
        assert_eq!(params[0].var.as_tensor().id(), a.id());
        let g = a.sum_all()?.backward()?;
        assert!(g.get(params[0].var.as_tensor()).is_some());
        assert_eq!(store.state_dict().len(), 2);
        Ok(())
    }
}
