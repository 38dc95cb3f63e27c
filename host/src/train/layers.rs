//! k-means pseudo-distance layers from training obstacles.
