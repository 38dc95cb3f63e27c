//! Obstacle-aware occlusion edges (spec §4). Filled in by the occlusion stage.
