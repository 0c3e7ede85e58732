//! One synthetic sample from a seed: scene layout, camera, render, sensor artefacts, annotations.

use super::annotate::{annotate, InstanceAnnotation};
use super::camera::{Camera, Intrinsics};
use super::material::{hsv, Material};
use super::math::{v3, Mat3, Pose, Vec3};
use super::mesh::Aabb;
use super::placement::HeightMap;
use super::render::{render, Render};
use super::scene::{bin, table, BinSize, Light, Scene, SceneKind, SceneObject};
use super::sensor::{colour_noise, SensorModel};
use super::shapes::{random_object, UserMesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::TAU;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneChoice {
    Table,
    Bin,
    /// Table or bin with equal probability per image.
    Mixed,
}

#[derive(Debug, Clone)]
pub struct SynthConfig {
    pub width: usize,
    pub height: usize,
    /// Focal length fx = fy in pixels; `None`: a D435's 615 px at 640 wide, scaled to `width`.
    pub focal: Option<f64>,
    pub scene: SceneChoice,
    /// Objects per image, drawn uniformly from this inclusive range (fewer if they do not fit).
    pub min_objects: usize,
    pub max_objects: usize,
    pub meshes: Vec<Arc<UserMesh>>,
    /// Probability that an object is a user mesh (when any are given).
    pub mesh_fraction: f64,
    /// Depth artefacts; `None` writes the exact depth.
    pub sensor: Option<SensorModel>,
    /// σ of additive colour noise in 8-bit levels (0 = none).
    pub colour_noise: f64,
    pub shadows: bool,
    /// Objects with fewer visible pixels are not annotated (they stay in the image).
    pub min_visible_pixels: u64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            width: 640,
            height: 480,
            focal: None,
            scene: SceneChoice::Mixed,
            min_objects: 1,
            max_objects: 40,
            meshes: Vec::new(),
            mesh_fraction: 0.5,
            sensor: Some(SensorModel::default()),
            colour_noise: 2.0,
            shadows: true,
            min_visible_pixels: 1,
        }
    }
}

impl SynthConfig {
    /// Values that would make `generate` panic (a probability outside [0, 1]) or render garbage
    /// (a non-positive focal length, an empty image).
    pub fn validate(&self) -> Result<(), String> {
        if self.width < 8 || self.height < 8 {
            return Err(format!("image size {}x{} is below 8x8", self.width, self.height));
        }
        if let Some(f) = self.focal.filter(|f| !(f.is_finite() && *f > 0.0)) {
            return Err(format!("focal length {f} must be a positive number of pixels"));
        }
        if !(0.0..=1.0).contains(&self.mesh_fraction) {
            return Err(format!("mesh fraction {} is not a probability in [0, 1]", self.mesh_fraction));
        }
        if self.min_objects > self.max_objects {
            return Err(format!("object count range {}..={} is empty", self.min_objects, self.max_objects));
        }
        if !(self.colour_noise.is_finite() && self.colour_noise >= 0.0) {
            return Err(format!("colour noise {} must be a finite number >= 0", self.colour_noise));
        }
        if let Some(s) = &self.sensor {
            if !(0.0..=1.0).contains(&s.edge_dropout) {
                return Err(format!("sensor edge dropout {} is not a probability in [0, 1]", s.edge_dropout));
            }
        }
        Ok(())
    }

    pub fn intrinsics(&self) -> Intrinsics {
        match self.focal {
            Some(f) => Intrinsics::with_focal(self.width, self.height, f),
            None => Intrinsics::d435(self.width, self.height),
        }
    }
}

/// Everything one generated image consists of.
#[derive(Debug, Clone)]
pub struct SynthSample {
    pub scene: Scene,
    pub camera: Camera,
    /// Noiseless render (exact depth in m, id map, colour before noise is added to `colour`).
    pub render: Render,
    /// Depth as the sensor would give it (m, 0 = no return); equals `render.depth` without noise.
    pub depth: Vec<f32>,
    /// RGB8 as written (with colour noise, if any).
    pub colour: Vec<u8>,
    pub instances: Vec<InstanceAnnotation>,
}

