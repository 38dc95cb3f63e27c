//! Float reference of the occlusion-edge stage.
