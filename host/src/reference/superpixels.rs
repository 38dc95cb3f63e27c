//! Float reference of the superpixel and atomic-edge stages.