/// The seed of image `index` of a run: SplitMix64 of the run seed, the split name and the index,
/// so each image is reproducible on its own, whatever the thread count or which images precede it.
pub fn image_seed(seed: u64, split: &str, index: u64) -> u64 {
    let mut h = seed ^ 0x5851_F42D_4C95_7F2D;
    for b in split.bytes().chain(index.to_le_bytes()) {
        h = splitmix(h ^ b as u64);
    }
    h
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Lays out a random scene (support + objects resting on it).
pub fn random_scene(cfg: &SynthConfig, rng: &mut impl Rng) -> Scene {
    let kind = match cfg.scene {
        SceneChoice::Table => SceneKind::Table,
        SceneChoice::Bin => SceneKind::Bin,
        SceneChoice::Mixed => {
            if rng.gen_bool(0.5) {
                SceneKind::Table
            } else {
                SceneKind::Bin
            }
        }
    };
    let (lo, hi) = (cfg.min_objects.min(cfg.max_objects), cfg.max_objects.max(cfg.min_objects));
    let n = rng.gen_range(lo..=hi);
    let table_mat = Material::random_support(rng);
    let (support, (x0, y0, x1, y1), max_top) = match kind {
        SceneKind::Table => {
            // Workspace grows with the object count (~0.02 m² per object).
            let half = (0.02 * n as f64 + 0.04).sqrt() / 2.0;
            (vec![table(2.4, 1.8, 0.0, table_mat)], (-half, -half, half, half), 0.35)
        }
        SceneKind::Bin => {
            let size = BinSize {
                inner_x: rng.gen_range(0.3..0.5),
                inner_y: rng.gen_range(0.22..0.38),
                wall_height: rng.gen_range(0.08..0.18),
                wall: 0.01,
            };
            let mut parts = vec![table(2.4, 1.8, -0.01, table_mat)];
            parts.extend(bin(size, Material::random_support(rng)));
            let (hx, hy) = (size.inner_x / 2.0, size.inner_y / 2.0);
            (parts, (-hx, -hy, hx, hy), size.wall_height + 0.15)
        }
    };
    let mut hm = HeightMap::new(x0, y0, x1, y1, 0.0, 0.0025);
    let mut objects = Vec::new();
    'objects: for _ in 0..n {
        let (mut mesh, mut label) = random_object(rng, &cfg.meshes, cfg.mesh_fraction);
        for attempt in 0..30 {
            if attempt % 10 == 9 {
                (mesh, label) = random_object(rng, &cfg.meshes, cfg.mesh_fraction);
            }
            let bb = match mesh.aabb() {
                Some(b) => b,
                None => continue 'objects,
            };
            let (hx, hy) = (bb.size().x / 2.0, bb.size().y / 2.0);
            if x1 - x0 <= 2.0 * hx || y1 - y0 <= 2.0 * hy {
                continue;
            }
            let (x, y) = (rng.gen_range(x0 + hx..x1 - hx), rng.gen_range(y0 + hy..y1 - hy));
            let moved = mesh.transformed(&Pose::new(Mat3::IDENTITY, v3(x, y, 1.0 - bb.min.z)));
            if let Some(d) = hm.drop(&moved, max_top) {
                let placed = moved.transformed(&Pose::new(Mat3::IDENTITY, v3(0.0, 0.0, d.dz)));
                objects.push(SceneObject { mesh: placed, material: Material::random_object(rng), casts_shadow: true, label });
                continue 'objects;
            }
        }
    }
    let light_el = rng.gen_range(35f64..85.0).to_radians();
    let light_az = rng.gen_range(0.0..TAU);
    let tint = [rng.gen_range(0.9..1.0), rng.gen_range(0.9..1.0), rng.gen_range(0.9..1.0)];
    let light = Light {
        direction: v3(light_el.cos() * light_az.cos(), light_el.cos() * light_az.sin(), light_el.sin()),
        colour: tint,
        ambient: rng.gen_range(0.25..0.45),
        diffuse: rng.gen_range(0.5..0.85),
    };
    Scene {
        kind,
        support,
        objects,
        light,
        shadows: cfg.shadows,
        background: hsv(rng.gen_range(0.0..1.0), rng.gen_range(0.0..0.3), rng.gen_range(0.1..0.5)),
        workspace: Aabb { min: v3(x0, y0, 0.0), max: v3(x1, y1, max_top) },
    }
}

/// A random viewpoint looking at the objects from above the support.
pub fn random_camera(scene: &Scene, intr: Intrinsics, rng: &mut impl Rng) -> Camera {
    let centres: Vec<Vec3> = scene.objects.iter().filter_map(|o| o.mesh.aabb().map(|b| b.center())).collect();
    let mut target = if centres.is_empty() {
        scene.workspace.center()
    } else {
        centres.iter().fold(Vec3::default(), |a, &c| a + c) * (1.0 / centres.len() as f64)
    };
    target.z = target.z.min(0.08);
    target = target + v3(rng.gen_range(-0.03..0.03), rng.gen_range(-0.03..0.03), 0.0);
    let side = scene.workspace.size().x.max(scene.workspace.size().y);
    let dist = rng.gen_range(0.5 + 0.4 * side..0.7 + 0.6 * side);
    let el = match scene.kind {
        SceneKind::Table => rng.gen_range(30f64..85.0),
        SceneKind::Bin => rng.gen_range(50f64..88.0),
    }
    .to_radians();
    let az = rng.gen_range(0.0..TAU);
    let eye = target + v3(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()) * dist;
    let cam = Camera::look_at(intr, eye, target, v3(0.0, 0.0, 1.0));
    let roll = Mat3::rot_z(rng.gen_range(-8f64..8.0).to_radians());
    let rot = roll.mul_mat(&cam.world_to_camera.rotation);
    Camera { intrinsics: intr, world_to_camera: Pose::new(rot, -rot.mul_vec(eye)) }
}

/// Generates the sample for one image seed (see [`image_seed`]).
pub fn generate(cfg: &SynthConfig, seed: u64) -> SynthSample {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scene = random_scene(cfg, &mut rng);
    let intr = cfg.intrinsics();
    // A viewpoint that sees no object is useless (and breaks OSD-style evaluation): retry.
    let mut camera = random_camera(&scene, intr, &mut rng);
    let mut rendered = render(&scene, &camera);
    let mut instances = annotate(&scene, &camera, &rendered, cfg.min_visible_pixels);
    for _ in 0..8 {
        if !instances.is_empty() || scene.objects.is_empty() {
            break;
        }
        camera = random_camera(&scene, intr, &mut rng);
        rendered = render(&scene, &camera);
        instances = annotate(&scene, &camera, &rendered, cfg.min_visible_pixels);
    }
    let depth = match &cfg.sensor {
        Some(s) => s.apply(&rendered.depth, rendered.width, intr.fx, &mut rng),
        None => rendered.depth.clone(),
    };
    let mut colour = rendered.colour.clone();
    if cfg.colour_noise > 0.0 {
        colour_noise(&mut colour, cfg.colour_noise, &mut rng);
    }
    SynthSample { scene, camera, render: rendered, depth, colour, instances }
}
