//! The bundle's configuration section: frame size, camera, layers, thresholds.
