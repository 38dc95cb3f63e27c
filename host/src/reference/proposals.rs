//! Float reference of the edge-box proposal stage.
