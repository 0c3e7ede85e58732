//! CG-Net foreground segmentation (`foreground_segmentation/model.py`, spec §12): the network,
//! its input, the foreground mask and the instance filter the `--use-cgnet` option applies.
//! A model of its own beside UOAIS-Net: it shares only `ops`, `checkpoint` and `preprocess`.

mod filter;
mod input;
mod layers;
mod mask;
mod net;

pub use filter::Foreground;
pub use input::{cgnet_input, CGNET_INPUT_SIZE};
pub use mask::{argmax_mask, filter_instances, foreground_mask, keep_instance, OverlapRule};
pub use net::{CgNet, CGNET_CLASSES, CGNET_IN_CHANNELS};
