//! Occlusion-aware scene understanding on top of the predicted instances: the occlusion graph
//! (who hides whom, layers, broken cycles — [`graph`]), retrieval planning (which objects to
//! remove before grasping a target — [`plan`]) and the exact occlusion relations of synthetic
//! scenes that `uoais eval-order` scores them against ([`truth`]), per-instance 3-D from the depth
//! ([`geometry`]) and the ROS node's RANSAC table-plane filter ([`plane`]).
//!
//! ```
//! use uoais::scene::{build_graph_from_masks, plan_retrieval, GraphOptions, InstancePlaces, Rule};
//! use uoais::structures::BitMask;
//! let rect = |x0: usize, x1: usize| {
//!     let mut m = BitMask::new(20, 60);
//!     (5..15).for_each(|y| (x0..x1).for_each(|x| m.set(y, x, true)));
//!     m
//! };
//! // B (index 1) stands in front of the right half of A (index 0).
//! let (a, b) = (rect(5, 30), rect(20, 45));
//! let (visible, amodal) = (vec![a.and_not(&b).unwrap(), b.clone()], vec![a, b]);
//! let graph = build_graph_from_masks(&visible, &amodal, None, &GraphOptions::default());
//! assert_eq!(graph.layers, vec![1, 0]);
//! let places = InstancePlaces::from_masks(&visible, &amodal);
//! let plan = plan_retrieval(&graph, &places, 0, Rule::Graph).unwrap();
//! assert_eq!(plan.order(), vec![1]);
//! ```

pub mod geometry;
pub mod graph;
pub mod plan;
pub mod plane;
pub mod truth;

pub use graph::{build_graph, build_graph_from_masks, graph_of_frame, BrokenCycle, GraphOptions, OcclusionEdge, OcclusionGraph, RejectedEdge};
pub use geometry::{instance_geometry, InstanceGeometry, Intrinsics, SceneGeometry, TablePlane};
pub use plane::{filter_plane_instances, fit_table_plane, table_plane_filter, Plane, PlaneOptions};
pub use plan::{instance_at, plan_for_instances, plan_for_places, plan_retrieval, InstancePlaces, PlanStep, RetrievalPlan, Rule, Target};
pub use truth::{OcclusionTruth, OcclusionTruthFile, OcclusionTruthImage, TruthInstance, TruthRelation};
